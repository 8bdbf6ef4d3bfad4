#pragma once
// Helpers shared by attractorctl's offline subcommands: data loading and JSON conversion.
#include <CLI/CLI.hpp>
#include <Eigen/Core>
#include <chrono>
#include <cstdint>
#include <map>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <vector>

#include "attractor/learning/clustering.hpp"
#include "attractor/learning/pipeline.hpp"
#include "attractor/learning/stop.hpp"
#include "attractor/model/demonstrations.hpp"
#include "attractor/model/error.hpp"
#include "attractor/model/mixture.hpp"
#include "attractor/model/model_io.hpp"
#include "attractor/report/report.hpp"

namespace attractor::ctl {

/// "1 demo", "3 demos": a count and its noun, plural unless the count is 1.
std::string Count(long long n, const std::string& noun);

/// Options every data-reading command takes.
struct DataArgs {
  std::string path;
  std::string demos;  ///< "0,1,2" / "0-3"; empty = all
  int subsample = 1;
  // A ROS 2 bag's options (core::BagOptions): --topic, --frames, --joints, --split-gap, --smooth.
  std::string topic;
  std::string frames;  ///< "PARENT,CHILD"
  std::string joints;  ///< "j1,j2,..."
  double split_gap = 0.0;
  double smooth = 0.1;
};

/// Adds --topic, --frames, --joints, --split-gap and --smooth (for a bag given as the data).
void AddBagOptions(CLI::App* cmd, DataArgs* data);

/// The clustering options of `cluster`, `fit` and `update`: one flag per entry of
/// core::ClusteringOptionTable() (--method, --relative-spacing, ..., the names of the daemon's
/// learning.clustering keys with '-' for '_') and --seed.
struct ClusteringArgs {
  std::map<std::string, std::string> values;  ///< option name -> text as given; absent = default
  std::uint64_t seed = 1;
};

/// Adds the clustering flags and --seed (help: `seed_help`) to a subcommand.
void AddClusteringOptions(CLI::App* cmd, ClusteringArgs* args, const std::string& seed_help);

/// The options the flags give, validated. @throws core::InvalidArgument naming the flag, the
/// value and the rule (e.g. "--relative-spacing = 0.7: must be in [0, 0.5] ...").
core::ClusteringOptions MakeClusteringOptions(const ClusteringArgs& args);

/// The data file as it is: a CSV file, or a ROS 2 bag (core::IsBagPath) read with the bag
/// options. @throws core::InvalidArgument for a bag option given with a CSV file.
core::Demonstrations LoadData(const DataArgs& args);
/// Loads the CSV or bag, selects the demos, sub-samples. Throws core::Error with a clear message
/// naming the flag (e.g. "--demos: no demo 7 in F.csv (it has 0-6)").
core::Demonstrations LoadDemos(const DataArgs& args);
/// LoadDemos for a model: the dimensions must agree (the message names --data and the model);
/// the demonstrations are aligned to the model's x*.
core::Demonstrations LoadDemosFor(const DataArgs& args, const core::ModelFile& model,
                                  const std::string& model_path);

/// Progress of a long step on stderr (stdout carries results only): on a terminal a bar redrawn
/// in place at most 10 times a second; otherwise one line every 5 s (ATTRACTOR_PROGRESS_INTERVAL_S
/// sets it), so that logs of long jobs show that they run. Silent when `quiet`. Called on the
/// computing thread. @throws core::InvalidArgument for a malformed ATTRACTOR_PROGRESS_INTERVAL_S.
class ProgressPrinter {
 public:
  ProgressPrinter(std::string verb, bool quiet);
  ~ProgressPrinter();
  ProgressPrinter(const ProgressPrinter&) = delete;
  ProgressPrinter& operator=(const ProgressPrinter&) = delete;
  /// The callback to give FitOptions::progress / UpdateOptions::progress (empty when quiet).
  core::ProgressFn Callback();
  /// Ends a bar's line (before printing results).
  void Finish();

 private:
  void Report(const core::Progress& p);
  std::string verb_;
  bool quiet_ = false;
  bool terminal_ = false;
  bool drawn_ = false;  // a bar is on the current line
  std::string stage_;
  std::chrono::duration<double> interval_{5.0};
  std::chrono::steady_clock::time_point start_;
  std::chrono::steady_clock::time_point last_;
};

/// --quiet: adds the flag that turns the progress display off.
void AddQuietOption(CLI::App* cmd, bool* quiet);

/// Prints each warning as "warning: <message> [<code>]" on stdout (the human output).
void PrintWarnings(const std::vector<core::FitWarning>& warnings);

/// A model that fails its stability check, where a verb would use it. Exit code 3.
class UnstableModel : public core::Error {
 public:
  explicit UnstableModel(const std::string& what);
};

/// The rule for unstable models (README, "Unstable models"): a model that fails its stability
/// check is never used. Every verb that uses a model file (eval, plot, convert, update, and the
/// daemon's import) refuses it with exit code 3; only `show --model` reads it, prints it marked
/// NOT STABLE and exits 3. @throws UnstableModel; core::Error for an unreadable file.
core::ModelFile LoadUsableModel(const std::string& path);
/// The rule's check of a model read from `path`. @throws UnstableModel.
void RefuseUnstable(const core::ModelFile& file, const std::string& path);

/// What `show --model` reads: a model file or a learner-state file (`update --state-out`),
/// stable or not.
struct InspectedModel {
  core::ModelFile file;
  std::optional<std::uint64_t> batches_seen;  ///< set for a learner-state file
};
InspectedModel LoadForInspection(const std::string& path);

// The JSON reports shared with the Python package (attractor/report/report.hpp).
using report::BudgetJson;
using report::MetricsJson;
using report::MixtureJson;
using report::WarningsJson;
inline nlohmann::json ToJson(const Eigen::VectorXd& v) { return report::VectorJson(v); }

}  // namespace attractor::ctl
