#include "common.hpp"

#include "attractor/core/error.hpp"

namespace attractor::ctl {

core::Demonstrations LoadDemos(const DataArgs& args) {
  ATTRACTOR_THROW_UNLESS(args.subsample >= 1, "--subsample " + std::to_string(args.subsample) +
                                                  ": must be >= 1");
  core::Demonstrations demos = core::LoadCsv(args.path);
  if (!args.demos.empty()) {
    const std::vector<int> ids = core::ParseIndexList(args.demos);
    demos = demos.Select(ids);
  }
  return demos.Subsample(args.subsample);
}

nlohmann::json ToJson(const Eigen::VectorXd& v) {
  nlohmann::json out = nlohmann::json::array();
  for (Eigen::Index i = 0; i < v.size(); ++i) out.push_back(v(i));
  return out;
}

nlohmann::json ToJson(const Eigen::MatrixXd& m) {
  nlohmann::json out = nlohmann::json::array();
  for (Eigen::Index r = 0; r < m.rows(); ++r) out.push_back(ToJson(Eigen::VectorXd(m.row(r).transpose())));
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
