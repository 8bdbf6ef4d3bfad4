#include "attractor/learning/metrics.hpp"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <Eigen/LU>
#include <algorithm>
#include <cmath>
#include <functional>
#include <limits>
#include <random>
#include <string>
#include <vector>

#include "attractor/model/error.hpp"
#include "datasets.hpp"
#include "exception_message.hpp"

namespace attractor::core {
namespace {

using ::testing::HasSubstr;

std::string ErrorOf(const std::function<void()>& f) {
  return attractor::testing::MessageOf<InvalidArgument>(f);
}

// A = -a I + w J with J = [[0, 1], [-1, 0]]: exp(A t) = e^{-a t} [[cos wt, sin wt],
// [-sin wt, cos wt]], and ||x(t) - x*|| = e^{-a t} ||x0 - x*||.
constexpr double kDecay = 0.8;
constexpr double kTurn = 2.0;

Eigen::Matrix2d SpiralA() {
  Eigen::Matrix2d a;
  a << -kDecay, kTurn, -kTurn, -kDecay;
  return a;
}

Eigen::Vector2d SpiralTarget() { return {1.0, -2.0}; }

Eigen::Vector2d SpiralExact(const Eigen::Vector2d& x0, double t) {
  Eigen::Matrix2d rotation;
  rotation << std::cos(kTurn * t), std::sin(kTurn * t), -std::sin(kTurn * t), std::cos(kTurn * t);
  return SpiralTarget() + std::exp(-kDecay * t) * rotation * (x0 - SpiralTarget());
}

// Two components sharing one A: the gammas mix identical systems, so f is exactly linear.
LpvDs SpiralModel() {
  LpvDsParameters p;
  p.attractor = SpiralTarget();
  p.mixture.priors = Eigen::Vector2d(0.3, 0.7);
  p.mixture.means = {Eigen::Vector2d(-5.0, 0.0), Eigen::Vector2d(5.0, 3.0)};
  p.mixture.covariances = {4.0 * Eigen::Matrix2d::Identity(), Eigen::Matrix2d::Identity()};
  p.a = {SpiralA(), SpiralA()};
  p.b = {-SpiralA() * p.attractor, -SpiralA() * p.attractor};
  return LpvDs(p);
}

// K QLF- or P-QLF-stable components with distinct A_k: a genuinely nonlinear DS.
LpvDs NonlinearModel(LyapunovType type, unsigned seed) {
  std::mt19937 rng(seed);
  std::normal_distribution<double> normal(0.0, 1.0);
  std::uniform_real_distribution<double> uniform(0.3, 1.5);
  const int k_count = 4;
  LpvDsParameters p;
  p.attractor = Eigen::Vector2d(2.0, 1.0);
  p.lyapunov = type;
  Eigen::Matrix2d pm = Eigen::Matrix2d::Identity();
  if (type == LyapunovType::kPqlf) pm << 4.0, 1.0, 1.0, 0.5;
  p.p = pm;
  p.mixture.priors = Eigen::VectorXd::Constant(k_count, 1.0 / k_count);
  for (int k = 0; k < k_count; ++k) {
    p.mixture.means.push_back(Eigen::Vector2d(8.0 * normal(rng), 8.0 * normal(rng)));
    const double s = 0.5 + uniform(rng);
    p.mixture.covariances.push_back(s * s * Eigen::Matrix2d::Identity());
    Eigen::Matrix2d skew;
    skew << 0.0, 2.0 * normal(rng), 0.0, 0.0;
    skew(1, 0) = -skew(0, 1);
    const Eigen::Matrix2d l = Eigen::Vector2d(normal(rng), normal(rng)) *
                              Eigen::RowVector2d(normal(rng), normal(rng)) * 0.3;
    const Eigen::Matrix2d q = uniform(rng) * Eigen::Matrix2d::Identity() + l * l.transpose();
    // A^T P + P A = -2 Q for A = P^-1 (S - Q).
    const Eigen::Matrix2d a = pm.inverse() * (skew - q);
    p.a.push_back(a);
    p.b.push_back(-a * p.attractor);
  }
  LpvDs model(p);
  EXPECT_TRUE(model.CheckStability().stable) << model.CheckStability().message;
  return model;
}

// Direct O(T1 T2) memory DTW, the textbook recursion, to check the two-row version.
double FullMatrixDtw(const Eigen::MatrixXd& a, const Eigen::MatrixXd& b) {
  const Eigen::Index n = a.cols();
  const Eigen::Index m = b.cols();
  const double inf = std::numeric_limits<double>::infinity();
  Eigen::MatrixXd d = Eigen::MatrixXd::Constant(n + 1, m + 1, inf);
  d(0, 0) = 0.0;
  for (Eigen::Index i = 1; i <= n; ++i) {
    for (Eigen::Index j = 1; j <= m; ++j) {
      const double cost = (a.col(i - 1) - b.col(j - 1)).norm();
      d(i, j) = cost + std::min({d(i - 1, j), d(i, j - 1), d(i - 1, j - 1)});
    }
  }
  return d(n, m);
}

Eigen::MatrixXd RandomPath(int m, int t, std::mt19937& rng) {
  std::normal_distribution<double> normal(0.0, 1.0);
  Eigen::MatrixXd out(m, t);
  for (int j = 0; j < t; ++j) {
    for (int i = 0; i < m; ++i) out(i, j) = normal(rng);
  }
  return out;
}

// ----------------------------------------------------------------------------- options

TEST(MetricsTest, ToStringNamesEnums) {
  EXPECT_EQ(ToString(Integrator::kEuler), "euler");
  EXPECT_EQ(ToString(Integrator::kRk4), "rk4");
  EXPECT_EQ(ToString(SimulationTermination::kConverged), "converged");
  EXPECT_EQ(ToString(SimulationTermination::kMaxSteps), "max_steps");
  EXPECT_EQ(ToString(SimulationTermination::kNonFinite), "non_finite");
}

TEST(MetricsTest, DefaultOptionsAreTheProtocol) {
  const SimulationOptions sim;
  EXPECT_EQ(sim.dt, 0.005);
  EXPECT_EQ(sim.tolerance, 0.5);
  EXPECT_EQ(sim.max_steps, 20000);
  EXPECT_EQ(sim.integrator, Integrator::kRk4);
  EXPECT_NO_THROW(sim.Validate());
  const MetricsOptions metrics;
  EXPECT_FALSE(metrics.tolerance.has_value());
  EXPECT_EQ(metrics.relative_tolerance, 0.01);
  EXPECT_FALSE(metrics.min_speed.has_value());
  EXPECT_EQ(metrics.relative_min_speed, 1e-8);
  EXPECT_EQ(metrics.ResolveTolerance(50.0), 0.5);
  EXPECT_EQ(metrics.ResolveTolerance(0.05), 5e-4);
  EXPECT_GT(metrics.ResolveTolerance(0.0), 0.0);  // a single point still converges
  EXPECT_DOUBLE_EQ(metrics.ResolveMinSpeed(50.0), 5e-7);
  EXPECT_NO_THROW(metrics.Validate());
}

TEST(MetricsTest, MaxDtwSamplesMustNotBeNegative) {
  MetricsOptions o;
  o.max_dtw_samples = -1;
  EXPECT_THAT(attractor::testing::MessageOf<InvalidArgument>([&] { o.Validate(); }),
              ::testing::HasSubstr("MetricsOptions.max_dtw_samples = -1: must be >= 0"));
}

TEST(MetricsTest, OptionsValidationNamesFieldAndRule) {
  auto sim_error = [](const std::function<void(SimulationOptions&)>& mutate) {
    SimulationOptions o;
    mutate(o);
    return ErrorOf([&] { o.Validate(); });
  };
  EXPECT_THAT(sim_error([](SimulationOptions& o) { o.dt = 0.0; }),
              HasSubstr("SimulationOptions.dt = 0: must be finite and > 0"));
  EXPECT_THAT(sim_error([](SimulationOptions& o) { o.dt = std::nan(""); }),
              HasSubstr("SimulationOptions.dt = nan"));
  EXPECT_THAT(sim_error([](SimulationOptions& o) { o.tolerance = -1.0; }),
              HasSubstr("SimulationOptions.tolerance = -1: must be finite and > 0"));
  EXPECT_THAT(sim_error([](SimulationOptions& o) { o.max_steps = 0; }),
              HasSubstr("SimulationOptions.max_steps = 0: must be >= 1"));
  EXPECT_THAT(sim_error([](SimulationOptions& o) { o.integrator = static_cast<Integrator>(7); }),
              HasSubstr("SimulationOptions.integrator = 7"));
  MetricsOptions m;
  m.min_speed = -1.0;
  EXPECT_THAT(ErrorOf([&] { m.Validate(); }),
              HasSubstr("MetricsOptions.min_speed = -1: must be finite and >= 0"));
  m = MetricsOptions();
  m.tolerance = 0.0;
  EXPECT_THAT(ErrorOf([&] { m.Validate(); }),
              HasSubstr("MetricsOptions.tolerance = 0: must be finite and > 0"));
  m = MetricsOptions();
  m.tolerance = std::nan("");
  EXPECT_THAT(ErrorOf([&] { m.Validate(); }), HasSubstr("MetricsOptions.tolerance = nan"));
  m = MetricsOptions();
  m.relative_tolerance = 1.5;
  EXPECT_THAT(ErrorOf([&] { m.Validate(); }),
              HasSubstr("MetricsOptions.relative_tolerance = 1.5: must be in (0, 1]"));
  m = MetricsOptions();
  m.relative_tolerance = 0.0;
  EXPECT_THAT(ErrorOf([&] { m.Validate(); }), HasSubstr("MetricsOptions.relative_tolerance = 0"));
  m = MetricsOptions();
  m.relative_min_speed = -1.0;
  EXPECT_THAT(ErrorOf([&] { m.Validate(); }),
              HasSubstr("MetricsOptions.relative_min_speed = -1: must be in [0, 1]"));
  m = MetricsOptions();
  m.simulation.tolerance = -1.0;  // not used by ComputeMetrics: not an error of its options
  EXPECT_NO_THROW(m.Validate());
  m = MetricsOptions();
  m.simulation.dt = -1.0;
  EXPECT_THAT(ErrorOf([&] { m.Validate(); }), HasSubstr("SimulationOptions.dt = -1"));
}

// -------------------------------------------------------------------------- simulation

TEST(MetricsTest, Rk4MatchesTheAnalyticLinearSolution) {
  const LpvDs model = SpiralModel();
  const Eigen::Vector2d x0(-30.0, 25.0);
  SimulationOptions options;
  options.dt = 1e-3;
  options.tolerance = 1e-3;
  const Reproduction r = Simulate(model, x0, options);
  ASSERT_TRUE(r.converged);
  EXPECT_EQ(r.termination, SimulationTermination::kConverged);
  EXPECT_EQ(r.dt, 1e-3);
  EXPECT_EQ(r.path.rows(), 2);
  EXPECT_EQ(r.path.cols(), r.steps + 1);
  EXPECT_EQ(r.path.col(0), Eigen::MatrixXd(x0));
  double max_error = 0.0;
  for (int i = 0; i <= r.steps; ++i) {
    max_error = std::max(max_error, (r.path.col(i) - SpiralExact(x0, i * options.dt)).norm());
  }
  EXPECT_LE(max_error, 1e-9);
  // Distance decays as e^{-a t} d0: the first step within tolerance is known in closed form.
  const double d0 = (x0 - SpiralTarget()).norm();
  const int expected_steps =
      static_cast<int>(std::ceil(std::log(d0 / options.tolerance) / kDecay / options.dt));
  EXPECT_NEAR(r.steps, expected_steps, 1);
  EXPECT_LE(r.final_distance, options.tolerance);
  EXPECT_NEAR(r.final_distance, (r.path.col(r.steps) - SpiralTarget()).norm(), 1e-15);
  EXPECT_NEAR(r.duration(), r.steps * 1e-3, 1e-12);
}

TEST(MetricsTest, EulerIsFirstOrderAndRk4FourthOrder) {
  const LpvDs model = SpiralModel();
  const Eigen::Vector2d x0(10.0, 10.0);
  auto error_at_one_second = [&](Integrator integrator, double dt) {
    SimulationOptions o;
    o.dt = dt;
    o.integrator = integrator;
    o.tolerance = 1e-9;
    o.max_steps = static_cast<int>(std::lround(1.0 / dt));
    const Reproduction r = Simulate(model, x0, o);
    EXPECT_EQ(r.termination, SimulationTermination::kMaxSteps);
    return (r.path.col(r.steps) - SpiralExact(x0, 1.0)).norm();
  };
  const double euler_coarse = error_at_one_second(Integrator::kEuler, 1e-2);
  const double euler_fine = error_at_one_second(Integrator::kEuler, 5e-3);
  const double rk4_coarse = error_at_one_second(Integrator::kRk4, 1e-2);
  const double rk4_fine = error_at_one_second(Integrator::kRk4, 5e-3);
  EXPECT_NEAR(euler_coarse / euler_fine, 2.0, 0.1);
  EXPECT_NEAR(rk4_coarse / rk4_fine, 16.0, 1.0);
  EXPECT_LT(rk4_coarse, 1e-4 * euler_coarse);
}

TEST(MetricsTest, StartInsideToleranceTakesNoStep) {
  const LpvDs model = SpiralModel();
  const Reproduction r = Simulate(model, SpiralTarget() + Eigen::Vector2d(0.1, 0.0));
  EXPECT_TRUE(r.converged);
  EXPECT_EQ(r.steps, 0);
  EXPECT_EQ(r.path.cols(), 1);
  EXPECT_NEAR(r.final_distance, 0.1, 1e-15);
}

TEST(MetricsTest, StepCapEndsTheSimulation) {
  const LpvDs model = SpiralModel();
  SimulationOptions o;
  o.max_steps = 10;
  const Reproduction r = Simulate(model, Eigen::Vector2d(30.0, 30.0), o);
  EXPECT_FALSE(r.converged);
  EXPECT_EQ(r.termination, SimulationTermination::kMaxSteps);
  EXPECT_EQ(r.steps, 10);
  EXPECT_EQ(r.path.cols(), 11);
  EXPECT_GT(r.final_distance, o.tolerance);
}

TEST(MetricsTest, BlowUpIsReportedAsNonFinite) {
  LpvDsParameters p;
  p.attractor = Eigen::Vector2d::Zero();
  p.mixture.priors = Eigen::VectorXd::Ones(1);
  p.mixture.means = {Eigen::Vector2d::Zero()};
  p.mixture.covariances = {Eigen::Matrix2d::Identity()};
  p.a = {-1e6 * Eigen::Matrix2d::Identity()};
  p.b = {Eigen::Vector2d::Zero()};
  const LpvDs stiff(p);
  SimulationOptions o;
  o.dt = 1.0;  // Euler multiplies by (1 - 1e6) per step: overflow after ~52 steps.
  o.integrator = Integrator::kEuler;
  const Reproduction r = Simulate(stiff, Eigen::Vector2d(1.0, 1.0), o);
  EXPECT_EQ(r.termination, SimulationTermination::kNonFinite);
  EXPECT_FALSE(r.converged);
  EXPECT_GT(r.steps, 40);
  EXPECT_LT(r.steps, 60);
  EXPECT_TRUE(r.path.allFinite());
  EXPECT_EQ(r.path.cols(), r.steps + 1);
}

TEST(MetricsTest, SimulateRejectsBadStarts) {
  const LpvDs model = SpiralModel();
  EXPECT_THAT(ErrorOf([&] { Simulate(model, Eigen::Vector3d::Zero()); }),
              HasSubstr("Simulate: x0 has size 3, expected M = 2"));
  EXPECT_THAT(ErrorOf([&] { Simulate(model, Eigen::Vector2d(std::nan(""), 0.0)); }),
              HasSubstr("Simulate: x0 has a non-finite entry"));
  SimulationOptions o;
  o.tolerance = 0.0;
  EXPECT_THAT(ErrorOf([&] { Simulate(model, Eigen::Vector2d::Zero(), o); }),
              HasSubstr("SimulationOptions.tolerance = 0"));
}

TEST(MetricsTest, LyapunovDecreasesAlongSimulatedTrajectories) {
  for (LyapunovType type : {LyapunovType::kQlf, LyapunovType::kPqlf}) {
    const LpvDs model = NonlinearModel(type, type == LyapunovType::kQlf ? 101u : 202u);
    std::mt19937 rng(7);
    std::uniform_real_distribution<double> start(-40.0, 40.0);
    SimulationOptions o;
    o.dt = 2e-3;
    o.tolerance = 1e-2;
    o.max_steps = 200000;  // the P-QLF's worst-case rate bound is slow; none needs this many
    for (int trial = 0; trial < 20; ++trial) {
      const Eigen::Vector2d x0(start(rng), start(rng));
      const Reproduction r = Simulate(model, x0, o);
      ASSERT_TRUE(r.converged) << ToString(type) << " trial " << trial << " "
                               << ToString(r.termination);
      double previous = model.Lyapunov(r.path.col(0));
      for (int i = 1; i <= r.steps; ++i) {
        const double v = model.Lyapunov(r.path.col(i));
        ASSERT_LT(v, previous) << ToString(type) << " trial " << trial << " step " << i;
        ASSERT_LT(model.LyapunovDerivative(r.path.col(i)), 0.0)
            << ToString(type) << " trial " << trial << " step " << i;
        previous = v;
      }
    }
  }
}

// --------------------------------------------------------------------------------- DTW

TEST(MetricsTest, DtwOfIdenticalPathsIsZero) {
  std::mt19937 rng(1);
  const Eigen::MatrixXd a = RandomPath(3, 50, rng);
  EXPECT_EQ(DtwDistance(a, a), 0.0);
}

TEST(MetricsTest, DtwSmallExamplesByHand) {
  // 1-D: a = [0 1 2], b = [0 2]. Costs |a_i - b_j|: [[0 2] [1 1] [2 0]];
  // accumulated: [[0 2] [1 1] [3 1]] -> 1 (0 -> 0, 1 -> 0 or 2, 2 -> 2).
  Eigen::MatrixXd a(1, 3);
  a << 0.0, 1.0, 2.0;
  Eigen::MatrixXd b(1, 2);
  b << 0.0, 2.0;
  EXPECT_DOUBLE_EQ(DtwDistance(a, b), 1.0);
  EXPECT_DOUBLE_EQ(DtwDistance(b, a), 1.0);
  // 2-D, a time-shifted copy: repeating a sample costs nothing.
  Eigen::MatrixXd c(2, 4);
  c << 0.0, 3.0, 3.0, 6.0, 0.0, 4.0, 4.0, 8.0;
  Eigen::MatrixXd d(2, 3);
  d << 0.0, 3.0, 6.0, 0.0, 4.0, 8.0;
  EXPECT_DOUBLE_EQ(DtwDistance(c, d), 0.0);
  // Offset by (4, -3), perpendicular to the path's direction (3, 4): pair (i, j) costs
  // 5 sqrt(1 + (i - j)^2), so the diagonal (three pairs of 5) is optimal; any other alignment
  // has at least four pairs of cost >= 5.
  Eigen::MatrixXd e = d;
  e.row(0).array() += 4.0;
  e.row(1).array() -= 3.0;
  EXPECT_DOUBLE_EQ(DtwDistance(d, e), 15.0);
  // One point against a path: the sum of the distances to it.
  Eigen::MatrixXd single(2, 1);
  single << 0.0, 0.0;
  EXPECT_DOUBLE_EQ(DtwDistance(single, d), 0.0 + 5.0 + 10.0);
}

TEST(MetricsTest, DtwIsSymmetricAndMatchesTheFullMatrixRecursion) {
  std::mt19937 rng(23);
  std::uniform_int_distribution<int> length(1, 40);
  for (int trial = 0; trial < 50; ++trial) {
    const int m = 1 + trial % 3;
    const Eigen::MatrixXd a = RandomPath(m, length(rng), rng);
    const Eigen::MatrixXd b = RandomPath(m, length(rng), rng);
    const double ab = DtwDistance(a, b);
    EXPECT_EQ(ab, DtwDistance(b, a)) << "trial " << trial;
    EXPECT_NEAR(ab, FullMatrixDtw(a, b), 1e-12 * (1.0 + ab)) << "trial " << trial;
    EXPECT_GE(ab, 0.0);
  }
}

TEST(MetricsTest, DtwRejectsBadPaths) {
  EXPECT_THAT(
      ErrorOf([] { DtwDistance(Eigen::MatrixXd::Zero(2, 3), Eigen::MatrixXd::Zero(3, 3)); }),
      HasSubstr("DtwDistance: the paths have 2 and 3 rows"));
  EXPECT_THAT(
      ErrorOf([] { DtwDistance(Eigen::MatrixXd::Zero(2, 0), Eigen::MatrixXd::Zero(2, 3)); }),
      HasSubstr("DtwDistance: the paths have 0 and 3 points: both need at least 1"));
  EXPECT_THAT(
      ErrorOf([] { DtwDistance(Eigen::MatrixXd::Zero(0, 2), Eigen::MatrixXd::Zero(0, 3)); }),
      HasSubstr("dimension must be >= 1"));
  Eigen::MatrixXd bad = Eigen::MatrixXd::Zero(2, 3);
  bad(1, 2) = std::numeric_limits<double>::infinity();
  EXPECT_THAT(ErrorOf([&] { DtwDistance(bad, bad); }), HasSubstr("non-finite"));
}

// ---------------------------------------------------------------------- velocity errors

TEST(MetricsTest, VelocityErrorsAreZeroForTheModelsOwnVelocities) {
  const LpvDs model = NonlinearModel(LyapunovType::kQlf, 5);
  std::mt19937 rng(4);
  const Eigen::MatrixXd x = 10.0 * RandomPath(2, 200, rng);
  const VelocityErrors e = ComputeVelocityErrors(model, x, model.EvaluateAll(x));
  EXPECT_EQ(e.n_points, 200);
  EXPECT_EQ(e.n_skipped, 0);
  EXPECT_LE(e.rmse, 1e-15);
  EXPECT_LE(e.e_dot, 1e-12);
}

TEST(MetricsTest, RmseIsAMeanOfNormsNotARootMeanSquare) {
  const LpvDs model = SpiralModel();
  std::mt19937 rng(8);
  const Eigen::MatrixXd x = 10.0 * RandomPath(2, 100, rng);
  Eigen::MatrixXd v = model.EvaluateAll(x);
  for (int n = 0; n < 100; ++n) v(0, n) += (n % 2 == 0) ? 1.0 : -3.0;  // errors of norm 1 and 3
  const VelocityErrors e = ComputeVelocityErrors(model, x, v);
  EXPECT_NEAR(e.rmse, 2.0, 1e-12);  // a root mean square would be sqrt(5)
}

TEST(MetricsTest, CosineErrorOfRotatedVelocities) {
  const LpvDs model = SpiralModel();
  std::mt19937 rng(9);
  const Eigen::MatrixXd x = 10.0 * RandomPath(2, 100, rng);
  const double angle = 0.3;
  Eigen::Matrix2d rotation;
  rotation << std::cos(angle), -std::sin(angle), std::sin(angle), std::cos(angle);
  // Scaled and rotated: e_dot only sees the angle.
  const Eigen::MatrixXd v = 2.5 * rotation * model.EvaluateAll(x);
  const VelocityErrors e = ComputeVelocityErrors(model, x, v);
  EXPECT_NEAR(e.e_dot, 1.0 - std::cos(angle), 1e-12);
  // Opposite velocities: e_dot = 2.
  EXPECT_NEAR(ComputeVelocityErrors(model, x, -model.EvaluateAll(x)).e_dot, 2.0, 1e-12);
}

TEST(MetricsTest, ZeroVelocitiesAreSkippedForTheCosineAndCounted) {
  const LpvDs model = SpiralModel();
  Eigen::MatrixXd x(2, 4);
  x.col(0) = Eigen::Vector2d(3.0, 4.0);
  x.col(1) = Eigen::Vector2d(-2.0, 1.0);
  x.col(2) = Eigen::Vector2d(7.0, 0.0);
  x.col(3) = SpiralTarget();  // f(x*) = 0: skipped as well
  Eigen::MatrixXd v = model.EvaluateAll(x);
  v.col(0) = -v.col(0);  // e = 2 at this point
  v.col(2).setZero();    // zero demonstrated velocity
  v.col(3).setZero();
  const VelocityErrors e = ComputeVelocityErrors(model, x, v);
  EXPECT_EQ(e.n_points, 4);
  EXPECT_EQ(e.n_skipped, 2);
  EXPECT_NEAR(e.e_dot, (2.0 + 0.0) / 2.0, 1e-12);
  const double expected_rmse =
      (2.0 * model.Evaluate(x.col(0)).norm() + model.Evaluate(x.col(2)).norm()) / 4.0;
  EXPECT_NEAR(e.rmse, expected_rmse, 1e-12);
  EXPECT_FALSE(std::isnan(e.e_dot));
}

TEST(MetricsTest, VelocityErrorsRejectBadInput) {
  const LpvDs model = SpiralModel();
  EXPECT_THAT(ErrorOf([&] {
                ComputeVelocityErrors(model, Eigen::MatrixXd::Zero(3, 4),
                                      Eigen::MatrixXd::Zero(3, 4));
              }),
              HasSubstr("ComputeVelocityErrors: position has 3 rows, expected M = 2"));
  EXPECT_THAT(ErrorOf([&] {
                ComputeVelocityErrors(model, Eigen::MatrixXd::Zero(2, 4),
                                      Eigen::MatrixXd::Zero(2, 5));
              }),
              HasSubstr("velocity is 2x5, expected 2x4"));
  Eigen::MatrixXd v = Eigen::MatrixXd::Zero(2, 4);
  v(0, 0) = std::nan("");
  EXPECT_THAT(ErrorOf([&] { ComputeVelocityErrors(model, Eigen::MatrixXd::Zero(2, 4), v); }),
              HasSubstr("velocity has a non-finite entry"));
  EXPECT_THAT(ErrorOf([&] {
                ComputeVelocityErrors(model, Eigen::MatrixXd::Zero(2, 4),
                                      Eigen::MatrixXd::Zero(2, 4), -1.0);
              }),
              HasSubstr("min_speed = -1"));
}

// ----------------------------------------------------------------------- whole metrics

// A demonstration that is exactly the model's own motion, sampled at dt from x0 for T samples.
Trajectory ExactDemo(int id, const Eigen::Vector2d& x0, double dt, int samples) {
  Trajectory t;
  t.id = id;
  t.time.resize(samples);
  t.position.resize(2, samples);
  for (int i = 0; i < samples; ++i) {
    t.time(i) = i * dt;
    const Eigen::Vector2d x = SpiralExact(x0, i * dt);
    t.position(0, i) = x(0);
    t.position(1, i) = x(1);
  }
  Eigen::Matrix2d a = SpiralA();
  t.velocity = a * (t.position.colwise() - SpiralTarget());
  return t;
}

TEST(MetricsTest, ModelsOwnMotionScoresZero) {
  const LpvDs model = SpiralModel();
  MetricsOptions o;
  o.tolerance = o.simulation.tolerance;  // absolute: the demos are made with it
  // The demos end where the reproductions stop: at the first sample within tolerance.
  std::vector<Trajectory> demos;
  const std::vector<Eigen::Vector2d> starts = {{-30.0, 20.0}, {25.0, 10.0}};
  for (const Eigen::Vector2d& x0 : starts) {
    const Reproduction r = Simulate(model, x0, o.simulation);
    demos.push_back(ExactDemo(static_cast<int>(demos.size()), x0, o.simulation.dt, r.steps + 1));
  }
  const Metrics m = ComputeMetrics(model, demos, o);
  EXPECT_EQ(m.n_trajectories, 2);
  EXPECT_EQ(m.n_points, demos[0].size() + demos[1].size());
  EXPECT_EQ(m.n_skipped, 0);
  EXPECT_LE(m.rmse, 1e-12);
  EXPECT_LE(m.e_dot, 1e-12);
  // RK4 at dt = 5 ms follows the exact solution to < 1e-8 per sample (sum ~3e-6 here).
  EXPECT_LE(m.dtwd, 1e-4);
  EXPECT_EQ(m.converged_fraction, 1.0);
  EXPECT_LE(m.max_final_distance, o.simulation.tolerance);
  EXPECT_EQ(m.tolerance, o.simulation.tolerance);
  ASSERT_EQ(m.dtw.size(), 2u);
  EXPECT_NEAR(m.dtwd, 0.5 * (m.dtw[0] + m.dtw[1]), 1e-15);
  ASSERT_EQ(m.reproductions.size(), 2u);
  EXPECT_EQ(m.reproductions[1].path.col(0), demos[1].position.col(0));
}

// The DTW tests' demonstration: SpiralModel's own motion from (-30, 20), shifted by 0.3 in x2,
// over the span of the reproduction from its (shifted) first point, at `density` x the
// reproduction's rate; with the options they are judged with (tolerance 0.05).
MetricsOptions ShiftedDemoOptions() {
  MetricsOptions o;
  o.tolerance = 0.05;
  o.keep_reproductions = false;
  return o;
}
const Eigen::Vector2d kShiftedStart(-30.0, 20.0);
int ShiftedReproductionSteps(const LpvDs& model, const MetricsOptions& o) {
  SimulationOptions sim = o.simulation;
  sim.tolerance = *o.tolerance;
  return Simulate(model, kShiftedStart + Eigen::Vector2d(0.0, 0.3), sim).steps;
}
Trajectory ShiftedDemo(const LpvDs& model, const MetricsOptions& o, int density) {
  const int steps = ShiftedReproductionSteps(model, o);
  Trajectory t = ExactDemo(0, kShiftedStart, o.simulation.dt / density, density * steps + 1);
  t.position.row(1).array() += 0.3;
  return t;
}

// The raw DTWD is a sum along the warping path: the same motion sampled 10x denser scores
// about 10x higher. The per-sample DTWD divides by the longer path and stays put.
TEST(MetricsTest, DtwdPerSampleDoesNotGrowWithTheSamplingRate) {
  const LpvDs model = SpiralModel();
  const MetricsOptions o = ShiftedDemoOptions();
  ASSERT_GT(ShiftedReproductionSteps(model, o), 100);
  const auto shifted = [&](int density) { return ShiftedDemo(model, o, density); };
  const Metrics coarse = ComputeMetrics(model, std::vector<Trajectory>{shifted(1)}, o);
  const Metrics fine = ComputeMetrics(model, std::vector<Trajectory>{shifted(10)}, o);
  EXPECT_GT(fine.dtwd, 8.0 * coarse.dtwd);  // the raw one grows with the rate
  EXPECT_GT(coarse.dtwd_per_sample, 0.01);
  EXPECT_LT(coarse.dtwd_per_sample, 0.3 + 1e-9);
  // Within 25 % (the warping matches a denser path a little closer), where the raw one is 10x.
  EXPECT_NEAR(fine.dtwd_per_sample, coarse.dtwd_per_sample, 0.25 * coarse.dtwd_per_sample);
}

// A demonstration longer than max_dtw_samples is matched with every k-th sample, its distance
// scaled to the sum it stands for: within 5 % of the full match (4 % here, 20x the
// reproduction's rate thinned to 1 in 7), at a seventh of its cost.
TEST(MetricsTest, LongDemonstrationsAreThinnedForTheDtwAndScaledBack) {
  const LpvDs model = SpiralModel();
  const MetricsOptions o = ShiftedDemoOptions();
  const Trajectory t = ShiftedDemo(model, o, 20);  // 20x the reproduction's rate
  ASSERT_GT(t.position.cols(), 2 * kDefaultMaxDtwSamples);
  const std::vector<Trajectory> demos{t};
  MetricsOptions full = o;
  full.max_dtw_samples = 0;
  const Metrics exact = ComputeMetrics(model, demos, full);
  const Metrics thinned = ComputeMetrics(model, demos, o);
  EXPECT_NEAR(thinned.dtwd, exact.dtwd, 0.05 * exact.dtwd);
  EXPECT_NEAR(thinned.dtwd_per_sample, exact.dtwd_per_sample, 0.05 * exact.dtwd_per_sample);
  EXPECT_EQ(thinned.rmse, exact.rmse);  // the velocity errors use every sample
  // At or under the bound nothing changes.
  MetricsOptions high = o;
  high.max_dtw_samples = static_cast<int>(t.position.cols());
  EXPECT_EQ(ComputeMetrics(model, demos, high).dtwd, exact.dtwd);
}

TEST(MetricsTest, MetricsCountUnconvergedReproductions) {
  const LpvDs model = SpiralModel();
  MetricsOptions o;
  o.simulation.max_steps = 50;
  o.keep_reproductions = false;
  // One demo starts next to x* (converges in a few steps), one far away (does not in 50).
  std::vector<Trajectory> demos = {
      ExactDemo(3, SpiralTarget() + Eigen::Vector2d(0.6, 0.0), 0.01, 20),
      ExactDemo(5, Eigen::Vector2d(40.0, 0.0), 0.01, 20)};
  o.tolerance = 0.5;
  const Metrics m = ComputeMetrics(model, demos, o);
  EXPECT_EQ(m.converged_fraction, 0.5);
  EXPECT_GT(m.max_final_distance, m.tolerance);
  EXPECT_TRUE(m.reproductions.empty());
  EXPECT_EQ(m.dtw.size(), 2u);
  EXPECT_GT(m.dtw[1], 0.0);
}

// The model of NonlinearModel with its positions in units 1/scale as large (e.g. mm -> m at
// scale 1e-3): f_s(s x) = s f(x), since the activations are invariant under the change of units.
LpvDs ScaledModel(const LpvDs& model, double scale) {
  LpvDsParameters p = model.parameters();
  p.attractor *= scale;
  for (int k = 0; k < p.size(); ++k) {
    const auto sk = static_cast<size_t>(k);
    p.mixture.means[sk] *= scale;
    p.mixture.covariances[sk] *= scale * scale;
    p.b[sk] = -p.a[sk] * p.attractor;
  }
  return LpvDs(p);
}

std::vector<Trajectory> ScaledDemos(std::vector<Trajectory> demos, double scale) {
  for (Trajectory& t : demos) {
    t.position *= scale;
    t.velocity *= scale;
  }
  return demos;
}

TEST(MetricsTest, ToleranceIsRelativeToTheDataSoUnitsDoNotChangeVerdicts) {
  const LpvDs mm = NonlinearModel(LyapunovType::kPqlf, 11);
  const LpvDs m = ScaledModel(mm, 1e-3);
  // Demos that do not follow the model exactly: its own motion, bent by a smooth offset.
  std::vector<Trajectory> demos_mm;
  const std::vector<Eigen::Vector2d> starts = {{-30.0, 20.0}, {25.0, 10.0}, {-10.0, -35.0}};
  for (const Eigen::Vector2d& x0 : starts) {
    MetricsOptions probe;
    const Reproduction r = Simulate(mm, x0, probe.simulation);
    Trajectory t;
    t.id = static_cast<int>(demos_mm.size());
    const Eigen::Index n = std::min<Eigen::Index>(r.path.cols(), 600);
    t.time = Eigen::VectorXd::LinSpaced(n, 0.0, (n - 1) * r.dt);
    t.position = r.path.leftCols(n);
    for (Eigen::Index i = 0; i < n; ++i) {
      t.position(1, i) += 2.0 * std::sin(0.01 * static_cast<double>(i));
    }
    t.velocity = Eigen::MatrixXd::Zero(2, n);
    for (Eigen::Index i = 1; i < n; ++i) {
      t.velocity.col(i) = (t.position.col(i) - t.position.col(i - 1)) / r.dt;
    }
    demos_mm.push_back(std::move(t));
  }
  const std::vector<Trajectory> demos_m = ScaledDemos(demos_mm, 1e-3);
  const Metrics a = ComputeMetrics(mm, demos_mm);
  const Metrics b = ComputeMetrics(m, demos_m);
  EXPECT_NEAR(b.extent, 1e-3 * a.extent, 1e-12 * a.extent);
  EXPECT_NEAR(a.tolerance, 0.01 * a.extent, 1e-12);
  EXPECT_NEAR(b.tolerance, 1e-3 * a.tolerance, 1e-15);
  EXPECT_EQ(a.converged_fraction, b.converged_fraction);
  EXPECT_GT(a.converged_fraction, 0.0);
  EXPECT_NEAR(b.dtwd, 1e-3 * a.dtwd, 1e-6 * a.dtwd);
  EXPECT_NEAR(b.rmse, 1e-3 * a.rmse, 1e-9 * a.rmse);
  EXPECT_NEAR(b.e_dot, a.e_dot, 1e-9);
  EXPECT_EQ(a.n_skipped, b.n_skipped);
  ASSERT_EQ(a.reproductions.size(), b.reproductions.size());
  for (size_t i = 0; i < a.reproductions.size(); ++i) {
    EXPECT_EQ(a.reproductions[i].steps, b.reproductions[i].steps) << "demo " << i;
  }
  // A fixed tolerance does not scale: 0.5 in metres stops every reproduction at its start.
  MetricsOptions fixed;
  fixed.tolerance = 0.5;
  const Metrics c = ComputeMetrics(m, demos_m, fixed);
  EXPECT_EQ(c.tolerance, 0.5);
  for (const Reproduction& r : c.reproductions) EXPECT_EQ(r.steps, 0);
}

TEST(MetricsTest, ComputeMetricsRejectsBadTrajectories) {
  const LpvDs model = SpiralModel();
  EXPECT_THAT(ErrorOf([&] { ComputeMetrics(model, std::vector<Trajectory>{}); }),
              HasSubstr("ComputeMetrics: no trajectories"));
  std::vector<Trajectory> demos = {ExactDemo(0, Eigen::Vector2d(3.0, 3.0), 0.01, 10),
                                   ExactDemo(4, Eigen::Vector2d(5.0, 3.0), 0.01, 10)};
  demos[1].velocity.conservativeResize(2, 9);
  EXPECT_THAT(ErrorOf([&] { ComputeMetrics(model, demos); }),
              HasSubstr("ComputeMetrics: trajectory 1 (id 4) velocity is 2x9, expected 2x10"));
  demos[1] = ExactDemo(4, Eigen::Vector2d(5.0, 3.0), 0.01, 10);
  demos[0].position(1, 3) = std::nan("");
  EXPECT_THAT(ErrorOf([&] { ComputeMetrics(model, demos); }),
              HasSubstr("trajectory 0 (id 0) position has a non-finite entry"));
  demos[0] = Trajectory();
  demos[0].position.resize(2, 0);
  EXPECT_THAT(ErrorOf([&] { ComputeMetrics(model, demos); }),
              HasSubstr("trajectory 0 (id 0) position has no samples"));
  demos[0] = ExactDemo(0, Eigen::Vector2d(3.0, 3.0), 0.01, 10);
  demos[0].position = Eigen::MatrixXd::Zero(3, 10);
  EXPECT_THAT(ErrorOf([&] { ComputeMetrics(model, demos); }),
              HasSubstr("position has 3 rows, expected M = 2"));
  MetricsOptions o;
  o.min_speed = std::nan("");
  EXPECT_THAT(ErrorOf([&] { ComputeMetrics(model, demos, o); }),
              HasSubstr("MetricsOptions.min_speed = nan"));
}

// On real LASA data with a plain linear model (A = -I toward the demos' mean end point): the
// protocol's reproductions all converge well within the step cap and the metrics are finite.
TEST(MetricsTest, LasaProtocolWithALinearModel) {
  ATTRACTOR_REQUIRE_DATASET(path, "lasa/Angle.csv");
  const Demonstrations demos = LoadCsv(path);
  ASSERT_EQ(demos.size(), 7);
  const Eigen::VectorXd target = demos.EstimateAttractor();
  const Demonstrations aligned = demos.AlignEndpoints(target);
  LpvDsParameters p;
  p.attractor = target;
  p.mixture.priors = Eigen::VectorXd::Ones(1);
  p.mixture.means = {target};
  p.mixture.covariances = {100.0 * Eigen::Matrix2d::Identity()};
  p.a = {-Eigen::Matrix2d::Identity()};
  p.b = {target};
  const LpvDs model(p);
  const Metrics m = ComputeMetrics(model, aligned);
  EXPECT_EQ(m.n_trajectories, 7);
  EXPECT_EQ(m.n_points, 7000);
  EXPECT_GE(m.n_skipped, 7);  // every demo ends with zero velocity
  EXPECT_EQ(m.converged_fraction, 1.0);
  for (const Reproduction& r : m.reproductions) {
    // At rate 1/s from d0 to 0.5 mm takes ln(2 d0) s: under 1200 steps for d0 < 200 mm.
    EXPECT_LT(r.steps, 1200);
  }
  EXPECT_TRUE(std::isfinite(m.rmse) && std::isfinite(m.e_dot) && std::isfinite(m.dtwd));
  EXPECT_GT(m.dtwd, 0.0);
  EXPECT_GT(m.e_dot, 0.0);
  EXPECT_LE(m.e_dot, 2.0);
}

}  // namespace
}  // namespace attractor::core
