#pragma once
// Helpers shared by attractorctl's offline subcommands: data loading and JSON conversion.
#include <Eigen/Core>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "attractor/core/demonstrations.hpp"
#include "attractor/core/mixture.hpp"

namespace attractor::ctl {

/// Options every data-reading command takes.
struct DataArgs {
  std::string path;
  std::string demos;  ///< "0,1,2" / "0-3"; empty = all
  int subsample = 1;
};

/// Loads the CSV, selects the demos, sub-samples. Throws core::Error with a clear message.
core::Demonstrations LoadDemos(const DataArgs& args);

nlohmann::json ToJson(const Eigen::VectorXd& v);
nlohmann::json ToJson(const Eigen::MatrixXd& m);  ///< list of rows
nlohmann::json MixtureJson(const core::Mixture& mixture);

}  // namespace attractor::ctl
