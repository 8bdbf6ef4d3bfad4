// Benchmarks of OptimizeLpvDs. The claim measured here: after the O(N) precompute (gammas and
// the Gram data), an Ipopt solve costs nothing in N.
//
//   BM_O1Total/N       the whole O1 call; counters split it into precompute and solve
//   BM_O1Precompute/N  gammas + Gram data only
//   BM_O1SolveOnly/N   the Ipopt solve only, from precomputed Gram data
//   BM_Lasa/<variant>  CShape (demos 0-3, sub-sampled by 2, PC-GMM seed 1): O1, O3, O2
//
// Data for the N series: K = 5, M = 2, trajectories of a curved 2-D system (8 demonstrations),
// N = 1000, 4000, 16000 points; the mixture covers consecutive phases of the trajectories.
//
// Measured (Release, 2-core 2.1 GHz x86-64 VM, Ipopt 3.11.9 + MUMPS 5.5, CPU time):
//   N                  1000     4000     16000
//   precompute [ms]    0.22     0.89     3.5      (linear in N)
//   solve only [ms]    4.1      4.4      4.6      (9 Ipopt iterations, 20 unknowns, flat in N)
//   O1 total   [ms]    4.4      5.0      11.4
//   LASA CShape (N = 2004, K = 21): O1 17 ms (15 it.), O3 33 ms (27 it., P estimation incl.),
//   O2 91 ms (78 it. including the O3 solve).

#include <benchmark/benchmark.h>

#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <map>
#include <string>
#include <vector>

#include "attractor/learning/clustering.hpp"
#include "attractor/learning/gaussian.hpp"
#include "attractor/learning/optimize.hpp"
#include "attractor/model/demonstrations.hpp"
#include "ipopt_lpvds_nlp.hpp"
#include "ipopt_solver.hpp"

