// LASA evaluation (the protocol of the README): for every motion in $ATTRACTOR_DATASETS/lasa,
// train on demos 0-3 sub-sampled by 2, test on demos 4-6, for PC-GMM+O1, PC-GMM+O3, EM+O1 and
// EM+O3. Prints a Markdown table per configuration and the means; exits non-zero if any learned
// model is unstable or any reproduction fails to converge. "slowest" is the longest reproduction
// (the protocol stops at 100 s): how much headroom the stability margin leaves.
//   build/release/core/lasa_eval [--motions Angle,CShape] [--configs pcgmm-o1,em-o3]
//                                [--eps E | --relative-eps R] [--json FILE]
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <map>
#include <nlohmann/json.hpp>
#include <sstream>
#include <string>
#include <vector>

#include "attractor/learning/metrics.hpp"
#include "attractor/learning/pipeline.hpp"
#include "bench_args.hpp"

namespace {

using namespace attractor::core;

constexpr const char* kUsage =
    "usage: lasa_eval [--motions A,B,...] [--configs pcgmm-o1,pcgmm-o3,em-o1,em-o3]\n"
    "                 [--eps E | --relative-eps R] [--relative-spacing H] [--subsample S]\n"
    "                 [--json FILE]\n"
    "  --motions       motions of $ATTRACTOR_DATASETS/lasa (default: all)\n"
    "  --configs       clustering-variant pairs (default: the four above)\n"
    "  --eps           absolute stability margin [1/s] for every motion\n"
    "  --relative-eps  margin relative to each motion's rate rms|v| / rms|x - x*|\n"
    "                  (default: OptimizeOptions' relative_stability_margin)\n"
    "  --relative-spacing  data budget of the clustering (DataBudgetOptions; 0 = every point)\n"
    "  --subsample     train on every S-th sample (default 2, the protocol's)\n"
    "  --json          also write every row to FILE\n";

struct Row {
  std::string motion;
  int k = 0;
  bool stable = false;
  double eps = 0;
  int converged = 0, total = 0;
  double slowest = 0;  // longest reproduction (train and test) [s]
  Metrics train, test;
  double seconds_cluster = 0, seconds_optimize = 0;
};

}  // namespace

