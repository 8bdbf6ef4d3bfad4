// What attractorctl's daemon verbs share: global options, joining the domain, one admin
// exchange, output helpers (daemon_common.hpp).
#include "daemon_common.hpp"

#include <attractor.h>
#include <time.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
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

namespace attractor::ctl {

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
  app.add_flag("--verbose", globals->verbose,
               "Say the DDS profile in full on stderr (the identity and its permissions' end of "
               "validity); without it only the plain profile is said, as a one-line warning");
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

// ---- output helpers --------------------------------------------------------------------------

void PrintJson(const json& j) {
  std::cout << j.dump(-1, ' ', false, json::error_handler_t::replace) << "\n" << std::flush;
}

json Brief(const json& j) {
  if (j.is_number_float()) {
    char buf[32];
    std::snprintf(buf, sizeof buf, "%.6g", j.get<double>());
    return std::strtod(buf, nullptr);
  }
  if (j.is_array() || j.is_object()) {
    json out = j;
    for (auto& item : out) item = Brief(item);
    return out;
  }
  return j;
}

// A field for human-readable output: strings as they are, numbers and the rest as JSON with
// 6 significant digits, "-" when absent or null.
std::string Field(const json& j, const char* key) {
  const auto it = j.find(key);
  if (it == j.end() || it->is_null()) return "-";
  if (it->is_string()) return it->get<std::string>();
  if (it->is_boolean()) return it->get<bool>() ? "yes" : "no";
  return Brief(*it).dump();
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

// The participant of a daemon verb, under the profile CYCLONEDDS_URI (or --identity) selects.
// The plain profile is said as one short warning on stderr; the secured one only with
// --verbose (in full). Refused credentials throw dds::CredentialError (one line, exit 3).
dds::Participant Join(const GlobalOptions& g) {
  if (g.identity) dds::UseIdentity(*g.identity);
  if (g.require_security) dds::RequireSecurity("--require-security");
  dds::Participant participant(Domain(g));
  const dds::SecurityProfile& profile = participant.profile();
  if (g.verbose) {
    std::fprintf(stderr, "attractorctl: %s\n", profile.StartLine().c_str());
  } else if (!profile.secured) {
    std::fprintf(stderr,
                 "attractorctl: warning: DDS profile: plain (no authentication, no encryption; "
                 "--verbose says more)\n");
  }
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

}  // namespace attractor::ctl
