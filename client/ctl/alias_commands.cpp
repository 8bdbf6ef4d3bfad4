// attractorctl pin, unpin, rollback, delete: moving (or removing) a skill's active alias.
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

}  // namespace

void RegisterAliasCommands(CLI::App& app, int* exit_code, const GlobalOptions* globals) {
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
}

}  // namespace attractor::ctl
