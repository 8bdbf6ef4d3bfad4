// Baseline mixtures: EM-GMM with BIC model selection and the CRP-GMM.

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <Eigen/Core>
#include <Eigen/LU>
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <functional>
#include <limits>
#include <map>
#include <numbers>
#include <random>
#include <string>
#include <vector>

#include "attractor/learning/clustering.hpp"
#include "attractor/learning/gaussian.hpp"
#include "attractor/model/error.hpp"
#include "crp_gmm_internal.hpp"
#include "exception_message.hpp"

namespace attractor::core {
namespace {

using ::testing::HasSubstr;

// Standard normal draws by Box-Muller from the raw 64-bit stream (same on every library).
class Normal {
 public:
  explicit Normal(std::uint64_t seed) : rng_(seed) {}
  double operator()() {
    const double u1 = (static_cast<double>(rng_() >> 11) + 0.5) * 0x1.0p-53;
    const double u2 = static_cast<double>(rng_() >> 11) * 0x1.0p-53;
    return std::sqrt(-2.0 * std::log(u1)) * std::cos(2.0 * std::numbers::pi * u2);
  }

 private:
  std::mt19937_64 rng_;
};

struct Truth {
  std::vector<Eigen::Vector2d> means;
  std::vector<Eigen::Matrix2d> chol;  // covariance = L L^T
};

Truth ThreeClusters() {
  Truth t;
  t.means = {Eigen::Vector2d(0.0, 0.0), Eigen::Vector2d(10.0, 0.0), Eigen::Vector2d(5.0, 9.0)};
  Eigen::Matrix2d a, b, c;
  a << 1.0, 0.0, 0.3, 0.6;
  b << 0.7, 0.0, -0.2, 0.9;
  c << 0.8, 0.0, 0.0, 0.8;
  t.chol = {a, b, c};
  return t;
}

// `per_cluster` points from each true Gaussian, interleaved so that no cluster is contiguous.
PointSet Sample(const Truth& truth, int per_cluster, std::uint64_t seed) {
  Normal normal(seed);
  const int k = static_cast<int>(truth.means.size());
  const int n = k * per_cluster;
  PointSet points;
  points.position.resize(2, n);
  points.velocity = Eigen::MatrixXd::Zero(2, n);
  for (int i = 0; i < n; ++i) {
    const int c = i % k;
    const Eigen::Vector2d z(normal(), normal());
    points.position.col(i) =
        truth.means[static_cast<size_t>(c)] + truth.chol[static_cast<size_t>(c)] * z;
    points.demo.push_back(c);
    points.sample.push_back(i / k);
  }
  return points;
}

// Each true mean must have a fitted mean within `tol`, and the matching must be one-to-one.
void ExpectMeansRecovered(const Mixture& mixture, const Truth& truth, double tol) {
  ASSERT_EQ(mixture.size(), static_cast<int>(truth.means.size()));
  std::vector<int> used(truth.means.size(), 0);
  for (const Eigen::Vector2d& mu : truth.means) {
    int best = -1;
    double best_d = std::numeric_limits<double>::infinity();
    for (int k = 0; k < mixture.size(); ++k) {
      const double d = (mixture.means[static_cast<size_t>(k)] - mu).norm();
      if (d < best_d) {
        best_d = d;
        best = k;
      }
    }
    EXPECT_LT(best_d, tol) << "true mean " << mu.transpose();
    ASSERT_GE(best, 0);
    ++used[static_cast<size_t>(best)];
  }
  for (int u : used) EXPECT_EQ(u, 1);
}

// Labels must agree with the generating cluster up to a permutation (well separated data).
void ExpectPartitionRecovered(const std::vector<int>& labels, const PointSet& points,
                              double min_purity) {
  ASSERT_EQ(static_cast<int>(labels.size()), points.size());
  std::vector<std::vector<int>> counts(3, std::vector<int>(3, 0));
  for (int i = 0; i < points.size(); ++i) {
    const int label = labels[static_cast<size_t>(i)];
    ASSERT_GE(label, 0);
    ASSERT_LT(label, 3);
    ++counts[static_cast<size_t>(points.demo[static_cast<size_t>(i)])][static_cast<size_t>(label)];
  }
  int agree = 0;
  for (const auto& row : counts) agree += *std::max_element(row.begin(), row.end());
  EXPECT_GE(agree, min_purity * points.size());
}

std::string ErrorOf(const std::function<void()>& f) {
  return attractor::testing::MessageOf<InvalidArgument>(f);
}

// ---------------------------------------------------------------------------------------------
// EM-GMM

TEST(EmGmm, RecoversThreeSeparatedGaussiansAndBicIsMinimalAtThree) {
  const Truth truth = ThreeClusters();
  const PointSet points = Sample(truth, 150, 7);
  EmOptions options;
  options.k_min = 1;
  options.k_max = 6;
  options.seed = 3;
  const ClusterResult r = FitEmGmm(points, options);
  ASSERT_NO_THROW(r.mixture.Validate());
  EXPECT_EQ(r.summary.method, ClusterMethod::kEm);
  EXPECT_EQ(r.summary.K, 3);
  ASSERT_EQ(r.summary.bic.size(), 6u);
  const auto min_it = std::min_element(r.summary.bic.begin(), r.summary.bic.end());
  EXPECT_EQ(min_it - r.summary.bic.begin(), 2) << "BIC minimum must be at K = 3";
  ExpectMeansRecovered(r.mixture, truth, 0.25);
  ExpectPartitionRecovered(r.labels, points, 0.99);
  for (int k = 0; k < 3; ++k) EXPECT_NEAR(r.mixture.priors[k], 1.0 / 3.0, 0.03);
  EXPECT_EQ(r.summary.termination, ClusterTermination::kCompleted);
  EXPECT_EQ(r.summary.n_points, points.size());
  EXPECT_EQ(r.summary.dim, 2);
  EXPECT_EQ(r.summary.map_iteration, -1);
  EXPECT_EQ(static_cast<int>(r.summary.log_posterior.size()), r.summary.iterations);
  EXPECT_DOUBLE_EQ(r.summary.log_posterior_map, r.summary.log_posterior.back());
  EXPECT_THAT(r.summary.message, HasSubstr("K = 3"));
  EXPECT_GE(r.summary.seconds_total, r.summary.seconds_sampler);
}

TEST(EmGmm, BicUsesTheFullCovarianceParameterCount) {
  const PointSet points = Sample(ThreeClusters(), 60, 11);
  EmOptions options;
  options.k_min = 3;
  options.k_max = 3;
  const ClusterResult r = FitEmGmm(points, options);
  ASSERT_EQ(r.summary.bic.size(), 1u);
  const double n = points.size();
  const double p = (3 - 1) + 3 * 2 + 3 * 2 * 3 / 2.0;  // 17 for K = 3, M = 2
  EXPECT_NEAR(r.summary.bic[0], -2.0 * r.summary.log_posterior_map + p * std::log(n), 1e-8);
}

TEST(EmGmm, SingleComponentIsTheMaximumLikelihoodGaussian) {
  const PointSet points = Sample(ThreeClusters(), 40, 5);
  EmOptions options;
  options.k_min = 1;
  options.k_max = 1;
  options.regularization = 0.0;
  const ClusterResult r = FitEmGmm(points, options);
  ASSERT_EQ(r.mixture.size(), 1);
  const Eigen::VectorXd mean = points.position.rowwise().mean();
  const Eigen::MatrixXd centered = points.position.colwise() - mean;
  const Eigen::MatrixXd cov = centered * centered.transpose() / points.size();
  EXPECT_LT((r.mixture.means[0] - mean).norm(), 1e-10);
  EXPECT_LT((r.mixture.covariances[0] - cov).norm(), 1e-9);
  EXPECT_DOUBLE_EQ(r.mixture.priors[0], 1.0);
  // Log-likelihood of the ML Gaussian in closed form: -N/2 (log|2 pi S| + M).
  const double expected =
      -0.5 * points.size() * (std::log((2.0 * std::numbers::pi * cov).determinant()) + 2.0);
  EXPECT_NEAR(r.summary.log_posterior_map, expected, 1e-8 * std::abs(expected));
}

TEST(EmGmm, SameSeedSameResult) {
  const PointSet points = Sample(ThreeClusters(), 50, 21);
  EmOptions options;
  options.k_max = 5;
  options.seed = 99;
  const ClusterResult a = FitEmGmm(points, options);
  const ClusterResult b = FitEmGmm(points, options);
  EXPECT_EQ(a.labels, b.labels);
  EXPECT_EQ(a.summary.bic, b.summary.bic);
  EXPECT_EQ(a.summary.log_posterior, b.summary.log_posterior);
}

TEST(EmGmm, ReportsMaxIterationsWhenNotConverged) {
  const PointSet points = Sample(ThreeClusters(), 50, 2);
  EmOptions options;
  options.k_min = 4;
  options.k_max = 4;
  options.max_iterations = 1;
  options.tolerance = 1e-15;
  const ClusterResult r = FitEmGmm(points, options);
  EXPECT_EQ(r.summary.termination, ClusterTermination::kMaxIterations);
  EXPECT_EQ(r.summary.iterations, 1);
  EXPECT_THAT(r.summary.message, HasSubstr("no convergence"));
  ASSERT_NO_THROW(r.mixture.Validate());
}

TEST(EmGmm, CapsKAtTheNumberOfPoints) {
  PointSet points;
  points.position.resize(2, 3);
  points.position << 0.0, 1.0, 5.0, 0.0, 2.0, 1.0;
  points.velocity = Eigen::MatrixXd::Zero(2, 3);
  EmOptions options;
  options.k_min = 1;
  options.k_max = 10;
  const ClusterResult r = FitEmGmm(points, options);
  EXPECT_EQ(r.summary.bic.size(), 3u);
  EXPECT_LE(r.summary.K, 3);
  EXPECT_THAT(r.summary.message, HasSubstr("capped at N = 3"));
  ASSERT_NO_THROW(r.mixture.Validate());
}

TEST(EmGmm, DuplicatePointsDoNotBreakTheFit) {
  PointSet points;
  points.position = Eigen::MatrixXd::Zero(2, 20);
  points.position.rightCols(10).setOnes();
  points.velocity = Eigen::MatrixXd::Zero(2, 20);
  EmOptions options;
  options.k_min = 1;
  options.k_max = 4;
  const ClusterResult r = FitEmGmm(points, options);
  ASSERT_NO_THROW(r.mixture.Validate());
  for (double b : r.summary.bic) EXPECT_TRUE(std::isfinite(b));
}

TEST(EmOptionsValidate, RejectsEveryInvalidField) {
  EXPECT_NO_THROW(EmOptions{}.Validate());
  auto check = [](auto mutate, const std::string& expected) {
    EmOptions o;
    mutate(o);
    EXPECT_THAT(ErrorOf([&] { o.Validate(); }), HasSubstr(expected));
  };
  check([](EmOptions& o) { o.k_min = 0; }, "EmOptions.k_min = 0: must be >= 1");
  check(
      [](EmOptions& o) {
        o.k_min = 4;
        o.k_max = 3;
      },
      "EmOptions.k_max = 3: must be >= k_min = 4");
  check([](EmOptions& o) { o.restarts = 0; }, "EmOptions.restarts = 0: must be >= 1");
  check([](EmOptions& o) { o.max_iterations = -2; }, "EmOptions.max_iterations = -2: must be >= 1");
  check([](EmOptions& o) { o.tolerance = 0.0; }, "EmOptions.tolerance = 0: must be finite and > 0");
  check([](EmOptions& o) { o.tolerance = std::numeric_limits<double>::quiet_NaN(); },
        "EmOptions.tolerance = nan: must be finite and > 0");
  check([](EmOptions& o) { o.regularization = -1.0; },
        "EmOptions.regularization = -1: must be finite and >= 0");
  check([](EmOptions& o) { o.regularization = std::numeric_limits<double>::infinity(); },
        "EmOptions.regularization = inf: must be finite and >= 0");
}

TEST(EmGmm, FitRejectsInvalidOptions) {
  const PointSet points = Sample(ThreeClusters(), 5, 1);
  EmOptions options;
  options.restarts = 0;
  EXPECT_THAT(ErrorOf([&] { FitEmGmm(points, options); }), HasSubstr("EmOptions.restarts = 0"));
}

TEST(EmGmm, FitRejectsInvalidPoints) {
  PointSet one;
  one.position = Eigen::MatrixXd::Zero(2, 1);
  one.velocity = Eigen::MatrixXd::Zero(2, 1);
  EXPECT_THAT(ErrorOf([&] { FitEmGmm(one); }), HasSubstr("need at least 2"));

  PointSet nan = Sample(ThreeClusters(), 5, 1);
  nan.position(1, 4) = std::numeric_limits<double>::quiet_NaN();
  EXPECT_THAT(ErrorOf([&] { FitEmGmm(nan); }), HasSubstr("points.position(1, 4)"));
  EXPECT_THAT(ErrorOf([&] { FitEmGmm(nan); }), HasSubstr("must be finite"));

  PointSet bad_velocity = Sample(ThreeClusters(), 5, 1);
  bad_velocity.velocity.resize(2, 3);
  EXPECT_THAT(ErrorOf([&] { FitEmGmm(bad_velocity); }), HasSubstr("points.velocity is 2 x 3"));
}

// ---------------------------------------------------------------------------------------------
// CRP-GMM

TEST(CrpGmm, RecoversThreeSeparatedGaussians) {
  const Truth truth = ThreeClusters();
  const PointSet points = Sample(truth, 150, 7);
  CrpOptions options;
  options.sweeps = 30;
  options.seed = 5;
  const ClusterResult r = FitCrpGmm(points, options);
  ASSERT_NO_THROW(r.mixture.Validate());
  EXPECT_EQ(r.summary.method, ClusterMethod::kCrp);
  EXPECT_EQ(r.summary.K, 3);
  ExpectMeansRecovered(r.mixture, truth, 0.25);
  ExpectPartitionRecovered(r.labels, points, 0.99);
  EXPECT_EQ(r.summary.termination, ClusterTermination::kCompleted);
  EXPECT_EQ(r.summary.iterations, 30);
  ASSERT_EQ(r.summary.log_posterior.size(), 30u);
  ASSERT_GE(r.summary.map_iteration, 0);
  ASSERT_LT(r.summary.map_iteration, 30);
  const double best =
      *std::max_element(r.summary.log_posterior.begin(), r.summary.log_posterior.end());
  EXPECT_DOUBLE_EQ(r.summary.log_posterior_map, best);
  EXPECT_DOUBLE_EQ(r.summary.log_posterior[static_cast<size_t>(r.summary.map_iteration)], best);
  EXPECT_THAT(r.summary.message, HasSubstr("K = 3"));
  EXPECT_EQ(r.summary.n_points, points.size());
}

TEST(CrpGmm, SameSeedSameResult) {
  const PointSet points = Sample(ThreeClusters(), 50, 21);
  CrpOptions options;
  options.sweeps = 10;
  options.seed = 42;
  const ClusterResult a = FitCrpGmm(points, options);
  const ClusterResult b = FitCrpGmm(points, options);
  EXPECT_EQ(a.labels, b.labels);
  EXPECT_EQ(a.summary.log_posterior, b.summary.log_posterior);
  EXPECT_EQ(a.summary.map_iteration, b.summary.map_iteration);
}

TEST(CrpGmm, LogPosteriorOfOneTableMatchesTheClosedForm) {
  // With a tiny alpha and one tight blob the sampler keeps a single table. Its log posterior is
  // the CRP prior of one table of N, lgamma(alpha) + log(alpha) + lgamma(N) - lgamma(alpha + N),
  // plus the NIW marginal of all points under mu0 = mean, Lambda0 = diag(cov) * scale.
  Truth one;
  one.means = {Eigen::Vector2d(1.0, 2.0)};
  Eigen::Matrix2d l;
  l << 0.5, 0.0, 0.1, 0.4;
  one.chol = {l};
  const PointSet points = Sample(one, 80, 3);
  CrpOptions options;
  options.alpha = 1e-6;
  options.kappa0 = 0.5;
  options.lambda0_scale = 2.0;
  options.sweeps = 5;
  const ClusterResult r = FitCrpGmm(points, options);
  ASSERT_EQ(r.summary.K, 1);

  const Eigen::MatrixXd& x = points.position;
  const double n = points.size();
  NiwPrior prior;
  prior.mu0 = x.rowwise().mean();
  prior.kappa0 = 0.5;
  prior.nu0 = 2.0;  // nu0 = 0 means M
  const Eigen::MatrixXd centered = x.colwise() - prior.mu0;
  prior.lambda0 =
      Eigen::MatrixXd((centered * centered.transpose() / (n - 1.0)).diagonal().asDiagonal()) * 2.0;
  const double alpha = options.alpha;
  const double expected = std::lgamma(alpha) + std::log(alpha) + std::lgamma(n) -
                          std::lgamma(alpha + n) + NiwLogMarginal(prior, SufficientStats::Of(x));
  ASSERT_EQ(r.summary.log_posterior.size(), 5u);
  for (double v : r.summary.log_posterior) EXPECT_NEAR(v, expected, 1e-9 * std::abs(expected));
}

// All set partitions of {0..n-1} as label vectors in first-appearance order.
void EnumeratePartitions(int n, std::vector<int>* current, int max_label,
                         std::vector<std::vector<int>>* out) {
  if (static_cast<int>(current->size()) == n) {
    out->push_back(*current);
    return;
  }
  for (int v = 0; v <= max_label + 1; ++v) {
    current->push_back(v);
    EnumeratePartitions(n, current, std::max(max_label, v), out);
    current->pop_back();
  }
}

std::vector<int> Canonical(const std::vector<int>& labels) {
  std::map<int, int> dense;
  std::vector<int> out;
  for (int l : labels)
    out.push_back(dense.try_emplace(l, static_cast<int>(dense.size())).first->second);
  return out;
}

// The chain's visit frequencies over the 203 partitions of 6 points must match the exact DP
// posterior (CRP prior times NIW marginals), with and without the split-merge moves; a
// state-dependent number of split-merge steps, for one, fails this by a wide margin.
TEST(CrpSampler, StationaryDistributionIsTheExactPosterior) {
  const int n = 6;
  Eigen::MatrixXd x(2, n);
  x << 0.0, 0.3, 5.0, 5.2, 2.5, 9.0,  //
      0.0, 0.5, 0.0, 0.4, 3.0, 1.0;
  NiwPrior prior;
  prior.mu0 = x.rowwise().mean();
  prior.kappa0 = 1.0;
  prior.nu0 = 2.0;
  const Eigen::MatrixXd centered = x.colwise() - prior.mu0;
  prior.lambda0 =
      Eigen::MatrixXd((centered * centered.transpose() / (n - 1.0)).diagonal().asDiagonal()) * 0.2;
  const double alpha = 1.0;

  std::vector<std::vector<int>> partitions;
  std::vector<int> current{0};
  EnumeratePartitions(n, &current, 0, &partitions);
  ASSERT_EQ(partitions.size(), 203u);  // Bell(6)
  std::vector<double> log_p;
  for (const auto& part : partitions) {
    const int k = *std::max_element(part.begin(), part.end()) + 1;
    double lp = 0.0;
    for (int c = 0; c < k; ++c) {
      SufficientStats s(2);
      for (int i = 0; i < n; ++i) {
        if (part[static_cast<size_t>(i)] == c) s.Add(x.col(i));
      }
      lp += std::log(alpha) + std::lgamma(s.n) + NiwLogMarginal(prior, s);
    }
    log_p.push_back(lp);
  }
  const double max_lp = *std::max_element(log_p.begin(), log_p.end());
  double z = 0.0;
  for (double lp : log_p) z += std::exp(lp - max_lp);
  std::map<std::vector<int>, double> exact;
  for (size_t p = 0; p < partitions.size(); ++p) {
    exact[partitions[p]] = std::exp(log_p[p] - max_lp) / z;
  }

  for (int moves : {0, 3}) {
    internal::CrpSampler sampler(x, prior, alpha, moves);
    std::mt19937_64 rng(17);
    sampler.Initialize(rng);
    const int sweeps = 40000;
    std::map<std::vector<int>, double> freq;
    for (int s = 0; s < sweeps; ++s) {
      sampler.Sweep(rng);
      freq[Canonical(sampler.labels())] += 1.0 / sweeps;
    }
    double tv = 0.0;
    for (const auto& [part, p] : exact) tv += 0.5 * std::abs(p - freq[part]);
    EXPECT_LT(tv, 0.03) << "split-merge moves per sweep: " << moves;
    // The log posterior the sampler reports is the exact one of its current partition.
    const auto it = std::find(partitions.begin(), partitions.end(), Canonical(sampler.labels()));
    ASSERT_NE(it, partitions.end());
    EXPECT_NEAR(sampler.LogPosterior(),
                log_p[static_cast<size_t>(it - partitions.begin())] + std::lgamma(alpha) -
                    std::lgamma(alpha + n),
                1e-9);
  }
}

TEST(CrpOptionsValidate, RejectsEveryInvalidField) {
  EXPECT_NO_THROW(CrpOptions{}.Validate());
  auto check = [](auto mutate, const std::string& expected) {
    CrpOptions o;
    mutate(o);
    EXPECT_THAT(ErrorOf([&] { o.Validate(); }), HasSubstr(expected));
  };
  check([](CrpOptions& o) { o.alpha = 0.0; }, "CrpOptions.alpha = 0: must be finite and > 0");
  check([](CrpOptions& o) { o.alpha = std::numeric_limits<double>::infinity(); },
        "CrpOptions.alpha = inf: must be finite and > 0");
  check([](CrpOptions& o) { o.kappa0 = -1.0; }, "CrpOptions.kappa0 = -1: must be finite and > 0");
  check([](CrpOptions& o) { o.nu0 = -0.5; },
        "CrpOptions.nu0 = -0.5: must be 0 (meaning M) or > M - 1");
  check([](CrpOptions& o) { o.lambda0_scale = 0.0; },
        "CrpOptions.lambda0_scale = 0: must be finite and > 0");
  check([](CrpOptions& o) { o.sweeps = 0; }, "CrpOptions.sweeps = 0: must be >= 1");
  check([](CrpOptions& o) { o.finalize.min_cluster_size = 0; },
        "FinalizeOptions.min_cluster_size = 0");
}

TEST(CrpGmm, FitRejectsNu0NotAboveDimensionMinusOne) {
  const PointSet points = Sample(ThreeClusters(), 5, 1);
  CrpOptions options;
  options.nu0 = 0.5;  // M = 2 needs nu0 > 1
  EXPECT_THAT(ErrorOf([&] { FitCrpGmm(points, options); }),
              HasSubstr("CrpOptions.nu0 = 0.5: must be 0 (meaning M) or > M - 1 = 1"));
}

TEST(CrpGmm, FitRejectsInvalidPoints) {
  PointSet one;
  one.position = Eigen::MatrixXd::Zero(3, 1);
  one.velocity = Eigen::MatrixXd::Zero(3, 1);
  EXPECT_THAT(ErrorOf([&] { FitCrpGmm(one); }), HasSubstr("need at least 2"));

  PointSet inf = Sample(ThreeClusters(), 5, 1);
  inf.position(0, 2) = std::numeric_limits<double>::infinity();
  EXPECT_THAT(ErrorOf([&] { FitCrpGmm(inf); }), HasSubstr("points.position(0, 2)"));
}

}  // namespace
}  // namespace attractor::core
