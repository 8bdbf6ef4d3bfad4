// Cost of evaluating an LPV-DS: LpvDs::Evaluate with a workspace (the control-loop path) for
// K = 5..20 components in M = 2, 3 dimensions, its batch form EvaluateMany (per point), plus one
// protocol reproduction and its DTW.
// Run: build/<dir>/core/evaluate_bench [--benchmark_repetitions=5] [--benchmark_filter=...]
// It fails (exit 1) when a bar of the control loop is missed by the slowest repetition:
// Evaluate at K = 10, M = 3 over 60 ns; M = 2 slower than M = 3 at the same K; K = 20 over 2x
// K = 10 at the same M.

#include <benchmark/benchmark.h>

#include <Eigen/Core>
#include <algorithm>
#include <cstdio>
#include <map>
#include <random>
#include <string>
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

// The points evaluated: kPoints positions over the models' workspace, fixed seed.
constexpr int kPoints = 1024;
Eigen::MatrixXd RandomPoints(int m) {
  std::mt19937 rng(3);
  std::normal_distribution<double> normal(0.0, 20.0);
  Eigen::MatrixXd points(m, kPoints);
  for (int n = 0; n < kPoints; ++n) {
    for (int i = 0; i < m; ++i) points(i, n) = normal(rng);
  }
  return points;
}

// What the evaluator benchmarks evaluate: the model of K = range(0) components in M = range(1)
// dimensions, its workspace and the points.
struct Setup {
  LpvDs model;
  LpvDsWorkspace ws;
  Eigen::MatrixXd points;
  explicit Setup(const benchmark::State& state)
      : model(MakeModel(static_cast<int>(state.range(0)), static_cast<int>(state.range(1)), 7)),
        ws(model),
        points(RandomPoints(model.dim())) {}
};

void BM_Evaluate(benchmark::State& state) {
  Setup s(state);
  const LpvDs& model = s.model;
  LpvDsWorkspace& ws = s.ws;
  const Eigen::MatrixXd& points = s.points;
  Eigen::VectorXd xdot(model.dim());
  int n = 0;
  for (auto _ : state) {
    model.Evaluate(points.col(n), ws, xdot);
    benchmark::DoNotOptimize(xdot.data());
    benchmark::ClobberMemory();
    n = (n + 1) & (kPoints - 1);
  }
  state.SetItemsProcessed(state.iterations());
}
// The slowest repetition, kept among the aggregates (--benchmark_repetitions=N) for the bars.
double Slowest(const std::vector<double>& v) { return *std::max_element(v.begin(), v.end()); }
BENCHMARK(BM_Evaluate)
    ->ArgNames({"K", "M"})
    ->ArgsProduct({{5, 10, 15, 20}, {2, 3}})
    ->ComputeStatistics("max", Slowest);

// The batch form: 1024 points per call, the time per point.
void BM_EvaluateMany(benchmark::State& state) {
  Setup s(state);
  Eigen::MatrixXd xdot(s.model.dim(), kPoints);
  for (auto _ : state) {
    s.model.EvaluateMany(s.points, s.ws, xdot);
    benchmark::DoNotOptimize(xdot.data());
    benchmark::ClobberMemory();
  }
  state.SetItemsProcessed(state.iterations() * kPoints);
  state.counters["ns_per_point"] =
      benchmark::Counter(static_cast<double>(state.iterations()) * kPoints,
                         benchmark::Counter::kIsRate | benchmark::Counter::kInvert);
}
BENCHMARK(BM_EvaluateMany)->ArgNames({"K", "M"})->ArgsProduct({{10}, {2, 3}});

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

// Keeps the slowest repetition of each Evaluate benchmark (real time per call, ns).
class BarReporter : public benchmark::ConsoleReporter {
 public:
  void ReportRuns(const std::vector<Run>& runs) override {
    for (const Run& run : runs) {
      const bool sample = run.run_type == Run::RT_Iteration ||
                          (run.run_type == Run::RT_Aggregate && run.aggregate_name == "max");
      if (!sample || run.error_occurred) continue;
      const std::string name = run.run_name.str();
      if (name.rfind("BM_Evaluate/", 0) != 0) continue;
      double& worst = worst_[name];
      worst = std::max(worst, run.GetAdjustedRealTime());
    }
    ConsoleReporter::ReportRuns(runs);
  }
  // The bars on what ran; false when one is missed (each miss is printed).
  bool Check() const {
    bool ok = true;
    const auto at = [&](int k, int m) {
      const auto it = worst_.find("BM_Evaluate/K:" + std::to_string(k) + "/M:" + std::to_string(m));
      return it == worst_.end() ? -1.0 : it->second;
    };
    const auto bar = [&](bool met, const std::string& what) {
      std::printf("bar %s: %s\n", met ? "met" : "MISSED", what.c_str());
      ok = ok && met;
    };
    if (at(10, 3) >= 0.0) {
      bar(at(10, 3) <= 60.0, "Evaluate K = 10, M = 3 worst " + Ns(at(10, 3)) + " <= 60 ns");
    }
    for (const int k : {5, 10, 15, 20}) {
      if (at(k, 2) >= 0.0 && at(k, 3) >= 0.0) {
        bar(at(k, 2) <= at(k, 3), "K = " + std::to_string(k) + ": M = 2 worst " + Ns(at(k, 2)) +
                                      " <= M = 3 worst " + Ns(at(k, 3)));
      }
    }
    for (const int m : {2, 3}) {
      if (at(10, m) >= 0.0 && at(20, m) >= 0.0) {
        bar(at(20, m) <= 2.0 * at(10, m), "M = " + std::to_string(m) + ": K = 20 worst " +
                                              Ns(at(20, m)) + " <= 2 x K = 10 worst " +
                                              Ns(at(10, m)));
      }
    }
    return ok;
  }

 private:
  static std::string Ns(double v) {
    char buf[32];
    std::snprintf(buf, sizeof buf, "%.1f ns", v);
    return buf;
  }
  std::map<std::string, double> worst_;
};

}  // namespace
}  // namespace attractor::core

int main(int argc, char** argv) {
  benchmark::Initialize(&argc, argv);
  if (benchmark::ReportUnrecognizedArguments(argc, argv)) return 2;
  attractor::core::BarReporter reporter;
  benchmark::RunSpecifiedBenchmarks(&reporter);
  benchmark::Shutdown();
  return reporter.Check() ? 0 : 1;
}
