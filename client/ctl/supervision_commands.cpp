// attractorctl's supervision verbs: batches (every stored batch of a skill, with its status and
// resemblance), approve and reject (a candidate held for review), exclude and include (batches
// taken out of learning and back, each time a version learned from the others).
#include <cstdio>
#include <memory>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "attractor/client/admin_client.hpp"
#include "attractor/client/cli_checks.hpp"
#include "attractor/model/error.hpp"
#include "attractor/model/names.hpp"
#include "commands.hpp"
#include "common.hpp"
#include "daemon_common.hpp"

namespace attractor::ctl {
namespace {

int RunBatches(const GlobalOptions& g, const std::string& skill) {
  core::ValidateSkillName(skill, "SKILL");
  client::AdminCall call;
  call.verb = client::AdminVerb::kListBatches;
  call.skill = skill;
  Reply reply;
  if (const int rc = Ask(g, call, "batches", &reply); rc != kExitOk) return rc;
  const json& batches = Array(reply.payload, "batches");
  if (g.json) {
    for (json b : batches) {
      b["skill"] = skill;
      PrintJson(b);
    }
    return kExitOk;
  }
  std::printf("skill %s: %zu batch%s, oldest first\n", skill.c_str(), batches.size(),
              batches.size() == 1 ? "" : "es");
  if (batches.empty()) return kExitOk;
  std::printf("  %5s %-24s %-24s %5s %8s %-8s %7s %7s %8s  %s\n", "BATCH", "ROBOT/EPOCH/SEQ",
              "RECEIVED", "DEMOS", "SAMPLES", "STATUS", "VERSION", "E_DOT", "OUTSIDE",
              "REASON / WARNINGS");
  for (const json& b : batches) {
    const std::string id = Field(b, "robot") + "/" + Field(b, "epoch") + "/" + Field(b, "sequence");
    char e_dot[32] = "-";
    char outside[32] = "-";
    const auto r = b.find("resemblance");
    if (r != b.end() && r->is_object()) {
      std::snprintf(e_dot, sizeof e_dot, "%.3g", r->value("e_dot", 0.0));
      std::snprintf(outside, sizeof outside, "%.0f %%", 100.0 * r->value("outside_fraction", 0.0));
    }
    std::string why = Field(b, "reason");
    if (why == "-") why.clear();
    for (const json& w : Array(b, "warnings")) {
      const std::string code = "[" + w.value("code", std::string()) + "]";
      if (why.find(code) == std::string::npos) why += (why.empty() ? "" : " ") + code;
    }
    const std::string version = Field(b, "version") == "0" ? "-" : "v" + Field(b, "version");
    std::printf("  %5s %-24s %-24s %5s %8s %-8s %7s %7s %8s  %s\n", Field(b, "batch_id").c_str(),
                id.c_str(), Field(b, "received_at").c_str(), Field(b, "demos").c_str(),
                Field(b, "samples").c_str(), Field(b, "status").c_str(), version.c_str(), e_dot,
                outside, why.c_str());
  }
  return kExitOk;
}

// approve SKILL V, reject SKILL V.
int RunReview(const GlobalOptions& g, client::AdminVerb verb, const std::string& name,
              const std::string& skill, std::uint64_t version) {
  core::ValidateSkillName(skill, "SKILL");
  client::AdminCall call;
  call.verb = verb;
  call.skill = skill;
  call.version = version;
  Reply reply;
  if (const int rc = Ask(g, call, name, &reply); rc != kExitOk) return rc;
  if (g.json) {
    PrintJson(reply.payload);
  } else {
    std::printf("%s\n%s\n", reply.result.message.c_str(), VersionLine(reply.payload).c_str());
  }
  return kExitOk;
}

// exclude SKILL BATCH_ID..., include SKILL BATCH_ID...
int RunExcludeOrInclude(const GlobalOptions& g, client::AdminVerb verb, const std::string& name,
                        const std::string& skill, const std::vector<std::uint64_t>& ids) {
  core::ValidateSkillName(skill, "SKILL");
  client::AdminCall call;
  call.verb = verb;
  call.skill = skill;
  for (const std::uint64_t id : ids) {
    if (!call.payload.empty()) call.payload += ',';
    call.payload += std::to_string(id);
  }
  Reply reply;
  if (const int rc = Ask(g, call, name, &reply); rc != kExitOk) return rc;
  if (g.json) {
    PrintJson(reply.payload);
  } else {
    std::printf("%s\n%s\n", reply.result.message.c_str(), VersionLine(reply.payload).c_str());
  }
  return kExitOk;
}

}  // namespace

void RegisterSupervisionCommands(CLI::App& app, int* exit_code, const GlobalOptions* globals) {
  {
    auto skill = std::make_shared<std::string>();
    CLI::App* cmd = app.add_subcommand(
        "batches",
        "List every stored batch of SKILL, oldest first: id, robot, time, size, status (queued, "
        "learned, held, excluded, failed), its version and its resemblance to the model it met");
    cmd->add_option("SKILL", *skill, "Skill name")->required();
    cmd->callback([exit_code, globals, skill] { *exit_code = RunBatches(*globals, *skill); });
  }
  const auto review = [&](const char* name, client::AdminVerb verb, const char* help) {
    auto skill = std::make_shared<std::string>();
    auto version = std::make_shared<std::uint64_t>(0);
    CLI::App* cmd = app.add_subcommand(name, help);
    cmd->add_option("SKILL", *skill, "Skill name")->required();
    cmd->add_option("V", *version, "The candidate's version (>= 1)")
        ->required()
        ->check(client::Positive());
    cmd->callback([exit_code, globals, skill, version, verb, name] {
      *exit_code = RunReview(*globals, verb, name, *skill, *version);
    });
  };
  review("approve", client::AdminVerb::kApprove,
         "Approve candidate V of SKILL (a version held for review): it becomes active (unless "
         "the skill is pinned) and is published; the skill's waiting batches are learned");
  review("reject", client::AdminVerb::kReject,
         "Reject candidate V of SKILL: it is never active, its batches are excluded (include "
         "takes them back)");
  const auto batches = [&](const char* name, client::AdminVerb verb, const char* help) {
    auto skill = std::make_shared<std::string>();
    auto ids = std::make_shared<std::vector<std::uint64_t>>();
    CLI::App* cmd = app.add_subcommand(name, help);
    cmd->add_option("SKILL", *skill, "Skill name")->required();
    cmd->add_option("BATCH_ID", *ids, "Batch ids, as attractorctl batches lists them")
        ->required()
        ->check(client::Positive());
    cmd->callback([exit_code, globals, skill, ids, verb, name] {
      *exit_code = RunExcludeOrInclude(*globals, verb, name, *skill, *ids);
    });
  };
  batches("exclude", client::AdminVerb::kExclude,
          "Take batches of SKILL out of learning and learn a new version from the others "
          "(replied when it is stored; refit never uses excluded batches)");
  batches("include", client::AdminVerb::kInclude,
          "Take excluded batches of SKILL back and learn a new version with them");
}

}  // namespace attractor::ctl
