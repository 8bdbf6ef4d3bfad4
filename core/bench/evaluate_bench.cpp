// Cost of evaluating an LPV-DS: LpvDs::Evaluate with a workspace (the control-loop path) for
// K = 5..20 components in M = 2, 3 dimensions, plus one protocol reproduction and its DTW.
// Run: build/<dir>/core/evaluate_bench [--benchmark_filter=...]

#include <benchmark/benchmark.h>

#include <Eigen/Core>
#include <random>
#include <vector>

#include "attractor/learning/metrics.hpp"
#include "attractor/model/lpvds.hpp"

namespace attractor::core {
namespace {

// K random QLF-stable components (A_k = S_k - a_k I - L_k L_k^T), means spread over +-40 units
// like a LASA workspace, fixed seed.
LpvDs MakeModel(int k_count, int m, unsigned seed) {
  std::mt19937 rng(seed);
  std::normal_distribution<double> normal(0.0, 1.0);
  std::uniform_real_distribution<double> uniform(0.5, 2.0);
  auto random_matrix = [&](int rows, int cols) {
    Eigen::MatrixXd out(rows, cols);
    for (int i = 0; i < rows; ++i) {
      for (int j = 0; j < cols; ++j) out(i, j) = normal(rng);
    }
    return out;
  };
  LpvDsParameters p;
  p.attractor = Eigen::VectorXd::Zero(m);
  p.mixture.priors = Eigen::VectorXd::Constant(k_count, 1.0 / k_count);
  for (int k = 0; k < k_count; ++k) {
    p.mixture.means.push_back(20.0 * random_matrix(m, 1).col(0));
    const Eigen::MatrixXd r = 3.0 * random_matrix(m, m);
    p.mixture.covariances.push_back(r * r.transpose() + 4.0 * Eigen::MatrixXd::Identity(m, m));
    const Eigen::MatrixXd w = random_matrix(m, m);
    const Eigen::MatrixXd l = 0.5 * random_matrix(m, m);
    const Eigen::MatrixXd a =
        (w - w.transpose()) - uniform(rng) * Eigen::MatrixXd::Identity(m, m) - l * l.transpose();
    p.a.push_back(a);
    p.b.push_back(-a * p.attractor);
  }
  return LpvDs(p);
}

void BM_Evaluate(benchmark::State& state) {
  const int k_count = static_cast<int>(state.range(0));
  const int m = static_cast<int>(state.range(1));
  const LpvDs model = MakeModel(k_count, m, 7);
  LpvDsWorkspace ws(model);
  std::mt19937 rng(3);
  std::normal_distribution<double> normal(0.0, 20.0);
  constexpr int kPoints = 1024;
  Eigen::MatrixXd points(m, kPoints);
  for (int n = 0; n < kPoints; ++n) {
    for (int i = 0; i < m; ++i) points(i, n) = normal(rng);
  }
  Eigen::VectorXd xdot(m);
  int n = 0;
  for (auto _ : state) {
    model.Evaluate(points.col(n), ws, xdot);
    benchmark::DoNotOptimize(xdot.data());
    benchmark::ClobberMemory();
    n = (n + 1) & (kPoints - 1);
  }
  state.SetItemsProcessed(state.iterations());
}
BENCHMARK(BM_Evaluate)->ArgNames({"K", "M"})->ArgsProduct({{5, 10, 15, 20}, {2, 3}});

// One reproduction with the protocol's SimulationOptions from a LASA-like start (~40 units from
// x*) and its DTW against a 1000-sample path (the size of a LASA demonstration).
void BM_SimulateAndDtw(benchmark::State& state) {
  const LpvDs model = MakeModel(static_cast<int>(state.range(0)), 2, 11);
  const Eigen::Vector2d x0(-35.0, 20.0);
  Eigen::MatrixXd demo(2, 1000);
  for (int i = 0; i < 1000; ++i) demo.col(i) = (1.0 - i / 999.0) * x0;
  int steps = 0;
  for (auto _ : state) {
    const Reproduction r = Simulate(model, x0);
    steps = r.steps;
    benchmark::DoNotOptimize(DtwDistance(demo, r.path));
  }
  state.counters["steps"] = steps;
}
BENCHMARK(BM_SimulateAndDtw)->ArgName("K")->Arg(10)->Unit(benchmark::kMillisecond);

}  // namespace
}  // namespace attractor::core

BENCHMARK_MAIN();
