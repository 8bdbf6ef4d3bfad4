// The data budget (ApplyDataBudget, Cluster), the long-range links of the sparse similarity, the
// named clustering options and the sub-sampling stability of the paper's length-scale rule. All
// data are generated here with fixed seeds.
#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <map>
#include <numeric>
#include <random>
#include <set>
#include <string>
#include <utility>
#include <vector>

#include "attractor/learning/clustering.hpp"
#include "attractor/learning/clustering_options.hpp"
#include "attractor/learning/similarity.hpp"
#include "attractor/model/demonstrations.hpp"
#include "attractor/model/error.hpp"
#include "synthetic.hpp"

namespace attractor::core {
namespace {

using ::testing::HasSubstr;
using ::testing::Not;

// ---- Generated data ----

// A 2-D motion through `vertices` with sharp turns: `demos` demonstrations, each offset and
// scaled slightly, traversed in 5 s with a smoothstep speed profile (slow at both ends, as a
// human demonstration), `samples` samples each; velocities by finite differences.
PointSet PolylineMotion(int samples, int demos = 3, double unit = 1.0) {
  const std::vector<Eigen::Vector2d> vertices = {{0.0, 0.0},  {5.0, 0.0},  {5.0, 4.0},
                                                 {10.0, 4.0}, {10.0, 0.0}, {15.0, 0.0}};
  std::vector<double> cumulative = {0.0};
  for (size_t v = 1; v < vertices.size(); ++v) {
    cumulative.push_back(cumulative.back() + (vertices[v] - vertices[v - 1]).norm());
  }
  const double length = cumulative.back();
  std::vector<Trajectory> trajectories;
  for (int d = 0; d < demos; ++d) {
    Trajectory t;
    t.id = d;
    t.time = Eigen::VectorXd::LinSpaced(samples, 0.0, 5.0);
    t.position.resize(2, samples);
    const Eigen::Vector2d offset(0.12 * d, 0.17 * d);
    const double scale = 1.0 + 0.03 * d;
    for (int s = 0; s < samples; ++s) {
      const double u = static_cast<double>(s) / (samples - 1);
      const double arc = length * u * u * (3.0 - 2.0 * u);
      size_t seg = 1;
      while (seg + 1 < vertices.size() && cumulative[seg] < arc) ++seg;
      const double f = (arc - cumulative[seg - 1]) / (cumulative[seg] - cumulative[seg - 1]);
      const Eigen::Vector2d p = vertices[seg - 1] + f * (vertices[seg] - vertices[seg - 1]);
      t.position.col(s) = unit * (scale * p + offset);
    }
    t.velocity = DeriveVelocities(t.position, t.time);
    trajectories.push_back(std::move(t));
  }
  return Flatten(Demonstrations(std::move(trajectories)));
}

// A smooth open curve (a widening spiral arc) with `n` samples, uniform in its parameter.
Eigen::MatrixXd SpiralCurve(int n) {
  Eigen::MatrixXd x(2, n);
  for (int i = 0; i < n; ++i) {
    const double t = 3.0 * M_PI * i / (n - 1);
    const double r = 1.0 + 0.5 * t;
    x.col(i) = Eigen::Vector2d(r * std::cos(t), r * std::sin(t));
  }
  return x;
}

// Appends `samples` points to `p` as trajectory `demo`, positions given by `at(s)`, unit velocity
// along x (the budget only looks at positions).
template <typename At>
void AppendRun(PointSet& p, int demo, int samples, At at) {
  const int start = p.size();
  p.position.conservativeResize(2, start + samples);
  p.velocity.conservativeResize(2, start + samples);
  for (int s = 0; s < samples; ++s) {
    p.position.col(start + s) = at(s);
    p.velocity.col(start + s) = Eigen::Vector2d(1.0, 0.0);
    p.demo.push_back(demo);
    p.sample.push_back(s);
  }
}

PointSet Empty2d() {
  PointSet p;
  p.position.resize(2, 0);
  p.velocity.resize(2, 0);
  return p;
}

// ---- Independent references ----

// [begin, end) of the trajectories: same demo id and increasing sample index.
std::vector<std::pair<int, int>> Trajectories(const PointSet& p) {
  std::vector<std::pair<int, int>> runs;
  if (p.demo.empty() || p.sample.empty()) return {{0, p.size()}};
  int begin = 0;
  for (int i = 1; i < p.size(); ++i) {
    if (p.demo[i] != p.demo[i - 1] || p.sample[i] <= p.sample[i - 1]) {
      runs.emplace_back(begin, i);
      begin = i;
    }
  }
  runs.emplace_back(begin, p.size());
  return runs;
}

double Distance(const PointSet& p, int a, int b) {
  return (p.position.col(a) - p.position.col(b)).norm();
}

double Diagonal(const PointSet& p) {
  return (p.position.rowwise().maxCoeff() - p.position.rowwise().minCoeff()).norm();
}

// The greedy distance thinning of the DataBudgetOptions comment, written out directly.
std::vector<int> ReferenceThin(const PointSet& p, double h) {
  std::vector<int> kept;
  for (const auto& [begin, end] : Trajectories(p)) {
    kept.push_back(begin);
    int last = begin;
    for (int i = begin + 1; i < end - 1; ++i) {
      if (Distance(p, i, last) >= h) {
        kept.push_back(i);
        last = i;
      }
    }
    if (end - 1 > begin) kept.push_back(end - 1);
  }
  return kept;
}

// The properties every uncapped budget has: ends kept, spacing between kept samples, and no
// sample dropped that lay `h` or more from the last kept one.
void ExpectThinnedAt(const PointSet& p, const std::vector<int>& kept, double h) {
  const std::set<int> in(kept.begin(), kept.end());
  ASSERT_EQ(in.size(), kept.size()) << "duplicate indices";
  ASSERT_TRUE(std::is_sorted(kept.begin(), kept.end()));
  for (const auto& [begin, end] : Trajectories(p)) {
    EXPECT_TRUE(in.count(begin)) << "first sample " << begin << " dropped";
    EXPECT_TRUE(in.count(end - 1)) << "last sample " << end - 1 << " dropped";
    int last = begin;
    for (int i = begin + 1; i < end - 1; ++i) {
      if (in.count(i)) {
        EXPECT_GE(Distance(p, i, last), h) << "kept samples " << last << " and " << i;
        last = i;
      } else {
        EXPECT_LT(Distance(p, i, last), h) << "sample " << i << " dropped, " << last;
      }
    }
  }
}

std::string ErrorOf(const DataBudgetOptions& o) {
  try {
    o.Validate();
  } catch (const InvalidArgument& e) {
    return e.what();
  }
  return "(no exception)";
}

template <typename F>
std::string MessageOf(F&& f) {
  try {
    f();
  } catch (const InvalidArgument& e) {
    return e.what();
  }
  return "(no exception)";
}

// ---- 1. ApplyDataBudget ----

TEST(DataBudget, KeepsTheEndsOfEveryTrajectoryAndThinsToTheSpacing) {
  const PointSet p = PolylineMotion(2000);
  const DataBudgetOptions o;
  const BudgetedPoints b = ApplyDataBudget(p, o);
  EXPECT_FALSE(b.capped);
  EXPECT_NEAR(b.spacing, o.relative_spacing * Diagonal(p), 1e-12 * Diagonal(p));
  const int kept = static_cast<int>(b.kept.size());
  EXPECT_LT(kept, p.size() / 5);  // 2000 samples per demo, ~100 spacings per path
  EXPECT_GT(kept, 3 * 50);
  ExpectThinnedAt(p, b.kept, b.spacing);
  EXPECT_EQ(b.kept, ReferenceThin(p, b.spacing));
}

TEST(DataBudget, RelativeSpacingIsUnitFree) {
  const PointSet mm = PolylineMotion(1500, 3, 100.0);
  PointSet m = mm;
  m.position /= 1000.0;
  m.velocity /= 1000.0;
  const BudgetedPoints in_mm = ApplyDataBudget(mm, {});
  const BudgetedPoints in_m = ApplyDataBudget(m, {});
  EXPECT_EQ(in_mm.kept, in_m.kept);
  EXPECT_NEAR(in_mm.spacing / in_m.spacing, 1000.0, 1e-9);
  EXPECT_LT(static_cast<int>(in_mm.kept.size()), mm.size() / 3);
}

TEST(DataBudget, AbsoluteSpacingOverridesRelative) {
  const PointSet p = PolylineMotion(1000);
  DataBudgetOptions o;
  o.relative_spacing = 0.3;
  o.spacing = 0.5;
  const BudgetedPoints b = ApplyDataBudget(p, o);
  EXPECT_EQ(b.spacing, 0.5);
  EXPECT_EQ(b.kept, ReferenceThin(p, 0.5));
  ExpectThinnedAt(p, b.kept, 0.5);
  // Different from what relative_spacing alone gives.
  o.spacing = 0.0;
  const BudgetedPoints relative = ApplyDataBudget(p, o);
  EXPECT_NEAR(relative.spacing, 0.3 * Diagonal(p), 1e-12);
  EXPECT_LT(relative.kept.size(), b.kept.size());
}

TEST(DataBudget, ZeroRelativeSpacingKeepsEveryPoint) {
  const PointSet p = PolylineMotion(300);
  DataBudgetOptions o;
  o.relative_spacing = 0.0;
  const BudgetedPoints b = ApplyDataBudget(p, o);
  std::vector<int> all(static_cast<size_t>(p.size()));
  std::iota(all.begin(), all.end(), 0);
  EXPECT_EQ(b.kept, all);
  EXPECT_EQ(b.spacing, 0.0);
  EXPECT_FALSE(b.capped);
}

TEST(DataBudget, StandingStillWithNoiseAddsNoPoints) {
  std::mt19937_64 rng(11);
  PointSet p = Empty2d();
  AppendRun(p, 0, 400, [](int s) { return Eigen::Vector2d(0.025 * s, 0.0); });  // 10 long
  const double h = DataBudgetOptions{}.relative_spacing * 10.0;
  std::uniform_real_distribution<double> jitter(-1e-3 * h, 1e-3 * h);
  // Demo 1 stands still at (5, 0) for 1000 samples.
  AppendRun(p, 1, 1000, [&](int) { return Eigen::Vector2d(5.0 + jitter(rng), jitter(rng)); });
  // Demo 2 moves, pauses for 1000 samples, and moves on; demo 3 is the same without the pause.
  auto with_pause = [&](int s) -> Eigen::Vector2d {
    if (s < 200) return {0.025 * s, 1.0};
    if (s < 1200) return {5.0 + jitter(rng), 1.0 + jitter(rng)};
    return {5.0 + 0.025 * (s - 1200), 1.0};
  };
  AppendRun(p, 2, 1400, with_pause);
  AppendRun(p, 3, 400, [](int s) { return Eigen::Vector2d(0.025 * s, 1.0); });
  ASSERT_NEAR(Diagonal(p), std::hypot(9.975, 1.0), 2e-3 * h);
  const BudgetedPoints b = ApplyDataBudget(p, {});
  std::map<int, int> per_demo;
  for (int i : b.kept) per_demo[p.demo[i]]++;
  EXPECT_EQ(per_demo[1], 2);  // first and last only
  EXPECT_LE(std::abs(per_demo[2] - per_demo[3]), 1) << per_demo[2] << " vs " << per_demo[3];
  EXPECT_GT(per_demo[3], 50);
  ExpectThinnedAt(p, b.kept, b.spacing);
}

TEST(DataBudget, KeptCountDoesNotDependOnTheSamplingDensity) {
  std::vector<double> counts;
  for (int factor : {1, 2, 5, 10}) {
    const PointSet p = PolylineMotion(1500 * factor);
    const BudgetedPoints b = ApplyDataBudget(p, {});
    EXPECT_FALSE(b.capped);
    counts.push_back(static_cast<double>(b.kept.size()));
  }
  const double lo = *std::min_element(counts.begin(), counts.end());
  const double hi = *std::max_element(counts.begin(), counts.end());
  EXPECT_LE(hi, 1.15 * lo) << "kept " << counts[0] << ", " << counts[1] << ", " << counts[2] << ", "
                           << counts[3] << " at 1x, 2x, 5x, 10x";
  // Whereas the input grew tenfold.
  EXPECT_GT(lo, 200.0);
}

TEST(DataBudget, MaxPointsCapsTheCountByWideningTheSpacing) {
  const PointSet p = PolylineMotion(2000);
  const BudgetedPoints uncapped = ApplyDataBudget(p, {});
  ASSERT_GT(uncapped.kept.size(), 150u);
  DataBudgetOptions o;
  o.max_points = 60;
  const BudgetedPoints b = ApplyDataBudget(p, o);
  EXPECT_TRUE(b.capped);
  EXPECT_LE(static_cast<int>(b.kept.size()), 60);
  EXPECT_GE(static_cast<int>(b.kept.size()), 20);  // widened, not emptied
  EXPECT_GT(b.spacing, uncapped.spacing);
  // Still a thinning at the spacing reported: ends kept.
  ExpectThinnedAt(p, b.kept, b.spacing);
  // Not capped when the budget already fits.
  o.max_points = static_cast<int>(uncapped.kept.size());
  const BudgetedPoints fits = ApplyDataBudget(p, o);
  EXPECT_FALSE(fits.capped);
  EXPECT_EQ(fits.kept, uncapped.kept);
}

TEST(DataBudget, MaxPointsCapsEveryPointWhenRelativeSpacingIsZero) {
  const PointSet p = PolylineMotion(500);
  DataBudgetOptions o;
  o.relative_spacing = 0.0;
  o.max_points = 100;
  const BudgetedPoints b = ApplyDataBudget(p, o);
  EXPECT_TRUE(b.capped);
  EXPECT_LE(static_cast<int>(b.kept.size()), 100);
  EXPECT_GT(b.spacing, 0.0);
  ExpectThinnedAt(p, b.kept, b.spacing);
}

TEST(DataBudget, MaxPointsJustBelowTheCountStillKeepsTrajectoryEnds) {
  // One trajectory of 101 samples 1 apart; spacing 0.9 keeps all 101 and max_points is 100. A
  // spacing of 1.5 would keep 52 samples with both ends; 2 end points fit into 100 easily.
  PointSet p = Empty2d();
  AppendRun(p, 0, 101, [](int s) { return Eigen::Vector2d(static_cast<double>(s), 0.0); });
  DataBudgetOptions o;
  o.spacing = 0.9;
  o.max_points = 100;
  const BudgetedPoints b = ApplyDataBudget(p, o);
  EXPECT_TRUE(b.capped);
  EXPECT_LE(static_cast<int>(b.kept.size()), 100);
  // Widening goes on until the points fit: both ends kept, a true thinning at the spacing.
  ASSERT_FALSE(b.kept.empty());
  EXPECT_EQ(b.kept.front(), 0);
  EXPECT_EQ(b.kept.back(), 100);
  EXPECT_EQ(b.kept, ReferenceThin(p, b.spacing));
  ExpectThinnedAt(p, b.kept, b.spacing);
}

TEST(DataBudget, MoreTrajectoriesThanTheCapHasEndsForFallsBackToAStride) {
  // 30 trajectories need 60 end points; max_points = 40 cannot hold them.
  PointSet p = Empty2d();
  for (int d = 0; d < 30; ++d) {
    AppendRun(p, d, 20, [d](int s) { return Eigen::Vector2d(0.5 * s, 0.3 * d); });
  }
  DataBudgetOptions o;
  o.max_points = 40;
  const BudgetedPoints b = ApplyDataBudget(p, o);
  EXPECT_TRUE(b.capped);
  EXPECT_LE(static_cast<int>(b.kept.size()), 40);
  EXPECT_GE(static_cast<int>(b.kept.size()), 30);  // an even stride fills the budget
  EXPECT_TRUE(std::adjacent_find(b.kept.begin(), b.kept.end(),
                                 [](int a, int c) { return a >= c; }) == b.kept.end())
      << "kept must be strictly increasing";
  EXPECT_GE(b.kept.front(), 0);
  EXPECT_LT(b.kept.back(), p.size());
  // Spread over the whole set, not the first trajectories only.
  EXPECT_GE(p.demo[b.kept.back()], 28);
  // max_points = 2, the smallest allowed.
  o.max_points = 2;
  const BudgetedPoints two = ApplyDataBudget(p, o);
  EXPECT_TRUE(two.capped);
  EXPECT_LE(static_cast<int>(two.kept.size()), 2);
  EXPECT_GE(static_cast<int>(two.kept.size()), 1);
}

TEST(DataBudget, TrajectoriesAreSplitByDemoIdAndByNonIncreasingSample) {
  // Eight points close together: with a large spacing only each run's ends remain.
  auto make = [](std::vector<int> demo, std::vector<int> sample) {
    PointSet p = Empty2d();
    AppendRun(p, 0, 8, [](int s) { return Eigen::Vector2d(0.01 * s, 0.0); });
    p.demo = std::move(demo);
    p.sample = std::move(sample);
    return p;
  };
  DataBudgetOptions o;
  o.spacing = 1e6;
  EXPECT_EQ(ApplyDataBudget(make({0, 0, 0, 0, 1, 1, 1, 1}, {0, 1, 2, 3, 4, 5, 6, 7}), o).kept,
            (std::vector<int>{0, 3, 4, 7}));
  EXPECT_EQ(ApplyDataBudget(make({0, 0, 0, 0, 0, 0, 0, 0}, {0, 1, 2, 3, 0, 1, 2, 3}), o).kept,
            (std::vector<int>{0, 3, 4, 7}));
  // A repeated sample index also starts a new run.
  EXPECT_EQ(ApplyDataBudget(make({0, 0, 0, 0, 0, 0, 0, 0}, {0, 1, 2, 3, 3, 4, 5, 6}), o).kept,
            (std::vector<int>{0, 3, 4, 7}));
  // One trajectory: only its ends.
  EXPECT_EQ(ApplyDataBudget(make({5, 5, 5, 5, 5, 5, 5, 5}, {0, 1, 2, 3, 4, 5, 6, 7}), o).kept,
            (std::vector<int>{0, 7}));
  // A single-sample run keeps its one sample, once.
  EXPECT_EQ(ApplyDataBudget(make({0, 0, 0, 1, 2, 2, 2, 2}, {0, 1, 2, 0, 0, 1, 2, 3}), o).kept,
            (std::vector<int>{0, 2, 3, 4, 7}));
}

TEST(DataBudget, PointsWithoutIdsAreOneRun) {
  PointSet p = Empty2d();
  AppendRun(p, 0, 50, [](int s) { return Eigen::Vector2d(0.01 * s, 0.0); });
  p.demo.clear();
  p.sample.clear();
  DataBudgetOptions o;
  o.spacing = 1e6;
  EXPECT_EQ(ApplyDataBudget(p, o).kept, (std::vector<int>{0, 49}));
  o.spacing = 0.1;
  const BudgetedPoints b = ApplyDataBudget(p, o);
  EXPECT_EQ(b.kept, ReferenceThin(p, 0.1));
  EXPECT_EQ(b.kept.front(), 0);
  EXPECT_EQ(b.kept.back(), 49);
}

TEST(DataBudget, RejectsInvalidPoints) {
  PointSet p = PolylineMotion(20);
  p.position(1, 4) = std::nan("");
  EXPECT_THAT(MessageOf([&] { ApplyDataBudget(p, {}); }),
              HasSubstr("points.position(1, 4) = nan: must be finite"));
  PointSet one = Empty2d();
  AppendRun(one, 0, 1, [](int) { return Eigen::Vector2d(0.0, 0.0); });
  EXPECT_THAT(MessageOf([&] { ApplyDataBudget(one, {}); }), HasSubstr("need at least 2"));
}

// ---- 2. DataBudgetOptions::Validate ----

TEST(DataBudgetOptions, RejectsEachInvalidField) {
  DataBudgetOptions o;
  EXPECT_EQ(ErrorOf(o), "(no exception)");
  o.relative_spacing = -0.1;
  EXPECT_THAT(ErrorOf(o), HasSubstr("DataBudgetOptions.relative_spacing = -0.1: must be in "
                                    "[0, 0.5]"));
  o.relative_spacing = 0.6;
  EXPECT_THAT(ErrorOf(o), HasSubstr("DataBudgetOptions.relative_spacing = 0.6: must be in "
                                    "[0, 0.5]"));
  o.relative_spacing = std::nan("");
  EXPECT_THAT(ErrorOf(o), HasSubstr("DataBudgetOptions.relative_spacing = nan: must be in "
                                    "[0, 0.5]"));
  o = {};
  o.spacing = -1.0;
  EXPECT_THAT(ErrorOf(o), HasSubstr("DataBudgetOptions.spacing = -1: must be finite and >= 0"));
  o.spacing = std::numeric_limits<double>::infinity();
  EXPECT_THAT(ErrorOf(o), HasSubstr("DataBudgetOptions.spacing = inf: must be finite and >= 0"));
  o = {};
  o.max_points = 1;
  EXPECT_THAT(ErrorOf(o), HasSubstr("DataBudgetOptions.max_points = 1: must be >= 2"));
  // The boundaries are accepted.
  o = {};
  o.relative_spacing = 0.5;
  o.spacing = 0.0;
  o.max_points = 2;
  EXPECT_EQ(ErrorOf(o), "(no exception)");
  o.relative_spacing = 0.0;
  EXPECT_EQ(ErrorOf(o), "(no exception)");
}

TEST(DataBudgetOptions, ApplyDataBudgetAndClusterValidateTheBudget) {
  const PointSet p = PolylineMotion(30);
  DataBudgetOptions o;
  o.max_points = 0;
  EXPECT_THAT(MessageOf([&] { ApplyDataBudget(p, o); }),
              HasSubstr("DataBudgetOptions.max_points = 0: must be >= 2"));
  ClusteringOptions c;
  c.budget.spacing = -2.5;
  EXPECT_THAT(MessageOf([&] { Cluster(p, c); }),
              HasSubstr("DataBudgetOptions.spacing = -2.5: must be finite and >= 0"));
}

// ---- 3. SelectPoints ----

TEST(SelectPoints, CopiesColumnsAndIds) {
  const PointSet p = PolylineMotion(10);
  const std::vector<int> indices = {0, 4, 9, 10, 29};
  const PointSet s = SelectPoints(p, indices);
  ASSERT_EQ(s.size(), 5);
  ASSERT_EQ(s.dim(), 2);
  ASSERT_EQ(s.demo.size(), 5u);
  ASSERT_EQ(s.sample.size(), 5u);
  for (int c = 0; c < 5; ++c) {
    const int i = indices[c];
    EXPECT_EQ(s.position.col(c), p.position.col(i));
    EXPECT_EQ(s.velocity.col(c), p.velocity.col(i));
    EXPECT_EQ(s.demo[c], p.demo[i]);
    EXPECT_EQ(s.sample[c], p.sample[i]);
  }
  EXPECT_EQ(s.demo, (std::vector<int>{0, 0, 0, 1, 2}));
  EXPECT_EQ(s.sample, (std::vector<int>{0, 4, 9, 0, 9}));
  PointSet bare = p;
  bare.demo.clear();
  bare.sample.clear();
  const PointSet t = SelectPoints(bare, {3, 1});
  EXPECT_TRUE(t.demo.empty());
  EXPECT_TRUE(t.sample.empty());
  EXPECT_EQ(t.position.col(0), p.position.col(3));
  EXPECT_EQ(t.position.col(1), p.position.col(1));
}

// ---- 4. Cluster() ----

// What Cluster() promises about its result: the budget's points clustered, one label in [0, K)
// per input point, summary counters, (samplers) priors and means that are the clustered points'
// own, and each point left out labelled as the nearer (in position) kept sample before or after
// it in its trajectory, the one before on a tie.
void ExpectClusterResultConsistent(const PointSet& p, const ClusterResult& r,
                                   const DataBudgetOptions& budget, bool priors_are_counts) {
  const BudgetedPoints b = ApplyDataBudget(p, budget);
  EXPECT_EQ(r.clustered, b.kept);
  ASSERT_EQ(static_cast<int>(r.labels.size()), p.size());
  const int k = r.mixture.size();
  ASSERT_GE(k, 1);
  EXPECT_EQ(r.summary.K, k);
  for (int label : r.labels) {
    ASSERT_GE(label, 0);
    ASSERT_LT(label, k);
  }
  EXPECT_EQ(r.summary.n_input_points, p.size());
  EXPECT_EQ(r.summary.n_points, static_cast<int>(b.kept.size()));
  EXPECT_EQ(r.summary.budget_spacing, b.spacing);
  EXPECT_EQ(r.summary.budget_capped, b.capped);
  EXPECT_NEAR(r.mixture.priors.sum(), 1.0, 1e-12);
  const double n = static_cast<double>(r.clustered.size());
  if (priors_are_counts) {
    std::vector<int> counts(static_cast<size_t>(k), 0);
    std::vector<Eigen::Vector2d> sums(static_cast<size_t>(k), Eigen::Vector2d::Zero());
    for (int i : r.clustered) {
      counts[r.labels[i]]++;
      sums[r.labels[i]] += p.position.col(i);
    }
    for (int c = 0; c < k; ++c) {
      const double count = r.mixture.priors(c) * n;
      EXPECT_NEAR(count, std::round(count), 1e-9) << "component " << c;
      EXPECT_NEAR(count, counts[c], 1e-9) << "component " << c;
      // The components are the clustered points' own (empirical means).
      EXPECT_LT((sums[c] / counts[c] - r.mixture.means[c]).norm(), 1e-9) << "component " << c;
    }
  }
  const std::set<int> kept(b.kept.begin(), b.kept.end());
  for (const auto& [begin, end] : Trajectories(p)) {
    for (int i = begin; i < end; ++i) {
      if (kept.count(i)) continue;
      int before = i - 1;
      while (before >= begin && !kept.count(before)) --before;
      int after = i + 1;
      while (after < end && !kept.count(after)) ++after;
      ASSERT_GE(before, begin);  // the first sample is kept (uncapped budget)
      ASSERT_LT(after, end);     // and so is the last
      const int source = Distance(p, after, i) < Distance(p, before, i) ? after : before;
      EXPECT_EQ(r.labels[i], r.labels[source]) << "point " << i;
    }
  }
}

TEST(Cluster, LabelsEveryInputPointAndClustersTheBudgetsPoints) {
  const PointSet p = PolylineMotion(600);
  ClusteringOptions o;
  const ClusterResult r = Cluster(p, o);
  EXPECT_LT(static_cast<int>(r.clustered.size()), p.size() / 2);
  ExpectClusterResultConsistent(p, r, o.budget, /*priors_are_counts=*/true);
  EXPECT_EQ(r.summary.method, ClusterMethod::kPcgmm);
  EXPECT_GT(r.summary.budget_spacing, 0.0);
  EXPECT_FALSE(r.summary.budget_capped);
  // Same seed, same result.
  const ClusterResult again = Cluster(p, o);
  EXPECT_EQ(again.labels, r.labels);
  EXPECT_EQ(again.clustered, r.clustered);
  EXPECT_EQ(again.mixture.priors, r.mixture.priors);
}

TEST(Cluster, WorksWithEmAndCrp) {
  const PointSet p = PolylineMotion(600);
  for (ClusterMethod method : {ClusterMethod::kEm, ClusterMethod::kCrp}) {
    SCOPED_TRACE(std::string(ToString(method)));
    ClusteringOptions o;
    o.method = method;
    o.em.k_max = 10;
    o.seed = 4;
    const ClusterResult r = Cluster(p, o);
    EXPECT_EQ(r.summary.method, method);
    EXPECT_GE(r.mixture.size(), 2);
    ExpectClusterResultConsistent(p, r, o.budget, method == ClusterMethod::kCrp);
    const ClusterResult again = Cluster(p, o);
    EXPECT_EQ(again.labels, r.labels);
    EXPECT_EQ(again.mixture.priors, r.mixture.priors);
  }
}

TEST(Cluster, ReportsACappedBudget) {
  const PointSet p = PolylineMotion(600);
  ClusteringOptions o;
  o.budget.max_points = 90;
  const ClusterResult r = Cluster(p, o);
  EXPECT_TRUE(r.summary.budget_capped);
  EXPECT_LE(r.summary.n_points, 90);
  EXPECT_EQ(static_cast<int>(r.clustered.size()), r.summary.n_points);
  EXPECT_EQ(r.summary.n_input_points, p.size());
  ExpectClusterResultConsistent(p, r, o.budget, /*priors_are_counts=*/true);
}

TEST(Cluster, WithoutBudgetClustersEveryPoint) {
  const PointSet p = PolylineMotion(60);
  ClusteringOptions o;
  o.budget.relative_spacing = 0.0;
  const ClusterResult r = Cluster(p, o);
  std::vector<int> all(static_cast<size_t>(p.size()));
  std::iota(all.begin(), all.end(), 0);
  EXPECT_EQ(r.clustered, all);
  EXPECT_EQ(r.summary.n_points, p.size());
  EXPECT_EQ(r.summary.budget_spacing, 0.0);
  // The same as FitPcgmm on all points with the same seed.
  PcgmmOptions po;
  po.seed = o.seed;
  EXPECT_EQ(r.labels, FitPcgmm(p, po).labels);
}

// ---- 5. K is a property of the motion ----

TEST(Cluster, KDoesNotDependOnTheSamplingDensity) {
  std::vector<int> ks;
  for (int factor : {1, 2, 5, 10}) {
    const PointSet p = PolylineMotion(250 * factor);
    const ClusterResult r = Cluster(p, {});
    ks.push_back(r.mixture.size());
  }
  const int lo = *std::min_element(ks.begin(), ks.end());
  const int hi = *std::max_element(ks.begin(), ks.end());
  EXPECT_GE(lo, 2);
  EXPECT_LE(hi, 1.5 * lo) << "K = " << ks[0] << ", " << ks[1] << ", " << ks[2] << ", " << ks[3]
                          << " at 1x, 2x, 5x, 10x";
}

TEST(Cluster, SparseAndDenseSimilarityAgreeOnK) {
  const PointSet p = PolylineMotion(1000);
  double sparse_k = 0.0;
  double dense_k = 0.0;
  for (std::uint64_t seed : {1, 2, 3}) {
    ClusteringOptions o;
    o.seed = seed;
    sparse_k += Cluster(p, o).mixture.size() / 3.0;
    o.pcgmm.sparse = false;
    dense_k += Cluster(p, o).mixture.size() / 3.0;
  }
  EXPECT_GE(dense_k, 2.0);
  EXPECT_NEAR(sparse_k, dense_k, 0.2 * dense_k) << "sparse " << sparse_k << ", dense " << dense_k;
}

// ---- 6. Long-range links ----

Eigen::MatrixXd RowsAsDense(const SparseSimilarity& s, int n) {
  Eigen::MatrixXd out = Eigen::MatrixXd::Zero(n, n);
  for (int i = 0; i < s.rows(); ++i) {
    for (int e = s.row_start[i]; e < s.row_start[i + 1]; ++e) out(i, s.col[e]) = s.weight[e];
  }
  return out;
}

TEST(LongRangeLinks, RowsAreBoundedSortedAndDeterministic) {
  const PointSet p = PolylineMotion(100);  // 300 points
  SimilarityOptions so;
  so.max_neighbors = 8;
  so.long_range_links = 12;
  const double l = EstimateLengthScale(p.position, so, 1);
  const SparseSimilarity s = ComputeSparseSimilarity(p, l, so, 7);
  ASSERT_EQ(s.rows(), p.size());
  ASSERT_EQ(static_cast<int>(s.row_start.size()), p.size() + 1);
  int longest = 0;
  for (int i = 0; i < s.rows(); ++i) {
    const int count = s.row_start[i + 1] - s.row_start[i];
    longest = std::max(longest, count);
    EXPECT_LE(count, 8 + 12) << "row " << i;
    for (int e = s.row_start[i]; e < s.row_start[i + 1]; ++e) {
      EXPECT_NE(s.col[e], i) << "self entry in row " << i;
      EXPECT_GE(s.col[e], 0);
      EXPECT_LT(s.col[e], p.size());
      EXPECT_GT(s.weight[e], 0.0);
      if (e > s.row_start[i]) {
        EXPECT_LT(s.col[e - 1], s.col[e]) << "row " << i;
      }
    }
  }
  // The far links are there: more than the neighbours alone.
  EXPECT_GT(longest, 8);
  const SparseSimilarity again = ComputeSparseSimilarity(p, l, so, 7);
  EXPECT_EQ(again.row_start, s.row_start);
  EXPECT_EQ(again.col, s.col);
  EXPECT_EQ(again.weight, s.weight);
  const SparseSimilarity other = ComputeSparseSimilarity(p, l, so, 8);
  EXPECT_NE(other.col, s.col) << "the seed draws the long-range links";
  // Without links, only the neighbours.
  so.long_range_links = 0;
  const SparseSimilarity capped = ComputeSparseSimilarity(p, l, so, 7);
  for (int i = 0; i < capped.rows(); ++i) {
    EXPECT_LE(capped.row_start[i + 1] - capped.row_start[i], 8) << "row " << i;
  }
}

TEST(LongRangeLinks, SmallPopulationLinksEveryOtherPointWithItsDenseWeight) {
  // 8 neighbours and 12 links: 21 points leave 12 others per row (as many as the links), 15
  // points leave 6 (fewer).
  for (int samples : {7, 5}) {
    const PointSet p = PolylineMotion(samples);
    SCOPED_TRACE(p.size());
    SimilarityOptions so;
    so.cutoff = 0.0;
    so.max_neighbors = 8;
    so.long_range_links = 12;
    const double l = EstimateLengthScale(p.position, so, 1);
    const Eigen::MatrixXd dense = DenseSimilarity(p, l, so);
    for (int i = 0; i < p.size(); ++i) {
      for (int j = 0; j < p.size(); ++j) {
        ASSERT_TRUE(i == j || dense(i, j) > 0.0) << i << ", " << j;
      }
    }
    const SparseSimilarity s = ComputeSparseSimilarity(p, l, so, 3);
    for (int i = 0; i < s.rows(); ++i) {
      EXPECT_EQ(s.row_start[i + 1] - s.row_start[i], p.size() - 1) << "row " << i;
    }
    EXPECT_LT((RowsAsDense(s, p.size()) - dense).cwiseAbs().maxCoeff(), 1e-15);
  }
}

// On row i: the entries whose weight is not the dense Delta_ij are the far links, and they carry
// Delta_ij x population / draws, population = the points outside the kept neighbours.
void ExpectFarWeightsScaled(const PointSet& p, const SimilarityOptions& so, double l, int i,
                            std::uint64_t seed) {
  const SparseSimilarity s = ComputeSparseSimilarity(p, l, so, seed);
  int neighbours = 0;
  std::vector<double> ratios;
  for (int e = s.row_start[i]; e < s.row_start[i + 1]; ++e) {
    const int j = s.col[e];
    const double delta = XiSimilarity(p.position.col(i), p.position.col(j), p.velocity.col(i),
                                      p.velocity.col(j), l, so);
    ASSERT_GT(delta, 0.0);
    const double ratio = s.weight[e] / delta;
    if (std::abs(ratio - 1.0) < 1e-12) {
      ++neighbours;
    } else {
      ratios.push_back(ratio);
    }
  }
  EXPECT_EQ(neighbours, so.max_neighbors);
  ASSERT_EQ(static_cast<int>(ratios.size()), so.long_range_links);
  const double population = p.size() - 1 - so.max_neighbors;
  for (double ratio : ratios) {
    EXPECT_NEAR(ratio, population / so.long_range_links, 1e-12 * population);
  }
}

TEST(LongRangeLinks, FarEntriesCarryTheirWeightTimesPopulationOverDraws) {
  SimilarityOptions so;
  so.cutoff = 0.0;
  so.max_neighbors = 6;
  so.long_range_links = 10;
  // Population 299 - 6 = 293 > 2 x 10 (rejection sampling) and 23 - 6 = 17 in (10, 20] (partial
  // shuffle).
  for (int samples : {100, 8}) {
    SCOPED_TRACE(samples);
    const PointSet p = PolylineMotion(samples);
    const double l = EstimateLengthScale(p.position, so, 1);
    ExpectFarWeightsScaled(p, so, l, p.size() / 2, 5);
    ExpectFarWeightsScaled(p, so, l, 0, 6);
  }
}

TEST(LongRangeLinks, KeepTheFarMassInExpectation) {
  const PointSet p = PolylineMotion(100);
  SimilarityOptions so;
  so.cutoff = 0.0;
  so.max_neighbors = 8;
  so.long_range_links = 20;
  const double l = EstimateLengthScale(p.position, so, 1);
  const Eigen::MatrixXd dense = DenseSimilarity(p, l, so);
  const int i = 40;
  // The dense row's mass outside the neighbours (those, in any draw, with the dense weight).
  SparseSimilarity first = ComputeSparseSimilarity(p, l, so, 0);
  std::set<int> neighbours;
  for (int e = first.row_start[i]; e < first.row_start[i + 1]; ++e) {
    if (std::abs(first.weight[e] - dense(i, first.col[e])) < 1e-12) neighbours.insert(first.col[e]);
  }
  ASSERT_EQ(static_cast<int>(neighbours.size()), so.max_neighbors);
  double far_mass = dense.row(i).sum();
  for (int j : neighbours) far_mass -= dense(i, j);
  double estimate = 0.0;
  const int draws = 200;
  for (int seed = 0; seed < draws; ++seed) {
    const SparseSimilarity s = ComputeSparseSimilarity(p, l, so, static_cast<std::uint64_t>(seed));
    for (int e = s.row_start[i]; e < s.row_start[i + 1]; ++e) {
      if (!neighbours.count(s.col[e])) estimate += s.weight[e] / draws;
    }
  }
  EXPECT_NEAR(estimate, far_mass, 0.05 * far_mass);
}

TEST(LongRangeLinks, NegativeCountIsRejected) {
  const PointSet p = PolylineMotion(10);
  SimilarityOptions so;
  so.long_range_links = -1;
  EXPECT_THAT(MessageOf([&] { so.Validate(); }),
              HasSubstr("SimilarityOptions.long_range_links = -1: must be >= 0"));
  EXPECT_THAT(MessageOf([&] { ComputeSparseSimilarity(p, 1.0, so, 1); }),
              HasSubstr("SimilarityOptions.long_range_links = -1: must be >= 0"));
  ClusteringOptions o;
  o.pcgmm.similarity.long_range_links = -3;
  EXPECT_THAT(MessageOf([&] { Cluster(p, o); }),
              HasSubstr("SimilarityOptions.long_range_links = -3: must be >= 0"));
}

// ---- 7. Named options ----

TEST(ClusteringOptionNames, EveryOptionRoundTrips) {
  const std::map<std::string, std::string> values = {{"method", "crp"},
                                                     {"relative_spacing", "0.25"},
                                                     {"spacing", "1.5"},
                                                     {"max_points", "123"},
                                                     {"sweeps", "7"},
                                                     {"alpha", "3.5"},
                                                     {"rule", "reference"},
                                                     {"sensitivity", "1.25"},
                                                     {"similarity", "dense"},
                                                     {"neighbors", "12"},
                                                     {"long_range_links", "17"},
                                                     {"min_cluster_size", "5"},
                                                     {"k_max", "9"}};
  const OptionSpelling spelling{"learning.clustering.", false};
  ClusteringOptions o;
  std::set<std::string> names;
  for (const ClusteringOptionInfo& info : ClusteringOptionTable()) {
    const std::string name(info.name);
    EXPECT_TRUE(names.insert(name).second) << "duplicate " << name;
    EXPECT_FALSE(info.help.empty()) << name;
    ASSERT_TRUE(values.count(name)) << "no test value for option " << name;
    EXPECT_NE(GetClusteringOption(o, name), values.at(name)) << name << ": already the default";
    SetClusteringOption(o, name, values.at(name), spelling);
    EXPECT_EQ(GetClusteringOption(o, name), values.at(name)) << name;
  }
  EXPECT_EQ(names.size(), values.size());
  // The fields themselves.
  EXPECT_EQ(o.method, ClusterMethod::kCrp);
  EXPECT_EQ(o.budget.relative_spacing, 0.25);
  EXPECT_EQ(o.budget.spacing, 1.5);
  EXPECT_EQ(o.budget.max_points, 123);
  EXPECT_EQ(o.pcgmm.sweeps, 7);
  EXPECT_EQ(o.crp.sweeps, 7);
  EXPECT_EQ(o.pcgmm.alpha, 3.5);
  EXPECT_EQ(o.pcgmm.similarity.rule, LengthScaleRule::kReference);
  EXPECT_EQ(o.pcgmm.similarity.sensitivity, 1.25);
  EXPECT_FALSE(o.pcgmm.sparse);
  EXPECT_EQ(o.pcgmm.similarity.max_neighbors, 12);
  EXPECT_EQ(o.pcgmm.similarity.long_range_links, 17);
  EXPECT_EQ(o.pcgmm.finalize.min_cluster_size, 5);
  EXPECT_EQ(o.crp.finalize.min_cluster_size, 5);
  EXPECT_EQ(o.em.k_max, 9);
  // Defaults read back as they are written.
  const ClusteringOptions d;
  EXPECT_EQ(GetClusteringOption(d, "relative_spacing"), "0.015");
  EXPECT_EQ(GetClusteringOption(d, "method"), "pcgmm");
  EXPECT_EQ(GetClusteringOption(d, "similarity"), "sparse");
  EXPECT_EQ(GetClusteringOption(d, "long_range_links"), "60");
  // Every default survives Get then Set.
  ClusteringOptions copy;
  copy.method = ClusterMethod::kEm;
  copy.budget.relative_spacing = 0.4;
  for (const ClusteringOptionInfo& info : ClusteringOptionTable()) {
    SetClusteringOption(copy, info.name, GetClusteringOption(d, info.name), spelling);
  }
  for (const ClusteringOptionInfo& info : ClusteringOptionTable()) {
    EXPECT_EQ(GetClusteringOption(copy, info.name), GetClusteringOption(d, info.name));
  }
  EXPECT_EQ(copy.budget.relative_spacing, d.budget.relative_spacing);
}

TEST(ClusteringOptionNames, BadTextIsRejectedNamingTheOption) {
  ClusteringOptions o;
  const OptionSpelling flag{"", true};
  const OptionSpelling key{"learning.clustering.", false};
  EXPECT_THAT(MessageOf([&] { SetClusteringOption(o, "relative_spacing", "abc", flag); }),
              HasSubstr("--relative-spacing = \"abc\": must be a number"));
  EXPECT_THAT(MessageOf([&] { SetClusteringOption(o, "relative_spacing", "abc", key); }),
              HasSubstr("learning.clustering.relative_spacing = \"abc\": must be a number"));
  EXPECT_THAT(MessageOf([&] { SetClusteringOption(o, "relative_spacing", "0.1x", flag); }),
              HasSubstr("--relative-spacing = \"0.1x\": must be a number"));
  EXPECT_THAT(MessageOf([&] { SetClusteringOption(o, "max_points", "1.5", flag); }),
              HasSubstr("--max-points = \"1.5\": must be an integer"));
  EXPECT_THAT(MessageOf([&] { SetClusteringOption(o, "long_range_links", "", key); }),
              HasSubstr("learning.clustering.long_range_links = \"\": must be an integer"));
  EXPECT_THAT(MessageOf([&] { SetClusteringOption(o, "method", "kmeans", flag); }),
              HasSubstr("--method = \"kmeans\": must be one of pcgmm, em, crp"));
  EXPECT_THAT(MessageOf([&] { SetClusteringOption(o, "rule", "exact", key); }),
              HasSubstr("learning.clustering.rule = \"exact\": must be paper or reference"));
  EXPECT_THAT(MessageOf([&] { SetClusteringOption(o, "similarity", "full", flag); }),
              HasSubstr("--similarity = \"full\": must be sparse or dense"));
  // Nothing was changed by the rejected values.
  const ClusteringOptions d;
  for (const ClusteringOptionInfo& info : ClusteringOptionTable()) {
    EXPECT_EQ(GetClusteringOption(o, info.name), GetClusteringOption(d, info.name)) << info.name;
  }
}

TEST(ClusteringOptionNames, UnknownNameIsRejectedListingTheKnownOnes) {
  ClusteringOptions o;
  const std::string flag_error = MessageOf([&] {
    SetClusteringOption(o, "relative_spacng", "0.1", {"", true});
  });
  EXPECT_THAT(flag_error, HasSubstr("--relative-spacng: unknown clustering option (known: "));
  for (const ClusteringOptionInfo& info : ClusteringOptionTable()) {
    EXPECT_THAT(flag_error, HasSubstr(std::string(info.name)));
  }
  EXPECT_THAT(flag_error, HasSubstr("method, relative_spacing, spacing, max_points"));
  EXPECT_THAT(MessageOf([&] {
                SetClusteringOption(o, "seed", "3", {"learning.clustering.", false});
              }),
              HasSubstr("learning.clustering.seed: unknown clustering option"));
  EXPECT_THAT(MessageOf([&] { GetClusteringOption(o, "bogus"); }),
              HasSubstr("bogus: unknown clustering option (known: method"));
}

TEST(ClusteringOptionNames, ValidationSpeaksTheUsersSpelling) {
  const OptionSpelling flag{"", true};
  const OptionSpelling key{"learning.clustering.", false};
  ClusteringOptions o;
  EXPECT_EQ(MessageOf([&] { ValidateClusteringOptions(o, flag); }), "(no exception)");
  o.budget.relative_spacing = 0.7;
  const std::string relative = MessageOf([&] { ValidateClusteringOptions(o, flag); });
  EXPECT_THAT(relative, HasSubstr("--relative-spacing = 0.7: must be in [0, 0.5]"));
  EXPECT_THAT(relative, Not(HasSubstr("DataBudgetOptions")));
  EXPECT_THAT(MessageOf([&] { ValidateClusteringOptions(o, key); }),
              HasSubstr("learning.clustering.relative_spacing = 0.7: must be in [0, 0.5]"));
  o = {};
  o.pcgmm.similarity.max_neighbors = -1;
  const std::string neighbors = MessageOf([&] { ValidateClusteringOptions(o, key); });
  EXPECT_THAT(neighbors, HasSubstr("learning.clustering.neighbors = -1: must be >= 0"));
  EXPECT_THAT(neighbors, Not(HasSubstr("SimilarityOptions")));
  o = {};
  o.pcgmm.sweeps = 0;
  EXPECT_THAT(MessageOf([&] { ValidateClusteringOptions(o, flag); }),
              HasSubstr("--sweeps = 0: must be >= 1"));
  o = {};
  o.method = ClusterMethod::kCrp;
  o.crp.sweeps = 0;
  EXPECT_THAT(MessageOf([&] { ValidateClusteringOptions(o, flag); }),
              HasSubstr("--sweeps = 0: must be >= 1"));
  o = {};
  o.pcgmm.similarity.long_range_links = -2;
  EXPECT_THAT(MessageOf([&] { ValidateClusteringOptions(o, flag); }),
              HasSubstr("--long-range-links = -2: must be >= 0"));
  o = {};
  o.budget.max_points = 1;
  EXPECT_THAT(MessageOf([&] { ValidateClusteringOptions(o, key); }),
              HasSubstr("learning.clustering.max_points = 1: must be >= 2"));
  o = {};
  o.method = ClusterMethod::kEm;
  o.em.k_max = 0;
  EXPECT_THAT(MessageOf([&] { ValidateClusteringOptions(o, flag); }),
              HasSubstr("--k-max = 0: must be >= k_min"));
  // A field without a user-facing name keeps the core spelling.
  o = {};
  o.pcgmm.kappa0 = -1.0;
  EXPECT_THAT(MessageOf([&] { ValidateClusteringOptions(o, flag); }),
              HasSubstr("PcgmmOptions.kappa0 = "));
}

TEST(ClusteringOptionNames, FlagsAndKeysAreSpelledFromTheName) {
  EXPECT_EQ(ClusteringOptionFlag("long_range_links"), "--long-range-links");
  EXPECT_EQ(ClusteringOptionFlag("method"), "--method");
  EXPECT_EQ((OptionSpelling{"learning.clustering.", false}.Spell("max_points")),
            "learning.clustering.max_points");
  EXPECT_EQ((OptionSpelling{"ignored.", true}.Spell("max_points")), "--max-points");
}

// ---- 8. The paper's length scale under sub-sampling ----

TEST(LengthScale, PaperRuleIsStableUnderSubsampling) {
  SimilarityOptions so;
  so.rule = LengthScaleRule::kPaper;
  const double sparse = EstimateLengthScale(SpiralCurve(350), so, 1);
  const double dense = EstimateLengthScale(SpiralCurve(3500), so, 1);
  ASSERT_GT(sparse, 0.0);
  ASSERT_GT(dense, 0.0);
  EXPECT_LT(std::max(sparse, dense) / std::min(sparse, dense), 1.25)
      << "l = " << sparse << " at 350 points, " << dense << " at 3500";
  // The same on the generated motion (3 demos).
  const double motion_sparse = EstimateLengthScale(PolylineMotion(117).position, so, 1);
  const double motion_dense = EstimateLengthScale(PolylineMotion(1167).position, so, 1);
  EXPECT_LT(std::max(motion_sparse, motion_dense) / std::min(motion_sparse, motion_dense), 1.25)
      << "l = " << motion_sparse << " at 351 points, " << motion_dense << " at 3501";
}

}  // namespace
}  // namespace attractor::core
