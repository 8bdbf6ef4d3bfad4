// Tests of incremental learning (incremental.hpp): stability after every update, disjoint batches
// add components and leave the old ones untouched, repeated batches merge, one-to-one matching,
// rejections (attractor, dimension, options, states), the learner state's storage.

#include "attractor/learning/incremental.hpp"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <Eigen/Eigenvalues>
#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <memory>
#include <nlohmann/json.hpp>
#include <random>
#include <string>
#include <vector>

#include "attractor/learning/gaussian.hpp"
#include "attractor/learning/metrics.hpp"
#include "attractor/learning/pipeline.hpp"
#include "attractor/learning/stop.hpp"
#include "attractor/model/demonstrations.hpp"
#include "attractor/model/error.hpp"
#include "attractor/model/lpvds.hpp"
#include "attractor/model/model_io.hpp"
#include "datasets.hpp"
#include "exception_message.hpp"

namespace attractor::core {
namespace {

using ::testing::HasSubstr;

// A demonstration along the polyline `waypoints` (the last one is where it ends) at constant
// speed, `samples` samples; velocities by finite differences.
Trajectory Polyline(int id, const std::vector<Eigen::Vector2d>& waypoints, int samples,
                    double speed = 20.0) {
  std::vector<double> cum{0.0};
  for (size_t i = 1; i < waypoints.size(); ++i) {
    cum.push_back(cum.back() + (waypoints[i] - waypoints[i - 1]).norm());
  }
  const double length = cum.back();
  Trajectory t;
  t.id = id;
  t.time.resize(samples);
  t.position.resize(2, samples);
  size_t seg = 1;
  for (int s = 0; s < samples; ++s) {
    const double d = length * s / (samples - 1);
    while (seg + 1 < waypoints.size() && d > cum[seg]) ++seg;
    const double u = (d - cum[seg - 1]) / (cum[seg] - cum[seg - 1]);
    t.position.col(s) = waypoints[seg - 1] + u * (waypoints[seg] - waypoints[seg - 1]);
    t.time(s) = d / speed;
  }
  t.position.col(samples - 1) = waypoints.back();
  t.velocity = DeriveVelocities(t.position, t.time);
  return t;
}

// Demonstrations in the left half of the workspace (x < 0), ending at the origin from the left.
Demonstrations LeftDemos(int first_id, int count, double offset = 0.0) {
  std::vector<Trajectory> out;
  for (int d = 0; d < count; ++d) {
    const double dy = 3.0 * d + offset;
    out.push_back(Polyline(
        first_id + d, {{-45.0, 25.0 + dy}, {-30.0, 32.0 + dy}, {-15.0, 0.0}, {0.0, 0.0}}, 200));
  }
  return Demonstrations(std::move(out));
}

// The mirror image: the right half (x > 0), ending at the origin from the right.
Demonstrations RightDemos(int first_id, int count) {
  std::vector<Trajectory> out;
  for (int d = 0; d < count; ++d) {
    const double dy = 3.0 * d;
    out.push_back(Polyline(first_id + d,
                           {{45.0, -25.0 - dy}, {30.0, -32.0 - dy}, {15.0, 0.0}, {0.0, 0.0}}, 200));
  }
  return Demonstrations(std::move(out));
}

FitOptions InitialFitOptions(StabilityVariant variant = StabilityVariant::kO1) {
  FitOptions o;
  o.optimize.variant = variant;
  o.subsample = 2;
  o.clustering.seed = 1;
  o.compute_train_metrics = false;
  return o;
}

UpdateOptions BatchOptions(std::uint64_t seed = 1) {
  UpdateOptions o;
  o.subsample = 2;
  o.clustering.seed = seed;
  return o;
}

LearnerState InitialState(const Demonstrations& demos,
                          StabilityVariant variant = StabilityVariant::kO1) {
  const FitOptions o = InitialFitOptions(variant);
  const FitResult fit = FitModel(demos, o);
  EXPECT_EQ(fit.summary.termination, FitTermination::kStable) << fit.summary.message;
  return StartLearner(fit, o);
}

// GAS evidence: the stability check, V_dot < 0 at seeded random points, and reproductions from
// seeded random starts that converge with V decreasing along the path.
void ExpectGloballyStable(const LearnerState& state, std::uint64_t seed) {
  const StabilityReport report = CheckStability(state.model.params);
  ASSERT_TRUE(report.stable) << report.message;
  const LpvDs model(state.model.params);
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> uni(-80.0, 80.0);
  const Eigen::VectorXd& xs = state.model.params.attractor;
  for (int i = 0; i < 500; ++i) {
    const Eigen::VectorXd x = xs + Eigen::Vector2d(uni(rng), uni(rng));
    EXPECT_LT(model.LyapunovDerivative(x), 0.0) << "at " << x.transpose();
  }
  SimulationOptions so;
  so.tolerance = 0.5;
  for (int i = 0; i < 6; ++i) {
    const Eigen::VectorXd x0 = xs + Eigen::Vector2d(uni(rng), uni(rng));
    const Reproduction r = Simulate(model, x0, so);
    EXPECT_TRUE(r.converged) << "from " << x0.transpose() << ": final distance "
                             << r.final_distance;
    double v_prev = model.Lyapunov(r.path.col(0));
    for (Eigen::Index c = 10; c < r.path.cols(); c += 10) {
      const double v = model.Lyapunov(r.path.col(c));
      EXPECT_LE(v, v_prev * (1.0 + 1e-9))
          << "V increased at step " << c << " from " << x0.transpose();
      v_prev = v;
    }
  }
}

void ExpectSameComponent(const LpvDsParameters& a, int ka, const LpvDsParameters& b, int kb) {
  const auto sa = static_cast<size_t>(ka);
  const auto sb = static_cast<size_t>(kb);
  EXPECT_EQ(a.mixture.means[sa], b.mixture.means[sb]) << "component " << ka;
  EXPECT_EQ(a.mixture.covariances[sa], b.mixture.covariances[sb]) << "component " << ka;
  EXPECT_EQ(a.a[sa], b.a[sb]) << "component " << ka;
  EXPECT_EQ(a.b[sa], b.b[sb]) << "component " << ka;
}

Mixture OneGaussian(const std::vector<Eigen::Vector2d>& means, double var) {
  Mixture m;
  m.priors = Eigen::VectorXd::Constant(static_cast<Eigen::Index>(means.size()),
                                       1.0 / static_cast<double>(means.size()));
  for (const Eigen::Vector2d& mu : means) {
    m.means.emplace_back(mu);
    m.covariances.emplace_back(var * Eigen::Matrix2d::Identity());
  }
  return m;
}

template <typename Fn>
std::string MessageOf(Fn&& fn) {
  try {
    fn();
  } catch (const Error& e) {
    return e.what();
  }
  return "(no exception)";
}

// ---- Stopping early ----

TEST(StopToken, ReasonsAndBudgets) {
  EXPECT_FALSE(StopToken().stop_requested());
  EXPECT_EQ(StopToken().reason(), "");
  auto flag = std::make_shared<std::atomic<bool>>(false);
  const StopToken token(flag);
  const StopToken budgeted = token.WithBudget(3600.0);
  EXPECT_FALSE(budgeted.stop_requested());
  flag->store(true);
  EXPECT_TRUE(budgeted.cancelled());  // copies share the flag
  EXPECT_EQ(budgeted.reason(), "cancelled");
  EXPECT_THROW(StopToken().WithBudget(0.0), InvalidArgument);
  EXPECT_THROW(StopToken().WithBudget(std::nan("")), InvalidArgument);
}

TEST(StopToken, AStoppedFitOrUpdateFailsWithTheReasonAndChangesNothing) {
  auto flag = std::make_shared<std::atomic<bool>>(true);  // raised before the start
  FitOptions fit = InitialFitOptions();
  fit.stop = StopToken(flag);
  const FitResult stopped = FitModel(LeftDemos(0, 2), fit);
  EXPECT_EQ(stopped.summary.termination, FitTermination::kFailed);
  EXPECT_EQ(stopped.summary.stopped, "cancelled");
  EXPECT_EQ(stopped.summary.message, "stopped: cancelled");

  // A spent budget: the reason names it.
  FitOptions spent = InitialFitOptions();
  spent.stop = StopToken().WithBudget(1e-9);
  const FitResult late = FitModel(LeftDemos(0, 2), spent);
  EXPECT_EQ(late.summary.termination, FitTermination::kFailed);
  EXPECT_THAT(late.summary.stopped, ::testing::HasSubstr("time budget of 1e-09 s exceeded"));

  const LearnerState state = InitialState(LeftDemos(0, 2));
  UpdateOptions update = BatchOptions(2);
  update.stop = StopToken(flag);
  const UpdateResult r = Update(state, RightDemos(10, 2), update);
  EXPECT_EQ(r.summary.termination, UpdateTermination::kFailed);
  EXPECT_EQ(r.summary.stopped, "cancelled");
  EXPECT_EQ(r.state.size(), state.size());
  EXPECT_EQ(r.state.batches_seen, state.batches_seen);
  // Without a stop the same update goes through.
  EXPECT_EQ(Update(state, RightDemos(10, 2), BatchOptions(2)).summary.termination,
            UpdateTermination::kUpdated);
}

// A budget that runs out while a long fit runs ends it early: the fit of 200,000 samples takes
// seconds (clustering, the O1 solve on every point, then the metrics); with a budget of 50 ms
// it returns stopped long before it would have finished (the check points are those a raised
// flag goes through).
TEST(StopToken, ABudgetSpentDuringALongFitStopsIt) {
  const Demonstrations big = LeftDemos(0, 4).Subsample(1);
  std::vector<Trajectory> dense;
  for (const Trajectory& t : big.trajectories()) {
    Trajectory d;
    d.id = t.id;
    const int n = 50000;
    d.time = Eigen::VectorXd::LinSpaced(n, t.time(0), t.time(t.time.size() - 1));
    d.position.resize(2, n);
    for (int i = 0; i < n; ++i) {
      const double u = static_cast<double>(i) / (n - 1) * (t.position.cols() - 1);
      const auto j = std::min<Eigen::Index>(static_cast<Eigen::Index>(u), t.position.cols() - 2);
      const double f = u - static_cast<double>(j);
      d.position.col(i) = (1 - f) * t.position.col(j) + f * t.position.col(j + 1);
    }
    d.velocity = DeriveVelocities(d.position, d.time);
    dense.push_back(std::move(d));
  }
  const Demonstrations demos(std::move(dense));
  FitOptions full = InitialFitOptions();
  full.subsample = 1;
  full.compute_train_metrics = true;
  const auto t0 = std::chrono::steady_clock::now();
  const FitResult done = FitModel(demos, full);
  const double uninterrupted =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  ASSERT_EQ(done.summary.termination, FitTermination::kStable) << done.summary.message;

  FitOptions stoppable = full;
  stoppable.stop = StopToken().WithBudget(0.05);
  const auto t1 = std::chrono::steady_clock::now();
  const FitResult stopped = FitModel(demos, stoppable);
  const double interrupted =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - t1).count();
  EXPECT_EQ(stopped.summary.stopped, "time budget of 0.05 s exceeded");
  EXPECT_EQ(stopped.summary.termination, FitTermination::kFailed);
  EXPECT_LT(interrupted, 0.5 * uninterrupted)
      << "stopped after " << interrupted << " s; the whole fit takes " << uninterrupted << " s";
}

// ---- Stability ----

TEST(IncrementalUpdate, EveryUpdateIsGloballyStable) {
  LearnerState state = InitialState(LeftDemos(0, 2));
  ExpectGloballyStable(state, 100);
  const std::vector<Demonstrations> batches{RightDemos(10, 2), LeftDemos(20, 2, 1.5),
                                            RightDemos(30, 1)};
  for (size_t b = 0; b < batches.size(); ++b) {
    const UpdateResult r = Update(state, batches[b], BatchOptions(b + 2));
    ASSERT_EQ(r.summary.termination, UpdateTermination::kUpdated) << r.summary.message;
    EXPECT_TRUE(r.summary.stable);
    EXPECT_EQ(r.summary.batch, static_cast<std::int64_t>(b + 1));
    EXPECT_EQ(r.state.batches_seen, static_cast<std::int64_t>(b + 2));
    EXPECT_EQ(r.summary.k_after, r.state.size());
    EXPECT_EQ(r.summary.k_after, r.summary.k_before + static_cast<int>(r.summary.added.size()) -
                                     static_cast<int>(r.summary.consolidated.size()));
    EXPECT_EQ(r.summary.k_batch,
              static_cast<int>(r.summary.added.size() + r.summary.merged.size()));
    EXPECT_NO_THROW(r.state.Validate());
    state = r.state;
    ExpectGloballyStable(state, 200 + b);
  }
}

TEST(IncrementalUpdate, PqlfModelKeepsItsPAndStaysStable) {
  const LearnerState state = InitialState(LeftDemos(0, 2), StabilityVariant::kO3);
  ASSERT_EQ(state.model.params.lyapunov, LyapunovType::kPqlf);
  const UpdateResult r = Update(state, RightDemos(10, 2), BatchOptions(2));
  ASSERT_EQ(r.summary.termination, UpdateTermination::kUpdated) << r.summary.message;
  ASSERT_FALSE(r.summary.added.empty());
  EXPECT_EQ(r.state.model.params.lyapunov, LyapunovType::kPqlf);
  EXPECT_EQ(r.state.model.params.p, state.model.params.p);
  EXPECT_EQ(r.summary.optimize.variant_used, StabilityVariant::kO3);
  // Every component, old and new, is certified by the same P.
  const Eigen::MatrixXd& p = r.state.model.params.p;
  for (const Eigen::MatrixXd& a : r.state.model.params.a) {
    const Eigen::MatrixXd s = a.transpose() * p + p * a;
    EXPECT_LE(Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd>(s).eigenvalues().maxCoeff(),
              -r.state.model.params.stability_margin);
  }
  ExpectGloballyStable(r.state, 7);
}

TEST(IncrementalUpdate, KeepsTheModelsOwnMarginWhateverTheBatchsRate) {
  // The initial fit resolves its margin from its data (relative by default); an update must keep
  // that eps, not resolve a new one from the batch (here 4 times faster, so a relative margin
  // would be 4 times larger) nor take the options' relative factor.
  for (const StabilityVariant variant : {StabilityVariant::kO1, StabilityVariant::kO3}) {
    SCOPED_TRACE(std::string(ToString(variant)));
    const Demonstrations initial = LeftDemos(0, 2);
    const LearnerState state = InitialState(initial, variant);
    const double eps = state.model.params.stability_margin;
    const Eigen::VectorXd& xs = state.model.params.attractor;
    OptimizeOptions defaults;
    EXPECT_NEAR(
        eps, ResolveStabilityMargin(defaults, Flatten(initial.AlignEndpoints(xs).Subsample(2)), xs),
        1e-12 * eps);
    std::vector<Trajectory> fast;
    for (int d = 0; d < 2; ++d) {
      const double dy = 3.0 * d;
      fast.push_back(Polyline(
          10 + d, {{45.0, -25.0 - dy}, {30.0, -32.0 - dy}, {15.0, 0.0}, {0.0, 0.0}}, 200, 80.0));
    }
    const Demonstrations batch(std::move(fast));
    const double batch_eps = ResolveStabilityMargin(defaults, Flatten(batch.Subsample(2)), xs);
    ASSERT_GT(batch_eps, 2.0 * eps);  // a margin resolved on the batch would differ
    UpdateOptions o = BatchOptions(2);
    o.optimize.relative_stability_margin = 0.3;  // ignored: the model's eps is kept
    const UpdateResult r = Update(state, batch, o);
    ASSERT_EQ(r.summary.termination, UpdateTermination::kUpdated) << r.summary.message;
    ASSERT_TRUE(r.summary.optimized);
    EXPECT_EQ(r.state.model.params.stability_margin, eps);
    EXPECT_EQ(r.summary.optimize.stability_margin, eps);
    EXPECT_LE(r.summary.stability.worst, -eps);
    ExpectGloballyStable(r.state, 11);
  }
}

// ---- Disjoint and repeated batches ----

TEST(IncrementalUpdate, DisjointBatchAddsComponentsAndKeepsOldOnesUnchanged) {
  // The KL merge alone: the consolidation may merge the appended components among themselves
  // (its own tests below).
  const LearnerState state = InitialState(LeftDemos(0, 3));
  const int k0 = state.size();
  UpdateOptions o = BatchOptions(2);
  o.consolidate = false;
  const UpdateResult r = Update(state, RightDemos(10, 3), o);
  ASSERT_EQ(r.summary.termination, UpdateTermination::kUpdated) << r.summary.message;
  const UpdateSummary& s = r.summary;
  EXPECT_TRUE(s.merged.empty());
  EXPECT_EQ(static_cast<int>(s.added.size()), s.k_batch);
  EXPECT_EQ(s.k_after, k0 + s.k_batch);
  ASSERT_EQ(static_cast<int>(s.kept.size()), k0);
  for (const AddedComponent& a : s.added) {
    EXPECT_GE(a.nearest_kl, 1.0);
    EXPECT_THAT(a.reason, HasSubstr("no existing component within tau"));
  }
  for (const KeptComponent& k : s.kept) EXPECT_THAT(k.reason, HasSubstr("no batch component"));
  // The old components' Gaussians and DS parameters are bit-for-bit the old ones; only their
  // priors change (counts over the larger total).
  const LpvDsParameters& before = state.model.params;
  const LpvDsParameters& after = r.state.model.params;
  const double total = r.state.total_points();
  for (int k = 0; k < k0; ++k) {
    ExpectSameComponent(after, k, before, k);
    EXPECT_EQ(r.state.components[static_cast<size_t>(k)], state.components[static_cast<size_t>(k)]);
    EXPECT_NEAR(after.mixture.priors(k), state.components[static_cast<size_t>(k)].n / total, 1e-15);
  }
  for (int k = k0; k < s.k_after; ++k) {
    EXPECT_EQ(r.state.components[static_cast<size_t>(k)].created_batch, 1);
    EXPECT_EQ(r.state.components[static_cast<size_t>(k)].last_merged_batch, -1);
  }
  EXPECT_NEAR(after.mixture.priors.sum(), 1.0, 1e-12);
  EXPECT_TRUE(s.optimized);
  EXPECT_EQ(s.optimize.fixed_components, k0);
  // The model now covers the right half too: reproductions from the new demos' starts converge.
  const LpvDs model(after);
  const Demonstrations right = RightDemos(10, 3);
  for (const Trajectory& t : right.trajectories()) {
    EXPECT_TRUE(Simulate(model, t.position.col(0)).converged);
  }
}

TEST(IncrementalUpdate, RepeatedBatchMergesInsteadOfAdding) {
  const Demonstrations demos = LeftDemos(0, 3);
  const LearnerState state = InitialState(demos);
  const int k0 = state.size();
  // The same demonstrations, clustered with the same seed: every batch component is an
  // existing one.
  UpdateOptions o = BatchOptions(1);
  o.consolidate = false;
  const UpdateResult r = Update(state, demos, o);
  ASSERT_EQ(r.summary.termination, UpdateTermination::kUpdated) << r.summary.message;
  const UpdateSummary& s = r.summary;
  EXPECT_EQ(s.k_after, k0);
  EXPECT_EQ(s.k_batch, k0);
  EXPECT_TRUE(s.added.empty());
  EXPECT_TRUE(s.kept.empty());
  ASSERT_EQ(static_cast<int>(s.merged.size()), k0);
  EXPECT_FALSE(s.optimized);  // nothing new: the A_k stay, no solve
  for (const MergedComponent& mc : s.merged) {
    EXPECT_LT(std::min(mc.kl_forward, mc.kl_backward), 1e-9);
    EXPECT_EQ(mc.model_index, mc.batch_index);
    const ComponentRecord& rec = r.state.components[static_cast<size_t>(mc.model_index)];
    EXPECT_NEAR(rec.n, mc.n_before + mc.n_batch, 1e-9);
    EXPECT_EQ(rec.created_batch, 0);
    EXPECT_EQ(rec.last_merged_batch, 1);
  }
  for (int k = 0; k < k0; ++k) {
    EXPECT_EQ(r.state.model.params.a[static_cast<size_t>(k)],
              state.model.params.a[static_cast<size_t>(k)]);
    // Merging a Gaussian with itself leaves it (up to rounding).
    EXPECT_TRUE(r.state.model.params.mixture.means[static_cast<size_t>(k)].isApprox(
        state.model.params.mixture.means[static_cast<size_t>(k)], 1e-12));
    EXPECT_TRUE(r.state.model.params.mixture.covariances[static_cast<size_t>(k)].isApprox(
        state.model.params.mixture.covariances[static_cast<size_t>(k)], 1e-9));
  }
  EXPECT_NO_THROW(r.state.Validate());
  ExpectGloballyStable(r.state, 11);
}

TEST(IncrementalUpdate, RepeatedDemonstrationsClusteredAgainMergeAlmostEverything) {
  // The same demonstrations clustered with other seeds: the sampler may cut a segment elsewhere,
  // and such a component (KL just above tau) is added, but nearly everything merges, whereas a
  // disjoint batch adds all its components (previous tests).
  const Demonstrations demos = LeftDemos(0, 3);
  const LearnerState state = InitialState(demos);
  int merged = 0, added = 0;
  for (std::uint64_t seed = 2; seed <= 7; ++seed) {
    UpdateOptions o = BatchOptions(seed);
    o.consolidate = false;  // the KL criterion alone
    const UpdateResult r = Update(state, demos, o);
    ASSERT_EQ(r.summary.termination, UpdateTermination::kUpdated) << r.summary.message;
    EXPECT_LE(r.summary.k_after, state.size() + 1) << "seed " << seed << ": " << r.summary.message;
    EXPECT_GE(static_cast<int>(r.summary.merged.size()), r.summary.k_batch - 1)
        << "seed " << seed << ": " << r.summary.message;
    EXPECT_NEAR(r.state.total_points(), state.total_points() + r.summary.n_points_clustered, 1e-6);
    merged += static_cast<int>(r.summary.merged.size());
    added += static_cast<int>(r.summary.added.size());
  }
  EXPECT_GE(merged, 6 * added);
}

TEST(IncrementalUpdate, MergedComponentsCombineTheirStatisticsExactly) {
  // The merged record must be the statistics of the union of the old points and the batch
  // component's points, computed here independently with raw moments (SufficientStats).
  const Demonstrations demos = LeftDemos(0, 3);
  const LearnerState state = InitialState(demos);
  const Demonstrations batch = LeftDemos(0, 3, 0.5);
  UpdateOptions o = BatchOptions(4);
  o.consolidate = false;  // the KL merge alone (consolidation has its own tests)
  const UpdateResult r = Update(state, batch, o);
  ASSERT_EQ(r.summary.termination, UpdateTermination::kUpdated) << r.summary.message;
  ASSERT_FALSE(r.summary.merged.empty());
  // The batch is clustered at the model's data-budget spacing: the same points here.
  const PointSet all_points = Flatten(batch.AlignEndpoints(Eigen::Vector2d::Zero()).Subsample(2));
  ClusteringOptions co = o.clustering;
  ASSERT_TRUE(state.model.metadata.clustering_spacing.has_value());
  co.budget.spacing = *state.model.metadata.clustering_spacing;
  const ClusterResult cluster = Cluster(all_points, co);
  ASSERT_EQ(cluster.mixture.size(), r.summary.k_batch);
  const PointSet points = SelectPoints(all_points, cluster.clustered);
  std::vector<int> labels;
  for (int i : cluster.clustered) labels.push_back(cluster.labels[static_cast<size_t>(i)]);
  for (const MergedComponent& mc : r.summary.merged) {
    const ComponentRecord& before = state.components[static_cast<size_t>(mc.model_index)];
    SufficientStats u(2);
    u.n = before.n;
    u.sum = before.n * before.mean;
    u.outer = before.scatter + before.n * before.mean * before.mean.transpose();
    for (int i = 0; i < points.size(); ++i) {
      if (labels[static_cast<size_t>(i)] == mc.batch_index) u.Add(points.position.col(i));
    }
    const ComponentRecord& after = r.state.components[static_cast<size_t>(mc.model_index)];
    EXPECT_NEAR(after.n, u.n, 1e-9);
    EXPECT_NEAR(mc.n_batch, u.n - before.n, 1e-9);
    EXPECT_TRUE(after.mean.isApprox(u.Mean(), 1e-10)) << after.mean << " vs " << u.Mean();
    EXPECT_TRUE(after.scatter.isApprox(u.Scatter(), 1e-8)) << after.scatter << "\nvs\n"
                                                           << u.Scatter();
    // The mixture's Gaussian is the count-weighted moment match of the two.
    const auto [mu, cov] =
        MomentMatch(before.n, state.model.params.mixture.means[static_cast<size_t>(mc.model_index)],
                    state.model.params.mixture.covariances[static_cast<size_t>(mc.model_index)],
                    mc.n_batch, cluster.mixture.means[static_cast<size_t>(mc.batch_index)],
                    cluster.mixture.covariances[static_cast<size_t>(mc.batch_index)]);
    EXPECT_TRUE(r.state.model.params.mixture.means[static_cast<size_t>(mc.model_index)].isApprox(
        mu, 1e-12));
    EXPECT_TRUE(
        r.state.model.params.mixture.covariances[static_cast<size_t>(mc.model_index)].isApprox(
            cov, 1e-12));
  }
}

TEST(IncrementalUpdate, ReestimatingMergedComponentsIsAnOption) {
  const Demonstrations demos = LeftDemos(0, 3);
  const LearnerState state = InitialState(demos);
  UpdateOptions o = BatchOptions(1);
  o.reestimate_merged = true;
  const UpdateResult r = Update(state, LeftDemos(0, 3, 0.5), o);
  ASSERT_EQ(r.summary.termination, UpdateTermination::kUpdated) << r.summary.message;
  ASSERT_FALSE(r.summary.merged.empty());
  EXPECT_TRUE(r.summary.optimized);
  int fixed = 0;
  for (const KeptComponent& k : r.summary.kept) {
    ExpectSameComponent(r.state.model.params, k.model_index, state.model.params, k.model_index);
    ++fixed;
  }
  EXPECT_EQ(r.summary.optimize.fixed_components, fixed);
  for (const MergedComponent& mc : r.summary.merged) EXPECT_TRUE(mc.a_reestimated);
  ExpectGloballyStable(r.state, 13);
}

TEST(IncrementalUpdate, UsesOnlyTheNewBatch) {
  LearnerState state = InitialState(LeftDemos(0, 3));
  const Demonstrations batch = RightDemos(10, 1);
  const UpdateResult r = Update(state, batch, BatchOptions(2));
  ASSERT_EQ(r.summary.termination, UpdateTermination::kUpdated) << r.summary.message;
  const int expected_points = Flatten(batch.Subsample(2)).size();
  EXPECT_EQ(r.summary.n_points, expected_points);
  // The clustering sees the data budget's points of the batch alone; the solve sees them all.
  EXPECT_EQ(r.summary.cluster.n_input_points, expected_points);
  EXPECT_EQ(r.summary.cluster.n_points, r.summary.n_points_clustered);
  EXPECT_LT(r.summary.n_points_clustered, expected_points);
  EXPECT_EQ(r.summary.optimize.points, expected_points);
}

TEST(IncrementalUpdate, IsDeterministic) {
  const LearnerState state = InitialState(LeftDemos(0, 2));
  const UpdateResult a = Update(state, RightDemos(10, 2), BatchOptions(3));
  const UpdateResult b = Update(state, RightDemos(10, 2), BatchOptions(3));
  ASSERT_EQ(a.summary.termination, UpdateTermination::kUpdated);
  EXPECT_EQ(a.state.components, b.state.components);
  EXPECT_EQ(a.state.model.params.a, b.state.model.params.a);
  EXPECT_EQ(a.state.model.params.mixture.priors, b.state.model.params.mixture.priors);
}

// ---- Consolidation ----

// Demonstrations of one motion (a polyline with two turns), each a little offset and bent.
Demonstrations OneMotionDemo(int id) {
  const double dy = 1.3 * (id % 5) - 2.5;
  const double bend = 2.0 * ((id * 7) % 3) - 2.0;
  std::vector<Trajectory> out;
  out.push_back(Polyline(
      id, {{-45.0, 25.0 + dy}, {-30.0, 32.0 + dy + bend}, {-15.0, 4.0 + bend}, {0.0, 0.0}}, 300));
  return Demonstrations(std::move(out));
}

TEST(Consolidation, OneDemoBatchesStayAsCompactAsARefit) {
  const FitOptions o = InitialFitOptions();
  LearnerState state = InitialState(OneMotionDemo(0));
  std::vector<Trajectory> all = OneMotionDemo(0).trajectories();
  int consolidated = 0;
  for (int b = 1; b < 7; ++b) {
    const Demonstrations batch = OneMotionDemo(b);
    const UpdateResult r = Update(state, batch, BatchOptions(static_cast<std::uint64_t>(b + 1)));
    ASSERT_EQ(r.summary.termination, UpdateTermination::kUpdated) << r.summary.message;
    EXPECT_TRUE(r.summary.stable);
    EXPECT_NO_THROW(r.state.Validate());
    EXPECT_NEAR(r.state.total_points(), state.total_points() + r.summary.n_points_clustered, 1e-6);
    consolidated += static_cast<int>(r.summary.consolidated.size());
    state = r.state;
    all.push_back(batch[0]);
  }
  EXPECT_GT(consolidated, 0);
  const FitResult refit = FitModel(Demonstrations(all), o);
  ASSERT_EQ(refit.summary.termination, FitTermination::kStable);
  EXPECT_LE(state.size(), 1.3 * refit.parameters.size())
      << "incremental K " << state.size() << " vs refit K " << refit.parameters.size();
  // Without the consolidation the same batches leave a larger model.
  LearnerState plain = InitialState(OneMotionDemo(0));
  for (int b = 1; b < 7; ++b) {
    UpdateOptions u = BatchOptions(static_cast<std::uint64_t>(b + 1));
    u.consolidate = false;
    const UpdateResult r = Update(plain, OneMotionDemo(b), u);
    ASSERT_EQ(r.summary.termination, UpdateTermination::kUpdated) << r.summary.message;
    plain = r.state;
  }
  EXPECT_GT(plain.size(), state.size());
  ExpectGloballyStable(state, 17);
}

TEST(Consolidation, KeepsCountsAndDirectionsAndNeverMergesOpposingMotions) {
  // The batch crosses the old demonstrations' first stroke in the opposite direction (from
  // (-25, 30) back to (-48, 30), then down and right to x*): a consolidated component must never
  // hold both directions.
  const LearnerState state = InitialState(LeftDemos(0, 3));
  std::vector<Trajectory> back;
  for (int d = 0; d < 2; ++d) {
    const double dy = 2.0 * d;
    back.push_back(Polyline(
        30 + d, {{-25.0, 29.0 + dy}, {-48.0, 30.0 + dy}, {-40.0, -10.0 - dy}, {0.0, 0.0}}, 300));
  }
  const Demonstrations batch(std::move(back));
  const UpdateResult r = Update(state, batch, BatchOptions(3));
  ASSERT_EQ(r.summary.termination, UpdateTermination::kUpdated) << r.summary.message;
  for (const ConsolidatedComponent& c : r.summary.consolidated) {
    EXPECT_GT(c.cosine, 0.0);
    EXPECT_GT(c.log_bayes_factor, 0.0);
  }
  // Every component's points still move one way: a mean resultant length well above what a
  // mix of opposite directions gives.
  for (const ComponentRecord& rec : r.state.components) {
    EXPECT_GT(rec.direction.norm() / rec.n, 0.5) << "a component mixes opposing motions";
  }
  // Counts and direction sums are conserved: the old ones plus the batch's clustered points.
  Eigen::VectorXd before = Eigen::VectorXd::Zero(2);
  for (const ComponentRecord& rec : state.components) before += rec.direction;
  Eigen::VectorXd after = Eigen::VectorXd::Zero(2);
  for (const ComponentRecord& rec : r.state.components) after += rec.direction;
  const PointSet batch_points = Flatten(batch.AlignEndpoints(Eigen::Vector2d::Zero()).Subsample(2));
  ClusteringOptions co;
  co.budget.spacing = *state.model.metadata.clustering_spacing;
  const BudgetedPoints kept = ApplyDataBudget(batch_points, co.budget);
  Eigen::VectorXd batch_direction = Eigen::VectorXd::Zero(2);
  for (int i : kept.kept) {
    const Eigen::VectorXd v = batch_points.velocity.col(i);
    if (v.norm() > 0.0) batch_direction += v / v.norm();
  }
  EXPECT_TRUE(after.isApprox(before + batch_direction, 1e-9));
  EXPECT_NEAR(r.state.total_points(), state.total_points() + static_cast<double>(kept.kept.size()),
              1e-9);
  ExpectGloballyStable(r.state, 23);
}

TEST(Consolidation, MergesOfOldComponentsGetAFittedAAndMergesWithNewOnesTheBatchs) {
  const LearnerState state = InitialState(OneMotionDemo(0));
  bool old_only = false, with_new = false;
  LearnerState s = state;
  for (int b = 1; b < 5; ++b) {
    const UpdateResult r = Update(s, OneMotionDemo(b), BatchOptions(static_cast<std::uint64_t>(b)));
    ASSERT_EQ(r.summary.termination, UpdateTermination::kUpdated) << r.summary.message;
    for (const ConsolidatedComponent& c : r.summary.consolidated) {
      if (c.a_from_batch) {
        with_new = true;
      } else {
        old_only = true;
        EXPECT_TRUE(c.a_fitted) << "the fit of a merged component's A failed";
      }
    }
    // Every A_k meets the model's condition with its margin.
    const LpvDsParameters& p = r.state.model.params;
    for (const Eigen::MatrixXd& a : p.a) {
      EXPECT_LE(Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd>(a + a.transpose())
                    .eigenvalues()
                    .maxCoeff(),
                -p.stability_margin * (1.0 - 1e-9));
    }
    s = r.state;
  }
  EXPECT_TRUE(with_new || old_only);
}

// ---- Matching ----

TEST(MatchComponents, IsOneToOneWhenTwoBatchComponentsFitOneExisting) {
  const Mixture existing = OneGaussian({{0.0, 0.0}, {50.0, 0.0}}, 4.0);
  // Batch components 0 and 1 are both within tau of existing 0; 1 is closer.
  const Mixture batch = OneGaussian({{0.6, 0.0}, {0.2, 0.0}, {100.0, 0.0}}, 4.0);
  const ComponentMatching m = MatchComponents(existing, batch, 1.0);
  EXPECT_LT(m.kl_forward(0, 0), 1.0);
  EXPECT_LT(m.kl_forward(0, 1), 1.0);
  ASSERT_EQ(m.pairs.size(), 1u);
  EXPECT_EQ(m.pairs[0].existing, 0);
  EXPECT_EQ(m.pairs[0].batch, 1);
  EXPECT_EQ(m.batch_to_existing, (std::vector<int>{-1, 0, -1}));
  EXPECT_EQ(m.existing_to_batch, (std::vector<int>{1, -1}));
}

TEST(MatchComponents, IsOneToOneWhenOneBatchComponentFitsTwoExisting) {
  const Mixture existing = OneGaussian({{0.0, 0.0}, {0.5, 0.0}}, 4.0);
  const Mixture batch = OneGaussian({{0.4, 0.0}}, 4.0);
  const ComponentMatching m = MatchComponents(existing, batch, 1.0);
  ASSERT_EQ(m.pairs.size(), 1u);
  EXPECT_EQ(m.pairs[0].existing, 1);  // the closer one
  EXPECT_EQ(m.existing_to_batch, (std::vector<int>{-1, 0}));
}

TEST(MatchComponents, EitherDirectionBelowTauMatches) {
  // A wide and a narrow Gaussian with the same mean: KL(narrow || wide) is small, the reverse
  // large; the pair matches because one direction is below tau.
  Mixture existing = OneGaussian({{0.0, 0.0}}, 1.0);
  Mixture batch = OneGaussian({{0.0, 0.0}}, 2.5);
  const ComponentMatching m = MatchComponents(existing, batch, 1.0);
  ASSERT_EQ(m.pairs.size(), 1u);
  EXPECT_LT(m.pairs[0].kl_forward, 1.0);
  EXPECT_GT(m.pairs[0].kl_backward, m.pairs[0].kl_forward);
  // KL(N(0, I) || N(0, 2.5 I)) in 2-D = log 2.5 + 1/2.5 - 1.
  EXPECT_NEAR(m.pairs[0].kl_forward, std::log(2.5) + 1.0 / 2.5 - 1.0, 1e-12);
  EXPECT_TRUE(MatchComponents(existing, batch, 0.25).pairs.empty());
}

TEST(MatchComponents, RejectsBadTauAndMismatchedDimensions) {
  const Mixture a = OneGaussian({{0.0, 0.0}}, 1.0);
  EXPECT_THAT(MessageOf([&] { MatchComponents(a, a, 0.0); }),
              HasSubstr("tau = 0: must be finite and > 0"));
  Mixture b;
  b.priors = Eigen::VectorXd::Ones(1);
  b.means.emplace_back(Eigen::Vector3d::Zero());
  b.covariances.emplace_back(Eigen::Matrix3d::Identity());
  EXPECT_THAT(MessageOf([&] { MatchComponents(a, b, 1.0); }),
              HasSubstr("the existing mixture has dimension 2, the batch mixture 3"));
}

// ---- Rejections ----

TEST(IncrementalUpdate, RejectsBatchWithAnotherAttractor) {
  const LearnerState state = InitialState(LeftDemos(0, 2));
  // The same shapes moved by (5, 5): their attractor is 7.1 from the origin, the tolerance 2%
  // of a ~60-unit diagonal.
  const Demonstrations right = RightDemos(10, 2);
  std::vector<Trajectory> moved;
  for (Trajectory t : right.trajectories()) {
    t.position.colwise() += Eigen::Vector2d(5.0, 5.0);
    moved.push_back(t);
  }
  const std::string msg = MessageOf([&] { Update(state, Demonstrations(moved), BatchOptions()); });
  EXPECT_THAT(msg,
              HasSubstr("the batch's attractor (5, 5) is 7.07106781187 from the model's (0, 0)"));
  EXPECT_THAT(msg, HasSubstr("UpdateOptions.attractor_tolerance = 0.02"));
  // A shift inside the tolerance is accepted (and aligned away).
  std::vector<Trajectory> nudged;
  for (Trajectory t : right.trajectories()) {
    t.position.colwise() += Eigen::Vector2d(0.3, 0.0);
    nudged.push_back(t);
  }
  const UpdateResult r = Update(state, Demonstrations(nudged), BatchOptions());
  EXPECT_EQ(r.summary.termination, UpdateTermination::kUpdated) << r.summary.message;
  EXPECT_NEAR(r.summary.attractor_offset, 0.3, 1e-12);
}

TEST(IncrementalUpdate, RejectsBatchOfAnotherDimension) {
  const LearnerState state = InitialState(LeftDemos(0, 2));
  Trajectory t;
  t.id = 0;
  t.time = Eigen::VectorXd::LinSpaced(10, 0.0, 1.0);
  t.position = Eigen::MatrixXd::Random(3, 10);
  t.velocity = Eigen::MatrixXd::Random(3, 10);
  const std::string msg = MessageOf([&] { Update(state, Demonstrations({t}), BatchOptions()); });
  EXPECT_THAT(msg, HasSubstr("the batch has dimension 3, the model has 2"));
  EXPECT_THAT(MessageOf([&] { Update(state, Demonstrations(), BatchOptions()); }),
              HasSubstr("the batch has no demonstration"));
}

TEST(IncrementalUpdate, RejectsInvalidOptions) {
  const LearnerState state = InitialState(LeftDemos(0, 2));
  const Demonstrations batch = RightDemos(10, 1);
  UpdateOptions o;
  o.tau = -1.0;
  EXPECT_THAT(MessageOf([&] { Update(state, batch, o); }),
              HasSubstr("UpdateOptions.tau = -1: must be finite and > 0"));
  o = UpdateOptions{};
  o.subsample = 0;
  EXPECT_THAT(MessageOf([&] { Update(state, batch, o); }),
              HasSubstr("UpdateOptions.subsample = 0: must be >= 1"));
  o = UpdateOptions{};
  o.attractor_tolerance = 0.0;
  EXPECT_THAT(MessageOf([&] { Update(state, batch, o); }),
              HasSubstr("UpdateOptions.attractor_tolerance = 0: must be in (0, 1]"));
  o = UpdateOptions{};
  o.clustering.pcgmm.alpha = -1.0;
  EXPECT_THAT(MessageOf([&] { Update(state, batch, o); }), HasSubstr("alpha"));
  o = UpdateOptions{};
  o.optimize.ridge = -1.0;
  EXPECT_THAT(MessageOf([&] { Update(state, batch, o); }), HasSubstr("ridge"));
}

TEST(LearnerState, ValidateNamesTheBrokenRule) {
  const LearnerState good = InitialState(LeftDemos(0, 2));
  EXPECT_NO_THROW(good.Validate());
  LearnerState s = good;
  s.components.pop_back();
  EXPECT_THAT(MessageOf([&] { s.Validate(); }),
              HasSubstr("LearnerState.components has " + std::to_string(good.size() - 1) +
                        " records, expected K = " + std::to_string(good.size())));
  s = good;
  s.components[0].n *= 2.0;
  EXPECT_THAT(MessageOf([&] { s.Validate(); }), HasSubstr("priors must be the counts"));
  s = good;
  s.components[0].n = -1.0;
  EXPECT_THAT(MessageOf([&] { s.Validate(); }),
              HasSubstr("LearnerState.components[0].n = -1: must be finite and > 0"));
  s = good;
  s.components[0].scatter(0, 1) += 1.0;
  EXPECT_THAT(MessageOf([&] { s.Validate(); }),
              HasSubstr("LearnerState.components[0].scatter is not symmetric"));
  s = good;
  s.components[0].scatter = -s.components[0].scatter;
  EXPECT_THAT(MessageOf([&] { s.Validate(); }), HasSubstr("must be positive semidefinite"));
  s = good;
  s.components[0].mean = Eigen::VectorXd::Zero(3);
  EXPECT_THAT(MessageOf([&] { s.Validate(); }),
              HasSubstr("LearnerState.components[0].mean has size 3, expected M = 2"));
  s = good;
  s.components[0].created_batch = 1;
  EXPECT_THAT(MessageOf([&] { s.Validate(); }),
              HasSubstr("created_batch = 1: must be in [0, batches_seen = 1)"));
  s = good;
  s.components[0].last_merged_batch = 0;
  EXPECT_THAT(MessageOf([&] { s.Validate(); }), HasSubstr("last_merged_batch = 0"));
  s = good;
  s.batches_seen = 0;
  EXPECT_THAT(MessageOf([&] { s.Validate(); }),
              HasSubstr("LearnerState.batches_seen = 0: must be >= 1"));
  s = good;
  s.model.params.a[0] = Eigen::Matrix2d::Identity();  // unstable
  EXPECT_THAT(MessageOf([&] { s.Validate(); }), HasSubstr("LearnerState.model"));
}

TEST(StartLearner, RebuildsStatisticsFromTheModel) {
  const FitOptions o = InitialFitOptions();
  const Demonstrations demos = LeftDemos(0, 2);
  const FitResult fit = FitModel(demos, o);
  ASSERT_EQ(fit.summary.termination, FitTermination::kStable);
  const LearnerState s = StartLearner(fit, o);
  ASSERT_EQ(s.size(), fit.parameters.size());
  // The statistics are of the points clustered (the data budget's), not of all points fitted.
  EXPECT_LT(fit.summary.n_points_clustered, fit.summary.n_points);
  EXPECT_NEAR(s.total_points(), fit.summary.n_points_clustered, 1e-9);
  for (int k = 0; k < s.size(); ++k) {
    const ComponentRecord& r = s.components[static_cast<size_t>(k)];
    EXPECT_NEAR(r.n, fit.parameters.mixture.priors(k) * fit.summary.n_points_clustered, 1e-9);
    // PC-GMM priors are counts / N: the counts are integers.
    EXPECT_NEAR(r.n, std::round(r.n), 1e-9);
    EXPECT_EQ(r.mean, fit.parameters.mixture.means[static_cast<size_t>(k)]);
    EXPECT_TRUE(r.scatter.isApprox(
        (r.n - 1.0) * fit.parameters.mixture.covariances[static_cast<size_t>(k)], 1e-12));
    EXPECT_EQ(r.created_batch, 0);
    EXPECT_EQ(r.last_merged_batch, -1);
  }
  EXPECT_EQ(s.batches_seen, 1);
  EXPECT_EQ(s.model.metadata.n_points, static_cast<std::uint64_t>(fit.summary.n_points_clustered));
  ASSERT_TRUE(s.model.metadata.clustering_spacing.has_value());
  EXPECT_EQ(*s.model.metadata.clustering_spacing, fit.summary.cluster.budget_spacing);
  // Directions: the exact sums of the unit velocities of each component's clustered points.
  std::vector<Eigen::VectorXd> direction(static_cast<size_t>(s.size()), Eigen::VectorXd::Zero(2));
  for (int i : fit.clustered) {
    const Eigen::VectorXd v = fit.points.velocity.col(i);
    if (v.norm() > 0.0)
      direction[static_cast<size_t>(fit.labels[static_cast<size_t>(i)])] += v / v.norm();
  }
  for (int k = 0; k < s.size(); ++k) {
    EXPECT_TRUE(s.components[static_cast<size_t>(k)].direction.isApprox(
        direction[static_cast<size_t>(k)], 1e-12));
    EXPECT_LE(direction[static_cast<size_t>(k)].norm(),
              s.components[static_cast<size_t>(k)].n * (1.0 + 1e-12));
  }
  EXPECT_THAT(MessageOf([&] { StartLearner(s.model, 0.5); }),
              HasSubstr("StartLearner: n_points = 0.5: must be >= K"));
  FitResult failed = fit;
  failed.summary.termination = FitTermination::kUnstable;
  EXPECT_THAT(MessageOf([&] { StartLearner(failed, o); }),
              HasSubstr("the fit is unstable, expected a stable model"));
}

// ---- Storage ----

// A state with every kind of provenance: initial, merged and added components.
LearnerState UpdatedState() {
  const LearnerState s0 = InitialState(LeftDemos(0, 3));
  UpdateResult r = Update(s0, LeftDemos(0, 3, 0.5), BatchOptions(4));
  EXPECT_EQ(r.summary.termination, UpdateTermination::kUpdated) << r.summary.message;
  r = Update(r.state, RightDemos(10, 2), BatchOptions(5));
  EXPECT_EQ(r.summary.termination, UpdateTermination::kUpdated) << r.summary.message;
  EXPECT_FALSE(r.summary.added.empty());
  r.state.model.metadata.skill = "reach";
  r.state.model.metadata.version = 3;
  r.state.model.metadata.created_at_unix_ms = 1700000000123;
  return r.state;
}

void ExpectSameState(const LearnerState& a, const LearnerState& b) {
  EXPECT_EQ(a.components, b.components);
  EXPECT_EQ(a.batches_seen, b.batches_seen);
  EXPECT_EQ(a.fit_k, b.fit_k);
  EXPECT_EQ(a.fit_e_dot, b.fit_e_dot);
  EXPECT_EQ(a.model.metadata, b.model.metadata);
  const LpvDsParameters& p = a.model.params;
  const LpvDsParameters& q = b.model.params;
  EXPECT_EQ(p.mixture.priors, q.mixture.priors);
  EXPECT_EQ(p.mixture.means, q.mixture.means);
  EXPECT_EQ(p.mixture.covariances, q.mixture.covariances);
  EXPECT_EQ(p.a, q.a);
  EXPECT_EQ(p.b, q.b);
  EXPECT_EQ(p.attractor, q.attractor);
  EXPECT_EQ(p.lyapunov, q.lyapunov);
  EXPECT_EQ(p.p, q.p);
  EXPECT_EQ(p.stability_margin, q.stability_margin);
}

std::string TempPath(const std::string& name) {
  return (std::filesystem::path(::testing::TempDir()) / ("incremental_test_" + name)).string();
}

TEST(LearnerStateStorage, RoundTripsBitForBitInBothEncodings) {
  const LearnerState state = UpdatedState();
  bool merged = false, added = false;
  for (const ComponentRecord& r : state.components) {
    merged = merged || r.last_merged_batch == 1;
    added = added || r.created_batch == 2;
  }
  EXPECT_TRUE(merged);
  EXPECT_TRUE(added);
  ExpectSameState(ParseLearnerState(SerializeLearnerState(state)), state);
  ExpectSameState(LearnerStateFromJson(LearnerStateToJson(state)), state);
  for (const char* ext : {".pb", ".json"}) {
    const std::string path = TempPath(std::string("roundtrip") + ext);
    SaveLearnerState(state, path);
    ExpectSameState(LoadLearnerState(path), state);
    ExpectSameState(LoadLearner(path), state);
    std::filesystem::remove(path);
  }
  const nlohmann::json j = nlohmann::json::parse(LearnerStateToJson(state));
  EXPECT_EQ(j["format_version"], 2);
  EXPECT_GE(j["fit_k"], 1);
  EXPECT_EQ(j["batches_seen"], "3");  // int64 is a string in Protobuf's JSON mapping
  EXPECT_EQ(j["components"].size(), state.components.size());
  EXPECT_TRUE(j["components"][0].contains("scatter"));
}

TEST(LearnerStateStorage, StateWithoutDirectionsTakesThemFromTheModel) {
  // States written before directions were recorded have none: each is rebuilt as n_k times the
  // unit vector of A_k (mu_k - x*).
  const LearnerState state = UpdatedState();
  nlohmann::json j = nlohmann::json::parse(LearnerStateToJson(state));
  for (auto& c : j["components"]) c.erase("direction");
  const LearnerState read = LearnerStateFromJson(j.dump());
  const LpvDsParameters& p = read.model.params;
  for (int k = 0; k < read.size(); ++k) {
    const auto sk = static_cast<size_t>(k);
    const Eigen::VectorXd v = p.a[sk] * (p.mixture.means[sk] - p.attractor);
    EXPECT_TRUE(
        read.components[sk].direction.isApprox(read.components[sk].n * v / v.norm(), 1e-12));
  }
  // A direction of the wrong size, or longer than n unit vectors, is refused.
  j["components"][0]["direction"] = {{"data", {1.0}}};
  EXPECT_THAT(MessageOf([&] { LearnerStateFromJson(j.dump()); }),
              HasSubstr("components[0].direction has 1 values, expected M = 2"));
  j["components"][0]["direction"] = {{"data", {1e9, 0.0}}};
  EXPECT_THAT(MessageOf([&] { LearnerStateFromJson(j.dump()); }), HasSubstr("direction has norm"));
}

TEST(LearnerStateStorage, LoadLearnerAlsoReadsAModelFile) {
  const FitOptions o = InitialFitOptions();
  const FitResult fit = FitModel(LeftDemos(0, 2), o);
  ASSERT_EQ(fit.summary.termination, FitTermination::kStable);
  const LearnerState expected = StartLearner(fit, o);
  for (const char* ext : {".pb", ".json"}) {
    const std::string path = TempPath(std::string("model") + ext);
    SaveModel(expected.model, path);
    const LearnerState s = LoadLearner(path);
    // A model file has no exact directions: they are rebuilt from the A_k, as StartLearner does.
    const LearnerState from_model =
        StartLearner(expected.model, static_cast<double>(expected.model.metadata.n_points));
    EXPECT_EQ(s.components, from_model.components);
    EXPECT_EQ(s.model.params.mixture.priors, expected.model.params.mixture.priors);
    // A model file is not a learner state, and says so.
    EXPECT_THAT(MessageOf([&] { LoadLearnerState(path); }), HasSubstr(path + ": "));
    ModelFile no_count = expected.model;
    no_count.metadata.n_points = 0;
    SaveModel(no_count, path);
    EXPECT_THAT(MessageOf([&] { LoadLearner(path); }), HasSubstr("the model has no n_points"));
    std::filesystem::remove(path);
  }
  EXPECT_THAT(MessageOf([&] { ParseLearnerState(SerializeModel(expected.model)); }),
              HasSubstr("format_version is missing"));
  EXPECT_THAT(MessageOf([&] { LoadLearner(TempPath("missing.pb")); }),
              HasSubstr("missing.pb: cannot open file"));
  EXPECT_THAT(MessageOf([&] { LoadLearner(TempPath("model.txt")); }), HasSubstr("use .pb or .bin"));
}

TEST(LearnerStateStorage, RejectsTruncatedCorruptAndInvalidStates) {
  const LearnerState state = UpdatedState();
  const std::string bytes = SerializeLearnerState(state);
  // Cut anywhere: a parse error, a missing format version, or a broken invariant.
  for (size_t cut = 0; cut < bytes.size(); cut += std::max<size_t>(1, bytes.size() / 97)) {
    EXPECT_THROW(ParseLearnerState(std::string_view(bytes).substr(0, cut)), DataError)
        << "cut at " << cut;
  }
  EXPECT_THAT(MessageOf([&] { ParseLearnerState("\xff\xff\xff", {}, "buf"); }),
              HasSubstr("buf: not a binary Protobuf attractor.v1.LearnerState"));
  nlohmann::json j = nlohmann::json::parse(LearnerStateToJson(state));
  j["components"][0]["n"] = -1.0;
  EXPECT_THAT(MessageOf([&] { LearnerStateFromJson(j.dump(), {}, "s.json"); }),
              HasSubstr("s.json: LearnerState.components[0].n = -1: must be finite and > 0"));
  j = nlohmann::json::parse(LearnerStateToJson(state));
  j["components"][1]["scatter"]["rows"] = 3;
  EXPECT_THAT(MessageOf([&] { LearnerStateFromJson(j.dump(), {}, "s.json"); }),
              HasSubstr("components[1].scatter is 3x2 with 4 values, expected 2x2 with 4"));
  j = nlohmann::json::parse(LearnerStateToJson(state));
  j["components"].erase(0);
  EXPECT_THAT(MessageOf([&] { LearnerStateFromJson(j.dump()); }),
              HasSubstr("records, expected K = "));
  j = nlohmann::json::parse(LearnerStateToJson(state));
  j["format_version"] = 3;
  EXPECT_THAT(MessageOf([&] { LearnerStateFromJson(j.dump()); }),
              HasSubstr("format_version 3 is newer than supported 2"));
  j = nlohmann::json::parse(LearnerStateToJson(state));
  j.erase("fit_k");  // written last from format 2: its absence is a state cut short
  EXPECT_THAT(MessageOf([&] { LearnerStateFromJson(j.dump(), {}, "s.json"); }),
              HasSubstr("s.json: fit_k is missing (0): must be >= 1 in format 2"));
  j = nlohmann::json::parse(LearnerStateToJson(state));
  j["surprise"] = 1;
  EXPECT_THAT(MessageOf([&] { LearnerStateFromJson(j.dump()); }),
              HasSubstr("not a Protobuf JSON attractor.v1.LearnerState"));
  j = nlohmann::json::parse(LearnerStateToJson(state));
  j["model"]["a"][0]["data"] = {1.0, 0.0, 0.0, 1.0};  // A_0 = I: unstable
  EXPECT_THAT(MessageOf([&] { LearnerStateFromJson(j.dump(), {}, "s.json"); }),
              HasSubstr("s.json: model: "));
  LearnerState bad = state;
  bad.batches_seen = 0;
  EXPECT_THAT(MessageOf([&] { SerializeLearnerState(bad); }),
              HasSubstr("LearnerState.batches_seen = 0: must be >= 1"));
}

TEST(LearnerStateStorage, AFormatOneStateMeasuresDriftFromWhereItIs) {
  const LearnerState state = UpdatedState();
  nlohmann::json j = nlohmann::json::parse(LearnerStateToJson(state));
  j["format_version"] = 1;
  j.erase("fit_k");
  j.erase("fit_e_dot");
  const LearnerState read = LearnerStateFromJson(j.dump());
  EXPECT_EQ(read.fit_k, state.size());
  EXPECT_FALSE(read.fit_e_dot.has_value());
  EXPECT_EQ(read.batches_seen, state.batches_seen);
}

// ---- Consolidation policy ----

TEST(ConsolidationPolicy, StartLearnerRecordsTheFullFitAndUpdatesKeepIt) {
  FitOptions o = InitialFitOptions();
  o.compute_train_metrics = true;
  const FitResult fit = FitModel(LeftDemos(0, 3), o);
  ASSERT_EQ(fit.summary.termination, FitTermination::kStable);
  const LearnerState s0 = StartLearner(fit, o);
  EXPECT_EQ(s0.fit_k, fit.parameters.size());
  ASSERT_TRUE(s0.fit_e_dot.has_value());
  ASSERT_TRUE(fit.summary.train.has_value());
  EXPECT_EQ(*s0.fit_e_dot, fit.summary.train->e_dot);
  const UpdateResult r = Update(s0, RightDemos(10, 2), BatchOptions(5));
  ASSERT_EQ(r.summary.termination, UpdateTermination::kUpdated) << r.summary.message;
  EXPECT_GT(r.state.size(), s0.size());
  EXPECT_EQ(r.state.fit_k, s0.fit_k);
  EXPECT_EQ(r.state.fit_e_dot, s0.fit_e_dot);
  EXPECT_EQ(r.state.batches_seen, 2);
}

TEST(ConsolidationPolicy, SaysWhichThresholdIsPassedAndNothingBelowThem) {
  LearnerState s = UpdatedState();  // 2 updates since its fit
  const int k = s.size();
  s.fit_k = k;
  s.fit_e_dot = 0.1;
  ConsolidationPolicy p;
  p.every_updates = 3;
  p.max_k_ratio = 1.2;
  p.max_e_dot_ratio = 1.5;
  p.min_updates = 3;  // the ratios are not looked at after 2 updates ...
  s.fit_k = 1;
  EXPECT_EQ(ConsolidationReason(s, p, 1.9), "");
  p.min_updates = 2;  // ... and are from here on
  s.fit_k = k;
  EXPECT_EQ(ConsolidationReason(s, p, 0.149), "");
  EXPECT_EQ(ConsolidationReason(s, p), "");
  // Count.
  p.every_updates = 2;
  EXPECT_EQ(ConsolidationReason(s, p), "2 updates since the last full fit (every_updates 2)");
  p.every_updates = 0;
  EXPECT_EQ(ConsolidationReason(s, p), "");
  // K: above the ratio and by at least 2 components.
  s.fit_k = k - 1;  // K / fit_k may pass 1.2, but only one component more
  EXPECT_EQ(ConsolidationReason(s, p), "");
  ASSERT_GE(k, 3);
  s.fit_k = 1;
  EXPECT_EQ(ConsolidationReason(s, p),
            "K " + std::to_string(k) + " > 1.2 x 1 of the last full fit (max_k_ratio)");
  p.max_k_ratio = 0.0;
  EXPECT_EQ(ConsolidationReason(s, p), "");
  // e_dot: only when both are known.
  EXPECT_EQ(ConsolidationReason(s, p, 0.16),
            "training e_dot 0.1600 > 1.5 x 0.1000 of the last full fit (max_e_dot_ratio)");
  s.fit_e_dot.reset();
  EXPECT_EQ(ConsolidationReason(s, p, 0.9), "");
  p.max_e_dot_ratio = 0.0;
  EXPECT_FALSE(p.enabled());
}

// With a sample of the history every A_k is solved again on it and the batch: the old
// components' A_k move (they are fitted to the merged mixture), the model stays stable, and a
// history of another dimension is refused.
TEST(ConsolidationPolicy, AnUpdateWithHistorySolvesEveryAOnItAndTheBatch) {
  const LearnerState s0 = InitialState(LeftDemos(0, 3));
  UpdateOptions plain = BatchOptions(5);
  plain.consolidate = false;  // the old components keep their indices
  const UpdateResult without = Update(s0, RightDemos(10, 2), plain);
  ASSERT_EQ(without.summary.termination, UpdateTermination::kUpdated) << without.summary.message;
  UpdateOptions with = plain;
  with.history = LeftDemos(0, 3);
  const UpdateResult r = Update(s0, RightDemos(10, 2), with);
  ASSERT_EQ(r.summary.termination, UpdateTermination::kUpdated) << r.summary.message;
  ExpectGloballyStable(r.state, 11);
  bool moved = false;
  for (int k = 0; k < s0.size(); ++k) {
    const auto sk = static_cast<size_t>(k);
    EXPECT_EQ(without.state.model.params.a[sk], s0.model.params.a[sk]);  // the paper's update
    moved = moved || (r.state.model.params.a[sk] - s0.model.params.a[sk]).norm() > 1e-9;
  }
  EXPECT_TRUE(moved);
  EXPECT_LE(HistoryEdot(r.state, LeftDemos(0, 3)),
            HistoryEdot(without.state, LeftDemos(0, 3)) + 0.05);
  std::vector<Trajectory> three_d;
  const Demonstrations one = LeftDemos(0, 1);
  for (Trajectory t : one.trajectories()) {
    t.position.conservativeResize(3, Eigen::NoChange);
    t.position.row(2).setZero();
    t.velocity.conservativeResize(3, Eigen::NoChange);
    t.velocity.row(2).setZero();
    three_d.push_back(t);
  }
  with.history = Demonstrations(three_d);
  EXPECT_THAT(MessageOf([&] { Update(s0, RightDemos(10, 2), with); }),
              HasSubstr("UpdateOptions.history has dimension 3, the model has 2"));
  EXPECT_THAT(MessageOf([&] { HistoryEdot(s0, with.history); }),
              HasSubstr("HistoryEdot: the history has dimension 3, the model 2"));
  EXPECT_EQ(HistoryEdot(s0, Demonstrations()), 0.0);
}

TEST(ConsolidationPolicy, RejectsInvalidThresholdsNamingThem) {
  const LearnerState s = UpdatedState();
  ConsolidationPolicy p;
  p.every_updates = -1;
  EXPECT_THAT(MessageOf([&] { ConsolidationReason(s, p); }),
              HasSubstr("ConsolidationPolicy.every_updates = -1: must be >= 0"));
  p = {};
  p.max_k_ratio = 0.9;
  EXPECT_THAT(MessageOf([&] { p.Validate(); }),
              HasSubstr("ConsolidationPolicy.max_k_ratio = 0.9: must be 0 or > 1"));
  p = {};
  p.max_e_dot_ratio = std::nan("");
  EXPECT_THAT(MessageOf([&] { p.Validate(); }),
              HasSubstr("ConsolidationPolicy.max_e_dot_ratio = nan: must be 0 or > 1"));
  LearnerState bad = s;
  bad.fit_k = 0;
  EXPECT_THAT(MessageOf([&] { bad.Validate(); }),
              HasSubstr("LearnerState.fit_k = 0: must be >= 1"));
}

TEST(ConsolidationPolicy, ConsolidateRefitsInTheStatesOwnVariantAndStartsAFreshBaseline) {
  const LearnerState pqlf = InitialState(LeftDemos(0, 3), StabilityVariant::kO3);
  ASSERT_EQ(pqlf.model.params.lyapunov, LyapunovType::kPqlf);
  const UpdateResult r = Update(pqlf, RightDemos(10, 2), BatchOptions(5));
  ASSERT_EQ(r.summary.termination, UpdateTermination::kUpdated) << r.summary.message;
  const Demonstrations left = LeftDemos(0, 3);
  const Demonstrations right = RightDemos(10, 2);
  std::vector<Trajectory> all(left.trajectories().begin(), left.trajectories().end());
  all.insert(all.end(), right.trajectories().begin(), right.trajectories().end());
  const FitOptions o = InitialFitOptions(StabilityVariant::kO1);  // asked for O1 ...
  const FitResult c = Consolidate(r.state, Demonstrations(all), o);
  ASSERT_EQ(c.summary.termination, FitTermination::kStable) << c.summary.message;
  EXPECT_EQ(c.parameters.lyapunov, LyapunovType::kPqlf);  // ... a P-QLF model stays one
  const LearnerState next = StartLearner(c, o);
  EXPECT_EQ(next.batches_seen, 1);
  EXPECT_EQ(next.fit_k, c.parameters.size());
  ExpectGloballyStable(next, 3);
  // Demonstrations of another dimension, or none, are refused.
  EXPECT_THAT(MessageOf([&] { Consolidate(r.state, Demonstrations(), o); }),
              HasSubstr("Consolidate: no demonstrations"));
}

// ---- LASA ----

TEST(IncrementalUpdate, LasaTwoBatchesAreStableAndReproduceTheTestDemos) {
  ATTRACTOR_REQUIRE_DATASET(path, "lasa/Angle.csv");
  const Demonstrations all = LoadCsv(path);
  FitOptions fo;
  fo.optimize.variant = StabilityVariant::kO1;
  fo.subsample = 2;
  fo.compute_train_metrics = false;
  const std::vector<int> first{0, 1}, second{2, 3}, test{4, 5, 6};
  const FitResult fit = FitModel(all.Select(first), fo);
  ASSERT_EQ(fit.summary.termination, FitTermination::kStable) << fit.summary.message;
  const LearnerState s0 = StartLearner(fit, fo);
  UpdateOptions uo;
  uo.subsample = 2;
  const UpdateResult r = Update(s0, all.Select(second), uo);
  ASSERT_EQ(r.summary.termination, UpdateTermination::kUpdated) << r.summary.message;
  EXPECT_LE(r.summary.k_after, s0.size() + r.summary.k_batch);
  const LpvDs model(r.state.model.params);
  MetricsOptions mo;
  mo.keep_reproductions = false;
  const Metrics m =
      ComputeMetrics(model, all.Select(test).AlignEndpoints(model.parameters().attractor), mo);
  EXPECT_EQ(m.converged_fraction, 1.0);
  EXPECT_LT(m.e_dot, 0.3);  // a refit on all four demos scores about 0.1
  std::printf("Angle, 2 batches: K %d -> %d (batch %d), test e_dot %.4f, DTWD %.0f\n", s0.size(),
              r.summary.k_after, r.summary.k_batch, m.e_dot, m.dtwd);
}

// ---- a batch that looks like another motion (CompareWithModel, batch_unlike_model) ----------

Demonstrations Scaled(const Demonstrations& demos, double factor) {
  std::vector<Trajectory> out = demos.trajectories();
  for (Trajectory& t : out) {
    t.position *= factor;
    t.velocity *= factor;
  }
  return Demonstrations(std::move(out));
}

// Below the left demos, also from the left to the origin: another path in the same half.
Demonstrations LowerLeftDemos(int first_id, int count) {
  std::vector<Trajectory> out;
  for (int d = 0; d < count; ++d) {
    const double dy = 3.0 * d;
    out.push_back(Polyline(
        first_id + d, {{-45.0, -40.0 - dy}, {-10.0, -45.0 - dy}, {-5.0, -15.0}, {0.0, 0.0}}, 200));
  }
  return Demonstrations(std::move(out));
}

TEST(BatchResemblance, OwnDemonstrationsLookAlikeAndOtherMotionsDoNot) {
  const LearnerState state = InitialState(LeftDemos(0, 3));
  const LpvDs model(state.model.params);
  const BatchResemblance own = CompareWithModel(model, LeftDemos(10, 2, 1.5));
  EXPECT_FALSE(own.unlike);
  EXPECT_LT(own.e_dot, 0.1);
  EXPECT_LT(own.outside_fraction, 0.05);
  EXPECT_EQ(own.n_points, 400);
  EXPECT_TRUE(ResemblanceWarnings(own).empty());
  for (const Demonstrations& other : {RightDemos(10, 3), LowerLeftDemos(10, 3)}) {
    const BatchResemblance r = CompareWithModel(model, other);
    EXPECT_TRUE(r.unlike) << "e_dot " << r.e_dot << ", outside " << r.outside_fraction;
    EXPECT_GT(r.outside_fraction, kUnlikeOutsideFraction);
    EXPECT_GT(r.e_dot, kUnlikeEDotWhenOutside);
    const std::vector<FitWarning> w = ResemblanceWarnings(r);
    ASSERT_EQ(w.size(), 1u);
    EXPECT_EQ(w[0].code, "batch_unlike_model");
    EXPECT_FALSE(w[0].cap);
    EXPECT_THAT(w[0].message, HasSubstr("does not look like the motion the model learned"));
    EXPECT_THAT(w[0].message, HasSubstr("99.9 % ellipsoid"));
  }
}

TEST(BatchResemblance, IsTheSameInAnyUnits) {
  // The same motion and batch in millimetres and in metres: the same figures.
  const LearnerState mm = InitialState(LeftDemos(0, 3));
  const LearnerState m = InitialState(Scaled(LeftDemos(0, 3), 1e-3));
  ASSERT_EQ(mm.size(), m.size());
  for (const Demonstrations& batch : {LeftDemos(10, 2, 1.5), RightDemos(10, 3)}) {
    const BatchResemblance a = CompareWithModel(LpvDs(mm.model.params), batch);
    const BatchResemblance b = CompareWithModel(LpvDs(m.model.params), Scaled(batch, 1e-3));
    EXPECT_NEAR(a.e_dot, b.e_dot, 1e-6);
    EXPECT_NEAR(a.outside_fraction, b.outside_fraction, 1e-9);
    EXPECT_EQ(a.unlike, b.unlike);
  }
}

TEST(BatchResemblance, UpdateReportsItBeforeLearningTheBatch) {
  const LearnerState state = InitialState(LeftDemos(0, 3));
  const UpdateResult other = Update(state, RightDemos(10, 3), BatchOptions());
  ASSERT_EQ(other.summary.termination, UpdateTermination::kUpdated) << other.summary.message;
  EXPECT_TRUE(other.summary.resemblance.unlike);
  // Measured against the model before the batch: the same as comparing with it directly.
  const BatchResemblance direct = CompareWithModel(
      LpvDs(state.model.params), RightDemos(10, 3).AlignEndpoints(state.model.params.attractor));
  EXPECT_DOUBLE_EQ(other.summary.resemblance.e_dot, direct.e_dot);
  EXPECT_DOUBLE_EQ(other.summary.resemblance.outside_fraction, direct.outside_fraction);
  const std::vector<FitWarning> warned = UpdateWarnings(other.summary, BatchOptions().clustering);
  ASSERT_FALSE(warned.empty());
  EXPECT_EQ(warned[0].code, "batch_unlike_model");
  const UpdateResult own = Update(state, LeftDemos(10, 2, 1.5), BatchOptions());
  ASSERT_EQ(own.summary.termination, UpdateTermination::kUpdated) << own.summary.message;
  EXPECT_FALSE(own.summary.resemblance.unlike);
  for (const FitWarning& w : UpdateWarnings(own.summary, BatchOptions().clustering)) {
    EXPECT_NE(w.code, "batch_unlike_model");
  }
}

TEST(BatchResemblance, RejectsEmptyAndMismatchedBatches) {
  const LearnerState state = InitialState(LeftDemos(0, 3));
  const LpvDs model(state.model.params);
  EXPECT_THAT(attractor::testing::MessageOf<InvalidArgument>(
                  [&] { (void)CompareWithModel(model, Demonstrations()); }),
              HasSubstr("the batch has no demonstration"));
  Trajectory t3;
  t3.id = 0;
  t3.time = Eigen::VectorXd::LinSpaced(3, 0.0, 1.0);
  t3.position = Eigen::MatrixXd::Ones(3, 3);
  t3.velocity = Eigen::MatrixXd::Zero(3, 3);
  EXPECT_THAT(attractor::testing::MessageOf<InvalidArgument>(
                  [&] { (void)CompareWithModel(model, Demonstrations({t3})); }),
              HasSubstr("the batch has dimension 3, the model 2"));
}

TEST(ChiSquareQuantile, MatchesTablesWithinThreePercentAndRejectsBadArguments) {
  // Reference quantiles (standard tables).
  EXPECT_NEAR(ChiSquareQuantile(1, 0.99), 6.635, 0.03 * 6.635);
  EXPECT_NEAR(ChiSquareQuantile(2, 0.999), 13.816, 0.03 * 13.816);
  EXPECT_NEAR(ChiSquareQuantile(3, 0.999), 16.266, 0.03 * 16.266);
  EXPECT_NEAR(ChiSquareQuantile(10, 0.999), 29.588, 0.03 * 29.588);
  EXPECT_NEAR(ChiSquareQuantile(7, 0.95), 14.067, 0.03 * 14.067);
  EXPECT_LT(ChiSquareQuantile(2, 0.99), ChiSquareQuantile(2, 0.999));
  EXPECT_THAT(
      attractor::testing::MessageOf<InvalidArgument>([] { (void)ChiSquareQuantile(0, 0.9); }),
      HasSubstr("k = 0: must be >= 1"));
  EXPECT_THAT(
      attractor::testing::MessageOf<InvalidArgument>([] { (void)ChiSquareQuantile(2, 1.0); }),
      HasSubstr("p = 1: must be in (0, 1)"));
  EXPECT_THAT(
      attractor::testing::MessageOf<InvalidArgument>([] { (void)ChiSquareQuantile(2, 0.0); }),
      HasSubstr("p = 0: must be in (0, 1)"));
}

}  // namespace
}  // namespace attractor::core
