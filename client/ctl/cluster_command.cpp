// attractorctl cluster: fits a mixture (PC-GMM, EM or CRP) to demonstrations from a CSV file.
#include <cstdio>
#include <iostream>
#include <memory>

#include "attractor/client/cli_checks.hpp"
#include "attractor/learning/clustering.hpp"
#include "attractor/model/error.hpp"
#include "clustering_file.hpp"
#include "commands.hpp"
#include "common.hpp"

namespace attractor::ctl {
namespace {

struct ClusterArgs {
  DataArgs data;
  ClusteringArgs clustering;
  std::string out;
  bool json = false;
};

int RunCluster(const ClusterArgs& a) {
  const core::ClusteringOptions options = MakeClusteringOptions(a.clustering);
  // The points `fit` clusters: each demonstration moved to end at x* (the mean end point), so
  // that `cluster` and `fit` give the same mixture from the same data and seed.
  const core::Demonstrations raw = LoadDemos(a.data);
  const core::Demonstrations demos = raw.AlignEndpoints(raw.EstimateAttractor());
  const core::PointSet points = core::Flatten(demos);
  const core::ClusterMethod method = options.method;
  const core::ClusterResult r = core::Cluster(points, options);
  if (!a.out.empty()) WriteClusteringFile(a.out, ClusteringJson(points, r, options, a.data));
  const core::ClusterSummary& s = r.summary;
  if (a.json) {
    nlohmann::json j = report::ClusterJson(r, options, demos.size());
    j["out"] = a.out.empty() ? nlohmann::json(nullptr) : nlohmann::json(a.out);
    std::cout << j.dump() << "\n";
    return kExitOk;
  }
  std::printf("%s: %s\n", std::string(core::ToString(method)).c_str(), s.message.c_str());
  std::printf(
      "points %d of %d clustered (M = %d, %s; data budget spacing %.4g%s), K = %d, "
      "log posterior %.6g\n",
      s.n_points, s.n_input_points, s.dim, Count(demos.size(), "demo").c_str(), s.budget_spacing,
      s.budget_capped ? ", widened to fit max_points" : "", s.K, s.log_posterior_map);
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
  if (!a.out.empty()) std::printf("clustering written to %s\n", a.out.c_str());
  return kExitOk;
}

}  // namespace

void AddDataOptions(CLI::App* cmd, DataArgs* data) {
  cmd->add_option("--data", data->path,
                  "Demonstrations: a CSV file (demo,t,x,y[,z...],vx,vy[,vz...]) or a ROS 2 bag (a "
                  "folder with metadata.yaml, a .db3 or an .mcap file)")
      ->required();
  cmd->add_option("--demos", data->demos, "Demos to use, e.g. 0,1,2,3 or 0-3 (default: all)");
  cmd->add_option("--subsample", data->subsample, "Keep every S-th sample (and the last)")
      ->check(attractor::client::Positive());
  AddBagOptions(cmd, data);
}

void RegisterCluster(CLI::App& app, int* exit_code) {
  auto args = std::make_shared<ClusterArgs>();
  CLI::App* cmd = app.add_subcommand("cluster", "Fit a Gaussian mixture to demonstrations");
  AddDataOptions(cmd, &args->data);
  AddClusteringOptions(cmd, &args->clustering, "Random seed (same seed, same result)");
  cmd->add_option("--out", args->out,
                  "Write the clustering (every point's label and the mixture) as JSON; "
                  "`attractorctl plot --clustering FILE` draws it");
  cmd->add_flag("--json", args->json, "Print one JSON object");
  cmd->callback([args, exit_code] { *exit_code = RunCluster(*args); });
}

}  // namespace attractor::ctl
