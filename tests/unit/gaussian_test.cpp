#include "attractor/learning/gaussian.hpp"

#include <gtest/gtest.h>

#include <Eigen/Eigenvalues>
#include <Eigen/LU>
#include <cmath>
#include <functional>
#include <limits>
#include <numbers>
#include <random>
#include <string>
#include <vector>

#include "attractor/model/error.hpp"
#include "attractor/model/mixture.hpp"

namespace attractor::core {
namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();
constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
constexpr double kPi = std::numbers::pi;

// Runs `fn`, expects InvalidArgument, and checks that its message contains every fragment.
void ExpectInvalid(const std::function<void()>& fn, const std::vector<std::string>& fragments) {
  try {
    fn();
    ADD_FAILURE() << "expected InvalidArgument containing '" << fragments.front() << "'";
  } catch (const InvalidArgument& e) {
    const std::string msg = e.what();
    for (const std::string& f : fragments) {
      EXPECT_NE(msg.find(f), std::string::npos) << "message '" << msg << "' lacks '" << f << "'";
    }
  }
}

Eigen::MatrixXd RandomSpd(std::mt19937& rng, int m, double ridge = 0.3) {
  std::normal_distribution<double> g(0.0, 1.0);
  Eigen::MatrixXd a(m, m);
  for (int i = 0; i < m; ++i)
    for (int j = 0; j < m; ++j) a(i, j) = g(rng);
  Eigen::MatrixXd s = a * a.transpose() / m + ridge * Eigen::MatrixXd::Identity(m, m);
  return 0.5 * (s + s.transpose());
}

Eigen::VectorXd RandomVector(std::mt19937& rng, int m, double scale = 1.0) {
  std::normal_distribution<double> g(0.0, scale);
  Eigen::VectorXd v(m);
  for (int i = 0; i < m; ++i) v(i) = g(rng);
  return v;
}

Eigen::MatrixXd RandomPoints(std::mt19937& rng, int m, int n, double scale = 1.0) {
  std::normal_distribution<double> g(0.0, scale);
  Eigen::MatrixXd x(m, n);
  for (int j = 0; j < n; ++j)
    for (int i = 0; i < m; ++i) x(i, j) = g(rng);
  return x;
}

// Direct density from the textbook formula with an explicit inverse and determinant (no
// Cholesky), as an independent reference.
double DirectLogDensity(const Eigen::VectorXd& x, const Eigen::VectorXd& mu,
                        const Eigen::MatrixXd& cov) {
  const Eigen::VectorXd d = x - mu;
  const double q = d.dot(cov.inverse() * d);
  return -0.5 *
         (static_cast<double>(x.size()) * std::log(2.0 * kPi) + std::log(cov.determinant()) + q);
}

Mixture TwoComponentMixture() {
  Mixture mix;
  mix.priors = Eigen::Vector2d(0.3, 0.7);
  mix.means = {Eigen::Vector2d(0.0, 0.0), Eigen::Vector2d(2.0, 1.0)};
  Eigen::Matrix2d c0;
  c0 << 1.0, 0.3, 0.3, 0.5;
  Eigen::Matrix2d c1;
  c1 << 0.4, -0.1, -0.1, 2.0;
  mix.covariances = {c0, c1};
  return mix;
}

bool RelNear(double a, double b, double rel) {
  return std::abs(a - b) <= rel * std::max(1.0, std::abs(b));
}

// ---------------------------------------------------------------------------------------------
// LogSumExp

TEST(LogSumExpTest, MatchesDirectSumForModerateValues) {
  std::mt19937 rng(11);
  std::uniform_real_distribution<double> u(-5.0, 5.0);
  for (int trial = 0; trial < 50; ++trial) {
    Eigen::VectorXd v(1 + trial % 7);
    double direct = 0.0;
    for (Eigen::Index i = 0; i < v.size(); ++i) {
      v(i) = u(rng);
      direct += std::exp(v(i));
    }
    EXPECT_NEAR(LogSumExp(v), std::log(direct), 1e-13);
  }
}

TEST(LogSumExpTest, FiniteAndShiftInvariantAtLargeOffsets) {
  Eigen::VectorXd v(3);
  v << 0.5, -1.0, 2.0;
  const double base = LogSumExp(v);
  for (const double offset : {1e6, -1e6}) {
    const Eigen::VectorXd shifted = (v.array() + offset).matrix();
    const double got = LogSumExp(shifted);
    ASSERT_TRUE(std::isfinite(got));
    EXPECT_NEAR(got - offset, base, 1e-9);
  }
  Eigen::VectorXd huge(2);
  huge << 1e150, 1e150;
  EXPECT_TRUE(std::isfinite(LogSumExp(huge)));
  EXPECT_DOUBLE_EQ(LogSumExp(huge), 1e150);
  huge << -1e150, -1e150;
  EXPECT_DOUBLE_EQ(LogSumExp(huge), -1e150);
  Eigen::VectorXd two(2);
  two << 1e6, 1e6;
  EXPECT_NEAR(LogSumExp(two), 1e6 + std::log(2.0), 1e-9);
}

TEST(LogSumExpTest, EdgeCases) {
  EXPECT_EQ(LogSumExp(Eigen::VectorXd()), -kInf);
  Eigen::VectorXd v(3);
  v << -kInf, -kInf, -kInf;
  EXPECT_EQ(LogSumExp(v), -kInf);
  v << -kInf, 0.0, -kInf;
  EXPECT_DOUBLE_EQ(LogSumExp(v), 0.0);
  v << kInf, 0.0, -kInf;
  EXPECT_EQ(LogSumExp(v), kInf);
  v << 1.0, kNaN, 0.0;
  EXPECT_TRUE(std::isnan(LogSumExp(v)));
}

// ---------------------------------------------------------------------------------------------
// GaussianDensity

TEST(GaussianDensityTest, MatchesDirectFormula) {
  std::mt19937 rng(3);
  for (int m = 1; m <= 5; ++m) {
    const Eigen::VectorXd mu = RandomVector(rng, m);
    const Eigen::MatrixXd cov = RandomSpd(rng, m);
    const GaussianDensity g(mu, cov);
    EXPECT_EQ(g.dim(), m);
    EXPECT_NEAR(g.log_det(), std::log(cov.determinant()), 1e-12);
    const Eigen::MatrixXd& l = g.cholesky_l();
    EXPECT_LE((l * l.transpose() - cov).cwiseAbs().maxCoeff(), 1e-12);
    EXPECT_LE(l.triangularView<Eigen::StrictlyUpper>().toDenseMatrix().cwiseAbs().maxCoeff(), 0.0);
    for (int t = 0; t < 10; ++t) {
      const Eigen::VectorXd x = RandomVector(rng, m, 2.0);
      const Eigen::VectorXd d = x - mu;
      EXPECT_NEAR(g.Mahalanobis2(x), d.dot(cov.inverse() * d), 1e-10);
      EXPECT_NEAR(g.LogDensity(x), DirectLogDensity(x, mu, cov), 1e-10);
    }
  }
}

TEST(GaussianDensityTest, StandardNormalValues) {
  const GaussianDensity g(Eigen::Vector2d::Zero(), Eigen::Matrix2d::Identity());
  EXPECT_NEAR(g.LogDensity(Eigen::Vector2d::Zero()), -std::log(2.0 * kPi), 1e-15);
  EXPECT_NEAR(g.LogDensity(Eigen::Vector2d(1.0, 1.0)), -std::log(2.0 * kPi) - 1.0, 1e-15);
  // Far away the log density is finite (no underflow to log 0).
  EXPECT_NEAR(g.LogDensity(Eigen::Vector2d(1e6, 0.0)), -std::log(2.0 * kPi) - 0.5e12, 1e-3);
  // Dimension above the stack buffer takes the heap path; same answer.
  std::mt19937 rng(5);
  const int m = 20;
  const Eigen::VectorXd mu = RandomVector(rng, m);
  const Eigen::MatrixXd cov = RandomSpd(rng, m, 1.0);
  const Eigen::VectorXd x = RandomVector(rng, m);
  EXPECT_NEAR(GaussianDensity(mu, cov).LogDensity(x), DirectLogDensity(x, mu, cov), 1e-9);
}

TEST(GaussianDensityTest, RejectsBadInput) {
  const Eigen::Vector2d mu(0.0, 0.0);
  Eigen::Matrix2d not_spd;
  not_spd << 1.0, 2.0, 2.0, 1.0;
  ExpectInvalid([&] { GaussianDensity(mu, not_spd); },
                {"GaussianDensity: covariance", "not positive definite"});
  Eigen::Matrix2d asym;
  asym << 1.0, 0.5, 0.0, 1.0;
  ExpectInvalid([&] { GaussianDensity(mu, asym); }, {"covariance", "not symmetric"});
  ExpectInvalid([&] { GaussianDensity(mu, Eigen::Matrix3d::Identity()); },
                {"covariance is 3x3, expected 2x2"});
  ExpectInvalid([&] { GaussianDensity(Eigen::Vector2d(kNaN, 0.0), Eigen::Matrix2d::Identity()); },
                {"mean has a non-finite entry"});
  Eigen::Matrix2d nan_cov = Eigen::Matrix2d::Identity();
  nan_cov(1, 1) = kNaN;
  ExpectInvalid([&] { GaussianDensity(mu, nan_cov); }, {"covariance has a non-finite entry"});
  ExpectInvalid([&] { GaussianDensity(Eigen::VectorXd(), Eigen::MatrixXd()); }, {"mean is empty"});
  const GaussianDensity g(mu, Eigen::Matrix2d::Identity());
  ExpectInvalid([&] { g.LogDensity(Eigen::Vector3d::Zero()); }, {"x has size 3, expected 2"});
}

// ---------------------------------------------------------------------------------------------
// Mixture::Validate and FloorEigenvalues

TEST(MixtureValidateTest, AcceptsValidMixture) {
  EXPECT_NO_THROW(TwoComponentMixture().Validate());
}

TEST(MixtureValidateTest, RejectsEveryBrokenRule) {
  {
    Mixture m;
    ExpectInvalid([&] { m.Validate(); }, {"Mixture.priors is empty"});
  }
  {
    Mixture m = TwoComponentMixture();
    m.priors << 0.3, 0.6;
    ExpectInvalid([&] { m.Validate(); }, {"Mixture.priors sum to 0.9", "must sum to 1"});
  }
  {
    Mixture m = TwoComponentMixture();
    m.priors << -0.2, 1.2;
    ExpectInvalid([&] { m.Validate(); }, {"Mixture.priors[0] = -0.2", "must be > 0"});
  }
  {
    Mixture m = TwoComponentMixture();
    m.priors << 1.0, 0.0;
    ExpectInvalid([&] { m.Validate(); }, {"Mixture.priors[1] = 0", "must be > 0"});
  }
  {
    Mixture m = TwoComponentMixture();
    m.priors << kNaN, 0.7;
    ExpectInvalid([&] { m.Validate(); }, {"Mixture.priors[0] = nan"});
  }
  {
    Mixture m = TwoComponentMixture();
    m.means.pop_back();
    ExpectInvalid([&] { m.Validate(); }, {"Mixture.means has 1 entries, expected 2"});
  }
  {
    Mixture m = TwoComponentMixture();
    m.covariances.push_back(Eigen::Matrix2d::Identity());
    ExpectInvalid([&] { m.Validate(); }, {"Mixture.covariances has 3 entries, expected 2"});
  }
  {
    Mixture m = TwoComponentMixture();
    m.means[1] = Eigen::Vector3d::Zero();
    ExpectInvalid([&] { m.Validate(); }, {"Mixture.means[1] has size 3, expected 2"});
  }
  {
    Mixture m = TwoComponentMixture();
    m.means[0] = Eigen::VectorXd();
    m.means[1] = Eigen::VectorXd();
    ExpectInvalid([&] { m.Validate(); }, {"Mixture.means[0] is empty"});
  }
  {
    Mixture m = TwoComponentMixture();
    m.means[1](0) = kInf;
    ExpectInvalid([&] { m.Validate(); }, {"Mixture.means[1] has a non-finite entry"});
  }
  {
    Mixture m = TwoComponentMixture();
    m.covariances[1] = Eigen::Matrix3d::Identity();
    ExpectInvalid([&] { m.Validate(); }, {"Mixture.covariances[1] is 3x3, expected 2x2"});
  }
  {
    Mixture m = TwoComponentMixture();
    m.covariances[0](0, 1) = kNaN;
    ExpectInvalid([&] { m.Validate(); }, {"Mixture.covariances[0] has a non-finite entry"});
  }
  {
    Mixture m = TwoComponentMixture();
    m.covariances[1](0, 1) = 0.5;  // (1, 0) stays -0.1
    ExpectInvalid([&] { m.Validate(); }, {"Mixture.covariances[1] is not symmetric"});
  }
  {
    Mixture m = TwoComponentMixture();
    m.covariances[1] << 1.0, 2.0, 2.0, 1.0;
    ExpectInvalid([&] { m.Validate(); }, {"Mixture.covariances[1] is not positive definite"});
  }
  {
    Mixture m = TwoComponentMixture();
    m.covariances[0] = Eigen::Matrix2d::Zero();
    ExpectInvalid([&] { m.Validate(); }, {"Mixture.covariances[0] is not positive definite"});
  }
}

TEST(FloorEigenvaluesTest, RaisesSmallEigenvaluesKeepingEigenvectors) {
  const double angle = 0.4;
  Eigen::Matrix2d r;
  r << std::cos(angle), -std::sin(angle), std::sin(angle), std::cos(angle);
  const Eigen::Matrix2d c = r * Eigen::Vector2d(4.0, 0.01).asDiagonal() * r.transpose();
  const Eigen::MatrixXd out = FloorEigenvalues(c, 0.25, 0.0);
  const Eigen::Matrix2d expected = r * Eigen::Vector2d(4.0, 1.0).asDiagonal() * r.transpose();
  EXPECT_LE((out - expected).cwiseAbs().maxCoeff(), 1e-12);
  EXPECT_EQ((out - out.transpose()).cwiseAbs().maxCoeff(), 0.0);

  // Absolute floor dominates when larger than ratio * largest.
  const Eigen::MatrixXd abs = FloorEigenvalues(c, 0.0, 0.5);
  const Eigen::Matrix2d expected_abs = r * Eigen::Vector2d(4.0, 0.5).asDiagonal() * r.transpose();
  EXPECT_LE((abs - expected_abs).cwiseAbs().maxCoeff(), 1e-12);

  // Already well conditioned: unchanged.
  const Eigen::Matrix2d good = r * Eigen::Vector2d(2.0, 1.0).asDiagonal() * r.transpose();
  EXPECT_LE((FloorEigenvalues(good, 0.25, 1e-6) - good).cwiseAbs().maxCoeff(), 1e-15);

  // Indefinite input becomes SPD with the requested ratio.
  Eigen::Matrix3d indefinite;
  indefinite << 1.0, 2.0, 0.0, 2.0, 1.0, 0.0, 0.0, 0.0, 0.5;
  const Eigen::MatrixXd fixed = FloorEigenvalues(indefinite, 0.1, 0.0);
  const Eigen::VectorXd ev = Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd>(fixed).eigenvalues();
  EXPECT_NEAR(ev.maxCoeff(), 3.0, 1e-12);
  EXPECT_NEAR(ev.minCoeff(), 0.3, 1e-12);
}

TEST(FloorEigenvaluesTest, RejectsBadArguments) {
  ExpectInvalid([] { FloorEigenvalues(Eigen::MatrixXd::Identity(2, 3), 0.1, 0.0); },
                {"covariance is 2x3"});
  ExpectInvalid([] { FloorEigenvalues(Eigen::Matrix2d::Identity(), 1.5, 0.0); },
                {"min_ratio = 1.5", "[0, 1]"});
  ExpectInvalid([] { FloorEigenvalues(Eigen::Matrix2d::Identity(), 0.1, -1.0); },
                {"abs_floor = -1", ">= 0"});
  Eigen::Matrix2d nan = Eigen::Matrix2d::Identity();
  nan(0, 0) = kNaN;
  ExpectInvalid([&] { FloorEigenvalues(nan, 0.1, 0.0); }, {"non-finite"});
}

// ---------------------------------------------------------------------------------------------
// Responsibilities and LogLikelihood

TEST(ResponsibilitiesTest, MatchesDirectComputationNearData) {
  const Mixture mix = TwoComponentMixture();
  std::mt19937 rng(17);
  const Eigen::MatrixXd x = RandomPoints(rng, 2, 40, 1.5);
  const Eigen::MatrixXd r = Responsibilities(mix, x);
  ASSERT_EQ(r.rows(), 2);
  ASSERT_EQ(r.cols(), 40);
  double ll = 0.0;
  for (int n = 0; n < x.cols(); ++n) {
    double total = 0.0;
    double p[2];
    for (int k = 0; k < 2; ++k) {
      p[k] = mix.priors(k) * std::exp(DirectLogDensity(x.col(n), mix.means[k], mix.covariances[k]));
      total += p[k];
    }
    for (int k = 0; k < 2; ++k) EXPECT_NEAR(r(k, n), p[k] / total, 1e-12);
    EXPECT_NEAR(r.col(n).sum(), 1.0, 1e-15);
    ll += std::log(total);
  }
  EXPECT_NEAR(LogLikelihood(mix, x), ll, 1e-10);
}

TEST(ResponsibilitiesTest, EqualMahalanobisFarAwayGivesThePriors) {
  // Two components mirrored about the y axis with the same covariance: any point on the y axis
  // is at equal Mahalanobis distance, so the responsibilities are exactly the priors, however far.
  Mixture mix;
  mix.priors = Eigen::Vector2d(0.25, 0.75);
  mix.means = {Eigen::Vector2d(-1.0, 0.0), Eigen::Vector2d(1.0, 0.0)};
  mix.covariances = {Eigen::Matrix2d::Identity(), Eigen::Matrix2d::Identity()};
  for (const double offset : {1.0, 1e6, 1e150}) {
    const Eigen::MatrixXd r = Responsibilities(mix, Eigen::Vector2d(0.0, offset));
    ASSERT_TRUE(r.allFinite()) << offset;
    EXPECT_NEAR(r(0, 0), 0.25, 1e-12) << offset;
    EXPECT_NEAR(r(1, 0), 0.75, 1e-12) << offset;
  }
}

TEST(ResponsibilitiesTest, FarAwayTheNearestInMahalanobisTermsWins) {
  // Component 0 is nearer in Euclidean terms but very tight; component 1 is broad. Far along +x,
  // component 1 is nearer in Mahalanobis terms and must take the whole weight (a direct density
  // computation underflows to 0/0 here).
  Mixture mix;
  mix.priors = Eigen::Vector2d(0.9, 0.1);
  mix.means = {Eigen::Vector2d(0.0, 0.0), Eigen::Vector2d(-10.0, 0.0)};
  mix.covariances = {0.01 * Eigen::Matrix2d::Identity(), 100.0 * Eigen::Matrix2d::Identity()};
  for (const double offset : {1e6, 1e150}) {
    const Eigen::Vector2d x(offset, 0.5 * offset);
    const GaussianDensity g0(mix.means[0], mix.covariances[0]);
    const GaussianDensity g1(mix.means[1], mix.covariances[1]);
    ASSERT_LT(g1.Mahalanobis2(x), g0.Mahalanobis2(x));
    const Eigen::MatrixXd r = Responsibilities(mix, x);
    ASSERT_TRUE(r.allFinite()) << offset;
    EXPECT_EQ(r(0, 0), 0.0) << offset;
    EXPECT_EQ(r(1, 0), 1.0) << offset;
    EXPECT_TRUE(std::isfinite(LogLikelihood(mix, x))) << offset;
  }
}

TEST(ResponsibilitiesTest, OverflowingMahalanobisStillPicksTheNearest) {
  // At 1e150 with variances 1e-20 and 1e-18 both squared distances overflow to +inf; the
  // component with the smaller whitened distance (the broader one) takes the weight.
  Mixture mix;
  mix.priors = Eigen::Vector2d(0.5, 0.5);
  mix.means = {Eigen::Vector2d(0.0, 0.0), Eigen::Vector2d(1.0, 0.0)};
  mix.covariances = {1e-20 * Eigen::Matrix2d::Identity(), 1e-18 * Eigen::Matrix2d::Identity()};
  const Eigen::Vector2d x(1e150, 1e150);
  ASSERT_EQ(GaussianDensity(mix.means[0], mix.covariances[0]).Mahalanobis2(x), kInf);
  const Eigen::MatrixXd r = Responsibilities(mix, x);
  ASSERT_TRUE(r.allFinite());
  EXPECT_EQ(r(0, 0), 0.0);
  EXPECT_EQ(r(1, 0), 1.0);
}

TEST(ResponsibilitiesTest, RejectsBadInput) {
  const Mixture mix = TwoComponentMixture();
  ExpectInvalid([&] { Responsibilities(mix, Eigen::MatrixXd::Zero(3, 4)); },
                {"Responsibilities: x has 3 rows, expected 2"});
  Eigen::MatrixXd x = Eigen::MatrixXd::Zero(2, 3);
  x(1, 2) = kNaN;
  ExpectInvalid([&] { Responsibilities(mix, x); }, {"Responsibilities: x has a non-finite entry"});
  ExpectInvalid([&] { LogLikelihood(mix, Eigen::MatrixXd::Zero(1, 4)); },
                {"LogLikelihood: x has 1 rows, expected 2"});
  Mixture bad = mix;
  bad.priors << 0.5, 0.6;
  ExpectInvalid([&] { Responsibilities(bad, Eigen::MatrixXd::Zero(2, 1)); },
                {"Mixture.priors sum to 1.1"});
}

// ---------------------------------------------------------------------------------------------
// KlDivergence

double Kl1d(double mp, double sp2, double mq, double sq2) {
  return 0.5 * std::log(sq2 / sp2) + (sp2 + (mp - mq) * (mp - mq)) / (2.0 * sq2) - 0.5;
}

TEST(KlDivergenceTest, ZeroForIdenticalGaussians) {
  std::mt19937 rng(23);
  for (int m = 1; m <= 4; ++m) {
    const Eigen::VectorXd mu = RandomVector(rng, m);
    const Eigen::MatrixXd cov = RandomSpd(rng, m);
    EXPECT_NEAR(KlDivergence(mu, cov, mu, cov), 0.0, 1e-12);
  }
}

TEST(KlDivergenceTest, ClosedFormIn1dAndSumOverIndependentAxes) {
  const double kl =
      KlDivergence(Eigen::VectorXd::Constant(1, 1.0), Eigen::MatrixXd::Constant(1, 1, 2.0),
                   Eigen::VectorXd::Constant(1, -0.5), Eigen::MatrixXd::Constant(1, 1, 0.5));
  // 0.5 ln(0.25) + (2 + 2.25) / 1 - 0.5
  EXPECT_NEAR(kl, 0.5 * std::log(0.25) + 4.25 - 0.5, 1e-14);
  EXPECT_NEAR(kl, Kl1d(1.0, 2.0, -0.5, 0.5), 1e-14);

  // Diagonal covariances: KL is the sum of the per-axis KLs.
  const Eigen::Vector3d mp(0.3, -1.0, 2.0);
  const Eigen::Vector3d mq(1.0, 0.5, 2.5);
  const Eigen::Vector3d vp(0.5, 2.0, 1.5);
  const Eigen::Vector3d vq(1.0, 0.7, 3.0);
  double sum = 0.0;
  for (int i = 0; i < 3; ++i) sum += Kl1d(mp(i), vp(i), mq(i), vq(i));
  EXPECT_NEAR(
      KlDivergence(mp, vp.asDiagonal().toDenseMatrix(), mq, vq.asDiagonal().toDenseMatrix()), sum,
      1e-13);
}

TEST(KlDivergenceTest, NonNegativeAndMatchesDefinitionOnRandomPairs) {
  std::mt19937 rng(29);
  for (int trial = 0; trial < 300; ++trial) {
    const int m = 1 + trial % 4;
    const Eigen::VectorXd mp = RandomVector(rng, m);
    const Eigen::VectorXd mq = RandomVector(rng, m);
    const Eigen::MatrixXd sp = RandomSpd(rng, m, 0.1);
    const Eigen::MatrixXd sq = RandomSpd(rng, m, 0.1);
    const double kl = KlDivergence(mp, sp, mq, sq);
    const Eigen::MatrixXd sq_inv = sq.inverse();
    const Eigen::VectorXd d = mq - mp;
    const double expected = 0.5 * ((sq_inv * sp).trace() + d.dot(sq_inv * d) - m +
                                   std::log(sq.determinant() / sp.determinant()));
    EXPECT_GT(kl, 0.0) << trial;  // distinct Gaussians: strictly positive
    EXPECT_TRUE(RelNear(kl, expected, 1e-9)) << trial << ": " << kl << " vs " << expected;
  }
}

TEST(KlDivergenceTest, MatchesMonteCarloExpectation) {
  // KL(p||q) = E_p[log p(x) - log q(x)], estimated with seeded samples from p.
  std::mt19937 rng(31);
  Eigen::Vector2d mp(0.0, 1.0);
  Eigen::Vector2d mq(1.0, 0.0);
  Eigen::Matrix2d sp;
  sp << 1.0, 0.4, 0.4, 0.6;
  Eigen::Matrix2d sq;
  sq << 2.0, -0.3, -0.3, 1.0;
  const GaussianDensity p(mp, sp);
  const GaussianDensity q(mq, sq);
  std::normal_distribution<double> g(0.0, 1.0);
  const int n = 200000;
  double sum = 0.0;
  double sum2 = 0.0;
  for (int i = 0; i < n; ++i) {
    const Eigen::Vector2d z(g(rng), g(rng));
    const Eigen::Vector2d x = mp + p.cholesky_l() * z;
    const double v = p.LogDensity(x) - q.LogDensity(x);
    sum += v;
    sum2 += v * v;
  }
  const double mean = sum / n;
  const double se = std::sqrt((sum2 / n - mean * mean) / n);
  EXPECT_NEAR(KlDivergence(mp, sp, mq, sq), mean, 5.0 * se);
}

TEST(KlDivergenceTest, IsAsymmetric) {
  const Eigen::VectorXd m0 = Eigen::VectorXd::Zero(1);
  const Eigen::MatrixXd narrow = Eigen::MatrixXd::Constant(1, 1, 0.1);
  const Eigen::MatrixXd wide = Eigen::MatrixXd::Constant(1, 1, 10.0);
  const double pq = KlDivergence(m0, narrow, m0, wide);
  const double qp = KlDivergence(m0, wide, m0, narrow);
  EXPECT_NEAR(pq, Kl1d(0.0, 0.1, 0.0, 10.0), 1e-14);
  EXPECT_NEAR(qp, Kl1d(0.0, 10.0, 0.0, 0.1), 1e-14);
  EXPECT_GT(std::abs(pq - qp), 1.0);
}

TEST(KlDivergenceTest, RejectsBadInput) {
  const Eigen::Vector2d mu(0.0, 0.0);
  const Eigen::Matrix2d id = Eigen::Matrix2d::Identity();
  ExpectInvalid([&] { KlDivergence(mu, id, Eigen::Vector3d::Zero(), id); },
                {"KlDivergence: mu_q has size 3, expected 2"});
  ExpectInvalid([&] { KlDivergence(mu, Eigen::Matrix3d::Identity(), mu, id); },
                {"KlDivergence: cov_p is 3x3, expected 2x2"});
  Eigen::Matrix2d not_spd;
  not_spd << 1.0, 0.0, 0.0, -1.0;
  ExpectInvalid([&] { KlDivergence(mu, id, mu, not_spd); },
                {"KlDivergence: cov_q is not positive definite"});
  ExpectInvalid([&] { KlDivergence(Eigen::Vector2d(kNaN, 0.0), id, mu, id); },
                {"KlDivergence: mu_p has a non-finite entry"});
  ExpectInvalid([&] { KlDivergence(Eigen::VectorXd(), Eigen::MatrixXd(), mu, id); },
                {"KlDivergence: mu_p is empty"});
}

// ---------------------------------------------------------------------------------------------
// MomentMatch and SufficientStats

std::pair<Eigen::VectorXd, Eigen::MatrixXd> EmpiricalMoments(const Eigen::MatrixXd& x) {
  const Eigen::VectorXd mean = x.rowwise().mean();
  const Eigen::MatrixXd c = x.colwise() - mean;
  return {mean, c * c.transpose() / static_cast<double>(x.cols())};
}

TEST(MomentMatchTest, EqualsMomentsOfTheUnionOfTwoPointSets) {
  std::mt19937 rng(37);
  Eigen::MatrixXd a = RandomPoints(rng, 3, 7);
  Eigen::MatrixXd b = RandomPoints(rng, 3, 12, 2.0);
  b.colwise() += Eigen::Vector3d(3.0, -1.0, 0.5);
  Eigen::MatrixXd both(3, 19);
  both << a, b;
  const auto [mu_a, cov_a] = EmpiricalMoments(a);
  const auto [mu_b, cov_b] = EmpiricalMoments(b);
  const auto [mu_u, cov_u] = EmpiricalMoments(both);
  for (const double scale : {1.0, 10.0, 1.0 / 19.0}) {
    const auto [mu, cov] = MomentMatch(7.0 * scale, mu_a, cov_a, 12.0 * scale, mu_b, cov_b);
    EXPECT_LE((mu - mu_u).cwiseAbs().maxCoeff(), 1e-13) << scale;
    EXPECT_LE((cov - cov_u).cwiseAbs().maxCoeff(), 1e-12) << scale;
  }
  // A zero weight returns the other component.
  const auto [mu0, cov0] = MomentMatch(0.0, mu_a, cov_a, 3.0, mu_b, cov_b);
  EXPECT_LE((mu0 - mu_b).cwiseAbs().maxCoeff(), 0.0);
  EXPECT_LE((cov0 - cov_b).cwiseAbs().maxCoeff(), 1e-15);
}

TEST(MomentMatchTest, RejectsBadInput) {
  const Eigen::Vector2d mu(0.0, 0.0);
  const Eigen::Matrix2d id = Eigen::Matrix2d::Identity();
  ExpectInvalid([&] { MomentMatch(-1.0, mu, id, 1.0, mu, id); }, {"MomentMatch: w_a = -1", ">= 0"});
  ExpectInvalid([&] { MomentMatch(1.0, mu, id, kNaN, mu, id); }, {"MomentMatch: w_b = nan"});
  ExpectInvalid([&] { MomentMatch(0.0, mu, id, 0.0, mu, id); }, {"must not both be 0"});
  ExpectInvalid([&] { MomentMatch(1.0, mu, id, 1.0, Eigen::Vector3d::Zero(), id); },
                {"MomentMatch: mu_b has size 3, expected 2"});
  ExpectInvalid([&] { MomentMatch(1.0, mu, id, 1.0, mu, Eigen::Matrix3d::Identity()); },
                {"MomentMatch: cov_b is 3x3, expected 2x2"});
}

void ExpectStatsNear(const SufficientStats& a, const SufficientStats& b, double tol) {
  EXPECT_EQ(a.n, b.n);
  ASSERT_EQ(a.dim(), b.dim());
  EXPECT_LE((a.sum - b.sum).cwiseAbs().maxCoeff(), tol);
  EXPECT_LE((a.outer - b.outer).cwiseAbs().maxCoeff(), tol);
}

TEST(SufficientStatsTest, AddRemoveMergeAgreeWithOf) {
  std::mt19937 rng(41);
  const Eigen::MatrixXd x = RandomPoints(rng, 3, 25, 2.0);
  const SufficientStats all = SufficientStats::Of(x);
  EXPECT_EQ(all.n, 25.0);
  EXPECT_LE((all.sum - x.rowwise().sum()).cwiseAbs().maxCoeff(), 1e-12);

  SufficientStats inc(3);
  for (int i = 0; i < 25; ++i) inc.Add(x.col(i));
  ExpectStatsNear(inc, all, 1e-12);

  SufficientStats lazy;  // dimension 0 adopts the first point's dimension
  lazy.Add(x.col(0));
  ExpectStatsNear(lazy, SufficientStats::Of(x.leftCols(1)), 0.0);

  SufficientStats removed = all;
  removed.Remove(x.col(0));
  ExpectStatsNear(removed, SufficientStats::Of(x.rightCols(24)), 1e-12);

  SufficientStats merged = SufficientStats::Of(x.leftCols(10));
  merged.Merge(SufficientStats::Of(x.rightCols(15)));
  ExpectStatsNear(merged, all, 1e-12);
  SufficientStats empty;
  empty.Merge(all);
  ExpectStatsNear(empty, all, 0.0);
  merged.Merge(SufficientStats());
  ExpectStatsNear(merged, all, 1e-12);

  const Eigen::VectorXd mean = x.rowwise().mean();
  const Eigen::MatrixXd c = x.colwise() - mean;
  EXPECT_LE((all.Mean() - mean).cwiseAbs().maxCoeff(), 1e-13);
  EXPECT_LE((all.Scatter() - c * c.transpose()).cwiseAbs().maxCoeff(), 1e-11);

  SufficientStats one(3);
  one.Add(x.col(3));
  one.Remove(x.col(3));
  EXPECT_EQ(one.n, 0.0);
  EXPECT_EQ(one.sum.cwiseAbs().maxCoeff(), 0.0);
  EXPECT_EQ(one.outer.cwiseAbs().maxCoeff(), 0.0);
}

TEST(SufficientStatsTest, RejectsBadInput) {
  SufficientStats s(2);
  ExpectInvalid([&] { s.Remove(Eigen::Vector2d::Zero()); },
                {"SufficientStats::Remove: n = 0", "must be >= 1"});
  ExpectInvalid([&] { s.Add(Eigen::Vector3d::Zero()); },
                {"SufficientStats::Add: x has size 3, expected 2"});
  ExpectInvalid([&] { s.Mean(); }, {"SufficientStats::Mean: n = 0", "must be > 0"});
  ExpectInvalid([&] { s.Scatter(); }, {"SufficientStats::Scatter: n = 0"});
  s.Add(Eigen::Vector2d(1.0, 2.0));
  ExpectInvalid([&] { s.Remove(Eigen::Vector3d::Zero()); },
                {"SufficientStats::Remove: x has size 3, expected 2"});
  ExpectInvalid([&] { s.Merge(SufficientStats::Of(Eigen::MatrixXd::Zero(3, 2))); },
                {"SufficientStats::Merge: other has dimension 3, expected 2"});
}

// ---------------------------------------------------------------------------------------------
// NIW prior, posterior, LogMultiGamma and the marginal likelihood

TEST(LogMultiGammaTest, MatchesDefinitionAndRecursion) {
  for (int m = 1; m <= 5; ++m) {
    for (const double a : {0.5 * m, 0.5 * m + 0.01, 1.7 + m, 12.25, 300.0}) {
      if (a <= 0.5 * (m - 1)) continue;
      double def = 0.25 * m * (m - 1) * std::log(kPi);
      for (int j = 1; j <= m; ++j) def += std::lgamma(a + 0.5 * (1 - j));
      EXPECT_NEAR(LogMultiGamma(m, a), def, 1e-12 * std::max(1.0, std::abs(def))) << m << " " << a;
      if (m >= 2) {
        // Gamma_M(a) = pi^((M-1)/2) Gamma(a) Gamma_{M-1}(a - 1/2)
        const double rec =
            0.5 * (m - 1) * std::log(kPi) + std::lgamma(a) + LogMultiGamma(m - 1, a - 0.5);
        EXPECT_NEAR(LogMultiGamma(m, a), rec, 1e-11 * std::max(1.0, std::abs(rec)));
      }
    }
  }
  EXPECT_NEAR(LogMultiGamma(1, 5.0), std::log(24.0), 1e-14);
  ExpectInvalid([] { LogMultiGamma(0, 1.0); }, {"LogMultiGamma: dim = 0", ">= 1"});
  ExpectInvalid([] { LogMultiGamma(3, 1.0); }, {"LogMultiGamma: a = 1", "> (dim - 1) / 2 = 1"});
}

NiwPrior MakePrior(std::mt19937& rng, int m, double kappa0, double nu0) {
  NiwPrior p;
  p.mu0 = RandomVector(rng, m);
  p.kappa0 = kappa0;
  p.nu0 = nu0;
  p.lambda0 = RandomSpd(rng, m, 0.5);
  return p;
}

TEST(NiwPriorTest, FromDataUsesReferenceDefaults) {
  std::mt19937 rng(43);
  const Eigen::MatrixXd x = RandomPoints(rng, 3, 30, 2.0);
  const NiwPrior p = NiwPrior::FromData(x);
  EXPECT_LE((p.mu0 - x.rowwise().mean()).cwiseAbs().maxCoeff(), 1e-14);
  EXPECT_EQ(p.kappa0, 1.0);
  EXPECT_EQ(p.nu0, 3.0);
  const Eigen::MatrixXd c = x.colwise() - x.rowwise().mean();
  const Eigen::MatrixXd cov = c * c.transpose() / 29.0;
  EXPECT_LE((p.lambda0.diagonal() - cov.diagonal()).cwiseAbs().maxCoeff(), 1e-13);
  EXPECT_EQ((p.lambda0 - Eigen::MatrixXd(p.lambda0.diagonal().asDiagonal())).cwiseAbs().maxCoeff(),
            0.0);
  const NiwPrior q = NiwPrior::FromData(x, 0.5, 7.0);
  EXPECT_EQ(q.kappa0, 0.5);
  EXPECT_EQ(q.nu0, 7.0);
  ExpectInvalid([&] { NiwPrior::FromData(x.leftCols(1)); },
                {"NiwPrior::FromData: x has 1 columns, expected >= 2"});
  ExpectInvalid([&] { NiwPrior::FromData(x, -1.0); }, {"NiwPrior.kappa0 = -1"});
  Eigen::MatrixXd flat = x;
  flat.row(1).setConstant(2.0);
  // A still coordinate gets a tiny variance relative to the others (1e-12 of their mean), so
  // that Lambda0 stays positive definite; the others keep theirs.
  const NiwPrior still = NiwPrior::FromData(flat);
  const double floor = 1e-12 * (still.lambda0(0, 0) + still.lambda0(2, 2)) / 3.0;
  EXPECT_NEAR(still.lambda0(1, 1), floor, 1e-6 * floor);
  EXPECT_GT(still.lambda0(1, 1), 0.0);
  EXPECT_EQ(still.lambda0(0, 0), p.lambda0(0, 0));
}

TEST(NiwPriorTest, ValidateRejectsEveryBrokenRule) {
  std::mt19937 rng(47);
  const NiwPrior good = MakePrior(rng, 2, 1.0, 2.0);
  EXPECT_NO_THROW(good.Validate());
  {
    NiwPrior p = good;
    p.mu0 = Eigen::VectorXd();
    ExpectInvalid([&] { p.Validate(); }, {"NiwPrior.mu0 is empty"});
  }
  {
    NiwPrior p = good;
    p.mu0(1) = kNaN;
    ExpectInvalid([&] { p.Validate(); }, {"NiwPrior.mu0 has a non-finite entry"});
  }
  {
    NiwPrior p = good;
    p.kappa0 = 0.0;
    ExpectInvalid([&] { p.Validate(); }, {"NiwPrior.kappa0 = 0: must be > 0"});
  }
  {
    NiwPrior p = good;
    p.kappa0 = kInf;
    ExpectInvalid([&] { p.Validate(); }, {"NiwPrior.kappa0 = inf"});
  }
  {
    NiwPrior p = good;
    p.nu0 = 1.0;
    ExpectInvalid([&] { p.Validate(); }, {"NiwPrior.nu0 = 1: must be > M - 1 = 1"});
  }
  {
    NiwPrior p = good;
    p.lambda0 = Eigen::Matrix3d::Identity();
    ExpectInvalid([&] { p.Validate(); }, {"NiwPrior.lambda0 is 3x3, expected 2x2"});
  }
  {
    NiwPrior p = good;
    p.lambda0(0, 0) = kNaN;
    ExpectInvalid([&] { p.Validate(); }, {"NiwPrior.lambda0 has a non-finite entry"});
  }
  {
    NiwPrior p = good;
    p.lambda0 << 1.0, 0.0, 0.0, -2.0;
    ExpectInvalid([&] { p.Validate(); }, {"NiwPrior.lambda0 is not positive definite"});
  }
  {
    NiwPrior p = good;
    p.lambda0 << 1.0, 0.2, 0.0, 1.0;
    ExpectInvalid([&] { p.Validate(); }, {"NiwPrior.lambda0 is not symmetric"});
  }
}

TEST(NiwPosteriorTest, MatchesAlternativeFormAndCovarianceSummaries) {
  std::mt19937 rng(53);
  const int m = 3;
  const NiwPrior prior = MakePrior(rng, m, 0.7, 4.5);
  const Eigen::MatrixXd x = RandomPoints(rng, m, 9);
  const SufficientStats s = SufficientStats::Of(x);
  const NiwPosterior post = Posterior(prior, s);
  EXPECT_EQ(post.kappa_n, 9.7);
  EXPECT_EQ(post.nu_n, 13.5);
  const Eigen::VectorXd mu_n = (0.7 * prior.mu0 + x.rowwise().sum()) / 9.7;
  EXPECT_LE((post.mu_n - mu_n).cwiseAbs().maxCoeff(), 1e-14);
  // Lambda_n = Lambda0 + sum x x^T + kappa0 mu0 mu0^T - kappa_n mu_n mu_n^T (uncentered form).
  const Eigen::MatrixXd lambda_n = prior.lambda0 + x * x.transpose() +
                                   0.7 * prior.mu0 * prior.mu0.transpose() -
                                   9.7 * mu_n * mu_n.transpose();
  EXPECT_LE((post.lambda_n - lambda_n).cwiseAbs().maxCoeff(), 1e-12);
  EXPECT_LE((post.MeanCovariance() - lambda_n / (13.5 - 4.0)).cwiseAbs().maxCoeff(), 1e-12);
  EXPECT_LE((post.ModeCovariance() - lambda_n / (13.5 + 4.0)).cwiseAbs().maxCoeff(), 1e-12);

  const NiwPosterior none = Posterior(prior, SufficientStats(m));
  EXPECT_EQ(none.kappa_n, 0.7);
  EXPECT_EQ(none.nu_n, 4.5);
  EXPECT_EQ((none.lambda_n - prior.lambda0).cwiseAbs().maxCoeff(), 0.0);
  NiwPosterior low = none;
  low.nu_n = 3.5;
  ExpectInvalid([&] { low.MeanCovariance(); },
                {"NiwPosterior::MeanCovariance: nu_n = 3.5", "must be > M + 1 = 4"});
  ExpectInvalid([&] { Posterior(prior, SufficientStats::Of(Eigen::MatrixXd::Zero(2, 3))); },
                {"Posterior: stats has dimension 2, expected 3"});
}

// Independent reference: the chain rule of posterior predictives. Each predictive is a
// multivariate Student-t; the posterior is updated one point at a time with the rank-one form
// Lambda' = Lambda + kappa/(kappa+1) (x - mu)(x - mu)^T, never the batch formula.
double StudentTLogPdf(const Eigen::VectorXd& x, const Eigen::VectorXd& loc,
                      const Eigen::MatrixXd& scale, double dof) {
  const double m = static_cast<double>(x.size());
  const Eigen::VectorXd d = x - loc;
  const double q = d.dot(scale.inverse() * d);
  return std::lgamma(0.5 * (dof + m)) - std::lgamma(0.5 * dof) - 0.5 * m * std::log(dof * kPi) -
         0.5 * std::log(scale.determinant()) - 0.5 * (dof + m) * std::log1p(q / dof);
}

double ChainRuleLogMarginal(const NiwPrior& prior, const Eigen::MatrixXd& x) {
  const double m = static_cast<double>(x.rows());
  Eigen::VectorXd mu = prior.mu0;
  double kappa = prior.kappa0;
  double nu = prior.nu0;
  Eigen::MatrixXd lambda = prior.lambda0;
  double total = 0.0;
  for (Eigen::Index i = 0; i < x.cols(); ++i) {
    const double dof = nu - m + 1.0;
    const Eigen::MatrixXd scale = lambda * (kappa + 1.0) / (kappa * dof);
    total += StudentTLogPdf(x.col(i), mu, scale, dof);
    const Eigen::VectorXd d = x.col(i) - mu;
    lambda += kappa / (kappa + 1.0) * d * d.transpose();
    mu = (kappa * mu + x.col(i)) / (kappa + 1.0);
    kappa += 1.0;
    nu += 1.0;
  }
  return total;
}

TEST(NiwLogMarginalTest, MatchesChainRuleOfPosteriorPredictives) {
  std::mt19937 rng(59);
  int checked = 0;
  for (int m = 1; m <= 3; ++m) {
    for (const double kappa0 : {0.3, 1.0, 4.0}) {
      for (const double nu_extra : {0.5, 1.0, 3.0}) {  // nu0 = M - 1 + extra > M - 1
        const NiwPrior prior = MakePrior(rng, m, kappa0, m - 1.0 + nu_extra);
        for (const int n : {1, 2, 3, 7, 25}) {
          Eigen::MatrixXd x = RandomPoints(rng, m, n, 1.5);
          x.colwise() += Eigen::VectorXd::Constant(m, 0.7);
          const double got = NiwLogMarginal(prior, SufficientStats::Of(x));
          const double expected = ChainRuleLogMarginal(prior, x);
          EXPECT_TRUE(RelNear(got, expected, 1e-9))
              << "M=" << m << " kappa0=" << kappa0 << " nu0=" << prior.nu0 << " n=" << n << ": "
              << got << " vs " << expected;
          ++checked;
        }
      }
    }
  }
  EXPECT_EQ(checked, 3 * 3 * 3 * 5);
}

// Independent reference in 1-D: the NIW prior is mu | s ~ N(mu0, s / kappa0),
// s ~ Inv-Gamma(nu0 / 2, Lambda0 / 2). Integrate likelihood x prior numerically over (mu, s)
// with the trapezoid rule on t = log s and mu = c + sqrt(s / (kappa0 + n)) u; both integrands are
// smooth and decay fast, so the rule converges geometrically.
double NumericLogMarginal1d(const NiwPrior& prior, const Eigen::VectorXd& x) {
  const double mu0 = prior.mu0(0);
  const double k0 = prior.kappa0;
  const double a = 0.5 * prior.nu0;
  const double b = 0.5 * prior.lambda0(0, 0);
  const double n = static_cast<double>(x.size());
  const double c = (k0 * mu0 + x.sum()) / (k0 + n);
  const double ht = 0.05;
  const double hu = 0.25;
  std::vector<double> logs;
  for (double t = -30.0; t <= 60.0; t += ht) {
    const double s = std::exp(t);
    const double width = std::sqrt(s / (k0 + n));
    const double log_ig = a * std::log(b) - std::lgamma(a) - (a + 1.0) * t - b / s;
    for (double u = -14.0; u <= 14.0; u += hu) {
      const double mu = c + width * u;
      double f =
          log_ig - 0.5 * std::log(2.0 * kPi * s / k0) - 0.5 * k0 * (mu - mu0) * (mu - mu0) / s;
      for (Eigen::Index i = 0; i < x.size(); ++i) {
        f += -0.5 * std::log(2.0 * kPi * s) - 0.5 * (x(i) - mu) * (x(i) - mu) / s;
      }
      logs.push_back(f + t + std::log(width));  // Jacobians ds = s dt, dmu = width du
    }
  }
  const Eigen::Map<const Eigen::VectorXd> v(logs.data(), static_cast<Eigen::Index>(logs.size()));
  return LogSumExp(v) + std::log(ht * hu);
}

TEST(NiwLogMarginalTest, MatchesNumericalIntegrationIn1d) {
  std::mt19937 rng(61);
  for (const int n : {1, 2, 3}) {
    for (const double nu0 : {0.8, 1.0, 2.5}) {
      NiwPrior prior;
      prior.mu0 = Eigen::VectorXd::Constant(1, 0.4);
      prior.kappa0 = n == 2 ? 0.5 : 1.0;
      prior.nu0 = nu0;
      prior.lambda0 = Eigen::MatrixXd::Constant(1, 1, 1.3);
      const Eigen::MatrixXd x = RandomPoints(rng, 1, n, 1.2);
      const double got = NiwLogMarginal(prior, SufficientStats::Of(x));
      const double numeric = NumericLogMarginal1d(prior, x.row(0).transpose());
      EXPECT_NEAR(got, numeric, 1e-9) << "n=" << n << " nu0=" << nu0;
    }
  }
}

TEST(NiwLogMarginalTest, ZeroForNoPointsAndRejectsBadPrior) {
  std::mt19937 rng(67);
  NiwPrior prior = MakePrior(rng, 2, 1.0, 2.0);
  EXPECT_EQ(NiwLogMarginal(prior, SufficientStats(2)), 0.0);
  const SufficientStats s = SufficientStats::Of(RandomPoints(rng, 2, 4));
  NiwPrior bad = prior;
  bad.nu0 = 0.5;
  ExpectInvalid([&] { NiwLogMarginal(bad, s); }, {"prior.nu0 = 0.5", "> M - 1 = 1"});
  bad = prior;
  bad.kappa0 = -2.0;
  ExpectInvalid([&] { NiwLogMarginal(bad, s); }, {"prior.kappa0 = -2"});
  bad = prior;
  bad.lambda0 << 1.0, 0.0, 0.0, -1.0;
  ExpectInvalid([&] { NiwLogMarginal(bad, s); }, {"prior.lambda0 is not positive definite"});
  bad = prior;
  bad.lambda0 = Eigen::Matrix3d::Identity();
  ExpectInvalid([&] { NiwLogMarginal(bad, s); }, {"prior.lambda0 is 3x3, expected 2x2"});
  ExpectInvalid([&] { NiwLogMarginal(prior, SufficientStats::Of(Eigen::MatrixXd::Zero(3, 2))); },
                {"stats has dimension 3, expected 2"});
}

}  // namespace
}  // namespace attractor::core
