// attractorctl submit and watch: batches to the daemon, and the models it publishes.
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
#include "attractor/client/batch_ids.hpp"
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

// ---- submit ----------------------------------------------------------------------------------

struct SubmitArgs {
  std::string skill;
  std::string file;
  std::string demos;
  std::string robot;
  std::string batch_id;
  bool batch_id_given = false;  // --batch-id was on the command line (an empty value is refused)
  bool wait = false;            // --wait: past the ack, for the batch's outcome
  DataArgs bag;                 // a bag's options (--topic, --frames, ...)
};

// --batch-id: the operator's id of the batch, stable across processes (client::MakeBatchId).
// Secured, a robot is its identity: its name is the default robot.
core::BatchId MakeBatchId(const SubmitArgs& a) {
  const std::string robot = a.robot.empty() ? client::DefaultRobotName("attractorctl") : a.robot;
  return client::MakeBatchId(
      a.batch_id_given ? std::optional<std::string>(a.batch_id) : std::nullopt, robot,
      !a.robot.empty(), "--batch-id");
}

int RunSubmit(const GlobalOptions& g, const SubmitArgs& a) {
  if (g.identity) dds::UseIdentity(*g.identity);  // before the default robot name is chosen
  core::ValidateSkillName(a.skill, "SKILL");
  const core::BatchId id = MakeBatchId(a);
  core::ValidateId(id.robot, "--robot");
  DataArgs data = a.bag;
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
  const auto t0 = std::chrono::steady_clock::now();
  const client::AckResult r = publisher.Submit(a.skill, demos, g.Timeout(), id);
  std::string label = core::BatchLabel(a.skill, id.robot, id.epoch, id.sequence);
  if (a.batch_id_given) label += " (--batch-id " + a.batch_id + ")";
  const bool stored =
      r.status == client::AckStatus::kAccepted || r.status == client::AckStatus::kDuplicate;
  std::optional<client::BatchOutcome> outcome;
  if (a.wait && stored) {
    // The rest of --timeout, from the start of the submit.
    const auto left = g.Timeout() - (std::chrono::steady_clock::now() - t0);
    outcome = publisher.WaitForOutcome(
        r, std::max<std::chrono::nanoseconds>(left, std::chrono::nanoseconds(0)));
  }
  if (g.json) {
    nlohmann::json line{
        {"skill", a.skill},
        {"batch_id", a.batch_id_given ? nlohmann::json(a.batch_id) : nlohmann::json(nullptr)},
        {"robot", id.robot},
        {"epoch", id.epoch},
        {"sequence", id.sequence},
        {"status", std::string(client::ToString(r.status))},
        {"reason", r.reason},
        {"model_version", r.model_version},
        {"sends", r.sends},
        {"demos", demos.size()},
        {"samples", samples}};
    if (a.wait && stored) {
      line["outcome"] = {
          {"status", outcome ? std::string(client::ToString(outcome->kind)) : std::string("none")},
          {"version", outcome ? outcome->version : 0},
          {"active", outcome && outcome->active},
          {"reason", outcome ? outcome->reason : std::string()}};
    }
    PrintJson(line);
  }
  if (a.wait && stored) {
    if (!g.json) {
      std::printf("%s: batch %s (%s, %s)\n", std::string(ToString(r.status)).c_str(), label.c_str(),
                  Count(demos.size(), "demo").c_str(), Count(samples, "sample").c_str());
    }
    if (!outcome) {
      std::fprintf(stderr,
                   "attractorctl: submit: batch %s was stored but its outcome did not come within "
                   "%s s (it may wait in the skill's queue behind a candidate held for review: "
                   "attractorctl status, attractorctl batches %s)\n",
                   label.c_str(), SecondsText(g.timeout_s.value_or(kDefaultTimeoutS)).c_str(),
                   a.skill.c_str());
      return kExitTimeout;
    }
    switch (outcome->kind) {
      case client::BatchOutcome::Kind::kLearned:
        if (!g.json) {
          std::printf("learned into %s v%llu%s%s\n", a.skill.c_str(),
                      static_cast<unsigned long long>(outcome->version),
                      outcome->active ? ", active" : "",
                      outcome->reason.empty() ? "" : (": " + outcome->reason).c_str());
        }
        return kExitOk;
      case client::BatchOutcome::Kind::kHeld:
        if (!g.json) {
          std::printf(
              "held for review in %s v%llu, not active (attractorctl approve or reject "
              "%s %llu): %s\n",
              a.skill.c_str(), static_cast<unsigned long long>(outcome->version), a.skill.c_str(),
              static_cast<unsigned long long>(outcome->version), outcome->reason.c_str());
        }
        return kExitHeld;
      case client::BatchOutcome::Kind::kFailed:
        std::fprintf(stderr, "attractorctl: submit: batch %s was stored but not learned: %s\n",
                     label.c_str(), outcome->reason.c_str());
        return kExitFailed;
    }
  }
  switch (r.status) {
    case client::AckStatus::kAccepted:
      if (!g.json) {
        std::printf("accepted: batch %s (%s, %s)%s\n", label.c_str(),
                    Count(demos.size(), "demo").c_str(), Count(samples, "sample").c_str(),
                    r.model_version > 0
                        ? (", model version " + std::to_string(r.model_version)).c_str()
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

void RegisterBatchCommands(CLI::App& app, int* exit_code, const GlobalOptions* globals) {
  {
    auto args = std::make_shared<SubmitArgs>();
    CLI::App* cmd = app.add_subcommand(
        "submit",
        "Publish demonstrations from a CSV file as one batch of SKILL and wait for the daemon's "
        "acknowledgement (exit 0 accepted or duplicate, 3 rejected, 4 timeout; --wait: for its "
        "outcome too)");
    cmd->add_option("SKILL", args->skill, "Skill name")->required();
    cmd->add_option("FILE", args->file,
                    "Demonstrations: a CSV file (demo,t,x,y[,z...][,vx,vy...]) or a ROS 2 bag (a "
                    "folder with metadata.yaml, a .db3 or an .mcap file)")
        ->required();
    cmd->add_option("--demos", args->demos, "Demos to send, e.g. 0,1 or 0-3 (default: all)");
    AddBagOptions(cmd, &args->bag);
    cmd->add_option("--robot", args->robot, "Producer id (default: attractorctl-<host>)");
    CLI::Option* batch_id = cmd->add_option(
        "--batch-id", args->batch_id,
        "The batch's id, the same in every run, so that a re-run is a duplicate (or "
        "refused if the content differs): TEXT such as b45, a number, or "
        "ROBOT/EPOCH/SEQUENCE (default: a new batch each run)");
    cmd->add_flag("--wait", args->wait,
                  "Wait past the acknowledgement for the batch's outcome (within --timeout): "
                  "exit 0 learned, 6 held for review, 3 rejected or failed, 4 no answer");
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
}

}  // namespace attractor::ctl
