// PC-GMM sampler benchmark on LASA motions: N = 1,000 / 4,000 / 7,000 / 16,000 points.
//   $ATTRACTOR_DATASETS/lasa (default ../shared/datasets/lasa); the points are the samples of
//   Angle demo 0 (1,000), Angle demos 0-3 (4,000), all of Angle (7,000), and Angle + BendedLine
//   + CShape demos 0-1 (16,000), not sub-sampled.
// Reports per run: seconds per sweep, sampler and total seconds, K, neighbours per point, the
// similarity structure's bytes (linear in N on the sparse path) and the process's peak RSS.
// BM_Cluster: the default clustering (Cluster(): data budget + sparse sampler) of all 7 demos
// of Angle and of CShape at 1x, 2x, 5x, 10x sampling density (every 10th, 5th, 2nd, every
// sample): K should not follow the density.
//   build/release/core/sampler_bench --benchmark_counters_tabular=true
#include <benchmark/benchmark.h>
#include <sys/resource.h>

#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <string>

#include "attractor/learning/clustering.hpp"
#include "attractor/model/demonstrations.hpp"

namespace {

using attractor::core::Demonstrations;
using attractor::core::PointSet;

std::string LasaDir() {
  const char* env = std::getenv("ATTRACTOR_DATASETS");
  return std::string(env != nullptr && *env != '\0' ? env : ATTRACTOR_DEFAULT_DATASETS) + "/lasa";
}

PointSet Append(PointSet a, const PointSet& b) {
  const int n = a.size();
  a.position.conservativeResize(b.dim(), n + b.size());
  a.velocity.conservativeResize(b.dim(), n + b.size());
  a.position.rightCols(b.size()) = b.position;
  a.velocity.rightCols(b.size()) = b.velocity;
  for (int i = 0; i < b.size(); ++i) {
    a.demo.push_back(b.demo[i] + 1000 * (n > 0 ? a.demo.back() / 1000 + 1 : 0));
    a.sample.push_back(b.sample[i]);
  }
  return a;
}

PointSet Points(int n) {
  const std::string dir = LasaDir();
  const Demonstrations angle = attractor::core::LoadCsv(dir + "/Angle.csv");
  const std::vector<int> d0{0}, d03{0, 1, 2, 3}, d01{0, 1};
  if (n == 1000) return Flatten(angle.Select(d0));
  if (n == 4000) return Flatten(angle.Select(d03));
  if (n == 7000) return Flatten(angle);
  PointSet p = Flatten(angle);
  p = Append(p, Flatten(attractor::core::LoadCsv(dir + "/BendedLine.csv")));
  return Append(p, Flatten(attractor::core::LoadCsv(dir + "/CShape.csv").Select(d01)));
}

double PeakRssMb() {
  rusage u{};
  getrusage(RUSAGE_SELF, &u);
  return static_cast<double>(u.ru_maxrss) / 1024.0;
}

void BM_Pcgmm(benchmark::State& state) {
  if (!std::filesystem::exists(LasaDir() + "/Angle.csv")) {
    state.SkipWithError(
        ("LASA data not found in " + LasaDir() + " (set ATTRACTOR_DATASETS)").c_str());
    return;
  }
  const int n = static_cast<int>(state.range(0));
  const PointSet points = Points(n);
  attractor::core::PcgmmOptions options;
  options.sweeps = 50;
  options.sparse = state.range(1) != 0;
  if (!options.sparse) options.similarity.max_neighbors = 0;
  attractor::core::ClusterResult r;
  for (auto _ : state) {
    r = attractor::core::FitPcgmm(points, options);
    benchmark::DoNotOptimize(r.labels.data());
  }
  const auto& s = r.summary;
  state.counters["N"] = points.size();
  state.counters["K"] = s.K;
  state.counters["s_per_sweep"] = s.seconds_sampler / options.sweeps;
  state.counters["s_sampler"] = s.seconds_sampler;
  state.counters["s_similarity"] = s.seconds_similarity;
  state.counters["s_total"] = s.seconds_total;
  state.counters["neighbors"] = s.mean_neighbors;
  state.counters["split_visits"] = s.split_visits_per_point;
  state.counters["sim_MB"] = s.mean_neighbors * points.size() * 12.0 / 1e6;
  state.counters["peak_RSS_MB"] = PeakRssMb();
}

void BM_Cluster(benchmark::State& state) {
  const std::string motion = state.range(0) == 0 ? "Angle" : "CShape";
  const std::string path = LasaDir() + "/" + motion + ".csv";
  if (!std::filesystem::exists(path)) {
    state.SkipWithError(
        ("LASA data not found in " + LasaDir() + " (set ATTRACTOR_DATASETS)").c_str());
    return;
  }
  const int step = static_cast<int>(state.range(1));
  const PointSet points = Flatten(attractor::core::LoadCsv(path).Subsample(step));
  const attractor::core::ClusteringOptions options;
  attractor::core::ClusterResult r;
  for (auto _ : state) {
    r = attractor::core::Cluster(points, options);
    benchmark::DoNotOptimize(r.labels.data());
  }
  state.SetLabel(motion);
  state.counters["density"] = 10.0 / step;
  state.counters["N"] = points.size();
  state.counters["clustered"] = r.summary.n_points;
  state.counters["K"] = r.summary.K;
  state.counters["s_total"] = r.summary.seconds_total;
  state.counters["peak_RSS_MB"] = PeakRssMb();
}

}  // namespace

// Default clustering per sampling density (motion 0 = Angle, 1 = CShape; sub-sample step).
BENCHMARK(BM_Cluster)
    ->ArgsProduct({{0, 1}, {10, 5, 2, 1}})
    ->Unit(benchmark::kMillisecond)
    ->Iterations(3)
    ->ArgNames({"motion", "step"});
// The raw sampler on every point (no data budget), sparse path (30 most similar neighbours and
// 60 long-range links per point).
BENCHMARK(BM_Pcgmm)
    ->ArgsProduct({{1000, 4000, 7000, 16000}, {1}})
    ->Unit(benchmark::kMillisecond)
    ->Iterations(3)
    ->ArgNames({"N", "sparse"});
// Dense reference path, exact (O(N^2) memory and time per sweep).
BENCHMARK(BM_Pcgmm)
    ->ArgsProduct({{1000, 4000}, {0}})
    ->Unit(benchmark::kMillisecond)
    ->Iterations(1)
    ->ArgNames({"N", "sparse"});

BENCHMARK_MAIN();
