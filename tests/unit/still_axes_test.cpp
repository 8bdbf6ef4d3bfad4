// Motions that do not use every axis: a still coordinate (at zero or elsewhere, exactly or
// within noise), a still joint in joint space, a motion along a line in 3-D. Each is learned on
// the directions that move, the same as the motion without the still axes, and the model is
// stable in all M dimensions, returning to the motion's subspace from a start off it.
#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <cmath>
#include <random>
#include <vector>

#include "attractor/learning/clustering.hpp"
#include "attractor/learning/incremental.hpp"
#include "attractor/learning/metrics.hpp"
#include "attractor/learning/pipeline.hpp"
#include "attractor/model/error.hpp"
#include "attractor/model/lpvds.hpp"

namespace attractor {
namespace {

using core::Demonstrations;
using core::Trajectory;
using ::testing::HasSubstr;

// Three demonstrations of a curved 2-D motion to the origin, about 100 units across.
Demonstrations Planar() {
  std::vector<Trajectory> out;
  for (int d = 0; d < 3; ++d) {
    Trajectory t;
    t.id = d;
    const int n = 300;
    t.time = Eigen::VectorXd::LinSpaced(n, 0.0, 3.0);
    t.position.resize(2, n);
    for (int i = 0; i < n; ++i) {
      const double s = static_cast<double>(i) / (n - 1);
      const double angle = (1.0 - s) * (2.4 + 0.1 * d);
      const double radius = 100.0 * std::pow(1.0 - s, 1.3);
      t.position.col(i) << radius * std::cos(angle), radius * std::sin(angle);
    }
    t.velocity = core::DeriveVelocities(t.position, t.time);
    out.push_back(std::move(t));
  }
  return Demonstrations(std::move(out));
}

// `planar` with rows inserted: at `at`, a coordinate of value `value` (plus noise of std `noise`).
Demonstrations WithStillAxis(const Demonstrations& planar, int at, double value, double noise) {
  std::mt19937 rng(3);
  std::normal_distribution<double> g(0.0, noise > 0 ? noise : 1.0);
  std::vector<Trajectory> out;
  for (Trajectory t : planar.trajectories()) {
    const Eigen::Index n = t.time.size();
    const Eigen::Index m = t.position.rows() + 1;
    Eigen::MatrixXd p(m, n);
    Eigen::MatrixXd v = Eigen::MatrixXd::Zero(m, n);
    for (Eigen::Index r = 0, src = 0; r < m; ++r) {
      if (r == at) {
        for (Eigen::Index j = 0; j < n; ++j) p(r, j) = value + (noise > 0 ? noise * g(rng) : 0.0);
      } else {
        p.row(r) = t.position.row(src);
        v.row(r) = t.velocity.row(src);
        ++src;
      }
    }
    t.position = p;
    t.velocity = v;
    out.push_back(std::move(t));
  }
  return Demonstrations(std::move(out));
}

struct Fitted {
  core::FitResult fit;
  core::Metrics metrics;
};

Fitted FitAndScore(const Demonstrations& demos) {
  Fitted f;
  f.fit = core::FitModel(demos, core::FitOptions{});
  EXPECT_EQ(f.fit.summary.termination, core::FitTermination::kStable) << f.fit.summary.message;
  if (f.fit.summary.termination == core::FitTermination::kStable) {
    f.metrics = core::ComputeMetrics(core::LpvDs(f.fit.parameters), demos);
  }
  return f;
}

bool HasWarning(const core::FitResult& r, const std::string& code) {
  for (const core::FitWarning& w : r.summary.warnings) {
    if (w.code == code) return true;
  }
  return false;
}

TEST(StillAxesTest, AConstantAxisIsLearnedAsThePlanarMotionAndHeldAtItsValue) {
  const Demonstrations planar = Planar();
  const Fitted two = FitAndScore(planar);
  for (const double value : {0.0, 250.0}) {
    const Demonstrations spatial = WithStillAxis(planar, 2, value, 0.0);
    const Fitted three = FitAndScore(spatial);
    ASSERT_EQ(three.fit.parameters.dim(), 3);
    EXPECT_EQ(three.fit.parameters.size(), two.fit.parameters.size()) << "the same K";
    EXPECT_NEAR(three.metrics.e_dot, two.metrics.e_dot, 0.01 * two.metrics.e_dot) << value;
    EXPECT_TRUE(core::CheckStability(three.fit.parameters).stable);
    EXPECT_DOUBLE_EQ(three.fit.parameters.attractor(2), value);
    EXPECT_TRUE(HasWarning(three.fit, "still_axes"));
    EXPECT_THAT(three.fit.summary.warnings.front().message,
                HasSubstr("axis 3 (spread 0) is still"));
    // From a start 10 units off the plane, the motion returns to it and reaches x*; in the plane
    // it is the planar model's.
    const core::LpvDs model(three.fit.parameters);
    const core::LpvDs flat(two.fit.parameters);
    Eigen::Vector3d x(-80.0, 40.0, value + 10.0);
    Eigen::Vector2d y(-80.0, 40.0);
    const double dt = 0.002;
    for (int i = 0; i < 20000; ++i) {
      x += dt * model.Evaluate(Eigen::VectorXd(x));
      y += dt * flat.Evaluate(Eigen::VectorXd(y));
    }
    EXPECT_NEAR(x(2), value, 1e-3);
    EXPECT_LT((x - three.fit.parameters.attractor).norm(), 1.0);
    EXPECT_NEAR((x.head<2>() - y).norm(), 0.0, 1e-6);
  }
}

TEST(StillAxesTest, ANearlyConstantAxisAndAStillJointAreStillToo) {
  const Demonstrations planar = Planar();
  const Fitted two = FitAndScore(planar);
  // Noise of 1e-9 of the extent on the still axis.
  const Fitted noisy = FitAndScore(WithStillAxis(planar, 0, 12.5, 1e-9 * 140.0));
  EXPECT_EQ(noisy.fit.parameters.size(), two.fit.parameters.size());
  EXPECT_NEAR(noisy.metrics.e_dot, two.metrics.e_dot, 0.01 * two.metrics.e_dot);
  EXPECT_TRUE(HasWarning(noisy.fit, "still_axes"));
  // Joint space: 4 joints, the second held still.
  const Fitted joints = FitAndScore(WithStillAxis(WithStillAxis(planar, 1, 0.7, 0.0), 3, 0.0, 0.0));
  ASSERT_EQ(joints.fit.parameters.dim(), 4);
  EXPECT_EQ(joints.fit.parameters.size(), two.fit.parameters.size());
  EXPECT_THAT(joints.fit.summary.warnings.front().message, HasSubstr("axes 2 (spread 0), 4"));
  EXPECT_TRUE(core::CheckStability(joints.fit.parameters).stable);
}

TEST(StillAxesTest, AMotionAlongALineIn3dIsLearnedOnItsDirection) {
  std::vector<Trajectory> out;
  const Eigen::Vector3d dir = Eigen::Vector3d(1.0, 2.0, -2.0).normalized();
  for (int d = 0; d < 3; ++d) {
    Trajectory t;
    t.id = d;
    const int n = 200;
    t.time = Eigen::VectorXd::LinSpaced(n, 0.0, 2.0);
    t.position.resize(3, n);
    for (int i = 0; i < n; ++i) {
      const double s = static_cast<double>(i) / (n - 1);
      t.position.col(i) = (80.0 + 5.0 * d) * (1.0 - s) * (1.0 - s) * dir;
    }
    t.velocity = core::DeriveVelocities(t.position, t.time);
    out.push_back(std::move(t));
  }
  const Demonstrations line(std::move(out));
  const Fitted f = FitAndScore(line);
  ASSERT_EQ(f.fit.parameters.dim(), 3);
  EXPECT_TRUE(core::CheckStability(f.fit.parameters).stable);
  EXPECT_THAT(f.fit.summary.warnings.front().message, HasSubstr("1 direction only"));
  EXPECT_LT(f.metrics.e_dot, 0.05);
  EXPECT_DOUBLE_EQ(f.metrics.converged_fraction, 1.0);
  // From off the line, back to x*.
  const core::LpvDs model(f.fit.parameters);
  Eigen::Vector3d x(30.0, 10.0, -20.0);
  for (int i = 0; i < 50000; ++i) x += 0.002 * model.Evaluate(Eigen::VectorXd(x));
  EXPECT_LT(x.norm(), 1.0);
}

TEST(StillAxesTest, ClusteringIgnoresAStillAxis) {
  const Demonstrations planar = Planar();
  const core::ClusterResult two = core::Cluster(core::Flatten(planar), core::ClusteringOptions{});
  const core::ClusterResult three =
      core::Cluster(core::Flatten(WithStillAxis(planar, 1, -40.0, 0.0)), core::ClusteringOptions{});
  ASSERT_EQ(three.mixture.size(), two.mixture.size());
  EXPECT_EQ(three.labels, two.labels);
  ASSERT_EQ(three.mixture.dim(), 3);
  for (int k = 0; k < two.mixture.size(); ++k) {
    const auto i = static_cast<std::size_t>(k);
    EXPECT_DOUBLE_EQ(three.mixture.means[i](1), -40.0);
    EXPECT_DOUBLE_EQ(three.mixture.means[i](2), two.mixture.means[i](1));
    EXPECT_GT(three.mixture.covariances[i](1, 1), 0.0);
  }
  EXPECT_NO_THROW(three.mixture.Validate());
}

TEST(StillAxesTest, AnUpdateWithTheStillAxisStaysStable) {
  const Demonstrations planar = Planar();
  const Demonstrations first = WithStillAxis(planar, 2, 250.0, 0.0);
  core::FitOptions options;
  const core::FitResult fit = core::FitModel(first, options);
  ASSERT_EQ(fit.summary.termination, core::FitTermination::kStable) << fit.summary.message;
  const core::LearnerState state = core::StartLearner(fit, options);
  const std::vector<int> one = {1};
  const Demonstrations batch = WithStillAxis(planar.Select(one), 2, 250.0, 0.0);
  const core::UpdateResult r = core::Update(state, batch);
  ASSERT_EQ(r.summary.termination, core::UpdateTermination::kUpdated) << r.summary.message;
  EXPECT_TRUE(core::CheckStability(r.state.model.params).stable);
  EXPECT_EQ(r.state.model.params.dim(), 3);
  const core::Metrics m = core::ComputeMetrics(core::LpvDs(r.state.model.params), first);
  EXPECT_DOUBLE_EQ(m.converged_fraction, 1.0);
}

TEST(StillAxesTest, NothingMovingIsRefusedInTheUsersTerms) {
  Trajectory t;
  t.time = Eigen::VectorXd::LinSpaced(10, 0.0, 1.0);
  t.position = Eigen::MatrixXd::Constant(2, 10, 3.0);
  t.velocity = Eigen::MatrixXd::Zero(2, 10);
  const Demonstrations still({t});
  try {
    core::FitModel(still, core::FitOptions{});
    ADD_FAILURE() << "no error";
  } catch (const core::InvalidArgument& e) {
    EXPECT_THAT(e.what(), HasSubstr("the demonstrations do not move"));
  }
}

}  // namespace
}  // namespace attractor
