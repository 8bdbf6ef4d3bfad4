// attractorctl status and skills: the daemon's health and its skills.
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

#include "attractor/client/admin_client.hpp"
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
  if (const auto bytes = s.find("store_bytes"); bytes != s.end() && bytes->is_number()) {
    std::printf("store: %s, %.1f MB\n", Field(s, "store").c_str(),
                bytes->get<double>() / (1024.0 * 1024.0));
  }
  if (const auto c = s.find("consolidation"); c != s.end() && c->is_object()) {
    std::printf(
        "consolidation: every %s updates, or from update %s on when K > %s x or e_dot on the "
        "history > %s x the last full fit's (learning.consolidation_*; 0 = off)\n",
        Field(*c, "every_updates").c_str(), Field(*c, "min_updates").c_str(),
        Field(*c, "max_k_ratio").c_str(), Field(*c, "max_e_dot_ratio").c_str());
  }
  if (const auto r = s.find("retention"); r != s.end() && r->is_object()) {
    std::printf(
        "retention: every %s versions (0 = only attractorctl gc), keep the newest %s versions, "
        "one per hour for %s h, one per day for %s days; the newest %s batches, those younger "
        "than %s s and %s spread over the history (retention.*)\n",
        Field(*r, "every_versions").c_str(), Field(*r, "keep_versions").c_str(),
        Field(*r, "hourly_hours").c_str(), Field(*r, "daily_days").c_str(),
        Field(*r, "keep_batches").c_str(), Field(*r, "min_batch_age_s").c_str(),
        Field(*r, "reservoir_batches").c_str());
  }
  std::printf("a batch unlike its skill's model is: %s (learning.on_unlike_batch)\n",
              Field(s, "on_unlike_batch") == "hold"    ? "held for review"
              : Field(s, "on_unlike_batch") == "learn" ? "learned, with a warning"
                                                       : "refused");
  const json& skills = Array(s, "skills");
  if (skills.empty()) {
    std::printf("no skills\n");
    return kExitOk;
  }
  for (const json& k : skills) {
    const std::string pending = Field(k, "pending_review");
    if (pending == "0" || pending == "-") continue;
    std::printf(
        "REVIEW: %s v%s is a candidate held for review, its later batches wait "
        "(attractorctl show %s --version %s; approve or reject %s %s)\n",
        Field(k, "skill").c_str(), pending.c_str(), Field(k, "skill").c_str(), pending.c_str(),
        Field(k, "skill").c_str(), pending.c_str());
  }
  std::printf("%-24s %7s %7s %6s %6s %9s %9s %9s %7s %12s %8s %8s\n", "SKILL", "ACTIVE", "LATEST",
              "PINNED", "QUEUE", "ACCEPTED", "DUPLICATE", "REJECTED", "FAILED", "CONSOLIDATED",
              "BATCHES", "VERSIONS");
  for (const json& k : skills) {
    const auto stored = k.find("stored");
    const json rows = stored != k.end() && stored->is_object() ? *stored : json::object();
    std::printf("%-24s %7s %7s %6s %6s %9s %9s %9s %7s %12s %8s %8s\n", Field(k, "skill").c_str(),
                Field(k, "active_version").c_str(), Field(k, "latest_version").c_str(),
                Field(k, "pinned").c_str(), Field(k, "queue_depth").c_str(),
                Field(k, "batches_accepted").c_str(), Field(k, "batches_duplicate").c_str(),
                Field(k, "batches_rejected").c_str(), Field(k, "models_failed").c_str(),
                Field(k, "consolidations").c_str(), Field(rows, "batches").c_str(),
                Field(rows, "versions").c_str());
  }
  for (const json& k : skills) {
    const std::string last = Field(k, "last_consolidation");
    if (!last.empty() && last != "-") {
      std::printf("%s: last consolidation %s\n", Field(k, "skill").c_str(), last.c_str());
    }
    const auto r = k.find("retention");
    if (r == k.end() || !r->is_object()) continue;
    const std::string would_v = Field(*r, "would_remove_versions");
    const std::string would_b = Field(*r, "would_remove_batches");
    const std::string done_v = Field(*r, "thinned_versions");
    const std::string done_b = Field(*r, "thinned_batches");
    if (would_v != "0" || would_b != "0" || done_v != "0" || done_b != "0") {
      const auto bytes = r->find("would_free_bytes");
      std::printf(
          "%s: retention removed %s version(s) and %s batch(es) so far; would remove %s and %s "
          "now (%.1f MB; attractorctl gc %s)\n",
          Field(k, "skill").c_str(), done_v.c_str(), done_b.c_str(), would_v.c_str(),
          would_b.c_str(),
          bytes != r->end() && bytes->is_number() ? bytes->get<double>() / 1e6 : 0.0,
          Field(k, "skill").c_str());
    }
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

}  // namespace

void RegisterStatusCommands(CLI::App& app, int* exit_code, const GlobalOptions* globals) {
  app.add_subcommand("status", "The daemon's status: uptime, counts, per-skill versions, queue")
      ->callback([exit_code, globals] { *exit_code = RunStatus(*globals); });
  app.add_subcommand("skills", "List the daemon's skills with their active and latest versions")
      ->callback([exit_code, globals] { *exit_code = RunSkills(*globals); });
}

}  // namespace attractor::ctl
