#include "attractor/dds/admin_verbs.hpp"

#include <attractor.h>  // the IDL's AdminVerb, checked against the table

#include "attractor/model/error.hpp"

namespace attractor::dds {
namespace {

constexpr bool TableFollowsTheIdl() {
  constexpr attractor_msg_AdminVerb kIdl[] = {attractor_msg_ADMIN_VERB_STATUS,
                                              attractor_msg_ADMIN_VERB_LIST_SKILLS,
                                              attractor_msg_ADMIN_VERB_LIST_VERSIONS,
                                              attractor_msg_ADMIN_VERB_SHOW,
                                              attractor_msg_ADMIN_VERB_PIN,
                                              attractor_msg_ADMIN_VERB_UNPIN,
                                              attractor_msg_ADMIN_VERB_ROLLBACK,
                                              attractor_msg_ADMIN_VERB_EXPORT,
                                              attractor_msg_ADMIN_VERB_IMPORT,
                                              attractor_msg_ADMIN_VERB_REFIT,
                                              attractor_msg_ADMIN_VERB_DELETE,
                                              attractor_msg_ADMIN_VERB_ANNOTATE,
                                              attractor_msg_ADMIN_VERB_LIST_BATCHES,
                                              attractor_msg_ADMIN_VERB_APPROVE,
                                              attractor_msg_ADMIN_VERB_REJECT,
                                              attractor_msg_ADMIN_VERB_EXCLUDE,
                                              attractor_msg_ADMIN_VERB_INCLUDE,
                                              attractor_msg_ADMIN_VERB_EXPORT_BATCH,
                                              attractor_msg_ADMIN_VERB_GC};
  if (std::size(kIdl) != kAdminVerbs.size()) return false;
  for (std::size_t i = 0; i < kAdminVerbs.size(); ++i) {
    if (static_cast<std::uint32_t>(kIdl[i]) != i) return false;
    if (WireValue(kAdminVerbs[i].verb) != i) return false;
  }
  return true;
}
static_assert(TableFollowsTheIdl(), "kAdminVerbs must list the IDL's AdminVerb, in its order");

}  // namespace

std::optional<AdminVerbSpec> FindAdminVerb(std::uint32_t wire) {
  if (wire >= kAdminVerbs.size()) return std::nullopt;
  return kAdminVerbs[wire];
}

const AdminVerbSpec& SpecOf(AdminVerb verb) {
  const std::uint32_t i = WireValue(verb);
  ATTRACTOR_DEMAND(i < kAdminVerbs.size());
  return kAdminVerbs[i];
}

std::string AdminVerbName(std::uint32_t wire) {
  if (const auto spec = FindAdminVerb(wire)) return std::string(spec->name);
  return "verb " + std::to_string(wire);
}

bool AdminVerbWrites(std::uint32_t wire) {
  const auto spec = FindAdminVerb(wire);
  return !spec || spec->writes;
}

std::string ReadOnlyCommands(bool with_watch) {
  std::string out;
  for (const AdminVerbSpec& spec : kAdminVerbs) {
    if (spec.writes) continue;
    if (!out.empty()) out += ", ";
    out += spec.command;
    if (with_watch && spec.verb == AdminVerb::kShow) out += ", watch";
  }
  return out;
}

}  // namespace attractor::dds
