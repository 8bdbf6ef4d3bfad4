#pragma once
// Models built in code for unit tests (fixed seeds) and their bit-exact comparison, shared by the
// tests of the model files (model_io_test), the wire conversions (convert_test) and the client
// (client_test).
#include <gtest/gtest.h>

#include <Eigen/Core>
#include <Eigen/LU>
#include <cstdint>
#include <cstring>
#include <optional>
#include <random>
#include <string>

#include "attractor/model/lpvds.hpp"
#include "attractor/model/model_io.hpp"

namespace attractor::testing {

/// A rows x cols matrix of standard normal draws from rng.
inline Eigen::MatrixXd RandomMatrix(int rows, int cols, std::mt19937_64& rng) {
  std::normal_distribution<double> gauss(0.0, 1.0);
  Eigen::MatrixXd m(rows, cols);
  for (Eigen::Index i = 0; i < m.size(); ++i) m.data()[i] = gauss(rng);
  return m;
}

/// A random P-QLF-stable model of K = k_count components in M = m dimensions whose doubles use
/// all their bits: A_k = P^-1 (W_k - S_k) with W_k skew and S_k SPD gives
/// A_k^T P + P A_k = -2 S_k < 0; b_k = -A_k x*. Stability margin 1e-3.
inline core::LpvDsParameters RandomPqlfParameters(int m, int k_count, std::uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> uniform(0.2, 1.0);
  core::LpvDsParameters p;
  p.attractor = RandomMatrix(m, 1, rng);
  const Eigen::MatrixXd r = RandomMatrix(m, m, rng);
  p.p = r.transpose() * r + Eigen::MatrixXd::Identity(m, m);
  p.p = 0.5 * (p.p + p.p.transpose());
  p.lyapunov = core::LyapunovType::kPqlf;
  p.stability_margin = 1e-3;
  p.mixture.priors.resize(k_count);
  for (int k = 0; k < k_count; ++k) p.mixture.priors(k) = uniform(rng);
  p.mixture.priors /= p.mixture.priors.sum();
  const Eigen::MatrixXd p_inv = p.p.inverse();
  for (int k = 0; k < k_count; ++k) {
    p.mixture.means.push_back(RandomMatrix(m, 1, rng));
    const Eigen::MatrixXd b = RandomMatrix(m, m, rng);
    p.mixture.covariances.push_back(b * b.transpose() + 0.1 * Eigen::MatrixXd::Identity(m, m));
    const Eigen::MatrixXd w = RandomMatrix(m, m, rng);
    const Eigen::MatrixXd l = RandomMatrix(m, m, rng);
    const Eigen::MatrixXd s = l * l.transpose() + 0.5 * Eigen::MatrixXd::Identity(m, m);
    const Eigen::MatrixXd a = p_inv * ((w - w.transpose()) - s);
    p.a.push_back(a);
    p.b.push_back(-a * p.attractor);
  }
  return p;
}

/// A small hand-made QLF model: M = 2, K = 2, x* = (1.5, -0.25), means (0, 1) and (1, 0); A_0 and
/// A_1 are not symmetric (so a transposed layout shows). Stability margin 1e-3.
inline core::LpvDsParameters SmallQlfParameters() {
  core::LpvDsParameters p;
  p.attractor = Eigen::Vector2d(1.5, -0.25);
  p.lyapunov = core::LyapunovType::kQlf;
  p.p = Eigen::MatrixXd::Identity(2, 2);
  p.stability_margin = 1e-3;
  p.mixture.priors = Eigen::Vector2d(0.25, 0.75);
  p.mixture.means = {Eigen::Vector2d(0.0, 1.0), Eigen::Vector2d(1.0, 0.0)};
  Eigen::MatrixXd c0(2, 2), c1(2, 2), a0(2, 2), a1(2, 2);
  c0 << 2.0, 0.5, 0.5, 1.0;
  c1 << 1.0, -0.25, -0.25, 0.5;
  a0 << -2.0, 1.0, -1.0, -2.0;
  a1 << -1.0, 0.25, 0.125, -3.0;
  p.mixture.covariances = {c0, c1};
  p.a = {a0, a1};
  p.b = {-a0 * p.attractor, -a1 * p.attractor};
  return p;
}

/// Makes component 1 unstable: A_1 = diag(0.31, -1), so A_1 + A_1^T has the eigenvalues 0.62 and
/// -2; b_1 = -A_1 x* keeps x* its equilibrium.
inline void MakeComponentOneUnstable(core::LpvDsParameters& p) {
  Eigen::MatrixXd a1(2, 2);
  a1 << 0.31, 0.0, 0.0, -1.0;
  p.a[1] = a1;
  p.b[1] = -a1 * p.attractor;
}

/// Same shape and the same bits in every entry (NaN payloads and signed zeros included).
inline void ExpectBitEqual(const Eigen::MatrixXd& a, const Eigen::MatrixXd& b,
                           const std::string& what) {
  ASSERT_EQ(a.rows(), b.rows()) << what;
  ASSERT_EQ(a.cols(), b.cols()) << what;
  EXPECT_EQ(0, std::memcmp(a.data(), b.data(), sizeof(double) * static_cast<size_t>(a.size())))
      << what << "\n"
      << a << "\nvs\n"
      << b;
}

/// Both empty, or both set to the same bits.
inline void ExpectBitEqual(const std::optional<double>& a, const std::optional<double>& b,
                           const std::string& what) {
  ASSERT_EQ(a.has_value(), b.has_value()) << what;
  if (a) {
    EXPECT_EQ(0, std::memcmp(&*a, &*b, sizeof(double))) << what;
  }
}

/// Every number of the two models bit for bit, and every metadata field (its doubles with ==).
inline void ExpectModelsBitEqual(const core::ModelFile& x, const core::ModelFile& y) {
  const core::LpvDsParameters& a = x.params;
  const core::LpvDsParameters& b = y.params;
  ExpectBitEqual(a.attractor, b.attractor, "attractor");
  ExpectBitEqual(a.p, b.p, "p");
  EXPECT_EQ(a.lyapunov, b.lyapunov);
  EXPECT_EQ(0, std::memcmp(&a.stability_margin, &b.stability_margin, sizeof(double)));
  ExpectBitEqual(a.mixture.priors, b.mixture.priors, "priors");
  ASSERT_EQ(a.size(), b.size());
  ASSERT_EQ(a.mixture.means.size(), b.mixture.means.size());
  ASSERT_EQ(a.mixture.covariances.size(), b.mixture.covariances.size());
  ASSERT_EQ(a.a.size(), b.a.size());
  ASSERT_EQ(a.b.size(), b.b.size());
  for (size_t k = 0; k < a.a.size(); ++k) {
    const std::string i = std::to_string(k);
    ExpectBitEqual(a.mixture.means[k], b.mixture.means[k], "means " + i);
    ExpectBitEqual(a.mixture.covariances[k], b.mixture.covariances[k], "covariances " + i);
    ExpectBitEqual(a.a[k], b.a[k], "a " + i);
    ExpectBitEqual(a.b[k], b.b[k], "b " + i);
  }
  const core::TrainingMetrics& m = x.metadata.metrics;
  const core::TrainingMetrics& n = y.metadata.metrics;
  ExpectBitEqual(m.rmse, n.rmse, "rmse");
  ExpectBitEqual(m.e_dot, n.e_dot, "e_dot");
  ExpectBitEqual(m.dtwd, n.dtwd, "dtwd");
  ExpectBitEqual(m.dtwd_per_sample, n.dtwd_per_sample, "dtwd_per_sample");
  ExpectBitEqual(m.fit_time_s, n.fit_time_s, "fit_time_s");
  ExpectBitEqual(m.converged_fraction, n.converged_fraction, "converged_fraction");
  ExpectBitEqual(m.max_final_distance, n.max_final_distance, "max_final_distance");
  EXPECT_EQ(x.metadata, y.metadata);  // every metadata field
}

}  // namespace attractor::testing
