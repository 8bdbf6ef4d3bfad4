// attractorctl's supervision verbs: batches (every stored batch of a skill, with its status and
// resemblance), approve and reject (a candidate held for review), exclude and include (batches
// taken out of learning and back, each time a version learned from the others), gc (the
// retention policy, now).
#include <cerrno>
#include <cstdio>
#include <cstring>
#include <memory>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "attractor/client/admin_client.hpp"
#include "attractor/client/admin_json.hpp"
#include "attractor/client/cli_checks.hpp"
#include "attractor/model/demonstrations.hpp"
#include "attractor/model/error.hpp"
#include "attractor/model/format.hpp"
#include "attractor/model/model_io.hpp"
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
    for (const json& b : client::RecordsWithSkill(reply.payload, "batches", skill)) PrintJson(b);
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

// The CSV layout the reader takes: demo,t, the positions (x,y,z for M <= 3, x1..xM above) and
// their velocities (vx, ...), every value at full precision.
void WriteBatchCsv(const core::Demonstrations& demos, const std::string& path) {
  const int m = demos.dim();
  std::vector<std::string> names;
  names.reserve(static_cast<std::size_t>(m));
  for (int i = 0; i < m; ++i) {
    names.push_back(m <= 3 ? std::string(1, "xyz"[i]) : "x" + std::to_string(i + 1));
  }
  const std::string tmp = path + ".tmp";
  std::FILE* f = std::fopen(tmp.c_str(), "w");
  if (f == nullptr)
    throw core::Error("--out " + path + ": cannot write it: " + std::strerror(errno));
  std::fprintf(f, "demo,t");
  for (const std::string& n : names) std::fprintf(f, ",%s", n.c_str());
  for (const std::string& n : names) std::fprintf(f, ",v%s", n.c_str());
  std::fprintf(f, "\n");
  for (const core::Trajectory& t : demos.trajectories()) {
    for (Eigen::Index s = 0; s < t.time.size(); ++s) {
      std::fprintf(f, "%d,%.17g", t.id, t.time(s));
      for (int i = 0; i < m; ++i) std::fprintf(f, ",%.17g", t.position(i, s));
      for (int i = 0; i < m; ++i) std::fprintf(f, ",%.17g", t.velocity(i, s));
      std::fprintf(f, "\n");
    }
  }
  const bool ok = std::fflush(f) == 0 && std::ferror(f) == 0;
  if (std::fclose(f) != 0 || !ok || std::rename(tmp.c_str(), path.c_str()) != 0) {
    throw core::Error("--out " + path + ": cannot write it: " + std::strerror(errno));
  }
}

