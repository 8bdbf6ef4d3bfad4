#pragma once
// Subcommands of attractorctl. Each Register* adds one subcommand to the app; its callback runs
// the command and stores the process exit code in *exit_code.
#include <CLI/CLI.hpp>

namespace attractor::ctl {

/// Exit codes shared by every subcommand.
inline constexpr int kExitOk = 0;
inline constexpr int kExitError = 2;  ///< bad input, unreadable file, invalid option value
inline constexpr int kExitFailed = 3;  ///< the work ran but failed (e.g. no stable model)

struct DataArgs;
/// Adds --data, --demos, --subsample to a subcommand.
void AddDataOptions(CLI::App* cmd, DataArgs* data);

void RegisterCluster(CLI::App& app, int* exit_code);
/// fit, eval, show, convert.
void RegisterModelCommands(CLI::App& app, int* exit_code);
void RegisterPlot(CLI::App& app, int* exit_code);
/// update: incremental learning from a new batch.
void RegisterUpdate(CLI::App& app, int* exit_code);

}  // namespace attractor::ctl
