#pragma once
// Helpers shared by attractorctl's offline subcommands: data loading and JSON conversion.
#include <CLI/CLI.hpp>
#include <Eigen/Core>
#include <cstdint>
#include <map>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "attractor/core/clustering.hpp"
#include "attractor/core/demonstrations.hpp"
#include "attractor/core/mixture.hpp"

namespace attractor::ctl {

/// Options every data-reading command takes.
struct DataArgs {
  std::string path;
  std::string demos;  ///< "0,1,2" / "0-3"; empty = all
  int subsample = 1;
};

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

/// JSON of the data budget a clustering used: n_points_input, n_points_clustered, spacing,
/// budget_capped.
nlohmann::json BudgetJson(const core::ClusterSummary& summary);

/// Loads the CSV, selects the demos, sub-samples. Throws core::Error with a clear message.
core::Demonstrations LoadDemos(const DataArgs& args);

nlohmann::json ToJson(const Eigen::VectorXd& v);
nlohmann::json ToJson(const Eigen::MatrixXd& m);  ///< list of rows
nlohmann::json MixtureJson(const core::Mixture& mixture);

}  // namespace attractor::ctl