// export-batch SKILL BATCH_ID --out FILE: a stored batch as CSV, or as a batch file (.pb, .json).
int RunExportBatch(const GlobalOptions& g, const std::string& skill, std::uint64_t id,
                   const std::string& out) {
  core::ValidateSkillName(skill, "SKILL");
  const std::string lower = core::AsciiLower(out);
  const auto ends = [&lower](const char* ext) {
    const std::string e(ext);
    return lower.size() > e.size() && lower.compare(lower.size() - e.size(), e.size(), e) == 0;
  };
  if (!ends(".csv") && !ends(".pb") && !ends(".json")) {
    std::fprintf(stderr,
                 "attractorctl: export-batch: --out %s: must end in .csv (demo,t,positions,"
                 "velocities), .pb (a binary batch file) or .json\n",
                 out.c_str());
    return kExitError;
  }
  client::AdminCall call;
  call.verb = client::AdminVerb::kExportBatch;
  call.skill = skill;
  call.payload = std::to_string(id);
  call.format = "binary";
  Reply reply;
  if (const int rc = Ask(g, call, "export-batch", &reply); rc != kExitOk) return rc;
  core::DemonstrationBatch batch;
  try {
    batch = core::ParseDemonstrations(reply.result.payload, {}, "the daemon's export-batch");
  } catch (const core::Error& e) {
    std::fprintf(stderr, "attractorctl: export-batch: %s\n", e.what());
    return kExitFailed;
  }
  if (ends(".csv")) {
    WriteBatchCsv(batch.demonstrations, out);
  } else {
    core::SaveDemonstrations(batch, out);
  }
  json b = reply.payload;
  b["skill"] = skill;
  if (g.json) {
    json line = b;
    line["out"] = out;
    PrintJson(line);
  } else {
    std::printf("batch %s of %s (%s/%s/%s, %s demos, %s samples, %s) written to %s\n",
                Field(b, "batch_id").c_str(), skill.c_str(), Field(b, "robot").c_str(),
                Field(b, "epoch").c_str(), Field(b, "sequence").c_str(), Field(b, "demos").c_str(),
                Field(b, "samples").c_str(), Field(b, "status").c_str(), out.c_str());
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

// gc SKILL | gc --all, with --dry-run: the daemon's retention policy, now.
int RunGc(const GlobalOptions& g, const std::string& skill, bool all, bool dry_run) {
  if (all == !skill.empty()) {
    std::fprintf(stderr, "attractorctl gc: name a SKILL or give --all (not both)\n");
    return kExitError;
  }
  if (!all) core::ValidateSkillName(skill, "SKILL");
  dds::Participant participant = Join(g);
  client::AdminClient admin(participant);
  std::vector<std::string> skills;
  if (all) {
    client::AdminCall list;
    list.verb = client::AdminVerb::kListSkills;
    Reply reply;
    if (const int rc = Ask(g, admin, list, "gc", &reply); rc != kExitOk) return rc;
    for (const json& k : Array(reply.payload, "skills")) skills.push_back(Field(k, "skill"));
    if (skills.empty() && !g.json) std::printf("no skills\n");
  } else {
    skills.push_back(skill);
  }
  for (const std::string& name : skills) {
    client::AdminCall call;
    call.verb = client::AdminVerb::kGc;
    call.skill = name;
    call.annotation = dry_run ? "dry-run" : "";
    Reply reply;
    if (const int rc = Ask(g, admin, call, "gc", &reply); rc != kExitOk) return rc;
    if (g.json) {
      PrintJson(reply.payload);
    } else {
      std::printf("%s; %s version(s) and %s batch(es) kept\n", reply.result.message.c_str(),
                  Field(reply.payload, "versions_kept").c_str(),
                  Field(reply.payload, "batches_kept").c_str());
    }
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
  {
    auto skill = std::make_shared<std::string>();
    auto id = std::make_shared<std::uint64_t>(0);
    auto out = std::make_shared<std::string>();
    CLI::App* cmd = app.add_subcommand(
        "export-batch",
        "Write a stored batch of SKILL (its demonstrations as the robot sent them) to a file: "
        ".csv (demo,t,positions,velocities: what fit and submit read), .pb or .json");
    cmd->add_option("SKILL", *skill, "Skill name")->required();
    cmd->add_option("BATCH_ID", *id, "The batch's id (the BATCH column of `batches`)")
        ->required()
        ->check(client::Positive());
    cmd->add_option("--out", *out, "Output file: .csv, .pb or .json")->required();
    cmd->callback([exit_code, globals, skill, id, out] {
      *exit_code = RunExportBatch(*globals, *skill, *id, *out);
    });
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
  {
    auto skill = std::make_shared<std::string>();
    auto all = std::make_shared<bool>(false);
    auto dry_run = std::make_shared<bool>(false);
    CLI::App* cmd = app.add_subcommand(
        "gc",
        "Apply the daemon's retention policy to SKILL (or every skill) now: thin old versions "
        "and batches, keeping the active, pinned, tagged, annotated and candidate versions "
        "(the daemon also runs it every retention.every_versions versions)");
    cmd->add_option("SKILL", *skill, "Skill name");
    cmd->add_flag("--all", *all, "Every skill");
    cmd->add_flag("--dry-run", *dry_run, "Say what would be removed; remove nothing");
    cmd->callback([exit_code, globals, skill, all, dry_run] {
      *exit_code = RunGc(*globals, *skill, *all, *dry_run);
    });
  }
}

}  // namespace attractor::ctl
