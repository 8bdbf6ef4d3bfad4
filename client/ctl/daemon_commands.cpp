// attractorctl's daemon verbs: status, skills, versions, show SKILL, diff, tag, note, submit,
// watch, pin, unpin, rollback, refit, delete, export, import (and eval SKILL's fetch). Each is one
// admin request/reply exchange (client::AdminClient), except submit (client::BatchPublisher, waits
// for the batch's acknowledgement) and watch (reads the model topic itself, so that every version
// is printed).
//
// Output: human-readable lines by default; with --json one JSON object per result line (the
// daemon's payload_json documents, see idl/attractor.idl). Errors and notices go to stderr.
#include <attractor.h>
#include <time.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <iostream>
#include <memory>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "attractor/model/names.hpp"
#include "attractor/client/admin_client.hpp"
#include "attractor/client/batch_publisher.hpp"
#include "attractor/client/cli_checks.hpp"
#include "attractor/model/error.hpp"
#include "attractor/model/lpvds.hpp"
#include "attractor/model/model_io.hpp"
#include "attractor/dds/convert.hpp"
#include "attractor/dds/entity.hpp"
#include "attractor/dds/security.hpp"
#include "attractor/dds/waitset.hpp"
#include "commands.hpp"
#include "common.hpp"

namespace attractor::ctl {

using nlohmann::json;

std::chrono::nanoseconds GlobalOptions::Timeout() const {
  return std::chrono::duration_cast<std::chrono::nanoseconds>(
      std::chrono::duration<double>(std::min(timeout_s.value_or(kDefaultTimeoutS), 1e9)));
}

void AddGlobalOptions(CLI::App& app, GlobalOptions* globals) {
  app.add_option_function<std::uint32_t>(
         "--domain", [globals](const std::uint32_t& d) { globals->domain = d; },
         "DDS domain id of the daemon, 0..232 (default: the Cyclone configuration's default, "
         "normally 0)")
      ->check(CLI::Range(0, 232));
  app.add_option_function<std::string>(
      "--identity", [globals](const std::string& dir) { globals->identity = dir; },
      std::string("DIR: ") + dds::kIdentityHelp);
  app.add_flag_function(
      "--require-security", [globals](std::int64_t) { globals->require_security = true; },
      dds::kRequireSecurityHelp);
  app.add_option_function<double>(
         "--timeout", [globals](const double& s) { globals->timeout_s = s; },
         "Seconds to wait for the daemon's reply or acknowledgement (default 10; watch: no "
         "limit unless given)")
      ->check(attractor::client::Positive());
  CLI::Option* json_flag = app.add_flag("--json", globals->json, "One JSON object per result line");
  // The offline verbs have a --json flag of their own; --json before the verb sets it too.
  // The app's parse-complete callback runs before the subcommands' callbacks.
  app.parse_complete_callback([&app, json_flag] {
    if (json_flag->count() == 0) return;
    for (CLI::App* sub : app.get_subcommands()) {
      CLI::Option* own = sub->get_option_no_throw("--json");
      if (own != nullptr && own->count() == 0) {
        own->add_result("true");
        own->run_callback();
      }
    }
  });
}

namespace {

// ---- output helpers --------------------------------------------------------------------------

void PrintJson(const json& j) {
  std::cout << j.dump(-1, ' ', false, json::error_handler_t::replace) << "\n" << std::flush;
}

// A field for human-readable output: strings as they are, numbers and the rest as JSON,
// "-" when absent or null.
std::string Field(const json& j, const char* key) {
  const auto it = j.find(key);
  if (it == j.end() || it->is_null()) return "-";
  if (it->is_string()) return it->get<std::string>();
  if (it->is_boolean()) return it->get<bool>() ? "yes" : "no";
  return it->dump();
}

bool Flag(const json& j, const char* key) {
  const auto it = j.find(key);
  return it != j.end() && it->is_boolean() && it->get<bool>();
}

std::string DomainText(const GlobalOptions& g) {
  return g.domain ? "DDS domain " + std::to_string(*g.domain)
                  : std::string("the default DDS domain");
}

std::string SecondsText(double s) {
  char buf[32];
  std::snprintf(buf, sizeof(buf), s < 100 ? "%.3g" : "%.0f", s);
  return buf;
}

// RFC 3339 UTC with milliseconds, as the daemon writes times: "2026-12-14T23:10:00.123Z".
std::string Rfc3339(const attractor_msg_Time& t) {
  const time_t sec = static_cast<time_t>(t.sec);
  struct tm tm {};
  gmtime_r(&sec, &tm);
  char buf[64];
  std::snprintf(buf, sizeof(buf), "%04d-%02d-%02dT%02d:%02d:%02d.%03uZ", tm.tm_year + 1900,
                tm.tm_mon + 1, tm.tm_mday, tm.tm_hour, tm.tm_min, tm.tm_sec,
                static_cast<unsigned>(t.nanosec / 1'000'000));
  return buf;
}

dds_domainid_t Domain(const GlobalOptions& g) {
  return g.domain ? static_cast<dds_domainid_t>(*g.domain) : DDS_DOMAIN_DEFAULT;
}

// The participant of a daemon verb, under the profile CYCLONEDDS_URI (or --identity) selects,
// said on stderr first. Refused credentials throw dds::CredentialError (one line, exit 3).
dds::Participant Join(const GlobalOptions& g) {
  if (g.identity) dds::UseIdentity(*g.identity);
  if (g.require_security) dds::RequireSecurity("--require-security");
  dds::Participant participant(Domain(g));
  std::fprintf(stderr, "attractorctl: %s\n", participant.profile().StartLine().c_str());
  return participant;
}

// "reach v2 (parent 1): K 5, stable, ok, created 2026-..., active, pinned"
std::string VersionLine(const json& v) {
  std::string line = Field(v, "skill") + " v" + Field(v, "version") + " (parent " +
                     Field(v, "parent_version") + "): K " + Field(v, "K") + ", " +
                     (Flag(v, "stable") ? "stable" : "NOT STABLE") + ", " + Field(v, "status");
  const std::string reason = Field(v, "failure_reason");
  if (reason != "-" && !reason.empty()) line += " (" + reason + ")";
  line += ", created " + Field(v, "created_at");
  if (Flag(v, "active")) line += ", active";
  if (Flag(v, "pinned")) line += ", pinned";
  return line;
}

// ---- one admin exchange ----------------------------------------------------------------------

struct Reply {
  client::AdminResult result;
  json payload;  ///< payload_json parsed; null when empty.
};

// Sends `call` and waits for the reply. Returns kExitOk with *out filled, or the exit code after
// printing why: kExitTimeout without a reply, kExitFailed for an error status or a payload that
// is not JSON.
int Ask(const GlobalOptions& g, client::AdminClient& admin, const client::AdminCall& call,
        std::string_view verb, Reply* out) {
  out->result = admin.Call(call, g.Timeout());
  const client::AdminResult& r = out->result;
  if (!r.replied) {
    std::fprintf(stderr,
                 "attractorctl: %.*s: no reply from the daemon within %s s on %s (is attractord "
                 "running with the same domain and CYCLONEDDS_URI? raise --timeout for slow "
                 "verbs such as refit; %s)\n",
                 static_cast<int>(verb.size()), verb.data(),
                 SecondsText(g.timeout_s.value_or(kDefaultTimeoutS)).c_str(), DomainText(g).c_str(),
                 dds::NoAnswerHint(dds::ReadSecurityProfile()).c_str());
    return kExitTimeout;
  }
  if (r.status != client::AdminStatus::kOk) {
    const std::string_view status = client::ToString(r.status);
    std::fprintf(stderr, "attractorctl: %.*s: %.*s: %s\n", static_cast<int>(verb.size()),
                 verb.data(), static_cast<int>(status.size()), status.data(), r.message.c_str());
    return kExitFailed;
  }
  if (!r.payload_json.empty()) {
    try {
      out->payload = json::parse(r.payload_json);
    } catch (const json::exception& e) {
      std::fprintf(stderr, "attractorctl: %.*s: the daemon's payload_json is not JSON: %s\n",
                   static_cast<int>(verb.size()), verb.data(), e.what());
      return kExitFailed;
    }
  }
  if (!out->payload.is_object()) {
    std::fprintf(stderr, "attractorctl: %.*s: the daemon's reply has no JSON object (\"%s\")\n",
                 static_cast<int>(verb.size()), verb.data(), r.payload_json.c_str());
    return kExitFailed;
  }
  return kExitOk;
}

// Ask on a participant of its own (one exchange).
int Ask(const GlobalOptions& g, const client::AdminCall& call, std::string_view verb, Reply* out) {
  dds::Participant participant = Join(g);
  client::AdminClient admin(participant);
  return Ask(g, admin, call, verb, out);
}

const json& Array(const json& j, const char* key) {
  static const json kEmpty = json::array();
  const auto it = j.find(key);
  return it != j.end() && it->is_array() ? *it : kEmpty;
}

// ---- status ----------------------------------------------------------------------------------

int RunStatus(const GlobalOptions& g) {
  client::AdminCall call;
  call.verb = client::AdminVerb::kStatus;
  Reply reply;
  if (const int rc = Ask(g, call, "status", &reply); rc != kExitOk) return rc;
  const json& s = reply.payload;
  if (g.json) {
    PrintJson(s);
    return kExitOk;
  }
  const auto uptime = s.find("uptime_s");
  std::printf(
      "daemon %s: up %s s (since %s), queue depth %s\n", Field(s, "daemon_id").c_str(),
      uptime != s.end() && uptime->is_number() ? SecondsText(uptime->get<double>()).c_str() : "-",
      Field(s, "started_at").c_str(), Field(s, "queue_depth").c_str());
  std::printf(
      "batches: %s accepted, %s duplicate, %s rejected; models: %s published, %s failed; "
      "admin requests: %s\n",
      Field(s, "batches_accepted").c_str(), Field(s, "batches_duplicate").c_str(),
      Field(s, "batches_rejected").c_str(), Field(s, "models_published").c_str(),
      Field(s, "models_failed").c_str(), Field(s, "admin_requests").c_str());
  if (Field(s, "security_profile") == "plain") {
    std::printf(
        "warning: the daemon runs the plain DDS profile: no authentication, no encryption, no "
        "access control (anyone on the network may submit, read or delete; run it with an "
        "identity and --require-security)\n");
  }
  const std::string last_error = Field(s, "last_error");
  std::printf("last error: %s\n",
              last_error.empty() || last_error == "-" ? "none" : last_error.c_str());
  const std::string condition = Field(s, "condition");
  if (!condition.empty() && condition != "-") {
    std::printf("CONDITION since %s: %s\n", Field(s, "condition_since").c_str(), condition.c_str());
  }
  const json& skills = Array(s, "skills");
  if (skills.empty()) {
    std::printf("no skills\n");
    return kExitOk;
  }
  std::printf("%-24s %7s %7s %6s %6s %9s %9s %9s %7s\n", "SKILL", "ACTIVE", "LATEST", "PINNED",
              "QUEUE", "ACCEPTED", "DUPLICATE", "REJECTED", "FAILED");
  for (const json& k : skills) {
    std::printf("%-24s %7s %7s %6s %6s %9s %9s %9s %7s\n", Field(k, "skill").c_str(),
                Field(k, "active_version").c_str(), Field(k, "latest_version").c_str(),
                Field(k, "pinned").c_str(), Field(k, "queue_depth").c_str(),
                Field(k, "batches_accepted").c_str(), Field(k, "batches_duplicate").c_str(),
                Field(k, "batches_rejected").c_str(), Field(k, "models_failed").c_str());
  }
  return kExitOk;
}

// ---- skills ----------------------------------------------------------------------------------

int RunSkills(const GlobalOptions& g) {
  client::AdminCall call;
  call.verb = client::AdminVerb::kListSkills;
  Reply reply;
  if (const int rc = Ask(g, call, "skills", &reply); rc != kExitOk) return rc;
  const json& skills = Array(reply.payload, "skills");
  if (g.json) {
    for (const json& k : skills) PrintJson(k);
    return kExitOk;
  }
  if (skills.empty()) {
    std::printf("no skills\n");
    return kExitOk;
  }
  std::printf("%-24s %7s %7s %6s %8s %6s  %s\n", "SKILL", "ACTIVE", "LATEST", "PINNED", "BATCHES",
              "QUEUE", "CREATED");
  for (const json& k : skills) {
    std::printf("%-24s %7s %7s %6s %8s %6s  %s\n", Field(k, "skill").c_str(),
                Field(k, "active_version").c_str(), Field(k, "latest_version").c_str(),
                Field(k, "pinned").c_str(), Field(k, "batches").c_str(),
                Field(k, "queue_depth").c_str(), Field(k, "created_at").c_str());
  }
  return kExitOk;
}

// ---- versions --------------------------------------------------------------------------------

int RunVersions(const GlobalOptions& g, const std::string& skill) {
  core::ValidateSkillName(skill, "SKILL");
  client::AdminCall call;
  call.verb = client::AdminVerb::kListVersions;
  call.skill = skill;
  Reply reply;
  if (const int rc = Ask(g, call, "versions", &reply); rc != kExitOk) return rc;
  const json& versions = Array(reply.payload, "versions");
  if (g.json) {
    for (json v : versions) {
      if (!v.contains("skill")) v["skill"] = skill;
      PrintJson(v);
    }
    return kExitOk;
  }
  std::printf("skill %s: %zu version%s\n", skill.c_str(), versions.size(),
              versions.size() == 1 ? "" : "s");
  if (versions.empty()) return kExitOk;
  std::printf("  %7s %7s %4s %-7s %-6s %-7s %-9s %-24s %s\n", "VERSION", "PARENT", "K", "STABLE",
              "STATUS", "VARIANT", "E_DOT", "CREATED", "TAGS / NOTE");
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
    if (Flag(v, "active")) add("active");
    add(Field(v, "failure_reason"));
    // The first line of the operators' note.
    add(Field(v, "note").substr(0, Field(v, "note").find('\n')));
    const auto e_dot = v.find("e_dot");
    char e_dot_text[32] = "-";
    if (e_dot != v.end() && e_dot->is_number()) {
      std::snprintf(e_dot_text, sizeof e_dot_text, "%.4g", e_dot->get<double>());
    }
    std::printf("%s %7s %7s %4s %-7s %-6s %-7s %-9s %-24s %s\n", Flag(v, "active") ? "*" : " ",
                Field(v, "version").c_str(), Field(v, "parent_version").c_str(),
                Field(v, "K").c_str(), Field(v, "stable").c_str(), Field(v, "status").c_str(),
                Field(v, "variant").c_str(), e_dot_text, Field(v, "created_at").c_str(),
                note.c_str());
  }
  return kExitOk;
}

// ---- diff, tag, note -------------------------------------------------------------------------

// The fields of a version object as "path" -> value, nested objects flattened with dots
// (parameters.options.clustering.seed); arrays stay whole.
void Flatten(const json& j, const std::string& prefix,
             std::vector<std::pair<std::string, json>>* out) {
  for (auto it = j.begin(); it != j.end(); ++it) {
    const std::string path = prefix.empty() ? it.key() : prefix + "." + it.key();
    if (it->is_object()) {
      Flatten(*it, path, out);
    } else {
      out->emplace_back(path, *it);
    }
  }
}

// What `diff` compares: what a version is and how it scores, not where it is now (active,
// created_at) or what the daemon derived for display (the duplicated variant and e_dot).
bool Compared(const std::string& field) {
  return field == "K" || field == "stable" || field == "status" || field == "parent_version" ||
         field == "failure_reason" || field == "tags" || field == "note" || field == "dim" ||
         field == "attractor" || field == "n_points" || field == "batches_included" ||
         field.rfind("parameters.", 0) == 0 || field.rfind("metrics.", 0) == 0;
}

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
  std::vector<std::pair<std::string, json>> fields[2];
  for (int i = 0; i < 2; ++i) Flatten(replies[i].payload, "", &fields[i]);
  // Every compared field of either version, in the first one's order, then the second's new ones.
  std::vector<std::string> names;
  for (const auto& side : fields) {
    for (const auto& [name, value] : side) {
      if (Compared(name) && std::find(names.begin(), names.end(), name) == names.end()) {
        names.push_back(name);
      }
    }
  }
  const auto value = [&fields](int i, const std::string& name) {
    for (const auto& [n, v] : fields[i]) {
      if (n == name) return v;
    }
    return json(nullptr);
  };
  json rows = json::array();
  int changed = 0;
  for (const std::string& name : names) {
    const json va = value(0, name);
    const json vb = value(1, name);
    const bool same = va == vb;
    if (!same) ++changed;
    rows.push_back(json{{"field", name}, {"a", va}, {"b", vb}, {"same", same}});
  }
  if (g.json) {
    PrintJson(json{{"skill", skill},
                   {"a", replies[0].payload.value("version", 0)},
                   {"b", replies[1].payload.value("version", 0)},
                   {"changed", changed},
                   {"fields", rows}});
    return kExitOk;
  }
  const std::string ta = "v" + Field(replies[0].payload, "version");
  const std::string tb = "v" + Field(replies[1].payload, "version");
  std::printf("%s %s against %s: %d of %zu fields differ (* marks them)\n", skill.c_str(),
              ta.c_str(), tb.c_str(), changed, names.size());
  std::printf("  %-44s %-22s %s\n", "FIELD", ta.c_str(), tb.c_str());
  for (const json& r : rows) {
    const std::string name = r["field"].get<std::string>();
    // Unchanged options are noise; K, the metrics and every change are shown.
    const bool same = r["same"].get<bool>();
    if (same && name.rfind("parameters.", 0) == 0) continue;
    std::printf("%s %-44s %-22s %s\n", same ? " " : "*", name.c_str(), ValueText(r["a"]).c_str(),
                ValueText(r["b"]).c_str());
  }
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

// ---- pin, unpin, rollback, delete ------------------------------------------------------------

int RunAlias(const GlobalOptions& g, client::AdminVerb verb, std::string_view name,
             const std::string& skill, std::uint64_t version) {
  core::ValidateSkillName(skill, "SKILL");
  client::AdminCall call;
  call.verb = verb;
  call.skill = skill;
  call.version = version;
  Reply reply;
  if (const int rc = Ask(g, call, name, &reply); rc != kExitOk) return rc;
  const json& a = reply.payload;
  if (g.json) {
    PrintJson(a);
    return kExitOk;
  }
  if (verb == client::AdminVerb::kDelete) {
    std::printf("deleted skill %s\n", skill.c_str());
  } else {
    std::printf("%s: active version %s%s\n", Field(a, "skill").c_str(),
                Field(a, "active_version").c_str(), Flag(a, "pinned") ? " (pinned)" : "");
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
  std::printf("M %s, attractor %s\n", Field(v, "dim").c_str(), Field(v, "attractor").c_str());
  std::printf("variant %s, clustering %s, seed %s, lyapunov %s, stability margin %s\n",
              Field(v, "variant").c_str(), Field(v, "clustering").c_str(), Field(v, "seed").c_str(),
              Field(v, "lyapunov").c_str(), Field(v, "stability_margin").c_str());
  std::printf("max eigenvalue per component %s\n", Field(v, "max_eigenvalue").c_str());
  json metrics = v.contains("metrics") && v["metrics"].is_object() ? v["metrics"] : json::object();
  const json warnings = metrics.value("warnings", json::array());
  metrics.erase("warnings");
  std::printf("%s points; metrics %s\n", Field(v, "n_points").c_str(),
              metrics.empty() ? "-" : metrics.dump().c_str());
  for (const json& w : warnings) {
    std::printf("warning: %s [%s]\n", Field(w, "message").c_str(), Field(w, "code").c_str());
  }
  const json& p = v.contains("parameters") ? v["parameters"] : json::object();
  std::printf("learned by %s with %s\n", Field(p, "source").c_str(),
              p.contains("options") ? p["options"].dump().c_str() : "(options not recorded)");
  std::printf("learned batches %s (%s with its ancestors')\n", Field(v, "learned_batches").c_str(),
              Field(v, "batches_included").c_str());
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

namespace {

// ---- submit ----------------------------------------------------------------------------------

std::string HostName() {
  char host[256] = {};
  if (gethostname(host, sizeof(host) - 1) != 0 || host[0] == '\0') return "unknown";
  std::string h(host);
  std::replace_if(
      h.begin(), h.end(), [](char c) { return c <= ' ' || c > '~'; }, '_');
  return h.substr(0, 64);
}

std::uint64_t ParseUnsigned(const std::string& text, const std::string& what) {
  ATTRACTOR_THROW_UNLESS(
      !text.empty() && text.size() <= 20 &&
          std::all_of(text.begin(), text.end(), [](char c) { return c >= '0' && c <= '9'; }),
      what + ": must be an unsigned integer");
  try {
    return std::stoull(text);
  } catch (const std::exception&) {
    throw core::InvalidArgument(what + ": must be an unsigned integer below 2^64");
  }
}

struct SubmitArgs {
  std::string skill;
  std::string file;
  std::string demos;
  std::string robot;
  std::string batch_id;
  bool batch_id_given = false;  // --batch-id was on the command line (an empty value is refused)
};

// The epoch of an operator's batch id (--batch-id TEXT, e.g. "b45"): the same text gives the
// same epoch in every process, so a re-run of submit is the same batch: FNV-1a (64 bits) in 62
// bits, with bit 62 set to keep it apart from epoch 0 (the numeric ids') and the store's keys
// signed 64-bit.
std::uint64_t EpochOfLabel(std::string_view text) {
  std::uint64_t h = 14695981039346656037ULL;
  for (const char c : text) {
    h ^= static_cast<unsigned char>(c);
    h *= 1099511628211ULL;
  }
  return (h >> 2) | (std::uint64_t{1} << 62);
}

// --batch-id: the operator's id of the batch, stable across processes:
//  - ROBOT/EPOCH/SEQUENCE: exactly that id (the robot may itself contain '/');
//  - a number N: epoch 0, sequence N;
//  - other text (1..64 of [A-Za-z0-9_.:-], e.g. "b45"): epoch EpochOfLabel(text), sequence 1.
// Without --batch-id, a new batch: epoch = now in ns, sequence 1.
core::BatchId MakeBatchId(const SubmitArgs& a) {
  const auto now_ns = std::chrono::duration_cast<std::chrono::nanoseconds>(
                          std::chrono::system_clock::now().time_since_epoch())
                          .count();
  // Secured, a robot is its identity: its name is the default.
  const dds::SecurityProfile profile = dds::ReadSecurityProfile();
  const std::string default_robot =
      profile.secured && !profile.name.empty() ? profile.name : "attractorctl-" + HostName();
  core::BatchId id{a.robot.empty() ? default_robot : a.robot, static_cast<std::uint64_t>(now_ns),
                   1};
  if (!a.batch_id_given) return id;
  const std::string shown =
      "--batch-id = \"" + (a.batch_id.size() > 72
                               ? a.batch_id.substr(0, 64) + "...\" (" +
                                     std::to_string(a.batch_id.size()) + " characters)"
                               : a.batch_id + "\"");
  ATTRACTOR_THROW_UNLESS(!a.batch_id.empty(),
                         shown +
                             ": is empty; give TEXT (e.g. b45), a number, or "
                             "ROBOT/EPOCH/SEQUENCE, or leave --batch-id out for a new batch");
  const std::size_t last = a.batch_id.rfind('/');
  if (last == std::string::npos) {
    const bool numeric = a.batch_id.find_first_not_of("0123456789") == std::string::npos;
    if (numeric) {
      id.epoch = 0;
      id.sequence = ParseUnsigned(a.batch_id, shown + " (a sequence number)");
      return id;
    }
    const bool label_ok =
        a.batch_id.size() <= 64 && a.batch_id.find_first_not_of(
                                       "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz"
                                       "0123456789_.:-") == std::string::npos;
    ATTRACTOR_THROW_UNLESS(label_ok, shown +
                                         ": must be 1..64 characters of A-Z a-z 0-9 _ . : - "
                                         "(e.g. b45), a number, or ROBOT/EPOCH/SEQUENCE");
    id.epoch = EpochOfLabel(a.batch_id);
    id.sequence = 1;
    return id;
  }
  const std::size_t middle = last == 0 ? std::string::npos : a.batch_id.rfind('/', last - 1);
  ATTRACTOR_THROW_UNLESS(middle != std::string::npos && middle > 0,
                         shown + ": must be TEXT (e.g. b45), a number, or ROBOT/EPOCH/SEQUENCE");
  const std::string robot = a.batch_id.substr(0, middle);
  ATTRACTOR_THROW_UNLESS(
      a.robot.empty() || a.robot == robot,
      shown + ": its robot \"" + robot + "\" differs from --robot \"" + a.robot + "\"");
  id.robot = robot;
  id.epoch =
      ParseUnsigned(a.batch_id.substr(middle + 1, last - middle - 1), shown + " (the epoch)");
  id.sequence = ParseUnsigned(a.batch_id.substr(last + 1), shown + " (the sequence number)");
  return id;
}

int RunSubmit(const GlobalOptions& g, const SubmitArgs& a) {
  if (g.identity) dds::UseIdentity(*g.identity);  // before the default robot name is chosen
  core::ValidateSkillName(a.skill, "SKILL");
  const core::BatchId id = MakeBatchId(a);
  core::ValidateId(id.robot, "--robot");
  DataArgs data;
  data.path = a.file;
  data.demos = a.demos;
  const core::Demonstrations demos = LoadDemos(data);
  ATTRACTOR_THROW_UNLESS(!demos.empty(), a.file + ": no demonstrations selected");
  const int samples = demos.total_samples();

  dds::Participant participant = Join(g);
  client::BatchPublisherOptions options;
  options.robot = id.robot;
  options.epoch = id.epoch;
  options.first_sequence = id.sequence;
  client::BatchPublisher publisher(participant, options);
  const client::AckResult r = publisher.Submit(a.skill, demos, g.Timeout(), id);
  std::string label = core::BatchLabel(a.skill, id.robot, id.epoch, id.sequence);
  if (a.batch_id_given) label += " (--batch-id " + a.batch_id + ")";
  if (g.json) {
    PrintJson(
        {{"skill", a.skill},
         {"batch_id", a.batch_id_given ? nlohmann::json(a.batch_id) : nlohmann::json(nullptr)},
         {"robot", id.robot},
         {"epoch", id.epoch},
         {"sequence", id.sequence},
         {"status", std::string(client::ToString(r.status))},
         {"reason", r.reason},
         {"model_version", r.model_version},
         {"sends", r.sends},
         {"demos", demos.size()},
         {"samples", samples}});
  }
  switch (r.status) {
    case client::AckStatus::kAccepted:
      if (!g.json) {
        std::printf(
            "accepted: batch %s (%d demos, %d samples)%s\n", label.c_str(), demos.size(), samples,
            r.model_version > 0 ? (", model version " + std::to_string(r.model_version)).c_str()
                                : "");
      }
      return kExitOk;
    case client::AckStatus::kDuplicate:
      if (!g.json) {
        std::printf("duplicate: batch %s was accepted before; nothing changed%s%s\n", label.c_str(),
                    r.reason.empty() ? "" : ": ", r.reason.c_str());
      }
      return kExitOk;
    case client::AckStatus::kRejected:
      std::fprintf(stderr, "attractorctl: submit: batch %s rejected: %s\n", label.c_str(),
                   r.reason.c_str());
      return kExitFailed;
    case client::AckStatus::kUnavailable:
      std::fprintf(stderr, "attractorctl: submit: batch %s not stored: %s\n", label.c_str(),
                   r.reason.c_str());
      return kExitTimeout;
    case client::AckStatus::kTimeout:
      break;
  }
  std::fprintf(stderr,
               "attractorctl: submit: no acknowledgement of batch %s within %s s on %s (%d "
               "send(s); is attractord running with the same domain and CYCLONEDDS_URI?)\n",
               label.c_str(), SecondsText(g.timeout_s.value_or(kDefaultTimeoutS)).c_str(),
               DomainText(g).c_str(), r.sends);
  return kExitTimeout;
}

// ---- watch -----------------------------------------------------------------------------------

json WatchJson(const attractor_msg_Model& msg, const core::ModelFile& model) {
  const core::StabilityReport st = core::CheckStability(model.params);
  return {{"skill", model.metadata.skill},
          {"version", model.metadata.version},
          {"parent_version", model.metadata.parent_version},
          {"K", model.params.size()},
          {"stable", st.stable},
          {"status", "ok"},
          {"created_at", Rfc3339(msg.created_at)},
          {"active", true},
          {"dim", model.params.dim()},
          // Spelled as the daemon's SHOW spells them (core's names).
          {"variant", model.metadata.variant
                          ? json(std::string(core::ToString(*model.metadata.variant)))
                          : json(nullptr)},
          {"clustering", model.metadata.method
                             ? json(std::string(core::ToString(*model.metadata.method)))
                             : json(nullptr)},
          {"seed", model.metadata.seed},
          {"stability_margin", model.params.stability_margin},
          {"lyapunov", std::string(core::ToString(model.params.lyapunov))}};
}

int RunWatch(const GlobalOptions& g, const std::string& skill, int count) {
  core::ValidateSkillName(skill, "SKILL");
  using Clock = std::chrono::steady_clock;
  const bool limited = g.timeout_s.has_value();
  const Clock::time_point deadline =
      limited ? Clock::now() + g.Timeout() : Clock::time_point::max();

  dds::Participant participant = Join(g);
  dds::Topic<attractor_msg_Model> topic(participant);
  // The model profile (TRANSIENT_LOCAL: the current version arrives at once), but a KEEP_ALL
  // reader history so that versions published in quick succession are all printed.
  // In the skill's partition (an operator's or viewer's permissions grant every skill's).
  dds::Reader<attractor_msg_Model> reader(
      participant, topic, dds::WithPartition(dds::ModelKeepAllQos(), dds::ModelPartition(skill)));
  dds::ReadCondition condition(reader);
  dds::WaitSet waitset(participant);
  waitset.Attach(condition, 1);

  int printed = 0;
  while (count == 0 || printed < count) {
    const auto now = Clock::now();
    if (limited && now >= deadline) break;
    waitset.Wait(limited ? std::chrono::nanoseconds(deadline - now) : std::chrono::hours(24));
    for (auto& sample : reader.Take()) {
      if (dds::View(sample.data().skill) != skill) continue;
      if (!sample.valid_data()) {
        if (sample.info().instance_state == DDS_IST_NOT_ALIVE_DISPOSED) {
          std::fprintf(stderr, "attractorctl: watch: skill %s was deleted (model disposed)\n",
                       skill.c_str());
        } else if (sample.info().instance_state == DDS_IST_NOT_ALIVE_NO_WRITERS) {
          std::fprintf(stderr, "attractorctl: watch: no daemon publishes %s any more\n",
                       skill.c_str());
        }
        continue;
      }
      if (count > 0 && printed >= count) break;
      try {
        const core::ModelFile model = dds::FromWire(sample.data(), /*require_stable=*/false);
        const json v = WatchJson(sample.data(), model);
        if (g.json) {
          PrintJson(v);
        } else {
          std::printf("%s, M %d, %s\n", VersionLine(v).c_str(), model.params.dim(),
                      Field(v, "variant").c_str());
          std::fflush(stdout);
        }
        ++printed;
      } catch (const core::Error& e) {
        std::fprintf(stderr, "attractorctl: watch: invalid model sample of %s: %s\n", skill.c_str(),
                     e.what());
      }
    }
  }
  if (count > 0 && printed < count) {
    std::fprintf(stderr, "attractorctl: watch: %d of %d versions of %s within %s s\n", printed,
                 count, skill.c_str(), SecondsText(g.timeout_s.value_or(kDefaultTimeoutS)).c_str());
    return kExitTimeout;
  }
  return kExitOk;
}

}  // namespace

void RegisterDaemonCommands(CLI::App& app, int* exit_code, const GlobalOptions* globals) {
  app.add_subcommand("status", "The daemon's status: uptime, counts, per-skill versions, queue")
      ->callback([exit_code, globals] { *exit_code = RunStatus(*globals); });
  app.add_subcommand("skills", "List the daemon's skills with their active and latest versions")
      ->callback([exit_code, globals] { *exit_code = RunSkills(*globals); });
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
    auto args = std::make_shared<SubmitArgs>();
    CLI::App* cmd = app.add_subcommand(
        "submit",
        "Publish demonstrations from a CSV file as one batch of SKILL and wait for the daemon's "
        "acknowledgement (exit 0 accepted or duplicate, 3 rejected, 4 timeout)");
    cmd->add_option("SKILL", args->skill, "Skill name")->required();
    cmd->add_option("FILE", args->file, "Demonstrations CSV (demo,t,x,y[,z...][,vx,vy...])")
        ->required();
    cmd->add_option("--demos", args->demos, "Demos to send, e.g. 0,1 or 0-3 (default: all)");
    cmd->add_option("--robot", args->robot, "Producer id (default: attractorctl-<host>)");
    CLI::Option* batch_id = cmd->add_option(
        "--batch-id", args->batch_id,
        "The batch's id, the same in every run, so that a re-run is a duplicate (or "
        "refused if the content differs): TEXT such as b45, a number, or "
        "ROBOT/EPOCH/SEQUENCE (default: a new batch each run)");
    cmd->callback([exit_code, globals, args, batch_id] {
      args->batch_id_given = batch_id->count() > 0;
      *exit_code = RunSubmit(*globals, *args);
    });
  }
  {
    auto skill = std::make_shared<std::string>();
    auto count = std::make_shared<int>(0);
    CLI::App* cmd = app.add_subcommand(
        "watch",
        "Print every model version of SKILL as it is published, starting with the current one "
        "(until --count versions, or --timeout S if given; exit 4 if --count was not reached)");
    cmd->add_option("SKILL", *skill, "Skill name")->required();
    cmd->add_option("--count", *count, "Stop after N versions (default: never)")
        ->check(attractor::client::Positive());
    cmd->callback(
        [exit_code, globals, skill, count] { *exit_code = RunWatch(*globals, *skill, *count); });
  }
  {
    auto skill = std::make_shared<std::string>();
    auto version = std::make_shared<std::uint64_t>(0);
    CLI::App* cmd = app.add_subcommand(
        "pin", "Make version V of SKILL active and keep it active (until unpin)");
    cmd->add_option("SKILL", *skill, "Skill name")->required();
    cmd->add_option("V", *version, "Version (>= 1)")
        ->required()
        ->check(attractor::client::Positive());
    cmd->callback([exit_code, globals, skill, version] {
      *exit_code = RunAlias(*globals, client::AdminVerb::kPin, "pin", *skill, *version);
    });
  }
  {
    auto skill = std::make_shared<std::string>();
    CLI::App* cmd = app.add_subcommand(
        "unpin", "Release the pin of SKILL: the newest learned version becomes active again");
    cmd->add_option("SKILL", *skill, "Skill name")->required();
    cmd->callback([exit_code, globals, skill] {
      *exit_code = RunAlias(*globals, client::AdminVerb::kUnpin, "unpin", *skill, 0);
    });
  }
  {
    auto skill = std::make_shared<std::string>();
    CLI::App* cmd = app.add_subcommand(
        "rollback",
        "Make the newest good version below the active one the active version of SKILL, and "
        "pin it (unpin follows new versions again)");
    cmd->add_option("SKILL", *skill, "Skill name")->required();
    cmd->callback([exit_code, globals, skill] {
      *exit_code = RunAlias(*globals, client::AdminVerb::kRollback, "rollback", *skill, 0);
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
    auto yes = std::make_shared<bool>(false);
    CLI::App* cmd = app.add_subcommand(
        "delete", "Delete SKILL with all its batches and versions (needs --yes)");
    cmd->add_option("SKILL", *skill, "Skill name")->required();
    cmd->add_flag("--yes", *yes, "Confirm the deletion");
    cmd->callback([exit_code, globals, skill, yes] {
      if (!*yes) {
        throw core::InvalidArgument("delete " + *skill +
                                    ": deletes every batch and version of the skill; add --yes "
                                    "to confirm");
      }
      *exit_code = RunAlias(*globals, client::AdminVerb::kDelete, "delete", *skill, 0);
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
