#pragma once
// Subcommands of attractorctl. Each Register* adds subcommands to the app; their callbacks run
// the command and store the process exit code in *exit_code.
#include <CLI/CLI.hpp>
#include <chrono>
#include <cstdint>
#include <optional>
#include <string>

namespace attractor::core {
struct ModelFile;
}  // namespace attractor::core

namespace attractor::ctl {

/// Exit codes shared by every subcommand.
inline constexpr int kExitOk = 0;
inline constexpr int kExitError = 2;   ///< bad input, unreadable file, invalid option value
inline constexpr int kExitFailed = 3;  ///< the work ran but failed (e.g. no stable model), or
                                       ///< the daemon rejected the request or the batch
inline constexpr int kExitTimeout = 4;
inline constexpr int kExitHeld = 6;  ///< submit --wait: the batch is held for an operator's review
                                     ///< ///< no reply / acknowledgement from the daemon in time

/// Default of --timeout [s].
inline constexpr double kDefaultTimeoutS = 10.0;

/// Options of the app itself, given before or after the verb (subcommands fall through):
/// --domain ID, --timeout S, --json.
struct GlobalOptions {
  std::optional<std::uint32_t> domain;  ///< unset: DDS_DOMAIN_DEFAULT (CYCLONEDDS_URI's default)
  std::optional<double> timeout_s;      ///< unset: kDefaultTimeoutS (watch: no limit)
  bool json = false;
  std::optional<std::string> identity;  ///< --identity DIR: DIR/cyclonedds.xml (security.hpp)
  bool require_security = false;        ///< --require-security (dds::RequireSecurity)
  bool verbose = false;                 ///< --verbose: say the secured profile too

  std::chrono::nanoseconds Timeout() const;
};
/// Adds --domain, --timeout and --json to the app, and makes --json given before the verb
/// count for the verbs that have their own --json flag (the offline commands).
void AddGlobalOptions(CLI::App& app, GlobalOptions* globals);

struct DataArgs;
/// Adds --data, --demos, --subsample to a subcommand.
void AddDataOptions(CLI::App* cmd, DataArgs* data);

void RegisterCluster(CLI::App& app, int* exit_code);
/// bag-info: a ROS 2 bag's topics, types, counts and durations (bag_command.cpp).
void RegisterBagInfo(CLI::App& app, int* exit_code, const GlobalOptions* globals);
/// fit, eval, show, convert. `show SKILL` asks the daemon (RunDaemonShow) with `globals`.
void RegisterModelCommands(CLI::App& app, int* exit_code, const GlobalOptions* globals);
void RegisterPlot(CLI::App& app, int* exit_code, const GlobalOptions* globals);
/// update: incremental learning from a new batch.
void RegisterUpdate(CLI::App& app, int* exit_code);
/// The daemon's verbs: status, skills, versions, diff, tag, note, submit, watch, pin, unpin,
/// rollback, refit, delete, export, import (show and eval SKILL are registered with the model
/// commands).
void RegisterDaemonCommands(CLI::App& app, int* exit_code, const GlobalOptions* globals);

/// `show SKILL [--version V]`: one version from the daemon (version 0 = the active one).
/// Fetches version `version` of `skill` from the daemon (0 = the active one) into *model;
/// *label names it in messages ("SKILL vN"). Returns kExitOk, or the exit code after printing why.
int FetchVersion(const GlobalOptions& globals, const std::string& skill, std::uint64_t version,
                 core::ModelFile* model, std::string* label);

int RunDaemonShow(const GlobalOptions& globals, const std::string& skill, std::uint64_t version,
                  bool json);

}  // namespace attractor::ctl
