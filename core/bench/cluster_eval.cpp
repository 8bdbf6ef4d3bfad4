// Compact models: K as a property of the motion (issue "Compact models at any sampling rate").
// For the 20 LASA motions (all 7 demos) and the 10 PC-GMM 2-D sets (all demos):
//  1. K with the default clustering (data budget, sparse similarity) at 1x, 2x, 5x and 10x
//     sampling density (every 10th, 5th, 2nd sample, every sample) and the ratio of the largest
//     to the smallest;
//  2. the same points clustered by the dense path (exact N x N) at full resolution, and the
//     sparse / dense ratio;
//  3. EM + BIC at full resolution (same budget) and the dense path with the reference's
//     length-scale rule on the reference's own data profile (LASA every 10th sample, the 2-D
//     sets every 2nd; no budget), which reproduces the public MATLAB code's K;
//  4. physical consistency at equal K: PC-GMM (defaults) against EM with K fixed to PC-GMM's, on
//     the multi-behaviour, crossing and sharp-turn sets: the mean resultant length of the unit
//     velocities of the points each component is most responsible for, weighted by points
//     (1 = every component's points move the same way). Also without the data budget.
// Means over seeds 1..S (--seeds, default 3). Prints Markdown; exits 1 when a check fails:
// full-resolution K within 0.6x-1.5x of the dense reference K on every set; on LASA (1,000
// samples per demonstration), K within 1.5x from the smallest to the largest density; the mean
// sparse / dense ratio of each group within 20 %; PC-GMM more consistent than EM at its K on
// every multi-behaviour and crossing 2-D set, and by at least 0.05 on the mean of all.
//   build/release/core/cluster_eval [--seeds 3] [--sets lasa/CShape,pcgmm-2d/2D_concentric]
//                                   [--json FILE]
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>
#include <string>
#include <vector>

#include "attractor/learning/clustering.hpp"
#include "bench_args.hpp"

namespace {

using namespace attractor::core;
using Clock = std::chrono::steady_clock;

struct Row {
  std::string set;
  std::vector<double> k_density;  // 1x, 2x, 5x, 10x
  double k_dense = 0, k_em = 0, k_reference = 0;
  double density_ratio = 0, sparse_dense = 0, reference_ratio = 0;
  int n_full = 0, n_clustered = 0;
  double seconds = 0;
};

struct Consistent {
  std::string set;
  double k = 0, pc = 0, em = 0;              // defaults (data budget)
  double k_all = 0, pc_all = 0, em_all = 0;  // no budget (every point)
};

double MeanK(const PointSet& p, ClusteringOptions o, int seeds, int* n_clustered = nullptr) {
  double k = 0;
  for (int s = 1; s <= seeds; ++s) {
    o.seed = static_cast<std::uint64_t>(s);
    const ClusterResult r = Cluster(p, o);
    k += r.summary.K;
    if (n_clustered != nullptr) *n_clustered = r.summary.n_points;
  }
  return k / seeds;
}

}  // namespace

