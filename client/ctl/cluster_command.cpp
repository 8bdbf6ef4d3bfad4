// attractorctl cluster: fits a mixture (PC-GMM, EM or CRP) to demonstrations from a CSV file.
#include <cstdio>
#include <iostream>
#include <memory>

#include "attractor/core/clustering.hpp"
#include "attractor/core/error.hpp"
#include "commands.hpp"
#include "common.hpp"

namespace attractor::ctl {
namespace {

struct ClusterArgs {
  DataArgs data;
  std::string method = "pcgmm";
  std::uint64_t seed = 1;
  int sweeps = 50;
  double alpha = 2.0;
  std::string rule = "paper";
  int neighbors = 30;
  bool json = false;
};

int RunCluster(const ClusterArgs& a) {
  const core::Demonstrations demos = LoadDemos(a.data);
  const core::PointSet points = core::Flatten(demos);
  const core::ClusterMethod method = core::ParseClusterMethod(a.method);
  core::ClusterResult r;
  switch (method) {
    case core::ClusterMethod::kPcgmm: {
      core::PcgmmOptions o;
      o.seed = a.seed;
      o.sweeps = a.sweeps;
      o.alpha = a.alpha;
      o.similarity.max_neighbors = a.neighbors;
      if (a.rule == "paper") {
        o.similarity.rule = core::LengthScaleRule::kPaper;
      } else if (a.rule == "reference") {
        o.similarity.rule = core::LengthScaleRule::kReference;
      } else {
        throw core::InvalidArgument("--rule '" + a.rule + "': expected paper or reference");
      }
      r = core::FitPcgmm(points, o);
      break;
    }
    case core::ClusterMethod::kEm: {
      core::EmOptions o;
      o.seed = a.seed;
      r = core::FitEmGmm(points, o);
      break;
    }
    case core::ClusterMethod::kCrp: {
      core::CrpOptions o;
      o.seed = a.seed;
      o.sweeps = a.sweeps;
      r = core::FitCrpGmm(points, o);
      break;
    }
  }
  const core::ClusterSummary& s = r.summary;
  if (a.json) {
    nlohmann::json j = MixtureJson(r.mixture);
    j["method"] = std::string(core::ToString(method));
    j["K"] = s.K;
    j["M"] = s.dim;
    j["n_points"] = s.n_points;
    j["n_demos"] = demos.size();
    j["seed"] = a.seed;
    j["iterations"] = s.iterations;
    j["map_iteration"] = s.map_iteration;
    j["log_posterior"] = s.log_posterior_map;
    j["log_posterior_per_iteration"] = s.log_posterior;
    j["length_scale"] = s.length_scale;
    j["dropped_clusters"] = s.dropped_clusters;
    j["seconds_similarity"] = s.seconds_similarity;
    j["seconds_sampler"] = s.seconds_sampler;
    j["seconds_finalize"] = s.seconds_finalize;
    j["seconds_total"] = s.seconds_total;
    j["message"] = s.message;
    std::cout << j.dump() << "\n";
    return kExitOk;
  }
  std::printf("%s: %s\n", std::string(core::ToString(method)).c_str(), s.message.c_str());
  std::printf("points %d (M = %d, %d demos), K = %d, log posterior %.6g\n", s.n_points, s.dim,
              demos.size(), s.K, s.log_posterior_map);
  std::printf("time: similarity %.3f s, %s %.3f s, finalize %.3f s, total %.3f s\n",
              s.seconds_similarity, method == core::ClusterMethod::kEm ? "EM" : "sampler",
              s.seconds_sampler, s.seconds_finalize, s.seconds_total);
  for (int k = 0; k < r.mixture.size(); ++k) {
    const auto& mu = r.mixture.means[static_cast<size_t>(k)];
    const auto& cov = r.mixture.covariances[static_cast<size_t>(k)];
    std::printf("  component %2d: prior %.4f  mean [", k, r.mixture.priors(k));
    for (int d = 0; d < mu.size(); ++d) std::printf("%s%.4g", d ? ", " : "", mu(d));
    std::printf("]  cov [");
    for (int i = 0; i < cov.rows(); ++i) {
      std::printf("%s[", i ? ", " : "");
      for (int d = 0; d < cov.cols(); ++d) std::printf("%s%.4g", d ? ", " : "", cov(i, d));
      std::printf("]");
    }
    std::printf("]\n");
  }
  return kExitOk;
}

}  // namespace

void AddDataOptions(CLI::App* cmd, DataArgs* data) {
  cmd->add_option("--data", data->path, "Demonstrations CSV (demo,t,x,y[,z...],vx,vy[,vz...])")
      ->required();
  cmd->add_option("--demos", data->demos, "Demos to use, e.g. 0,1,2,3 or 0-3 (default: all)");
  cmd->add_option("--subsample", data->subsample, "Keep every S-th sample (and the last)")
      ->check(CLI::PositiveNumber);
}

void RegisterCluster(CLI::App& app, int* exit_code) {
  auto args = std::make_shared<ClusterArgs>();
  CLI::App* cmd = app.add_subcommand("cluster", "Fit a Gaussian mixture to demonstrations");
  AddDataOptions(cmd, &args->data);
  cmd->add_option("--method", args->method, "pcgmm (default), em or crp")
      ->check(CLI::IsMember({"pcgmm", "em", "crp"}));
  cmd->add_option("--seed", args->seed, "Random seed (same seed, same result)");
  cmd->add_option("--sweeps", args->sweeps, "Gibbs sweeps (pcgmm, crp)")->check(CLI::PositiveNumber);
  cmd->add_option("--alpha", args->alpha, "Concentration (pcgmm)");
  cmd->add_option("--rule", args->rule, "Length-scale rule: paper or reference (pcgmm)");
  cmd->add_option("--neighbors", args->neighbors, "Neighbour cap of the sparse similarity, 0 = none");
  cmd->add_flag("--json", args->json, "Print one JSON object");
  cmd->callback([args, exit_code] { *exit_code = RunCluster(*args); });
}

}  // namespace attractor::ctl
