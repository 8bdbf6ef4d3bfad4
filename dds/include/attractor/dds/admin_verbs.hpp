#pragma once
/// @file admin_verbs.hpp
/// The admin verbs, declared once: every verb's wire value (the IDL's AdminVerb, in the same
/// order), its name in logs, the attractorctl verb that sends it, whether it changes state
/// (only operators may send it: attractor/admin/rw/), whether it is queued to the skill's
/// learning worker (ordered with the skill's batches) and which request fields it uses. The
/// daemon's permission check, its log names and its read-only list, the client's writer choice
/// and its messages all follow from this table; a verb added later is one row here (and one in
/// the IDL) plus its handler.
///
/// A plain header (no Cyclone, no generated types): the robot-side client's public API uses it.

#include <array>
#include <cstddef>
#include <cstdint>
#include <optional>
#include <string>
#include <string_view>

namespace attractor::dds {

/// The admin verbs, in the order of the IDL's AdminVerb (checked where both are seen).
enum class AdminVerb : std::uint8_t {
  kStatus,        ///< The daemon status (reply payload_json).
  kListSkills,    ///< Skills with active / latest versions.
  kListVersions,  ///< skill: the skill's versions.
  kShow,          ///< skill, version (0 = active): one model.
  kPin,           ///< skill, version: make it active and keep it active.
  kUnpin,         ///< skill: the newest learned version becomes active again.
  kRollback,      ///< skill, version (0 = the newest ok version below the active one).
  kExport,        ///< skill, version (0 = active), format "binary" | "json"; reply payload.
  kImport,        ///< skill, payload: a Protobuf model file (format as for kExport).
  kRefit,         ///< skill, variant "O1" | "O3" ("" = the configured one).
  kDelete,        ///< skill: delete the skill, its batches and versions.
  kAnnotate,      ///< skill, version, annotation "tag" | "untag" | "note", payload: the text.
  kListBatches,   ///< skill: every stored batch with its status, review and resemblance.
  kApprove,       ///< skill, version: activate a candidate held for review.
  kReject,        ///< skill, version: reject a candidate; its batches are excluded.
  kExclude,       ///< skill, payload "3,7": exclude batches, learn a version without them.
  kInclude,       ///< skill, payload "3,7": include batches again, learn a version with them.
  kExportBatch,   ///< skill, payload "3", format: one stored batch's demonstrations.
  kGc,            ///< skill, annotation "dry-run" | "": apply the retention policy now.
};

/// Which AdminRequest fields a verb reads.
struct AdminVerbFields {
  bool skill = false;       ///< `skill` (required unless the verb names none)
  bool version = false;     ///< `version`
  bool variant = false;     ///< `variant`: the stability variant (REFIT only)
  bool format = false;      ///< `format`: the model file's encoding (EXPORT, IMPORT)
  bool annotation = false;  ///< `annotation`: tag, untag or note (ANNOTATE); "dry-run" (GC)
  bool payload = false;     ///< `payload`: bytes (IMPORT's model file, ANNOTATE's text)
};

struct AdminVerbSpec {
  AdminVerb verb;
  std::string_view name;     ///< "LIST_VERSIONS": logs and refusals
  std::string_view command;  ///< "versions": the attractorctl verb, for messages to users
  bool writes;               ///< changes state: an operator's (attractor/admin/rw/) only
  bool queued;               ///< runs on the skill's learning worker, after its queued batches
  AdminVerbFields fields;
};

// clang-format off
inline constexpr std::array<AdminVerbSpec, 19> kAdminVerbs{{
  //  verb                       name             command     writes queued  skill  version variant format annot. payload
  {AdminVerb::kStatus,       "STATUS",        "status",       false, false, {false, false, false, false, false, false}},
  {AdminVerb::kListSkills,   "LIST_SKILLS",   "skills",       false, false, {false, false, false, false, false, false}},
  {AdminVerb::kListVersions, "LIST_VERSIONS", "versions",     false, false, {true,  false, false, false, false, false}},
  {AdminVerb::kShow,         "SHOW",          "show",         false, false, {true,  true,  false, false, false, false}},
  {AdminVerb::kPin,          "PIN",           "pin",          true,  false, {true,  true,  false, false, false, false}},
  {AdminVerb::kUnpin,        "UNPIN",         "unpin",        true,  false, {true,  false, false, false, false, false}},
  {AdminVerb::kRollback,     "ROLLBACK",      "rollback",     true,  false, {true,  true,  false, false, false, false}},
  {AdminVerb::kExport,       "EXPORT",        "export",       false, false, {true,  true,  false, true,  false, false}},
  {AdminVerb::kImport,       "IMPORT",        "import",       true,  true,  {true,  false, false, true,  false, true}},
  {AdminVerb::kRefit,        "REFIT",         "refit",        true,  true,  {true,  false, true,  false, false, false}},
  {AdminVerb::kDelete,       "DELETE",        "delete",       true,  true,  {true,  false, false, false, false, false}},
  {AdminVerb::kAnnotate,     "ANNOTATE",      "tag or note",  true,  false, {true,  true,  false, false, true,  true}},
  {AdminVerb::kListBatches,  "LIST_BATCHES",  "batches",      false, false, {true,  false, false, false, false, false}},
  {AdminVerb::kApprove,      "APPROVE",       "approve",      true,  true,  {true,  true,  false, false, false, false}},
  {AdminVerb::kReject,       "REJECT",        "reject",       true,  true,  {true,  true,  false, false, false, false}},
  {AdminVerb::kExclude,      "EXCLUDE",       "exclude",      true,  true,  {true,  false, false, false, false, true}},
  {AdminVerb::kInclude,      "INCLUDE",       "include",      true,  true,  {true,  false, false, false, false, true}},
  {AdminVerb::kExportBatch,  "EXPORT_BATCH",  "export-batch", false, false, {true,  false, false, true,  false, true}},
  {AdminVerb::kGc,           "GC",            "gc",           true,  true,  {true,  false, false, false, true,  false}},
}};
// clang-format on

/// The row of a wire value; nullopt for a value this build does not know (a newer client).
std::optional<AdminVerbSpec> FindAdminVerb(std::uint32_t wire);
/// The row of a verb.
const AdminVerbSpec& SpecOf(AdminVerb verb);
/// The wire value of a verb (its position in the IDL's enum).
constexpr std::uint32_t WireValue(AdminVerb verb) { return static_cast<std::uint32_t>(verb); }
/// The log name of a wire value: "STATUS", ..., or "verb 17" for an unknown one.
std::string AdminVerbName(std::uint32_t wire);
/// Whether a wire value changes state; an unknown verb does (refused to read-only senders).
bool AdminVerbWrites(std::uint32_t wire);
/// The attractorctl verbs that only read, for messages, in the table's order: "status, skills,
/// versions, show, export, batches" (with watch, which reads the model topic, after show when
/// `with_watch`).
std::string ReadOnlyCommands(bool with_watch = true);

}  // namespace attractor::dds
