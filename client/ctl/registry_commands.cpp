// attractorctl's registry verbs: versions, show SKILL, diff, tag, note, refit, export, import
// (and eval SKILL's fetch of a stored version).
#include <attractor.h>
#include <time.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <iostream>
#include <memory>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "attractor/client/admin_client.hpp"
#include "attractor/client/admin_json.hpp"
#include "attractor/client/batch_publisher.hpp"
#include "attractor/client/cli_checks.hpp"
#include "attractor/dds/convert.hpp"
#include "attractor/dds/entity.hpp"
#include "attractor/dds/security.hpp"
#include "attractor/dds/waitset.hpp"
#include "attractor/model/error.hpp"
#include "attractor/model/lpvds.hpp"
#include "attractor/model/model_io.hpp"
#include "attractor/model/names.hpp"
#include "commands.hpp"
#include "common.hpp"
#include "daemon_common.hpp"

namespace attractor::ctl {
namespace {

// ---- versions --------------------------------------------------------------------------------

int RunVersions(const GlobalOptions& g, const std::string& skill) {
  core::ValidateSkillName(skill, "SKILL");
  client::AdminCall call;
  call.verb = client::AdminVerb::kListVersions;
  call.skill = skill;
  dds::Participant participant = Join(g);
  client::AdminClient admin(participant);
  Reply reply;
  if (const int rc = Ask(g, admin, call, "versions", &reply); rc != kExitOk) return rc;
  const json& versions = Array(reply.payload, "versions");
  if (g.json) {
    for (const json& v : client::RecordsWithSkill(reply.payload, "versions", skill)) PrintJson(v);
    return kExitOk;
  }
  std::printf("skill %s: %zu version%s\n", skill.c_str(), versions.size(),
              versions.size() == 1 ? "" : "s");
  if (versions.empty()) return kExitOk;
  // Whether the skill is pinned (its record in `skills`): the active version is then marked so.
  bool pinned = false;
  client::AdminCall skills_call;
  skills_call.verb = client::AdminVerb::kListSkills;
  Reply skills;
  if (Ask(g, admin, skills_call, "versions", &skills) == kExitOk) {
    for (const json& k : Array(skills.payload, "skills")) {
      if (Field(k, "skill") == skill) pinned = Flag(k, "pinned");
    }
  }
  std::printf("  %7s %7s %4s %-7s %-6s %-7s %-9s %-24s %-14s %s\n", "VERSION", "PARENT", "K",
              "STABLE", "STATUS", "VARIANT", "E_DOT", "CREATED", "MARKS", "TAGS / NOTE");
  std::int64_t previous = 0;  // the version printed last
  for (const json& v : versions) {
    std::string tags;
    for (const json& t : Array(v, "tags")) {
      if (!tags.empty()) tags += ", ";
      tags += t.is_string() ? t.get<std::string>() : t.dump();
    }
    std::string note = tags;
    const auto add = [&note](const std::string& text) {
      if (text.empty() || text == "-") return;
      if (!note.empty()) note += "; ";
      note += text;
    };
    std::string marks;
    if (Flag(v, "active")) marks = pinned ? "active,pinned" : "active";
    const std::string review = Field(v, "review");
    if (review == "pending") add("CANDIDATE: held for review (approve or reject)");
    if (review == "rejected") add("rejected candidate");
    add(Field(v, "failure_reason"));
    // The first line of the operators' note.
    add(Field(v, "note").substr(0, Field(v, "note").find('\n')));
    const auto e_dot = v.find("e_dot");
    char e_dot_text[32] = "-";
    if (e_dot != v.end() && e_dot->is_number()) {
      std::snprintf(e_dot_text, sizeof e_dot_text, "%.4g", e_dot->get<double>());
    }
    if (review == "pending") marks = marks.empty() ? "candidate" : marks + ",candidate";
    // Version numbers are dense: a gap is what retention removed (attractorctl gc).
    const auto number = v.find("version");
    if (number != v.end() && number->is_number_integer()) {
      const std::int64_t n = number->get<std::int64_t>();
      if (n > previous + 1) {
        const std::int64_t first = previous + 1;
        const std::int64_t last = n - 1;
        const std::int64_t count = last - first + 1;
        std::printf("  %7s (v%s-v%s: %s version(s) removed by retention)\n", "...",
                    std::to_string(first).c_str(), std::to_string(last).c_str(),
                    std::to_string(count).c_str());
      }
      previous = n;
    }
    std::printf("%s %7s %7s %4s %-7s %-6s %-7s %-9s %-24s %-14s %s\n",
                Flag(v, "active") ? "*" : " ", Field(v, "version").c_str(),
                Field(v, "parent_version").c_str(), Field(v, "K").c_str(),
                Field(v, "stable").c_str(), Field(v, "status").c_str(), Field(v, "variant").c_str(),
                e_dot_text, Field(v, "created_at").c_str(), marks.empty() ? "-" : marks.c_str(),
                note.c_str());
  }
  return kExitOk;
}

// ---- diff, tag, note -------------------------------------------------------------------------

std::string ValueText(const json& v) {
  if (v.is_null()) return "-";
  if (v.is_string()) return v.get<std::string>();
  if (v.is_number_float()) {
    char buf[32];
    std::snprintf(buf, sizeof buf, "%.6g", v.get<double>());
    return buf;
  }
  return v.dump(-1, ' ', false, json::error_handler_t::replace);
}

int RunDiff(const GlobalOptions& g, const std::string& skill, std::uint64_t a, std::uint64_t b) {
  core::ValidateSkillName(skill, "SKILL");
  dds::Participant participant = Join(g);
  client::AdminClient admin(participant);
  Reply replies[2];
  const std::uint64_t versions[2] = {a, b};
  for (int i = 0; i < 2; ++i) {
    client::AdminCall call;
    call.verb = client::AdminVerb::kShow;
    call.skill = skill;
    call.version = versions[i];
    if (const int rc = Ask(g, admin, call, "diff", &replies[i]); rc != kExitOk) return rc;
  }
  const json diff = client::DiffVersions(skill, replies[0].payload, replies[1].payload);
  if (g.json) {
    PrintJson(diff);
    return kExitOk;
  }
  const json& rows = diff["fields"];
  const std::string ta = "v" + Field(replies[0].payload, "version");
  const std::string tb = "v" + Field(replies[1].payload, "version");
  std::printf("%s %s against %s: %d of %zu fields differ (* marks them)\n", skill.c_str(),
              ta.c_str(), tb.c_str(), diff["changed"].get<int>(), rows.size());
  std::printf("  %-44s %-22s %s\n", "FIELD", ta.c_str(), tb.c_str());
  for (const json& r : rows) {
    const std::string name = r["field"].get<std::string>();
    // Unchanged options are noise; K, the metrics and every change are shown.
    const bool same = r["same"].get<bool>();
    if (same && name.rfind("parameters.", 0) == 0) continue;
    // Numbers that differ beyond what is shown: their relative difference, so that "1064.4 vs
    // 1064.4" is never an unexplained '*'.
    std::string b_text = ValueText(r["b"]);
    if (!same && r["a"].is_number() && r["b"].is_number() && ValueText(r["a"]) == b_text) {
      const double va = r["a"].get<double>();
      const double vb = r["b"].get<double>();
      char rel[48];
      std::snprintf(rel, sizeof rel, " (relative difference %.1e)",
                    std::abs(vb - va) / std::max(std::abs(va), std::abs(vb)));
      b_text += rel;
    }
    std::printf("%s %-44s %-22s %s\n", same ? " " : "*", name.c_str(), ValueText(r["a"]).c_str(),
                b_text.c_str());
  }
  const auto ids = [](const json& v) {
    std::string out;
    for (const json& id : v) out += (out.empty() ? "" : ",") + id.dump();
    return out.empty() ? std::string("none") : out;
  };
  std::printf("batches only in %s: %s; only in %s: %s\n", ta.c_str(),
              ids(diff["batches_only_a"]).c_str(), tb.c_str(), ids(diff["batches_only_b"]).c_str());
  return kExitOk;
}

// tag SKILL V TEXT [--remove], note SKILL V TEXT: ANNOTATE with annotation "tag", "untag", "note".
int RunAnnotate(const GlobalOptions& g, const std::string& skill, std::uint64_t version,
                const std::string& what, const std::string& text) {
  core::ValidateSkillName(skill, "SKILL");
  client::AdminCall call;
  call.verb = client::AdminVerb::kAnnotate;
  call.skill = skill;
  call.version = version;
  call.annotation = what;
  call.payload = text;
  Reply reply;
  const std::string verb = what == "note" ? "note" : "tag";
  if (const int rc = Ask(g, call, verb, &reply); rc != kExitOk) return rc;
  if (g.json) {
    PrintJson(reply.payload);
  } else {
    std::printf("%s\n", reply.result.message.c_str());
  }
  return kExitOk;
}

// ---- refit, import ---------------------------------------------------------------------------

// A new version object: printed; a version that failed its checks is exit code kExitFailed.
int ReportNewVersion(const GlobalOptions& g, std::string_view verb, const Reply& reply) {
  const json& v = reply.payload;
  if (g.json) {
    PrintJson(v);
  } else {
    std::printf("%s\n", VersionLine(v).c_str());
    if (!reply.result.message.empty()) std::printf("%s\n", reply.result.message.c_str());
  }
  if (Field(v, "status") == "failed") {
    std::fprintf(stderr, "attractorctl: %.*s: version %s failed its checks: %s\n",
                 static_cast<int>(verb.size()), verb.data(), Field(v, "version").c_str(),
                 Field(v, "failure_reason").c_str());
    return kExitFailed;
  }
  return kExitOk;
}

int RunRefit(const GlobalOptions& g, const std::string& skill, const std::string& variant) {
  core::ValidateSkillName(skill, "SKILL");
  client::AdminCall call;
  call.verb = client::AdminVerb::kRefit;
  call.skill = skill;
  call.variant = variant == "o1" ? "O1" : variant == "o3" ? "O3" : "";
  Reply reply;
  if (const int rc = Ask(g, call, "refit", &reply); rc != kExitOk) return rc;
  return ReportNewVersion(g, "refit", reply);
}

int RunImport(const GlobalOptions& g, const std::string& skill, const std::string& path) {
  core::ValidateSkillName(skill, "SKILL");
  core::LoadOptions lo;
  lo.require_stable = false;  // the daemon checks it and says why it refuses it
  core::ModelFile model = core::LoadModel(path, lo);
  model.metadata.skill = skill;  // imported as SKILL, whatever the file was fitted as
  client::AdminCall call;
  call.verb = client::AdminVerb::kImport;
  call.skill = skill;
  call.format = "binary";
  call.payload = core::SerializeModel(model);
  Reply reply;
  if (const int rc = Ask(g, call, "import", &reply); rc != kExitOk) return rc;
  return ReportNewVersion(g, "import", reply);
}

// ---- export ----------------------------------------------------------------------------------

int RunExport(const GlobalOptions& g, const std::string& skill, std::uint64_t version,
              const std::string& out) {
  core::ValidateSkillName(skill, "SKILL");
  const core::FileEncoding encoding = core::EncodingForPath(out);  // bad extension: bad input
  client::AdminCall call;
  call.verb = client::AdminVerb::kExport;
  call.skill = skill;
  call.version = version;
  call.format = encoding == core::FileEncoding::kJson ? "json" : "binary";
  Reply reply;
  if (const int rc = Ask(g, call, "export", &reply); rc != kExitOk) return rc;
  core::LoadOptions lo;
  lo.require_stable = false;  // a failed version can be exported for inspection
  core::ModelFile model;
  try {
    model = encoding == core::FileEncoding::kJson
                ? core::ModelFromJson(reply.result.payload, lo, "the daemon's export")
                : core::ParseModel(reply.result.payload, lo, "the daemon's export");
  } catch (const core::Error& e) {
    std::fprintf(stderr, "attractorctl: export: %s\n", e.what());
    return kExitFailed;
  }
  core::SaveModel(model, out);
  json v = reply.payload;
  if (g.json) {
    v["out"] = out;
    v["bytes"] = reply.result.payload.size();
    PrintJson(v);
  } else {
    std::printf("%s\nwritten to %s\n", VersionLine(v).c_str(), out.c_str());
  }
  return kExitOk;
}

}  // namespace

// ---- show SKILL ------------------------------------------------------------------------------

int RunDaemonShow(const GlobalOptions& g, const std::string& skill, std::uint64_t version,
                  bool json_output) {
  core::ValidateSkillName(skill, "SKILL");
  client::AdminCall call;
  call.verb = client::AdminVerb::kShow;
  call.skill = skill;
  call.version = version;
  Reply reply;
  if (const int rc = Ask(g, call, "show", &reply); rc != kExitOk) return rc;
  const json& v = reply.payload;
  if (json_output || g.json) {
    PrintJson(v);
    return kExitOk;
  }
  std::printf("%s\n", VersionLine(v).c_str());
  const std::string review = Field(v, "review");
  if (review == "pending") {
    std::printf("CANDIDATE, held for review (attractorctl approve|reject %s %s): %s\n",
                skill.c_str(), Field(v, "version").c_str(), Field(v, "review_reason").c_str());
  } else if (review == "rejected" || review == "approved") {
    std::printf("a candidate, %s (held for: %s)\n", review.c_str(),
                Field(v, "review_reason").c_str());
  }
  std::printf("M %s, attractor %s\n", Field(v, "dim").c_str(), Field(v, "attractor").c_str());
  std::printf("variant %s, clustering %s, seed %s, lyapunov %s, stability margin %s\n",
              Field(v, "variant").c_str(), Field(v, "clustering").c_str(), Field(v, "seed").c_str(),
              Field(v, "lyapunov").c_str(), Field(v, "stability_margin").c_str());
  std::printf("max eigenvalue per component %s\n", Field(v, "max_eigenvalue").c_str());
  json metrics = v.contains("metrics") && v["metrics"].is_object() ? v["metrics"] : json::object();
  const json warnings = metrics.value("warnings", json::array());
  metrics.erase("warnings");
  metrics.erase("n_points");  // = n_points_clustered, printed as such
  metrics.erase("n_points_clustered");
  metrics.erase("n_points_fitted");
  std::printf("points: %s clustered, %s fitted; metrics %s\n",
              Field(v, "n_points_clustered").c_str(), Field(v, "n_points_fitted").c_str(),
              metrics.empty() ? "-" : Brief(metrics).dump().c_str());
  for (const json& w : warnings) {
    std::printf("warning: %s [%s]\n", Field(w, "message").c_str(), Field(w, "code").c_str());
  }
  const json& p = v.contains("parameters") ? v["parameters"] : json::object();
  std::printf("learned by %s with %s\n", Field(p, "source").c_str(),
              p.contains("options") ? p["options"].dump().c_str() : "(options not recorded)");
  std::printf("learned batches %s\n", Field(v, "learned_batches").c_str());
  const std::string thinned = Field(v, "lineage_thinned");
  std::printf("lineage: %s batch(es) %s%s\n", Field(v, "batches_included").c_str(),
              Field(v, "lineage").c_str(),
              thinned.empty() || thinned == "-" || thinned == "0"
                  ? ""
                  : (" (and " + thinned + " removed by retention)").c_str());
  std::string tags;
  for (const json& t : Array(v, "tags")) tags += (tags.empty() ? "" : ", ") + ValueText(t);
  std::printf("tags %s\n", tags.empty() ? "-" : tags.c_str());
  const std::string note = Field(v, "note");
  std::printf("note %s\n", note.empty() ? "-" : note.c_str());
  return kExitOk;
}

int FetchVersion(const GlobalOptions& g, const std::string& skill, std::uint64_t version,
                 core::ModelFile* model, std::string* label) {
  core::ValidateSkillName(skill, "SKILL");
  client::AdminCall call;
  call.verb = client::AdminVerb::kExport;
  call.skill = skill;
  call.version = version;
  call.format = "binary";
  Reply reply;
  if (const int rc = Ask(g, call, "eval", &reply); rc != kExitOk) return rc;
  *label = skill + " v" + Field(reply.payload, "version");
  core::LoadOptions lo;
  lo.require_stable = false;  // the caller applies the rule for unstable models
  try {
    *model = core::ParseModel(reply.result.payload, lo, *label);
  } catch (const core::Error& e) {
    std::fprintf(stderr, "attractorctl: eval: the daemon's export of %s: %s\n", label->c_str(),
                 e.what());
    return kExitFailed;
  }
  return kExitOk;
}

void RegisterRegistryCommands(CLI::App& app, int* exit_code, const GlobalOptions* globals) {
  {
    auto skill = std::make_shared<std::string>();
    CLI::App* cmd = app.add_subcommand(
        "versions", "List every stored version of SKILL (--json: one version object per line)");
    cmd->add_option("SKILL", *skill, "Skill name")->required();
    cmd->callback([exit_code, globals, skill] { *exit_code = RunVersions(*globals, *skill); });
  }
  {
    auto skill = std::make_shared<std::string>();
    auto a = std::make_shared<std::uint64_t>(0);
    auto b = std::make_shared<std::uint64_t>(0);
    CLI::App* cmd = app.add_subcommand(
        "diff",
        "Compare two versions of SKILL: K, the training metrics, and every parameter that differs");
    cmd->add_option("SKILL", *skill, "Skill name")->required();
    cmd->add_option("V1", *a, "First version (>= 1)")->required()->check(client::Positive());
    cmd->add_option("V2", *b, "Second version (>= 1)")->required()->check(client::Positive());
    cmd->callback(
        [exit_code, globals, skill, a, b] { *exit_code = RunDiff(*globals, *skill, *a, *b); });
  }
  {
    auto skill = std::make_shared<std::string>();
    auto version = std::make_shared<std::uint64_t>(0);
    auto text = std::make_shared<std::string>();
    auto remove = std::make_shared<bool>(false);
    CLI::App* cmd = app.add_subcommand(
        "tag", "Tag version V of SKILL (e.g. production, tested-on-r2); --remove takes it off");
    cmd->add_option("SKILL", *skill, "Skill name")->required();
    cmd->add_option("V", *version, "Version (>= 1)")->required()->check(client::Positive());
    cmd->add_option("TEXT", *text, "The tag: 1 to 64 bytes of printable text")->required();
    cmd->add_flag("--remove", *remove, "Remove the tag instead");
    cmd->callback([exit_code, globals, skill, version, text, remove] {
      *exit_code = RunAnnotate(*globals, *skill, *version, *remove ? "untag" : "tag", *text);
    });
  }
  {
    auto skill = std::make_shared<std::string>();
    auto version = std::make_shared<std::uint64_t>(0);
    auto text = std::make_shared<std::string>();
    CLI::App* cmd = app.add_subcommand(
        "note", "Set the note of version V of SKILL (\"\" removes it); show prints it");
    cmd->add_option("SKILL", *skill, "Skill name")->required();
    cmd->add_option("V", *version, "Version (>= 1)")->required()->check(client::Positive());
    cmd->add_option("TEXT", *text, "The note: at most 4096 bytes, newlines allowed")->required();
    cmd->callback([exit_code, globals, skill, version, text] {
      *exit_code = RunAnnotate(*globals, *skill, *version, "note", *text);
    });
  }
  {
    auto skill = std::make_shared<std::string>();
    auto variant = std::make_shared<std::string>();
    CLI::App* cmd = app.add_subcommand(
        "refit",
        "Learn SKILL again from all its stored batches; replied when the new version is stored "
        "(a long fit may need a larger --timeout)");
    cmd->add_option("SKILL", *skill, "Skill name")->required();
    cmd->add_option("--variant", *variant, "o1 (QLF) or o3 (P-QLF); default: the daemon's")
        ->check(CLI::IsMember({"o1", "o3"}));
    cmd->callback([exit_code, globals, skill, variant] {
      *exit_code = RunRefit(*globals, *skill, *variant);
    });
  }
  {
    auto skill = std::make_shared<std::string>();
    auto version = std::make_shared<std::uint64_t>(0);
    auto out = std::make_shared<std::string>();
    CLI::App* cmd = app.add_subcommand(
        "export", "Write a version of SKILL to a model file (.pb binary or .json)");
    cmd->add_option("SKILL", *skill, "Skill name")->required();
    cmd->add_option("--version", *version, "Version (default: the active one)")
        ->check(attractor::client::Positive());
    cmd->add_option("--out", *out, "Model file: .pb (binary) or .json")->required();
    cmd->callback([exit_code, globals, skill, version, out] {
      *exit_code = RunExport(*globals, *skill, *version, *out);
    });
  }
  {
    auto skill = std::make_shared<std::string>();
    auto file = std::make_shared<std::string>();
    CLI::App* cmd = app.add_subcommand(
        "import",
        "Store a model file (.pb or .json) as a new version of SKILL (the daemon checks it)");
    cmd->add_option("SKILL", *skill, "Skill name")->required();
    cmd->add_option("FILE", *file, "Model file (.pb or .json)")
        ->required()
        ->check(CLI::ExistingFile);
    cmd->callback(
        [exit_code, globals, skill, file] { *exit_code = RunImport(*globals, *skill, *file); });
  }
}

}  // namespace attractor::ctl
