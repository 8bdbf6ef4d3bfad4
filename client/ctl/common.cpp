#include "common.hpp"

#include "attractor/core/clustering_options.hpp"
#include "attractor/core/error.hpp"

namespace attractor::ctl {

core::Demonstrations LoadDemos(const DataArgs& args) {
  ATTRACTOR_THROW_UNLESS(args.subsample >= 1,
                         "--subsample " + std::to_string(args.subsample) + ": must be >= 1");
  core::Demonstrations demos = core::LoadCsv(args.path);
  if (!args.demos.empty()) {
    const std::vector<int> ids = core::ParseIndexList(args.demos);
    demos = demos.Select(ids);
  }
  return demos.Subsample(args.subsample);
}

void AddClusteringOptions(CLI::App* cmd, ClusteringArgs* args, const std::string& seed_help) {
  for (const core::ClusteringOptionInfo& option : core::ClusteringOptionTable()) {
    const std::string name(option.name);
    cmd->add_option(core::ClusteringOptionFlag(name), args->values[name], std::string(option.help));
  }
  cmd->add_option("--seed", args->seed, seed_help);
}

core::ClusteringOptions MakeClusteringOptions(const ClusteringArgs& args) {
  core::ClusteringOptions o;
  const core::OptionSpelling flags{"", true};
  for (const auto& [name, value] : args.values) {
    if (!value.empty()) core::SetClusteringOption(o, name, value, flags);
  }
  o.seed = args.seed;
  core::ValidateClusteringOptions(o, flags);
  return o;
}

nlohmann::json BudgetJson(const core::ClusterSummary& s) {
  return {{"n_points_input", s.n_input_points},
          {"n_points_clustered", s.n_points},
          {"spacing", s.budget_spacing},
          {"budget_capped", s.budget_capped}};
}

nlohmann::json ToJson(const Eigen::VectorXd& v) {
  nlohmann::json out = nlohmann::json::array();
  for (Eigen::Index i = 0; i < v.size(); ++i) out.push_back(v(i));
  return out;
}

nlohmann::json ToJson(const Eigen::MatrixXd& m) {
  nlohmann::json out = nlohmann::json::array();
  for (Eigen::Index r = 0; r < m.rows(); ++r)
    out.push_back(ToJson(Eigen::VectorXd(m.row(r).transpose())));
  return out;
}

nlohmann::json MixtureJson(const core::Mixture& mixture) {
  nlohmann::json means = nlohmann::json::array();
  nlohmann::json covs = nlohmann::json::array();
  for (int k = 0; k < mixture.size(); ++k) {
    means.push_back(ToJson(mixture.means[static_cast<size_t>(k)]));
    covs.push_back(ToJson(mixture.covariances[static_cast<size_t>(k)]));
  }
  return {{"priors", ToJson(mixture.priors)}, {"means", means}, {"covariances", covs}};
}

}  // namespace attractor::ctl
