#include "attractor/model/lpvds.hpp"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>
#include <Eigen/LU>
#include <algorithm>
#include <atomic>
#include <cerrno>
#include <cmath>
#include <cstdlib>
#include <functional>
#include <limits>
#include <new>
#include <numbers>
#include <random>
#include <string>
#include <vector>

#include "attractor/model/error.hpp"
#include "counting_allocator.hpp"  // replaces new/delete and malloc: one per program

namespace attractor::core {
namespace {

using ::testing::HasSubstr;

using testing::AllocationCounts;
using testing::CountAllocations;

// A random model: K components in M dimensions, A_k = S_k - (a_k I + L_k L_k^T) with S_k skew,
// so A_k + A_k^T = -2 (a_k I + L_k L_k^T) <= -2 a_k I (QLF-stable), b_k = -A_k x*.
LpvDsParameters RandomParams(int k_count, int m, unsigned seed) {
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
  p.attractor = random_matrix(m, 1).col(0);
  p.mixture.priors = Eigen::VectorXd::Zero(k_count);
  for (int k = 0; k < k_count; ++k) {
    p.mixture.priors(k) = uniform(rng);
    p.mixture.means.push_back(10.0 * random_matrix(m, 1).col(0));
    const Eigen::MatrixXd r = random_matrix(m, m);
    p.mixture.covariances.push_back(r * r.transpose() + 0.5 * Eigen::MatrixXd::Identity(m, m));
    const Eigen::MatrixXd w = random_matrix(m, m);
    const Eigen::MatrixXd l = 0.5 * random_matrix(m, m);
    const Eigen::MatrixXd a =
        (w - w.transpose()) - uniform(rng) * Eigen::MatrixXd::Identity(m, m) - l * l.transpose();
    p.a.push_back(a);
    p.b.push_back(-a * p.attractor);
  }
  p.mixture.priors /= p.mixture.priors.sum();
  return p;
}

// Direct evaluation of paper eq. 1 from the densities, as the reference code does.
double DirectDensity(const Eigen::VectorXd& x, const Eigen::VectorXd& mu,
                     const Eigen::MatrixXd& s) {
  const int m = static_cast<int>(x.size());
  const Eigen::VectorXd d = x - mu;
  return std::exp(-0.5 * d.dot(s.inverse() * d)) /
         std::sqrt(std::pow(2.0 * std::numbers::pi, m) * s.determinant());
}

Eigen::VectorXd DirectGammas(const LpvDsParameters& p, const Eigen::VectorXd& x) {
  Eigen::VectorXd g(p.size());
  for (int k = 0; k < p.size(); ++k) {
    g(k) = p.mixture.priors(k) * DirectDensity(x, p.mixture.means[k], p.mixture.covariances[k]);
  }
  return g / g.sum();
}

Eigen::VectorXd DirectF(const LpvDsParameters& p, const Eigen::VectorXd& x) {
  const Eigen::VectorXd g = DirectGammas(p, x);
  Eigen::VectorXd f = Eigen::VectorXd::Zero(x.size());
  for (int k = 0; k < p.size(); ++k) f += g(k) * (p.a[k] * x + p.b[k]);
  return f;
}

std::string ConstructionError(const LpvDsParameters& p) {
  try {
    LpvDs model(p);
  } catch (const InvalidArgument& e) {
    return e.what();
  }
  return "(no exception)";
}

TEST(LpvDsTest, ToStringNamesLyapunovTypes) {
  EXPECT_EQ(ToString(LyapunovType::kQlf), "qlf");
  EXPECT_EQ(ToString(LyapunovType::kPqlf), "pqlf");
}

TEST(LpvDsTest, EvaluateMatchesDirectFormula) {
  for (int m : {2, 3}) {
    const LpvDsParameters p = RandomParams(5, m, 11u + static_cast<unsigned>(m));
    const LpvDs model(p);
    LpvDsWorkspace ws(model);
    std::mt19937 rng(3);
    std::normal_distribution<double> normal(0.0, 6.0);
    for (int trial = 0; trial < 50; ++trial) {
      Eigen::VectorXd x(m);
      for (int i = 0; i < m; ++i) x(i) = normal(rng);
      const Eigen::VectorXd expected_f = DirectF(p, x);
      const Eigen::VectorXd expected_g = DirectGammas(p, x);
      Eigen::VectorXd f(m);
      Eigen::VectorXd g(5);
      model.Evaluate(x, ws, f);
      model.Gammas(x, ws, g);
      EXPECT_LE((f - expected_f).norm(), 1e-10 * (1.0 + expected_f.norm())) << "trial " << trial;
      EXPECT_LE((g - expected_g).cwiseAbs().maxCoeff(), 1e-12) << "trial " << trial;
      EXPECT_LE((model.Evaluate(x) - expected_f).norm(), 1e-10 * (1.0 + expected_f.norm()));
    }
  }
}

// The scalar evaluator the SIMD one replaced, kept here as the reference: log-sum-exp over the
// components with std::exp, then sum_k gamma_k (b_k + A_k x).
Eigen::VectorXd ScalarF(const LpvDsParameters& p, const Eigen::VectorXd& x, Eigen::VectorXd* g) {
  const int k_count = p.size();
  Eigen::VectorXd lg(k_count);
  for (int k = 0; k < k_count; ++k) {
    const Eigen::LLT<Eigen::MatrixXd> llt(p.mixture.covariances[k]);
    const Eigen::VectorXd z = llt.matrixL().solve(x - p.mixture.means[k]);
    lg(k) = std::log(p.mixture.priors(k)) -
            Eigen::MatrixXd(llt.matrixL()).diagonal().array().log().sum() - 0.5 * z.squaredNorm();
  }
  const double top = lg.maxCoeff();
  Eigen::VectorXd w(k_count);
  for (int k = 0; k < k_count; ++k) w(k) = lg(k) - top < -746.0 ? 0.0 : std::exp(lg(k) - top);
  *g = w / w.sum();
  Eigen::VectorXd f = Eigen::VectorXd::Zero(x.size());
  for (int k = 0; k < k_count; ++k) f += (*g)(k) * (p.b[k] + p.a[k] * x);
  return f;
}

// The side-by-side (SIMD) evaluator equals the scalar one to 1e-12 relative, for every K (padded
// or not to the lane count), near the means, between them and far outside, and its batch form
// equals it column by column, in place too.
TEST(LpvDsTest, SimdEvaluatorEqualsTheScalarOneTo1e12Relative) {
  for (int m : {2, 3}) {
    for (int k_count : {1, 2, 3, 4, 5, 7, 8, 10, 13, 20, 33}) {
      const LpvDsParameters p = RandomParams(k_count, m, 300u + static_cast<unsigned>(k_count));
      const LpvDs model(p);
      LpvDsWorkspace ws(model);
      std::mt19937 rng(7);
      std::normal_distribution<double> normal(0.0, 1.0);
      Eigen::MatrixXd points(m, 300);
      for (int n = 0; n < points.cols(); ++n) {
        const double scale = n < 100 ? 3.0 : n < 200 ? 20.0 : n < 290 ? 500.0 : 1e5;
        for (int i = 0; i < m; ++i) points(i, n) = scale * normal(rng);
        if (n < 50) points.col(n) += p.mixture.means[static_cast<size_t>(n % k_count)];
      }
      double worst = 0.0;
      for (int n = 0; n < points.cols(); ++n) {
        Eigen::VectorXd g_ref;
        const Eigen::VectorXd ref = ScalarF(p, points.col(n), &g_ref);
        Eigen::VectorXd f(m);
        Eigen::VectorXd g(k_count);
        model.Evaluate(points.col(n), ws, f);
        model.Gammas(points.col(n), ws, g);
        // Relative to the size of the terms summed (|f| itself where they do not cancel).
        double terms = 0.0;
        for (int k = 0; k < k_count; ++k) {
          terms +=
              g_ref(k) *
              (p.b[static_cast<size_t>(k)] + p.a[static_cast<size_t>(k)] * points.col(n)).norm();
        }
        const double rel = (f - ref).norm() / std::max(ref.norm(), 1e-3 * terms);
        worst = std::max(worst, rel);
        EXPECT_LE(rel, 1e-12) << "M=" << m << " K=" << k_count << " point " << n;
        EXPECT_LE((g - g_ref).cwiseAbs().maxCoeff(), 1e-13) << "M=" << m << " K=" << k_count;
      }
      // The batch form, and in place (xdot is x).
      Eigen::MatrixXd many(m, points.cols());
      model.EvaluateMany(points, ws, many);
      Eigen::MatrixXd inplace = points;
      model.EvaluateMany(inplace, ws, inplace);
      for (int n = 0; n < points.cols(); ++n) {
        Eigen::VectorXd f(m);
        model.Evaluate(points.col(n), ws, f);
        EXPECT_EQ(many.col(n), f) << n;
        EXPECT_EQ(inplace.col(n), f) << n;
      }
    }
  }
}

// Beyond the mixture (every Mahalanobis distance overflows) and for non-finite x the evaluator
// takes the scalar path: the priors as the weights, NaN in, NaN out.
TEST(LpvDsTest, SimdEvaluatorFallsBackFarAwayAndOnNonFiniteInput) {
  for (int m : {2, 3}) {
    const LpvDsParameters p = RandomParams(6, m, 41);
    const LpvDs model(p);
    LpvDsWorkspace ws(model);
    Eigen::VectorXd x = Eigen::VectorXd::Constant(m, 1e200);
    Eigen::VectorXd g(6);
    model.Gammas(x, ws, g);
    EXPECT_EQ(g, p.mixture.priors);
    x(0) = std::numeric_limits<double>::quiet_NaN();
    Eigen::VectorXd f(m);
    model.Evaluate(x, ws, f);
    EXPECT_TRUE(std::isnan(f(0)));
    model.Gammas(x, ws, g);
    EXPECT_EQ(g, p.mixture.priors);
  }
}

TEST(LpvDsTest, AllFormsAgreeColumnByColumn) {
  const LpvDsParameters p = RandomParams(4, 2, 5);
  const LpvDs model(p);
  Eigen::MatrixXd x(2, 3);
  x << 0.5, -3.0, 12.0, 1.0, 7.0, -4.0;
  const Eigen::MatrixXd f = model.EvaluateAll(x);
  const Eigen::MatrixXd g = model.GammasAll(x);
  ASSERT_EQ(f.rows(), 2);
  ASSERT_EQ(f.cols(), 3);
  ASSERT_EQ(g.rows(), 4);
  ASSERT_EQ(g.cols(), 3);
  for (int n = 0; n < 3; ++n) {
    EXPECT_LE((f.col(n) - DirectF(p, x.col(n))).norm(), 1e-10 * (1.0 + f.col(n).norm()));
    EXPECT_LE((g.col(n) - DirectGammas(p, x.col(n))).cwiseAbs().maxCoeff(), 1e-12);
  }
}

TEST(LpvDsTest, SingleComponentIsTheLinearSystem) {
  LpvDsParameters p;
  p.attractor = Eigen::Vector2d(1.0, -2.0);
  p.mixture.priors = Eigen::VectorXd::Ones(1);
  p.mixture.means = {Eigen::Vector2d(5.0, 5.0)};
  p.mixture.covariances = {Eigen::Matrix2d::Identity()};
  Eigen::Matrix2d a;
  a << -1.0, 2.0, -2.0, -1.0;
  p.a = {a};
  p.b = {-a * p.attractor};
  const LpvDs model(p);
  const Eigen::Vector2d x(3.0, 4.0);
  EXPECT_LE((model.Evaluate(x) - a * (x - p.attractor)).norm(), 1e-14);
  EXPECT_LE(model.Evaluate(p.attractor).norm(), 1e-14);
  EXPECT_EQ(model.dim(), 2);
  EXPECT_EQ(model.size(), 1);
}

TEST(LpvDsTest, GammasSumToOneAndStayFiniteFarAway) {
  for (int m : {2, 3}) {
    const LpvDsParameters p = RandomParams(8, m, 21u + static_cast<unsigned>(m));
    const LpvDs model(p);
    LpvDsWorkspace ws(model);
    std::mt19937 rng(9);
    std::normal_distribution<double> normal(0.0, 1.0);
    for (double scale : {0.0, 1.0, 30.0, 1e4, 1e8, 1e12, 1e160, 1e300}) {
      for (int trial = 0; trial < 20; ++trial) {
        Eigen::VectorXd x(m);
        for (int i = 0; i < m; ++i) x(i) = scale * normal(rng);
        Eigen::VectorXd g(8);
        model.Gammas(x, ws, g);
        ASSERT_TRUE(g.allFinite()) << "scale " << scale;
        EXPECT_NEAR(g.sum(), 1.0, 1e-12) << "scale " << scale;
        EXPECT_GE(g.minCoeff(), 0.0);
        EXPECT_LE(g.maxCoeff(), 1.0 + 1e-15);
        if (scale <= 1e12) {
          Eigen::VectorXd f(m);
          model.Evaluate(x, ws, f);
          EXPECT_TRUE(f.allFinite()) << "scale " << scale;
        }
      }
    }
  }
}

TEST(LpvDsTest, FarFieldWeightGoesToTheNearestComponentInMahalanobisTerms) {
  LpvDsParameters p;
  p.attractor = Eigen::Vector2d::Zero();
  p.mixture.priors = Eigen::Vector2d(0.5, 0.5);
  p.mixture.means = {Eigen::Vector2d(-10.0, 0.0), Eigen::Vector2d(10.0, 0.0)};
  // Component 1 is wide along y: far away along y it wins despite being further in L2.
  p.mixture.covariances = {Eigen::Matrix2d::Identity(),
                           Eigen::Vector2d(1.0, 100.0).asDiagonal().toDenseMatrix()};
  p.a = {-Eigen::Matrix2d::Identity(), -2.0 * Eigen::Matrix2d::Identity()};
  p.b = {Eigen::Vector2d::Zero(), Eigen::Vector2d::Zero()};
  const LpvDs model(p);
  LpvDsWorkspace ws(model);
  Eigen::Vector2d g;
  model.Gammas(Eigen::Vector2d(-1e8, 0.0), ws, g);
  EXPECT_EQ(g(0), 1.0);
  EXPECT_EQ(g(1), 0.0);
  model.Gammas(Eigen::Vector2d(-10.0, 1e8), ws, g);
  EXPECT_EQ(g(0), 0.0);
  EXPECT_EQ(g(1), 1.0);
  // Both Mahalanobis distances overflow: the priors take over.
  model.Gammas(Eigen::Vector2d(1e300, 1e300), ws, g);
  EXPECT_EQ(g(0), 0.5);
  EXPECT_EQ(g(1), 0.5);
}

TEST(LpvDsTest, StabilityCheckPassesStableModels) {
  const LpvDsParameters p = RandomParams(6, 3, 31);
  const StabilityReport report = CheckStability(p);
  EXPECT_TRUE(report.stable) << report.message;
  EXPECT_EQ(report.message, "");
  ASSERT_EQ(report.max_eigenvalue.size(), 6u);
  ASSERT_EQ(report.equilibrium_error.size(), 6u);
  double worst = -1e300;
  for (int k = 0; k < 6; ++k) {
    const Eigen::MatrixXd sym = p.a[k] + p.a[k].transpose();
    const double expected =
        Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd>(sym).eigenvalues().maxCoeff();
    EXPECT_NEAR(report.max_eigenvalue[k], expected, 1e-12);
    EXPECT_LE(report.max_eigenvalue[k], -1.0);  // -2 a_k with a_k >= 0.5
    EXPECT_LE(report.equilibrium_error[k], 1e-12);
    worst = std::max(worst, expected);
  }
  EXPECT_NEAR(report.worst, worst, 1e-12);
  EXPECT_TRUE(LpvDs(p).CheckStability().stable);
}

TEST(LpvDsTest, StabilityCheckFlagsUnstableComponentsByIndex) {
  LpvDsParameters p = RandomParams(5, 2, 41);
  Eigen::Matrix2d unstable;
  unstable << 0.2, 1.0, -1.0, -1.0;  // A + A^T = diag(0.4, -2)
  p.a[2] = unstable;
  p.b[2] = -unstable * p.attractor;
  // A + A^T = -8e-4 I: stable, but inside the default 1e-3 margin.
  const Eigen::Matrix2d marginal = -4e-4 * Eigen::Matrix2d::Identity();
  p.a[4] = marginal;
  p.b[4] = -marginal * p.attractor;
  const StabilityReport report = CheckStability(p);
  EXPECT_FALSE(report.stable);
  EXPECT_THAT(report.message, HasSubstr("components 2, 4 break the qlf condition"));
  EXPECT_THAT(report.message, HasSubstr("k=2: 0.4; k=4: -0.0008"));
  EXPECT_THAT(report.message, ::testing::Not(HasSubstr("k=0")));
  EXPECT_NEAR(report.worst, 0.4, 1e-12);
  EXPECT_NEAR(report.max_eigenvalue[4], -8e-4, 1e-15);
  // The same model passes with a margin the marginal component meets.
  p.a[2] = p.a[0];
  p.b[2] = p.b[0];
  p.stability_margin = 5e-4;
  EXPECT_TRUE(CheckStability(p).stable) << CheckStability(p).message;
}

TEST(LpvDsTest, StabilityCheckFlagsWrongEquilibrium) {
  LpvDsParameters p = RandomParams(3, 2, 43);
  p.b[1] += Eigen::Vector2d(1e-3, 0.0);
  const StabilityReport report = CheckStability(p);
  EXPECT_FALSE(report.stable);
  EXPECT_THAT(report.message, HasSubstr("components 1 do not have x* as equilibrium"));
  EXPECT_NEAR(report.equilibrium_error[1], 1e-3, 1e-12);
  EXPECT_LE(report.equilibrium_error[0], 1e-12);
}

TEST(LpvDsTest, StabilityCheckFlagsNonFiniteMatrices) {
  LpvDsParameters p = RandomParams(3, 2, 44);
  p.a[0](1, 1) = std::nan("");
  const StabilityReport report = CheckStability(p);
  EXPECT_FALSE(report.stable);
  EXPECT_TRUE(std::isnan(report.max_eigenvalue[0]));
  EXPECT_TRUE(std::isnan(report.worst));
  EXPECT_THAT(report.message, HasSubstr("components 0 break"));
}

TEST(LpvDsTest, PqlfCheckUsesP) {
  // A_k = P^-1 (S_k - Q_k): A^T P + P A = -2 Q_k < 0, while A + A^T can be indefinite.
  Eigen::Matrix2d p_mat;
  p_mat << 10.0, 0.0, 0.0, 0.1;
  Eigen::Matrix2d s;
  s << 0.0, 3.0, -3.0, 0.0;
  const Eigen::Matrix2d a = p_mat.inverse() * (s - 0.5 * Eigen::Matrix2d::Identity());
  LpvDsParameters params;
  params.attractor = Eigen::Vector2d(0.5, 0.5);
  params.mixture.priors = Eigen::VectorXd::Ones(1);
  params.mixture.means = {Eigen::Vector2d::Zero()};
  params.mixture.covariances = {Eigen::Matrix2d::Identity()};
  params.a = {a};
  params.b = {-a * params.attractor};
  params.lyapunov = LyapunovType::kPqlf;
  params.p = p_mat;
  const StabilityReport pqlf = CheckStability(params);
  EXPECT_TRUE(pqlf.stable) << pqlf.message;
  EXPECT_NEAR(pqlf.max_eigenvalue[0], -1.0, 1e-12);

  params.lyapunov = LyapunovType::kQlf;
  params.p = Eigen::MatrixXd();
  const StabilityReport qlf = CheckStability(params);
  EXPECT_FALSE(qlf.stable);
  EXPECT_THAT(qlf.message, HasSubstr("lambda_max(A_k + A_k^T)"));

  params.lyapunov = LyapunovType::kPqlf;
  params.p = -p_mat;
  const StabilityReport bad_p = CheckStability(params);
  EXPECT_FALSE(bad_p.stable);
  EXPECT_THAT(bad_p.message, HasSubstr("p is not positive definite"));
}

TEST(LpvDsTest, StabilityCheckRejectsInconsistentShapes) {
  LpvDsParameters p = RandomParams(3, 2, 45);
  p.b.pop_back();
  try {
    CheckStability(p);
    ADD_FAILURE() << "no exception";
  } catch (const InvalidArgument& e) {
    EXPECT_THAT(std::string(e.what()), HasSubstr("LpvDsParameters.b has 2 entries, expected 3"));
  }
  p = RandomParams(3, 2, 45);
  p.stability_margin = -1.0;
  try {
    CheckStability(p);
    ADD_FAILURE() << "no exception";
  } catch (const InvalidArgument& e) {
    EXPECT_THAT(std::string(e.what()), HasSubstr("LpvDsParameters.stability_margin = -1"));
  }
}

TEST(LpvDsTest, LyapunovFunctionAndDerivative) {
  for (LyapunovType type : {LyapunovType::kQlf, LyapunovType::kPqlf}) {
    LpvDsParameters p = RandomParams(4, 2, 51);
    if (type == LyapunovType::kPqlf) {
      p.lyapunov = type;
      Eigen::Matrix2d p_mat;
      p_mat << 2.0, 0.3, 0.3, 0.5;
      p.p = p_mat;
    }
    const LpvDs model(p);
    const Eigen::MatrixXd pm = model.parameters().p;
    EXPECT_EQ(model.Lyapunov(p.attractor), 0.0);
    EXPECT_EQ(model.LyapunovDerivative(p.attractor), 0.0);
    std::mt19937 rng(5);
    std::normal_distribution<double> normal(0.0, 10.0);
    for (int trial = 0; trial < 30; ++trial) {
      const Eigen::Vector2d x(normal(rng), normal(rng));
      const Eigen::Vector2d d = x - p.attractor;
      EXPECT_NEAR(model.Lyapunov(x), d.dot(pm * d), 1e-10 * (1.0 + d.squaredNorm()));
      // Central difference of V along the flow: dV/dt = grad V . f.
      const Eigen::VectorXd f = model.Evaluate(x);
      const double h = 1e-6;
      const double numeric = (model.Lyapunov(x + h * f) - model.Lyapunov(x - h * f)) / (2.0 * h);
      EXPECT_NEAR(model.LyapunovDerivative(x), numeric, 1e-5 * (1.0 + std::abs(numeric)));
      if (type == LyapunovType::kQlf) {
        EXPECT_LT(model.LyapunovDerivative(x), 0.0);
      }
    }
  }
}

TEST(LpvDsTest, QlfModelStoresIdentityP) {
  const LpvDs model(RandomParams(2, 3, 61));
  EXPECT_EQ(model.parameters().p, Eigen::MatrixXd::Identity(3, 3));
}

// ------------------------------------------------------------------ constructor rejections

struct Rejection {
  std::string name;
  std::function<void(LpvDsParameters&)> mutate;
  std::string expected;
};

TEST(LpvDsTest, ConstructorRejectsInvalidParameters) {
  const double nan = std::nan("");
  const std::vector<Rejection> cases = {
      {"empty attractor", [](LpvDsParameters& p) { p.attractor = Eigen::VectorXd(); },
       "LpvDsParameters.attractor is empty"},
      {"nan attractor", [nan](LpvDsParameters& p) { p.attractor(1) = nan; },
       "LpvDsParameters.attractor has a non-finite entry"},
      {"no components",
       [](LpvDsParameters& p) {
         p.mixture = Mixture();
         p.a.clear();
         p.b.clear();
       },
       "LpvDsParameters.mixture has K = 0 components"},
      {"mixture dimension",
       [](LpvDsParameters& p) {
         for (auto& mu : p.mixture.means) mu = Eigen::Vector3d::Zero();
       },
       "LpvDsParameters.mixture has dimension 3, expected 2"},
      {"priors do not sum to 1", [](LpvDsParameters& p) { p.mixture.priors *= 0.9; },
       "LpvDsParameters.mixture: Mixture.priors sum to 0.9"},
      {"negative prior", [](LpvDsParameters& p) { p.mixture.priors(1) = -0.1; },
       "LpvDsParameters.mixture: Mixture.priors[1] = -0.1: must be > 0"},
      {"covariance not SPD",
       [](LpvDsParameters& p) { p.mixture.covariances[2] = -Eigen::Matrix2d::Identity(); },
       "LpvDsParameters.mixture: Mixture.covariances[2] is not positive definite"},
      {"nan mean", [nan](LpvDsParameters& p) { p.mixture.means[0](0) = nan; },
       "LpvDsParameters.mixture: Mixture.means[0] has a non-finite entry"},
      {"too few A", [](LpvDsParameters& p) { p.a.pop_back(); },
       "LpvDsParameters.a has 2 entries, expected K = 3"},
      {"too few b", [](LpvDsParameters& p) { p.b.pop_back(); },
       "LpvDsParameters.b has 2 entries, expected 3"},
      {"A wrong size", [](LpvDsParameters& p) { p.a[1] = Eigen::Matrix3d::Identity(); },
       "LpvDsParameters.a[1] is 3x3, expected 2x2"},
      {"b wrong size", [](LpvDsParameters& p) { p.b[2] = Eigen::Vector3d::Zero(); },
       "LpvDsParameters.b[2] has size 3, expected 2"},
      {"nan A", [nan](LpvDsParameters& p) { p.a[1](0, 1) = nan; },
       "LpvDsParameters.a[1] has a non-finite entry"},
      {"inf b", [](LpvDsParameters& p) { p.b[0](1) = std::numeric_limits<double>::infinity(); },
       "LpvDsParameters.b[0] has a non-finite entry"},
      {"QLF with non-identity P",
       [](LpvDsParameters& p) { p.p = 2.0 * Eigen::Matrix2d::Identity(); },
       "LpvDsParameters.p must be the identity (or empty) for lyapunov = qlf"},
      {"QLF with P of the wrong size",
       [](LpvDsParameters& p) { p.p = Eigen::Matrix3d::Identity(); },
       "LpvDsParameters.p is 3x3, expected 2x2 or empty"},
      {"PQLF without P",
       [](LpvDsParameters& p) {
         p.lyapunov = LyapunovType::kPqlf;
         p.p = Eigen::MatrixXd();
       },
       "LpvDsParameters.p is 0x0, expected 2x2"},
      {"PQLF with non-symmetric P",
       [](LpvDsParameters& p) {
         p.lyapunov = LyapunovType::kPqlf;
         p.p = Eigen::Matrix2d::Identity();
         p.p(0, 1) = 0.5;
       },
       "LpvDsParameters.p is not symmetric (max |P - P^T| = 0.5)"},
      {"PQLF with indefinite P",
       [](LpvDsParameters& p) {
         p.lyapunov = LyapunovType::kPqlf;
         p.p = Eigen::Vector2d(1.0, -1.0).asDiagonal();
       },
       "LpvDsParameters.p is not positive definite"},
      {"PQLF with nan P",
       [nan](LpvDsParameters& p) {
         p.lyapunov = LyapunovType::kPqlf;
         p.p = Eigen::Matrix2d::Identity();
         p.p(1, 1) = nan;
       },
       "LpvDsParameters.p has a non-finite entry"},
      {"negative margin", [](LpvDsParameters& p) { p.stability_margin = -0.5; },
       "LpvDsParameters.stability_margin = -0.5: must be finite and >= 0"},
      {"nan margin", [nan](LpvDsParameters& p) { p.stability_margin = nan; },
       "LpvDsParameters.stability_margin = nan"},
  };
  for (const Rejection& c : cases) {
    LpvDsParameters p = RandomParams(3, 2, 71);
    ASSERT_NO_THROW(LpvDs{p}) << c.name;
    c.mutate(p);
    EXPECT_THAT(ConstructionError(p), HasSubstr(c.expected)) << c.name;
  }
}

TEST(LpvDsTest, ConvenienceFormsRejectWrongSizes) {
  const LpvDs model(RandomParams(3, 2, 81));
  auto message = [](const std::function<void()>& f) -> std::string {
    try {
      f();
    } catch (const InvalidArgument& e) {
      return e.what();
    }
    return "(no exception)";
  };
  EXPECT_THAT(message([&] { model.Evaluate(Eigen::VectorXd::Zero(3)); }),
              HasSubstr("LpvDs::Evaluate: x has size 3, expected 2"));
  EXPECT_THAT(message([&] { model.EvaluateAll(Eigen::MatrixXd::Zero(3, 4)); }),
              HasSubstr("LpvDs::EvaluateAll: x has 3 rows, expected 2"));
  EXPECT_THAT(message([&] { model.GammasAll(Eigen::MatrixXd::Zero(1, 4)); }),
              HasSubstr("LpvDs::GammasAll: x has 1 rows, expected 2"));
  EXPECT_THAT(message([&] { model.Lyapunov(Eigen::VectorXd::Zero(1)); }),
              HasSubstr("LpvDs::Lyapunov: x has size 1, expected 2"));
  EXPECT_THAT(message([&] { model.LyapunovDerivative(Eigen::VectorXd::Zero(4)); }),
              HasSubstr("LpvDs::LyapunovDerivative: x has size 4, expected 2"));
  EXPECT_THAT(message([&] { LpvDsWorkspace ws(0, 3); }),
              HasSubstr("LpvDsWorkspace: dim = 0: must be >= 1"));
  EXPECT_THAT(message([&] { LpvDsWorkspace ws(2, 0); }),
              HasSubstr("LpvDsWorkspace: components = 0: must be >= 1"));
}

// ------------------------------------------------------------------------- no allocation

TEST(LpvDsTest, AllocationCounterSeesEigenAndStdAllocations) {
  // The counters must be able to fail: an Eigen heap vector and a std::vector are both seen.
  const AllocationCounts eigen = CountAllocations([] {
    Eigen::VectorXd v = Eigen::VectorXd::Ones(64);
    ASSERT_EQ(v.size(), 64);
  });
  EXPECT_GE(eigen.mallocs, 1);
  const AllocationCounts stl = CountAllocations([] {
    std::vector<int> v(64, 1);
    ASSERT_EQ(v.size(), 64u);
  });
  EXPECT_GE(stl.news, 1);
  // And an allocation inside the library: the convenience form builds a workspace.
  const LpvDs model(RandomParams(3, 2, 1));
  const Eigen::VectorXd x = Eigen::VectorXd::Ones(2);
  const AllocationCounts library = CountAllocations([&] {
    const Eigen::VectorXd f = model.Evaluate(x);
    ASSERT_TRUE(f.allFinite());
  });
  EXPECT_GE(library.mallocs, 1);
}

TEST(LpvDsTest, EvaluateAndGammasAllocateNothing) {
  for (int m : {2, 3}) {
    for (int k_count : {1, 7, 20}) {
      const LpvDs model(RandomParams(k_count, m, 91u + static_cast<unsigned>(k_count * m)));
      LpvDsWorkspace ws(model);
      std::mt19937 rng(17);
      std::normal_distribution<double> normal(0.0, 20.0);
      Eigen::MatrixXd points(m, 100);
      for (int n = 0; n < 100; ++n) {
        for (int i = 0; i < m; ++i) points(i, n) = normal(rng);
      }
      points.col(99).setConstant(1e8);  // the far field takes no other path
      Eigen::VectorXd xdot(m);
      Eigen::VectorXd gamma(k_count);
      double checksum = 0.0;
      const AllocationCounts counts = CountAllocations([&] {
        for (int i = 0; i < 10000; ++i) {
          model.Evaluate(points.col(i % 100), ws, xdot);
          checksum += xdot(0);
          model.Gammas(points.col((i + 7) % 100), ws, gamma);
          checksum += gamma(0);
        }
      });
      EXPECT_EQ(counts.news, 0) << "M=" << m << " K=" << k_count;
      EXPECT_EQ(counts.mallocs, 0) << "M=" << m << " K=" << k_count;
      EXPECT_TRUE(std::isfinite(checksum));
    }
  }
}

}  // namespace
}  // namespace attractor::core
