// attractor_robot: a simulated robot that publishes demonstrations of a skill from a CSV file to
// the daemon, one batch per group of demo ids, and waits for each acknowledgement.
//
//   attractor_robot --skill S --data FILE.csv [--batches "0,1;2;3"] [--robot R] [--domain ID]
//                   [--timeout S] [--outbox DIR] [--json]
//
// Prints one line per batch (with --json one JSON object per line:
// {"skill","robot","epoch","sequence","status","reason","sends","model_version"}).
// With --outbox, batches left unacknowledged by an earlier run are re-sent first.
// Exit codes: 0 all accepted or duplicate, 3 some batch rejected, 4 no acknowledgement within
// --timeout (later batches are then not sent), 2 bad input, 1 a DDS failure.
// Honours CYCLONEDDS_URI; logs go to stderr.
#include <spdlog/sinks/stdout_color_sinks.h>
#include <spdlog/spdlog.h>
#include <unistd.h>

#include <CLI/CLI.hpp>
#include <array>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <vector>

#include "attractor/bag/bag.hpp"
#include "attractor/client/batch_publisher.hpp"
#include "attractor/client/cli_checks.hpp"
#include "attractor/dds/security.hpp"
#include "attractor/model/demonstrations.hpp"
#include "attractor/model/error.hpp"
#include "attractor/model/names.hpp"