int main(int argc, char** argv) {
  const char* env = std::getenv("ATTRACTOR_DATASETS");
  const std::string dir =
      std::string(env != nullptr && *env ? env : ATTRACTOR_DEFAULT_DATASETS) + "/lasa";
  std::vector<std::string> motions, configs{"pcgmm-o1", "pcgmm-o3", "em-o1", "em-o3"};
  std::string json_path;
  OptimizeOptions margin;
  DataBudgetOptions budget;
  int subsample = 2;
  for (int i = 1; i < argc; i += 2) {
    const std::string flag = argv[i];
    if (flag == "--help" || flag == "-h") {
      std::printf("%s", kUsage);
      return 0;
    }
    if (i + 1 >= argc) {
      std::fprintf(stderr, "lasa_eval: %s needs a value\n%s", flag.c_str(), kUsage);
      return 2;
    }
    const std::string value = argv[i + 1];
    if (flag == "--motions")
      motions = attractor::bench::SplitList(value);
    else if (flag == "--configs")
      configs = attractor::bench::SplitList(value);
    else if (flag == "--json")
      json_path = value;
    else if (flag == "--eps")
      margin.stability_margin = std::strtod(value.c_str(), nullptr);
    else if (flag == "--relative-eps")
      margin.relative_stability_margin = std::strtod(value.c_str(), nullptr);
    else if (flag == "--relative-spacing")
      budget.relative_spacing = std::strtod(value.c_str(), nullptr);
    else if (flag == "--subsample")
      subsample = std::atoi(value.c_str());
    else {
      std::fprintf(stderr, "lasa_eval: unknown flag %s\n%s", flag.c_str(), kUsage);
      return 2;
    }
  }
  try {
    margin.Validate();
    budget.Validate();
    if (subsample < 1)
      throw std::invalid_argument("--subsample " + std::to_string(subsample) + ": must be >= 1");
  } catch (const std::exception& e) {
    std::fprintf(stderr, "lasa_eval: %s\n", e.what());
    return 2;
  }
  char margin_text[128];
  if (margin.stability_margin) {
    std::snprintf(margin_text, sizeof margin_text, "eps = %g", *margin.stability_margin);
  } else {
    std::snprintf(margin_text, sizeof margin_text, "eps = %g x rms|v| / rms|x - x*|",
                  margin.relative_stability_margin);
  }
  if (!std::filesystem::exists(dir)) {
    std::fprintf(stderr, "lasa_eval: %s not found (set ATTRACTOR_DATASETS)\n", dir.c_str());
    return 2;
  }
  if (motions.empty()) {
    for (const auto& e : std::filesystem::directory_iterator(dir)) {
      if (e.path().extension() == ".csv") motions.push_back(e.path().stem().string());
    }
    std::sort(motions.begin(), motions.end());
  }
  const std::vector<int> train_ids{0, 1, 2, 3}, test_ids{4, 5, 6};
  bool all_good = true;
  nlohmann::json out = nlohmann::json::object();
  for (const std::string& config : configs) {
    FitOptions o;
    const auto dash = config.find('-');
    o.clustering.method = ParseClusterMethod(config.substr(0, dash));
    o.optimize.variant = ParseStabilityVariant(config.substr(dash + 1));
    o.optimize.stability_margin = margin.stability_margin;
    o.optimize.relative_stability_margin = margin.relative_stability_margin;
    o.subsample = subsample;
    o.clustering.budget = budget;
    o.clustering.seed = 1;
    o.compute_train_metrics = false;  // computed below, keeping the reproductions
    std::printf(
        "\n### %s (train demos 0-3 sub-sampled by %d, test demos 4-6, %s, data budget %g)\n\n",
        config.c_str(), subsample, margin_text, budget.relative_spacing);
    std::printf(
        "| motion | K | stable | eps [1/s] | RMSE train | e_dot train | DTWD train | RMSE test | "
        "e_dot test | DTWD test | DTWD/sample test | converged | slowest [s] | t cluster [s] | t "
        "optimize [s] |\n");
    std::printf("|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|\n");
    std::vector<Row> rows;
    for (const std::string& motion : motions) {
      const Demonstrations all = LoadCsv(dir + "/" + motion + ".csv");
      const FitResult r = FitModel(all.Select(train_ids), o);
      Row row;
      row.motion = motion;
      row.k = r.parameters.size();
      row.stable = r.summary.termination == FitTermination::kStable;
      row.eps = r.parameters.stability_margin;
      row.seconds_cluster = r.summary.seconds_cluster;
      row.seconds_optimize = r.summary.seconds_optimize;
      if (r.summary.termination != FitTermination::kFailed) {
        const LpvDs model(r.parameters);
        const MetricsOptions mo;  // the protocol; keeps the reproductions for their durations
        row.train = ComputeMetrics(model, r.aligned, mo);  // what FitModel's train metrics are
        row.test =
            ComputeMetrics(model, all.Select(test_ids).AlignEndpoints(r.parameters.attractor), mo);
        for (const Metrics* m : {&row.train, &row.test}) {
          for (const Reproduction& rep : m->reproductions)
            row.slowest = std::max(row.slowest, rep.duration());
        }
      }
      const int converged =
          static_cast<int>(std::lround(row.train.converged_fraction * row.train.n_trajectories +
                                       row.test.converged_fraction * row.test.n_trajectories));
      const int total = row.train.n_trajectories + row.test.n_trajectories;
      row.converged = converged;
      row.total = total;
      all_good = all_good && row.stable && converged == total;
      std::printf(
          "| %s | %d | %s | %.4f | %.2f | %.4f | %.0f | %.2f | %.4f | %.0f | %.3f | %d/%d | %.1f | "
          "%.2f | %.3f |\n",
          motion.c_str(), row.k, row.stable ? "yes" : "NO", row.eps, row.train.rmse,
          row.train.e_dot, row.train.dtwd, row.test.rmse, row.test.e_dot, row.test.dtwd,
          row.test.dtwd_per_sample, converged, total, row.slowest, row.seconds_cluster,
          row.seconds_optimize);
      std::fflush(stdout);
      if (converged != total) {
        std::fprintf(stderr,
                     "lasa_eval: %s %s: %d of %d reproductions did not converge (max final "
                     "distance train %.3g, test %.3g)\n",
                     config.c_str(), motion.c_str(), total - converged, total,
                     row.train.max_final_distance, row.test.max_final_distance);
      }
      out[config][motion] = {{"K", row.k},
                             {"stable", row.stable},
                             {"stability_margin", row.eps},
                             {"train",
                              {{"rmse", row.train.rmse},
                               {"e_dot", row.train.e_dot},
                               {"dtwd", row.train.dtwd},
                               {"dtwd_per_sample", row.train.dtwd_per_sample}}},
                             {"test",
                              {{"rmse", row.test.rmse},
                               {"e_dot", row.test.e_dot},
                               {"dtwd", row.test.dtwd},
                               {"dtwd_per_sample", row.test.dtwd_per_sample}}},
                             {"converged", converged},
                             {"trajectories", total},
                             {"slowest_reproduction_s", row.slowest},
                             {"max_final_distance",
                              std::max(row.train.max_final_distance, row.test.max_final_distance)},
                             {"seconds_cluster", row.seconds_cluster},
                             {"seconds_optimize", row.seconds_optimize}};
      rows.push_back(row);
    }
    Row mean;
    int converged_all = 0, total_all = 0;
    for (const Row& r : rows) {
      mean.k += r.k;
      mean.eps += r.eps;
      converged_all += r.converged;
      mean.slowest = std::max(mean.slowest, r.slowest);  // the max, not the mean
      total_all += r.total;
      mean.train.rmse += r.train.rmse;
      mean.train.e_dot += r.train.e_dot;
      mean.train.dtwd += r.train.dtwd;
      mean.test.rmse += r.test.rmse;
      mean.test.e_dot += r.test.e_dot;
      mean.test.dtwd += r.test.dtwd;
      mean.test.dtwd_per_sample += r.test.dtwd_per_sample;
      mean.seconds_cluster += r.seconds_cluster;
      mean.seconds_optimize += r.seconds_optimize;
    }
    const double n = static_cast<double>(rows.size());
    std::printf(
        "| **mean** | %.1f | | %.4f | %.2f | %.4f | %.0f | %.2f | %.4f | %.0f | %.3f | %d/%d | max "
        "%.1f | %.2f | %.3f |\n",
        mean.k / n, mean.eps / n, mean.train.rmse / n, mean.train.e_dot / n, mean.train.dtwd / n,
        mean.test.rmse / n, mean.test.e_dot / n, mean.test.dtwd / n, mean.test.dtwd_per_sample / n,
        converged_all, total_all, mean.slowest, mean.seconds_cluster / n,
        mean.seconds_optimize / n);
  }
  if (!json_path.empty()) std::ofstream(json_path) << out.dump(1) << "\n";
  std::printf("\n%s\n", all_good ? "all models stable, all reproductions converged"
                                 : "SOME MODEL IS UNSTABLE OR SOME REPRODUCTION DID NOT CONVERGE");
  return all_good ? 0 : 1;
}