int main(int argc, char** argv) {
  const char* env = std::getenv("ATTRACTOR_DATASETS");
  const std::string dir = env != nullptr && *env ? env : ATTRACTOR_DEFAULT_DATASETS;
  int seeds = 3;
  std::vector<std::string> sets;
  std::string json_path;
  DataBudgetOptions budget;
  for (int i = 1; i < argc; ++i) {
    const std::string flag = argv[i];
    if (flag == "--help" || flag == "-h") {
      std::printf(
          "usage: cluster_eval [--seeds S] [--sets lasa/CShape,pcgmm-2d/2D_snake,...] "
          "[--relative-spacing H] [--json FILE]\n");
      return 0;
    }
    if (i + 1 >= argc) {
      std::fprintf(stderr, "cluster_eval: %s needs a value\n", flag.c_str());
      return 2;
    }
    const std::string value = argv[++i];
    if (flag == "--seeds") {
      seeds = std::max(1, std::atoi(value.c_str()));
    } else if (flag == "--sets") {
      sets = attractor::bench::SplitList(value);
    } else if (flag == "--json") {
      json_path = value;
    } else if (flag == "--relative-spacing") {
      budget.relative_spacing = std::strtod(value.c_str(), nullptr);
    } else {
      std::fprintf(stderr, "cluster_eval: unknown flag %s\n", flag.c_str());
      return 2;
    }
  }
  if (!std::filesystem::exists(dir + "/lasa") || !std::filesystem::exists(dir + "/pcgmm-2d")) {
    std::fprintf(stderr, "cluster_eval: %s/lasa or /pcgmm-2d not found (set ATTRACTOR_DATASETS)\n",
                 dir.c_str());
    return 2;
  }
  if (sets.empty()) {
    for (const char* sub : {"lasa", "pcgmm-2d"}) {
      std::vector<std::string> names;
      for (const auto& e : std::filesystem::directory_iterator(dir + "/" + sub)) {
        if (e.path().extension() == ".csv") names.push_back(e.path().stem().string());
      }
      std::sort(names.begin(), names.end());
      for (const auto& n : names) sets.push_back(std::string(sub) + "/" + n);
    }
  }
  const std::vector<int> steps{10, 5, 2, 1};
  const DataBudgetOptions budget_options = budget;
  const std::vector<std::string> consistency_sets{"pcgmm-2d/2D_opposing",
                                                  "pcgmm-2d/2D_multi-behavior",
                                                  "pcgmm-2d/2D_concentric",
                                                  "pcgmm-2d/2D_multiple",
                                                  "lasa/Sharpc",
                                                  "lasa/Angle",
                                                  "lasa/LShape",
                                                  "lasa/NShape",
                                                  "lasa/Khamesh"};

  bool ok = true;
  std::vector<Row> rows;
  std::vector<Consistent> cons;
  nlohmann::json out = nlohmann::json::object();
  std::printf("\n### K per sampling density (means over seeds 1..%d)\n\n", seeds);
  std::printf(
      "| set | points | clustered | K 1x | K 2x | K 5x | K 10x (full) | max/min | K dense | "
      "sparse/dense | K EM-BIC | K dense reference | full/reference |\n");
  std::printf("|---|---|---|---|---|---|---|---|---|---|---|---|---|\n");
  for (const std::string& set : sets) {
    const auto t0 = Clock::now();
    const Demonstrations demos = LoadCsv(dir + "/" + set + ".csv");
    const bool lasa = set.rfind("lasa/", 0) == 0;
    Row row;
    row.set = set;
    ClusteringOptions defaults;
    defaults.budget = budget;
    for (int s : steps) {
      int n = 0;
      row.k_density.push_back(MeanK(Flatten(demos.Subsample(s)), defaults, seeds, &n));
      if (s == 1) row.n_clustered = n;
    }
    const PointSet full = Flatten(demos);
    row.n_full = full.size();
    ClusteringOptions dense = defaults;
    dense.pcgmm.sparse = false;
    row.k_dense = MeanK(full, dense, seeds);
    ClusteringOptions em = defaults;
    em.method = ClusterMethod::kEm;
    row.k_em = MeanK(full, em, 1);  // deterministic enough; BIC search is the slow part
    ClusteringOptions reference;
    reference.budget.relative_spacing = 0.0;
    reference.pcgmm.sparse = false;
    reference.pcgmm.similarity.rule = LengthScaleRule::kReference;
    row.k_reference = MeanK(Flatten(demos.Subsample(lasa ? 10 : 2)), reference, seeds);
    const auto [lo, hi] = std::minmax_element(row.k_density.begin(), row.k_density.end());
    row.density_ratio = *hi / *lo;
    row.sparse_dense = row.k_density.back() / row.k_dense;
    row.reference_ratio = row.k_density.back() / row.k_reference;
    row.seconds = std::chrono::duration<double>(Clock::now() - t0).count();
    const bool row_ok = (!lasa || row.density_ratio <= 1.5) && row.reference_ratio >= 0.6 &&
                        row.reference_ratio <= 1.5;
    ok = ok && row_ok;
    std::printf(
        "| %s | %d | %d | %.1f | %.1f | %.1f | %.1f | %.2f | %.1f | %.2f | %.0f | %.1f | %.2f "
        "|%s\n",
        set.c_str(), row.n_full, row.n_clustered, row.k_density[0], row.k_density[1],
        row.k_density[2], row.k_density[3], row.density_ratio, row.k_dense, row.sparse_dense,
        row.k_em, row.k_reference, row.reference_ratio, row_ok ? "" : " **check failed**");
    std::fflush(stdout);
    out["k"][set] = {{"points", row.n_full},       {"clustered", row.n_clustered},
                     {"k_density", row.k_density}, {"k_dense", row.k_dense},
                     {"k_em_bic", row.k_em},       {"k_dense_reference", row.k_reference},
                     {"seconds", row.seconds}};
    rows.push_back(row);
  }
  auto mean = [&](auto get, const std::string& prefix) {
    double s = 0;
    int n = 0;
    for (const Row& r : rows) {
      if (r.set.rfind(prefix, 0) == 0) {
        s += get(r);
        ++n;
      }
    }
    return n > 0 ? s / n : 0.0;
  };
  for (const char* prefix : {"lasa/", "pcgmm-2d/"}) {
    const double ratio = mean([](const Row& r) { return r.sparse_dense; }, prefix);
    if (ratio > 0.0 && std::abs(ratio - 1.0) > 0.2) {
      ok = false;
      std::printf("**mean sparse/dense of %s off by more than 20 %%**\n", prefix);
    }
    std::printf(
        "| **mean %s** | | | %.1f | %.1f | %.1f | %.1f | %.2f | %.1f | %.2f | %.1f | %.1f | %.2f "
        "|\n",
        prefix, mean([](const Row& r) { return r.k_density[0]; }, prefix),
        mean([](const Row& r) { return r.k_density[1]; }, prefix),
        mean([](const Row& r) { return r.k_density[2]; }, prefix),
        mean([](const Row& r) { return r.k_density[3]; }, prefix),
        mean([](const Row& r) { return r.density_ratio; }, prefix),
        mean([](const Row& r) { return r.k_dense; }, prefix),
        mean([](const Row& r) { return r.sparse_dense; }, prefix),
        mean([](const Row& r) { return r.k_em; }, prefix),
        mean([](const Row& r) { return r.k_reference; }, prefix),
        mean([](const Row& r) { return r.reference_ratio; }, prefix));
  }

  std::printf(
      "\n### Physical consistency at equal K (full resolution; mean resultant length of the unit "
      "velocities per component, weighted by points; seed 1)\n\n");
  std::printf(
      "| set | K | PC-GMM | EM at K | PC-GMM - EM | K no budget | PC-GMM no budget | EM at K no "
      "budget |\n");
  std::printf("|---|---|---|---|---|---|---|---|\n");
  for (const std::string& set : consistency_sets) {
    if (std::find(sets.begin(), sets.end(), set) == sets.end()) continue;
    const PointSet full = Flatten(LoadCsv(dir + "/" + set + ".csv"));
    Consistent c;
    c.set = set;
    for (int use_budget = 1; use_budget >= 0; --use_budget) {
      ClusteringOptions o;
      o.budget = budget_options;
      if (use_budget == 0) o.budget.relative_spacing = 0.0;
      const ClusterResult pc = Cluster(full, o);
      ClusteringOptions e = o;
      e.method = ClusterMethod::kEm;
      e.em.k_min = e.em.k_max = pc.summary.K;
      const ClusterResult em = Cluster(full, e);
      const double r_pc = MeanResultantLength(pc.mixture, full);
      const double r_em = MeanResultantLength(em.mixture, full);
      (use_budget ? c.k : c.k_all) = pc.summary.K;
      (use_budget ? c.pc : c.pc_all) = r_pc;
      (use_budget ? c.em : c.em_all) = r_em;
    }
    const bool crossing = set.rfind("pcgmm-2d/", 0) == 0;
    const bool wins = c.pc > c.em;
    ok = ok && (wins || !crossing);
    std::printf("| %s | %.0f | %.3f | %.3f | %+.3f | %.0f | %.3f | %.3f |%s\n", set.c_str(), c.k,
                c.pc, c.em, c.pc - c.em, c.k_all, c.pc_all, c.em_all,
                wins       ? ""
                : crossing ? " **PC-GMM not more consistent**"
                           : " (EM as coherent)");
    std::fflush(stdout);
    out["consistency"][set] = {{"K", c.k},
                               {"pcgmm", c.pc},
                               {"em", c.em},
                               {"K_no_budget", c.k_all},
                               {"pcgmm_no_budget", c.pc_all},
                               {"em_no_budget", c.em_all}};
    cons.push_back(c);
  }
  if (!cons.empty()) {
    double k = 0, pc = 0, em = 0, ka = 0, pca = 0, ema = 0;
    for (const Consistent& c : cons) {
      k += c.k;
      pc += c.pc;
      em += c.em;
      ka += c.k_all;
      pca += c.pc_all;
      ema += c.em_all;
    }
    const double n = static_cast<double>(cons.size());
    std::printf("| **mean** | %.1f | %.3f | %.3f | %+.3f | %.1f | %.3f | %.3f |\n", k / n, pc / n,
                em / n, (pc - em) / n, ka / n, pca / n, ema / n);
    if ((pc - em) / n < 0.05) {
      ok = false;
      std::printf("**PC-GMM's mean margin over EM is below 0.05**\n");
    }
  }
  if (!json_path.empty()) std::ofstream(json_path) << out.dump(1) << "\n";
  std::printf("\n%s\n", ok ? "every check passed" : "SOME CHECK FAILED");
  return ok ? 0 : 1;
}