namespace {

using attractor::client::AckResult;
using attractor::client::AckStatus;

constexpr int kExitOk = 0;
constexpr int kExitError = 1;
constexpr int kExitBadInput = 2;
constexpr int kExitRejected = 3;
constexpr int kExitRefused = 3;  // credentials or permissions refused: 3 in every program
constexpr int kExitTimeout = 4;
constexpr int kExitHeld = 6;  // --wait: a batch is held for an operator's review

std::string DefaultRobot() {
  std::array<char, 256> host{};
  if (gethostname(host.data(), host.size() - 1) != 0 || host[0] == '\0') return "attractor_robot";
  std::string id = std::string("sim-") + host.data();
  for (char& ch : id) {
    if (ch <= ' ' || ch >= 127) ch = '_';
  }
  return id.substr(0, 128);
}

// "0,1;2;3" -> {{0, 1}, {2}, {3}}; empty -> one group with every demo.
std::vector<std::vector<int>> ParseGroups(const std::string& text,
                                          const attractor::core::Demonstrations& demos) {
  if (text.empty()) return {demos.ids()};
  std::vector<std::vector<int>> groups;
  std::size_t start = 0;
  for (;;) {
    const std::size_t end = text.find(';', start);
    const std::string group = text.substr(start, end == std::string::npos ? end : end - start);
    ATTRACTOR_THROW_UNLESS(
        group.find_first_not_of(" \t") != std::string::npos,
        "--batches = \"" + text + "\": group " + std::to_string(groups.size()) + " is empty");
    groups.push_back(attractor::core::ParseIndexList(group));
    if (end == std::string::npos) break;
    start = end + 1;
  }
  return groups;
}

// `outcome`: with --wait, what became of an accepted batch (nullopt: none came in time).
void Print(const AckResult& r, bool json, bool waited = false,
           const std::optional<attractor::client::BatchOutcome>& outcome = std::nullopt) {
  using attractor::client::BatchOutcome;
  if (json) {
    nlohmann::json line = {{"skill", r.skill},
                           {"robot", r.id.robot},
                           {"epoch", r.id.epoch},
                           {"sequence", r.id.sequence},
                           {"status", std::string(ToString(r.status))},
                           {"reason", r.reason},
                           {"sends", r.sends},
                           {"model_version", r.model_version}};
    if (waited) {
      line["outcome"] = {
          {"status", outcome ? std::string(ToString(outcome->kind)) : std::string("none")},
          {"version", outcome ? outcome->version : 0},
          {"active", outcome && outcome->active},
          {"reason", outcome ? outcome->reason : std::string()}};
    }
    std::printf("%s\n", line.dump().c_str());
  } else {
    std::printf("%s %s (%d send%s)%s%s\n",
                attractor::core::BatchLabel(r.skill, r.id.robot, r.id.epoch, r.id.sequence).c_str(),
                std::string(ToString(r.status)).c_str(), r.sends, r.sends == 1 ? "" : "s",
                r.reason.empty() ? "" : ": ", r.reason.c_str());
    if (waited && !outcome) std::printf("  outcome: none within the timeout\n");
    if (outcome) {
      std::printf(
          "  outcome: %s, version %llu%s%s%s\n", std::string(ToString(outcome->kind)).c_str(),
          static_cast<unsigned long long>(outcome->version),
          outcome->kind == BatchOutcome::Kind::kLearned && outcome->active ? ", active" : "",
          outcome->reason.empty() ? "" : ": ", outcome->reason.c_str());
    }
  }
  std::fflush(stdout);
}

// The exit code so far after one more outcome (--wait): held 6, failed 3, none 4.
int Worse(int code, const std::optional<attractor::client::BatchOutcome>& outcome) {
  using attractor::client::BatchOutcome;
  if (!outcome) return kExitTimeout;
  if (outcome->kind == BatchOutcome::Kind::kFailed && code == kExitOk) return kExitRejected;
  if (outcome->kind == BatchOutcome::Kind::kHeld && code == kExitOk) return kExitHeld;
  return code;
}

// The exit code so far after one more result.
int Worse(int code, AckStatus status) {
  if (status == AckStatus::kTimeout || status == AckStatus::kUnavailable) return kExitTimeout;
  if (status == AckStatus::kRejected && code == kExitOk) return kExitRejected;
  return code;
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"attractor_robot: a simulated robot publishing demonstrations from a CSV file"};
  app.footer(
      "Exit codes: 0 every batch accepted, 1 other errors, 2 bad input, 3 a batch rejected or "
      "failed, credentials refused or not permitted, 4 no acknowledgement in time, 6 --wait: a "
      "batch held for review.");
  std::string skill, data, batches, outbox, log_level = "warn";
  std::string robot;
  std::string identity;
  int domain = -1;
  double timeout_s = 30.0, resend_s = 1.0;
  bool json = false;
  app.add_option("--skill", skill, "Skill name ([A-Za-z0-9_.-], 1..64 characters)")->required();
  app.add_option("--data", data,
                 "CSV file (demo,t,x1..xM[,vx1..vxM]) or ROS 2 bag (a folder with metadata.yaml, "
                 "a .db3 or an .mcap file)")
      ->required();
  attractor::core::BagOptions bag;
  std::string frames;
  app.add_option("--topic", bag.topic, "A bag's topic (default: its only one that is read)");
  app.add_option("--frames", frames, "PARENT,CHILD: a bag's transform (TFMessage)");
  app.add_option("--split-gap", bag.split_gap,
                 "Seconds: cut a bag into demonstrations at pauses longer than this")
      ->check(CLI::NonNegativeNumber);
  app.add_option("--smooth", bag.smoothing_window,
                 "Seconds: the smoothing differentiator's window for a bag's velocities")
      ->check(CLI::NonNegativeNumber)
      ->capture_default_str();
  app.add_option("--batches", batches,
                 "Demo ids per batch, batches separated by ';', e.g. \"0,1;2;3-5\" (default: one "
                 "batch with every demo)");
  app.add_option("--robot", robot,
                 "Producer id (part of every batch id; default: the DDS identity's name when "
                 "secured, else sim-<host>)");
  app.add_option("--identity", identity, std::string("DIR: ") + attractor::dds::kIdentityHelp);
  bool require_security = false;
  app.add_flag("--require-security", require_security, attractor::dds::kRequireSecurityHelp);
  bool wait = false;
  app.add_flag("--wait", wait,
               "After each acknowledgement, wait (--timeout) for the batch's outcome: learned, "
               "held for review or failed (exit 6 when one is held, 3 failed, 4 none came)");
  app.add_option("--domain", domain, "DDS domain id, 0..232 (default: the configuration's)")
      ->check(CLI::Range(0, 232));
  app.add_option("--timeout", timeout_s, "Seconds to wait for each acknowledgement")
      ->check(attractor::client::Positive())
      ->capture_default_str();
  app.add_option("--resend-interval", resend_s, "Seconds between re-sends of an unacked batch")
      ->check(attractor::client::Positive())
      ->capture_default_str();
  app.add_option("--outbox", outbox,
                 "Keep unacknowledged batches in this folder and re-send those of earlier runs");
  app.add_option("--log-level", log_level, "trace, debug, info, warn, error or off")
      ->check(CLI::IsMember({"trace", "debug", "info", "warn", "error", "off"}))
      ->capture_default_str();
  app.add_flag("--json", json, "One JSON object per batch");
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    return app.exit(e) == 0 ? kExitOk : kExitBadInput;
  }
  spdlog::set_default_logger(spdlog::stderr_color_mt("attractor_robot"));
  spdlog::set_level(spdlog::level::from_str(log_level));
  try {
    if (!identity.empty()) attractor::dds::UseIdentity(identity);
    if (require_security) attractor::dds::RequireSecurity("--require-security");
    const attractor::dds::SecurityProfile profile = attractor::dds::ReadSecurityProfile();
    if (robot.empty())
      robot = profile.secured && !profile.name.empty() ? profile.name : DefaultRobot();
  } catch (const attractor::dds::CredentialError& e) {
    std::fprintf(stderr, "attractor_robot: DDS credentials refused: %s\n", e.what());
    return kExitRefused;
  }

  attractor::client::BatchPublisherOptions options;
  std::vector<attractor::core::Demonstrations> selections;
  try {
    attractor::core::ValidateSkillName(skill, "--skill");
    if (!frames.empty()) {
      const std::size_t comma = frames.find(',');
      bag.frames = {frames.substr(0, comma),
                    comma == std::string::npos ? "" : frames.substr(comma + 1)};
      ATTRACTOR_THROW_UNLESS(
          comma != std::string::npos && !bag.frames[0].empty() && !bag.frames[1].empty(),
          "--frames \"" + frames + "\": must be PARENT,CHILD");
    }
    const attractor::core::Demonstrations demos = attractor::core::IsBagPath(data)
                                                      ? attractor::core::LoadBag(data, bag)
                                                      : attractor::core::LoadCsv(data);
    for (const std::vector<int>& ids : ParseGroups(batches, demos)) {
      selections.push_back(demos.Select(ids));
    }
    options.robot = robot;
    options.outbox_dir = outbox;
    options.resend_interval = std::chrono::milliseconds(std::lround(resend_s * 1000.0));
    if (options.resend_interval.count() == 0)
      options.resend_interval = std::chrono::milliseconds(1);
    options.Validate();
  } catch (const attractor::core::Error& e) {
    std::fprintf(stderr, "attractor_robot: error: %s\n", e.what());
    return kExitBadInput;
  }

  const auto timeout = std::chrono::duration_cast<std::chrono::nanoseconds>(
      std::chrono::duration<double>(timeout_s));
  int code = kExitOk;
  try {
    attractor::dds::Participant participant(domain >= 0 ? static_cast<dds_domainid_t>(domain)
                                                        : DDS_DOMAIN_DEFAULT);
    std::fprintf(stderr, "attractor_robot: %s\n", participant.profile().StartLine().c_str());
    attractor::client::BatchPublisher publisher(participant, options);
    if (!outbox.empty()) {
      for (const AckResult& r : publisher.ResendOutbox(timeout)) {
        Print(r, json);
        code = Worse(code, r.status);
      }
      if (code == kExitTimeout) {
        std::fprintf(stderr,
                     "attractor_robot: no acknowledgement for the outbox within %g s: is the "
                     "daemon running on the same domain and CYCLONEDDS_URI?\n",
                     timeout_s);
        return code;
      }
    }
    for (std::size_t i = 0; i < selections.size(); ++i) {
      const AckResult r = publisher.Submit(skill, selections[i], timeout);
      const bool stored = r.status == AckStatus::kAccepted || r.status == AckStatus::kDuplicate;
      std::optional<attractor::client::BatchOutcome> outcome;
      if (wait && stored) outcome = publisher.WaitForOutcome(r, timeout);
      Print(r, json, wait && stored, outcome);
      code = Worse(code, r.status);
      if (wait && stored) code = Worse(code, outcome);
      if (r.status == AckStatus::kTimeout || r.status == AckStatus::kUnavailable) {
        const std::size_t unsent = selections.size() - i - 1;
        const std::string why = r.status == AckStatus::kUnavailable
                                    ? "the daemon cannot store batches now: " + r.reason
                                    : "no acknowledgement within the timeout: is the daemon "
                                      "running on the same domain and CYCLONEDDS_URI?";
        std::fprintf(stderr, "attractor_robot: %s%s\n", why.c_str(),
                     unsent == 0
                         ? ""
                         : (" " + std::to_string(unsent) + " later batch(es) not sent").c_str());
        break;
      }
    }
  } catch (const attractor::core::Error& e) {
    std::fprintf(stderr, "attractor_robot: error: %s\n", e.what());
    return kExitBadInput;
  } catch (const attractor::dds::PermissionError& e) {
    std::fprintf(stderr, "attractor_robot: %s\n", e.what());
    return kExitRefused;
  } catch (const attractor::dds::CredentialError& e) {
    std::fprintf(stderr, "attractor_robot: DDS credentials refused: %s\n", e.what());
    return kExitRefused;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "attractor_robot: error: %s\n", e.what());
    return kExitError;
  }
  return code;
}