namespace attractor::core {
namespace {

constexpr int kComponents = 5;
constexpr int kDemos = 8;

struct Problem {
  PointSet points;
  Eigen::VectorXd attractor;
  Mixture mixture;
};

// Deterministic curved trajectories (the same system as the unit tests' CurvedData).
Problem MakeProblem(int n) {
  Problem problem;
  problem.attractor = Eigen::Vector2d(1.0, -2.0);
  const int per_demo = n / kDemos;
  PointSet& points = problem.points;
  points.position.resize(2, static_cast<Eigen::Index>(per_demo) * kDemos);
  points.velocity.resizeLike(points.position);
  // Step chosen so that every demonstration covers the same path whatever N is.
  const double dt = 3.0 / per_demo;
  Eigen::Index col = 0;
  for (int d = 0; d < kDemos; ++d) {
    const double phi = 2.0 * M_PI * d / kDemos + 0.3;
    Eigen::Vector2d x = problem.attractor + 40.0 * Eigen::Vector2d(std::cos(phi), std::sin(phi));
    for (int t = 0; t < per_demo; ++t, ++col) {
      const Eigen::Vector2d xt = x - problem.attractor;
      const double w = 2.0 * std::exp(-xt.norm() / 20.0);
      Eigen::Matrix2d a;
      a << -0.6, 3.0 + w, -0.2 - w, -0.8;
      const Eigen::Vector2d v = a * xt;
      points.position.col(col) = x;
      points.velocity.col(col) = v;
      points.demo.push_back(d);
      points.sample.push_back(t);
      x += dt * v;
    }
  }
  std::vector<SufficientStats> stats(kComponents, SufficientStats(2));
  for (int i = 0; i < points.size(); ++i) {
    const int c =
        std::min(kComponents - 1, points.sample[static_cast<size_t>(i)] * kComponents / per_demo);
    stats[static_cast<size_t>(c)].Add(points.position.col(i));
  }
  problem.mixture.priors.resize(kComponents);
  for (int c = 0; c < kComponents; ++c) {
    const SufficientStats& st = stats[static_cast<size_t>(c)];
    problem.mixture.priors(c) = st.n / points.size();
    problem.mixture.means.push_back(st.Mean());
    problem.mixture.covariances.push_back(st.Scatter() / st.n + 1e-2 * Eigen::Matrix2d::Identity());
  }
  problem.mixture.priors /= problem.mixture.priors.sum();
  return problem;
}

const Problem& CachedProblem(int n) {
  static std::map<int, Problem> cache;
  auto it = cache.find(n);
  if (it == cache.end()) it = cache.emplace(n, MakeProblem(n)).first;
  return it->second;
}

void BM_O1Total(benchmark::State& state) {
  const Problem& problem = CachedProblem(static_cast<int>(state.range(0)));
  OptimizeOptions options;
  options.variant = StabilityVariant::kO1;
  double precompute = 0.0, solve = 0.0, iterations = 0.0, objective = 0.0;
  for (auto _ : state) {
    const OptimizeResult result =
        OptimizeLpvDs(problem.mixture, problem.points, problem.attractor, options);
    precompute += result.summary.seconds_precompute;
    solve += result.summary.seconds_solve;
    iterations += result.summary.iterations;
    objective = result.summary.objective;
    benchmark::DoNotOptimize(result.parameters.a.data());
  }
  const double runs = static_cast<double>(state.iterations());
  state.counters["precompute_ms"] = 1e3 * precompute / runs;
  state.counters["solve_ms"] = 1e3 * solve / runs;
  state.counters["ipopt_iterations"] = iterations / runs;
  state.counters["objective"] = objective;
}
BENCHMARK(BM_O1Total)->Arg(1000)->Arg(4000)->Arg(16000)->Unit(benchmark::kMillisecond);

void BM_O1Precompute(benchmark::State& state) {
  const Problem& problem = CachedProblem(static_cast<int>(state.range(0)));
  const Eigen::MatrixXd xt = problem.points.position.colwise() - problem.attractor;
  for (auto _ : state) {
    const Eigen::MatrixXd gamma = Responsibilities(problem.mixture, problem.points.position);
    const internal::LpvDsGram gram = internal::ComputeLpvDsGram(gamma, xt, problem.points.velocity);
    benchmark::DoNotOptimize(gram.g.data());
  }
}
BENCHMARK(BM_O1Precompute)->Arg(1000)->Arg(4000)->Arg(16000)->Unit(benchmark::kMillisecond);

void BM_O1SolveOnly(benchmark::State& state) {
  const Problem& problem = CachedProblem(static_cast<int>(state.range(0)));
  const Eigen::MatrixXd xt = problem.points.position.colwise() - problem.attractor;
  const Eigen::MatrixXd gamma = Responsibilities(problem.mixture, problem.points.position);
  const internal::LpvDsGram gram = internal::ComputeLpvDsGram(gamma, xt, problem.points.velocity);
  std::vector<int> free;
  for (int c = 0; c < kComponents; ++c) free.push_back(c);
  const std::vector<Eigen::MatrixXd> zero(kComponents, Eigen::MatrixXd::Zero(2, 2));
  const std::vector<Eigen::MatrixXd> start = internal::LeastSquares(gram, free, zero, 0.0);
  internal::LpvDsNlpSpec spec;
  spec.gram = &gram;
  spec.free = free;
  spec.a_fixed = zero;
  spec.margin = 1e-3 * gram.position_scale / gram.velocity_scale;
  spec.p = Eigen::MatrixXd::Identity(2, 2);
  const internal::LpvDsNlp nlp(spec, start, 1e-2);
  const NlpSolverOptions options;
  double iterations = 0.0;
  for (auto _ : state) {
    const internal::NlpOutcome outcome = internal::SolveWithIpopt(nlp, options);
    iterations += outcome.iterations;
    benchmark::DoNotOptimize(outcome.z.data());
  }
  state.counters["ipopt_iterations"] = iterations / static_cast<double>(state.iterations());
  state.counters["variables"] = nlp.num_variables();
}
BENCHMARK(BM_O1SolveOnly)->Arg(1000)->Arg(4000)->Arg(16000)->Unit(benchmark::kMillisecond);

std::string DatasetsDir() {
  const char* env = std::getenv("ATTRACTOR_DATASETS");
  if (env != nullptr && *env != '\0') return env;
  return ATTRACTOR_DEFAULT_DATASETS;
}

void BM_Lasa(benchmark::State& state) {
  const std::string path = DatasetsDir() + "/lasa/CShape.csv";
  if (!std::filesystem::exists(path)) {
    state.SkipWithError(("dataset not found: " + path).c_str());
    return;
  }
  static const Problem problem = [&] {
    Problem p;
    const Demonstrations demos = LoadCsv(path).Select(std::vector<int>{0, 1, 2, 3}).Subsample(2);
    p.attractor = demos.EstimateAttractor();
    p.points = Flatten(demos.AlignEndpoints(p.attractor));
    PcgmmOptions pcgmm;
    pcgmm.seed = 1;
    p.mixture = FitPcgmm(p.points, pcgmm).mixture;
    return p;
  }();
  OptimizeOptions options;
  options.variant = static_cast<StabilityVariant>(state.range(0));
  double iterations = 0.0, objective = 0.0;
  for (auto _ : state) {
    const OptimizeResult result =
        OptimizeLpvDs(problem.mixture, problem.points, problem.attractor, options);
    iterations += result.summary.iterations;
    objective = result.summary.objective;
    benchmark::DoNotOptimize(result.parameters.a.data());
  }
  state.SetLabel(std::string(ToString(options.variant)) +
                 ", K = " + std::to_string(problem.mixture.size()) +
                 ", N = " + std::to_string(problem.points.size()));
  state.counters["ipopt_iterations"] = iterations / static_cast<double>(state.iterations());
  state.counters["objective"] = objective;
}
BENCHMARK(BM_Lasa)
    ->Arg(static_cast<int>(StabilityVariant::kO1))
    ->Arg(static_cast<int>(StabilityVariant::kO3))
    ->Arg(static_cast<int>(StabilityVariant::kO2))
    ->Unit(benchmark::kMillisecond);

}  // namespace
}  // namespace attractor::core

BENCHMARK_MAIN();
