#include "attractor/learning/gaussian.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <numbers>
#include <sstream>
#include <string>

#include "attractor/model/error.hpp"
#include "attractor/model/format.hpp"
#include "stop_internal.hpp"

namespace attractor::core {
namespace {

constexpr double kSymmetryTolerance = 1e-9;  // relative to the largest absolute entry
constexpr int kStackDim = 16;  // dimensions up to this size evaluate densities without allocating
const double kLogTwoPi = std::log(2.0 * std::numbers::pi);
const double kLogPi = std::log(std::numbers::pi);
constexpr double kInf = std::numeric_limits<double>::infinity();

using StackVector = Eigen::Matrix<double, Eigen::Dynamic, 1, 0, kStackDim, 1>;
void CheckVector(const Eigen::VectorXd& v, int expected, const std::string& what) {
  ATTRACTOR_THROW_UNLESS(v.size() == expected, what + " has size " + std::to_string(v.size()) +
                                                   ", expected " + std::to_string(expected));
  ATTRACTOR_THROW_UNLESS(v.allFinite(), what + " has a non-finite entry");
}

/// Checks shape, finiteness, symmetry and positive definiteness; returns the Cholesky factor.
Eigen::LLT<Eigen::MatrixXd> CheckedCholesky(const Eigen::MatrixXd& c, int dim,
                                            const std::string& what) {
  ATTRACTOR_THROW_UNLESS(c.rows() == dim && c.cols() == dim,
                         what + " is " + FormatShape((c).rows(), (c).cols()) + ", expected " +
                             std::to_string(dim) + "x" + std::to_string(dim));
  ATTRACTOR_THROW_UNLESS(c.allFinite(), what + " has a non-finite entry");
  const double scale = dim > 0 ? c.cwiseAbs().maxCoeff() : 0.0;
  const double asym = dim > 0 ? (c - c.transpose()).cwiseAbs().maxCoeff() : 0.0;
  ATTRACTOR_THROW_UNLESS(asym <= kSymmetryTolerance * scale,
                         what + " is not symmetric (max |C - C^T| = " + FormatNumber(asym) + ")");
  Eigen::LLT<Eigen::MatrixXd> llt(c);
  ATTRACTOR_THROW_UNLESS(llt.info() == Eigen::Success, what + " is not positive definite");
  return llt;
}

double LogDetFromCholesky(const Eigen::MatrixXd& l) {
  return 2.0 * l.diagonal().array().log().sum();
}

/// Squared whitened distance ||L^-1 (x - mean)||^2 (the squared Mahalanobis distance) and, only
/// when that square overflows, the unsquared norm computed without overflow, so that far-field
/// comparisons still order the components. No heap allocation for dim <= kStackDim.
struct Whitened {
  double squared = 0.0;
  double norm = 0.0;  ///< set only when `squared` is +inf
};

template <typename Vector>
Whitened WhitenInto(Vector& z, const Eigen::MatrixXd& l) {
  l.triangularView<Eigen::Lower>().solveInPlace(z);
  Whitened w;
  w.squared = z.squaredNorm();
  if (std::isinf(w.squared)) w.norm = z.stableNorm();
  return w;
}

Whitened Whiten(const Eigen::MatrixXd& l, const Eigen::VectorXd& mean,
                const Eigen::Ref<const Eigen::VectorXd>& x) {
  if (mean.size() <= kStackDim) {
    StackVector z = x - mean;
    return WhitenInto(z, l);
  }
  Eigen::VectorXd z = x - mean;
  return WhitenInto(z, l);
}

}  // namespace

double LogSumExp(const Eigen::Ref<const Eigen::VectorXd>& v) {
  if (v.size() == 0) return -kInf;
  if (v.hasNaN()) return std::numeric_limits<double>::quiet_NaN();
  const double max = v.maxCoeff();
  if (std::isinf(max)) return max;  // all -inf, or some +inf
  double sum = 0.0;
  for (Eigen::Index i = 0; i < v.size(); ++i) sum += std::exp(v(i) - max);
  return max + std::log(sum);
}

GaussianDensity::GaussianDensity(const Eigen::VectorXd& mean, const Eigen::MatrixXd& covariance)
    : mean_(mean) {
  ATTRACTOR_THROW_UNLESS(mean.size() > 0, "GaussianDensity: mean is empty");
  ATTRACTOR_THROW_UNLESS(mean.allFinite(), "GaussianDensity: mean has a non-finite entry");
  const Eigen::LLT<Eigen::MatrixXd> llt =
      CheckedCholesky(covariance, static_cast<int>(mean.size()), "GaussianDensity: covariance");
  l_ = llt.matrixL();
  log_det_ = LogDetFromCholesky(l_);
}

double GaussianDensity::Mahalanobis2(const Eigen::Ref<const Eigen::VectorXd>& x) const {
  ATTRACTOR_THROW_UNLESS(x.size() == mean_.size(), "GaussianDensity: x has size " +
                                                       std::to_string(x.size()) + ", expected " +
                                                       std::to_string(mean_.size()));
  return Whiten(l_, mean_, x).squared;
}

double GaussianDensity::LogDensity(const Eigen::Ref<const Eigen::VectorXd>& x) const {
  return -0.5 * (static_cast<double>(dim()) * kLogTwoPi + log_det_ + Mahalanobis2(x));
}

Eigen::MatrixXd Responsibilities(const Mixture& mixture, const Eigen::MatrixXd& x) {
  mixture.Validate();
  const int k = mixture.size();
  const int m = mixture.dim();
  ATTRACTOR_THROW_UNLESS(x.rows() == m, "Responsibilities: x has " + std::to_string(x.rows()) +
                                            " rows, expected " + std::to_string(m) +
                                            " (mixture dimension)");
  ATTRACTOR_THROW_UNLESS(x.allFinite(), "Responsibilities: x has a non-finite entry");

  std::vector<GaussianDensity> densities;
  densities.reserve(k);
  Eigen::VectorXd log_weight_const(k);
  for (int j = 0; j < k; ++j) {
    densities.emplace_back(mixture.means[j], mixture.covariances[j]);
    log_weight_const(j) = std::log(mixture.priors(j)) -
                          0.5 * (static_cast<double>(m) * kLogTwoPi + densities[j].log_det());
  }

  // log w_k = c_k - q_k / 2 with q_k the squared Mahalanobis distance. Far from the data the q_k
  // are huge and would absorb the constants c_k (log prior, log-determinant), so the smallest
  // q is subtracted before the constants are added: log w_k - const = c_k - (q_k - q_min) / 2.
  Eigen::MatrixXd out(k, x.cols());
  Eigen::VectorXd log_w(k);
  std::vector<Whitened> whitened(k);
  for (Eigen::Index n = 0; n < x.cols(); ++n) {
    if ((n & 0xffff) == 0xffff) internal::CheckStop();  // a stop within 65,536 points
    double q_min = kInf;
    for (int j = 0; j < k; ++j) {
      whitened[j] = Whiten(densities[j].cholesky_l(), densities[j].mean(), x.col(n));
      q_min = std::min(q_min, whitened[j].squared);
    }
    if (std::isfinite(q_min)) {
      for (int j = 0; j < k; ++j) {
        log_w(j) = log_weight_const(j) - 0.5 * (whitened[j].squared - q_min);
      }
      const double lse = LogSumExp(log_w);
      for (int j = 0; j < k; ++j) out(j, n) = std::exp(log_w(j) - lse);
    } else {
      // Every squared distance overflowed: the smallest whitened distance dominates (priors and
      // log-determinants are negligible at that range); ties share the weight. Should even the
      // unsquared distances overflow, fall back to the priors.
      double r_min = kInf;
      for (int j = 0; j < k; ++j) r_min = std::min(r_min, whitened[j].norm);
      for (int j = 0; j < k; ++j) {
        out(j, n) =
            std::isfinite(r_min) ? (whitened[j].norm == r_min ? 1.0 : 0.0) : mixture.priors(j);
      }
    }
    out.col(n) /= out.col(n).sum();  // exact normalization against rounding
  }
  return out;
}

double LogLikelihood(const Mixture& mixture, const Eigen::MatrixXd& x) {
  mixture.Validate();
  const int k = mixture.size();
  const int m = mixture.dim();
  ATTRACTOR_THROW_UNLESS(x.rows() == m, "LogLikelihood: x has " + std::to_string(x.rows()) +
                                            " rows, expected " + std::to_string(m) +
                                            " (mixture dimension)");
  ATTRACTOR_THROW_UNLESS(x.allFinite(), "LogLikelihood: x has a non-finite entry");
  std::vector<GaussianDensity> densities;
  densities.reserve(k);
  for (int j = 0; j < k; ++j) densities.emplace_back(mixture.means[j], mixture.covariances[j]);
  Eigen::VectorXd log_w(k);
  double total = 0.0;
  for (Eigen::Index n = 0; n < x.cols(); ++n) {
    for (int j = 0; j < k; ++j) {
      log_w(j) = std::log(mixture.priors(j)) + densities[j].LogDensity(x.col(n));
    }
    total += LogSumExp(log_w);
  }
  return total;
}

double KlDivergence(const Eigen::VectorXd& mu_p, const Eigen::MatrixXd& cov_p,
                    const Eigen::VectorXd& mu_q, const Eigen::MatrixXd& cov_q) {
  const int m = static_cast<int>(mu_p.size());
  ATTRACTOR_THROW_UNLESS(m > 0, "KlDivergence: mu_p is empty");
  ATTRACTOR_THROW_UNLESS(mu_p.allFinite(), "KlDivergence: mu_p has a non-finite entry");
  CheckVector(mu_q, m, "KlDivergence: mu_q");
  const Eigen::LLT<Eigen::MatrixXd> llt_p = CheckedCholesky(cov_p, m, "KlDivergence: cov_p");
  const Eigen::LLT<Eigen::MatrixXd> llt_q = CheckedCholesky(cov_q, m, "KlDivergence: cov_q");
  const Eigen::MatrixXd lp = llt_p.matrixL();
  const Eigen::MatrixXd lq = llt_q.matrixL();
  // tr(S_q^-1 S_p) = || L_q^-1 L_p ||_F^2 ; Mahalanobis term = || L_q^-1 (mu_q - mu_p) ||^2.
  const Eigen::MatrixXd w = lq.triangularView<Eigen::Lower>().solve(lp);
  const Eigen::VectorXd z = lq.triangularView<Eigen::Lower>().solve(mu_q - mu_p);
  const double kl = 0.5 * (w.squaredNorm() + z.squaredNorm() - static_cast<double>(m) +
                           LogDetFromCholesky(lq) - LogDetFromCholesky(lp));
  return std::max(kl, 0.0);  // KL >= 0; clamp rounding below zero
}

std::pair<Eigen::VectorXd, Eigen::MatrixXd> MomentMatch(double w_a, const Eigen::VectorXd& mu_a,
                                                        const Eigen::MatrixXd& cov_a, double w_b,
                                                        const Eigen::VectorXd& mu_b,
                                                        const Eigen::MatrixXd& cov_b) {
  ATTRACTOR_THROW_UNLESS(std::isfinite(w_a) && w_a >= 0.0,
                         "MomentMatch: w_a = " + FormatNumber(w_a) + ": must be finite and >= 0");
  ATTRACTOR_THROW_UNLESS(std::isfinite(w_b) && w_b >= 0.0,
                         "MomentMatch: w_b = " + FormatNumber(w_b) + ": must be finite and >= 0");
  ATTRACTOR_THROW_UNLESS(w_a + w_b > 0.0, "MomentMatch: w_a = w_b = 0: weights must not both be 0");
  const int m = static_cast<int>(mu_a.size());
  ATTRACTOR_THROW_UNLESS(m > 0, "MomentMatch: mu_a is empty");
  ATTRACTOR_THROW_UNLESS(mu_a.allFinite(), "MomentMatch: mu_a has a non-finite entry");
  CheckVector(mu_b, m, "MomentMatch: mu_b");
  const auto check_cov = [m](const Eigen::MatrixXd& c, const std::string& what) {
    ATTRACTOR_THROW_UNLESS(c.rows() == m && c.cols() == m,
                           "MomentMatch: " + what + " is " + FormatShape((c).rows(), (c).cols()) +
                               ", expected " + std::to_string(m) + "x" + std::to_string(m));
    ATTRACTOR_THROW_UNLESS(c.allFinite(), "MomentMatch: " + what + " has a non-finite entry");
  };
  check_cov(cov_a, "cov_a");
  check_cov(cov_b, "cov_b");
  const double total = w_a + w_b;
  const double a = w_a / total;
  const double b = w_b / total;
  Eigen::VectorXd mean = a * mu_a + b * mu_b;
  const Eigen::VectorXd da = mu_a - mean;
  const Eigen::VectorXd db = mu_b - mean;
  Eigen::MatrixXd cov = a * (cov_a + da * da.transpose()) + b * (cov_b + db * db.transpose());
  cov = 0.5 * (cov + cov.transpose()).eval();
  return {std::move(mean), std::move(cov)};
}

SufficientStats SufficientStats::Of(const Eigen::MatrixXd& points) {
  SufficientStats s(static_cast<int>(points.rows()));
  s.n = static_cast<double>(points.cols());
  s.sum = points.rowwise().sum();
  s.outer = points * points.transpose();
  return s;
}

void SufficientStats::Add(const Eigen::Ref<const Eigen::VectorXd>& x) {
  if (n == 0.0 && dim() == 0) *this = SufficientStats(static_cast<int>(x.size()));
  ATTRACTOR_THROW_UNLESS(x.size() == dim(), "SufficientStats::Add: x has size " +
                                                std::to_string(x.size()) + ", expected " +
                                                std::to_string(dim()));
  n += 1.0;
  sum += x;
  outer.noalias() += x * x.transpose();
}

void SufficientStats::Remove(const Eigen::Ref<const Eigen::VectorXd>& x) {
  ATTRACTOR_THROW_UNLESS(n >= 1.0, "SufficientStats::Remove: n = " + FormatNumber(n) +
                                       ": must be >= 1 to remove a point");
  ATTRACTOR_THROW_UNLESS(x.size() == dim(), "SufficientStats::Remove: x has size " +
                                                std::to_string(x.size()) + ", expected " +
                                                std::to_string(dim()));
  n -= 1.0;
  if (n == 0.0) {  // reset exactly rather than keep rounding residue
    sum.setZero();
    outer.setZero();
    return;
  }
  sum -= x;
  outer.noalias() -= x * x.transpose();
}

void SufficientStats::Merge(const SufficientStats& other) {
  if (other.n == 0.0 && other.dim() == 0) return;
  if (n == 0.0 && dim() == 0) {
    *this = other;
    return;
  }
  ATTRACTOR_THROW_UNLESS(other.dim() == dim(), "SufficientStats::Merge: other has dimension " +
                                                   std::to_string(other.dim()) + ", expected " +
                                                   std::to_string(dim()));
  n += other.n;
  sum += other.sum;
  outer += other.outer;
}

Eigen::VectorXd SufficientStats::Mean() const {
  ATTRACTOR_THROW_UNLESS(n > 0.0,
                         "SufficientStats::Mean: n = " + FormatNumber(n) + ": must be > 0");
  return sum / n;
}

Eigen::MatrixXd SufficientStats::Scatter() const {
  ATTRACTOR_THROW_UNLESS(n > 0.0,
                         "SufficientStats::Scatter: n = " + FormatNumber(n) + ": must be > 0");
  Eigen::MatrixXd s = outer - sum * sum.transpose() / n;
  return 0.5 * (s + s.transpose());
}

NiwPrior NiwPrior::FromData(const Eigen::MatrixXd& x, double kappa0, double nu0) {
  const int m = static_cast<int>(x.rows());
  ATTRACTOR_THROW_UNLESS(m > 0, "NiwPrior::FromData: x has 0 rows, expected >= 1");
  ATTRACTOR_THROW_UNLESS(x.cols() >= 2, "NiwPrior::FromData: x has " + std::to_string(x.cols()) +
                                            " columns, expected >= 2");
  ATTRACTOR_THROW_UNLESS(x.allFinite(), "NiwPrior::FromData: x has a non-finite entry");
  NiwPrior prior;
  prior.mu0 = x.rowwise().mean();
  prior.kappa0 = kappa0;
  prior.nu0 = nu0 == 0.0 ? static_cast<double>(m) : nu0;
  const Eigen::MatrixXd centered = x.colwise() - prior.mu0;
  const Eigen::VectorXd variance =
      centered.array().square().rowwise().sum() / static_cast<double>(x.cols() - 1);
  // A still coordinate would make Lambda0 singular: a tiny variance relative to the others (1
  // when every coordinate is still), as CRP-GMM's prior does.
  const double mean_variance = variance.mean();
  const double floor = mean_variance > 0.0 ? 1e-12 * mean_variance : 1.0;
  prior.lambda0 = variance.cwiseMax(floor).asDiagonal();
  prior.Validate();
  return prior;
}

void NiwPrior::Validate() const {
  const int m = dim();
  ATTRACTOR_THROW_UNLESS(m > 0, "NiwPrior.mu0 is empty: dimension must be >= 1");
  ATTRACTOR_THROW_UNLESS(mu0.allFinite(), "NiwPrior.mu0 has a non-finite entry");
  ATTRACTOR_THROW_UNLESS(std::isfinite(kappa0) && kappa0 > 0.0,
                         "NiwPrior.kappa0 = " + FormatNumber(kappa0) + ": must be > 0");
  ATTRACTOR_THROW_UNLESS(
      std::isfinite(nu0) && nu0 > static_cast<double>(m - 1),
      "NiwPrior.nu0 = " + FormatNumber(nu0) + ": must be > M - 1 = " + std::to_string(m - 1));
  CheckedCholesky(lambda0, m, "NiwPrior.lambda0");
}

Eigen::MatrixXd NiwPosterior::MeanCovariance() const {
  const auto m = static_cast<double>(mu_n.size());
  ATTRACTOR_THROW_UNLESS(nu_n > m + 1.0,
                         "NiwPosterior::MeanCovariance: nu_n = " + FormatNumber(nu_n) +
                             ": must be > M + 1 = " + FormatNumber(m + 1.0));
  return lambda_n / (nu_n - m - 1.0);
}

Eigen::MatrixXd NiwPosterior::ModeCovariance() const {
  const auto m = static_cast<double>(mu_n.size());
  return lambda_n / (nu_n + m + 1.0);
}

NiwPosterior Posterior(const NiwPrior& prior, const SufficientStats& stats) {
  const int m = prior.dim();
  ATTRACTOR_THROW_UNLESS(stats.n >= 0.0,
                         "Posterior: stats.n = " + FormatNumber(stats.n) + ": must be >= 0");
  NiwPosterior post;
  post.kappa_n = prior.kappa0 + stats.n;
  post.nu_n = prior.nu0 + stats.n;
  if (stats.n == 0.0) {
    post.mu_n = prior.mu0;
    post.lambda_n = prior.lambda0;
    return post;
  }
  ATTRACTOR_THROW_UNLESS(stats.dim() == m, "Posterior: stats has dimension " +
                                               std::to_string(stats.dim()) + ", expected " +
                                               std::to_string(m) + " (size of prior mu0)");
  const Eigen::VectorXd mean = stats.Mean();
  const Eigen::VectorXd d = mean - prior.mu0;
  post.mu_n = (prior.kappa0 * prior.mu0 + stats.sum) / post.kappa_n;
  post.lambda_n = prior.lambda0 + stats.Scatter() +
                  (prior.kappa0 * stats.n / post.kappa_n) * (d * d.transpose());
  post.lambda_n = 0.5 * (post.lambda_n + post.lambda_n.transpose()).eval();
  return post;
}

double LogMultiGamma(int dim, double a) {
  ATTRACTOR_THROW_UNLESS(dim >= 1,
                         "LogMultiGamma: dim = " + std::to_string(dim) + ": must be >= 1");
  ATTRACTOR_THROW_UNLESS(std::isfinite(a) && a > 0.5 * (dim - 1),
                         "LogMultiGamma: a = " + FormatNumber(a) +
                             ": must be > (dim - 1) / 2 = " + FormatNumber(0.5 * (dim - 1)));
  double out = 0.25 * dim * (dim - 1) * kLogPi;
  for (int j = 0; j < dim; ++j) out += std::lgamma(a - 0.5 * j);
  return out;
}

double NiwLogMarginal(const NiwPrior& prior, const SufficientStats& stats) {
  if (stats.n == 0.0) return 0.0;
  const int m = prior.dim();
  // Cheap checks only: this runs in the Gibbs sampler's inner loop. The Cholesky factor of
  // lambda0 is needed for its log-determinant anyway and doubles as the SPD check.
  ATTRACTOR_THROW_UNLESS(m > 0, "NiwLogMarginal: prior.mu0 is empty");
  ATTRACTOR_THROW_UNLESS(prior.kappa0 > 0.0, "NiwLogMarginal: prior.kappa0 = " +
                                                 FormatNumber(prior.kappa0) + ": must be > 0");
  ATTRACTOR_THROW_UNLESS(prior.nu0 > m - 1.0,
                         "NiwLogMarginal: prior.nu0 = " + FormatNumber(prior.nu0) +
                             ": must be > M - 1 = " + std::to_string(m - 1));
  ATTRACTOR_THROW_UNLESS(prior.lambda0.rows() == m && prior.lambda0.cols() == m,
                         "NiwLogMarginal: prior.lambda0 is " +
                             FormatShape((prior.lambda0).rows(), (prior.lambda0).cols()) +
                             ", expected " + std::to_string(m) + "x" + std::to_string(m));
  const NiwPosterior post = Posterior(prior, stats);
  const Eigen::LLT<Eigen::MatrixXd> llt0(prior.lambda0);
  ATTRACTOR_THROW_UNLESS(llt0.info() == Eigen::Success,
                         "NiwLogMarginal: prior.lambda0 is not positive definite");
  const Eigen::LLT<Eigen::MatrixXd> lltn(post.lambda_n);
  ATTRACTOR_THROW_UNLESS(lltn.info() == Eigen::Success,
                         "NiwLogMarginal: posterior lambda_n is not positive definite");
  const double log_det0 = LogDetFromCholesky(llt0.matrixLLT());
  const double log_detn = LogDetFromCholesky(lltn.matrixLLT());
  const auto md = static_cast<double>(m);
  return LogMultiGamma(m, 0.5 * post.nu_n) - LogMultiGamma(m, 0.5 * prior.nu0) +
         0.5 * prior.nu0 * log_det0 - 0.5 * post.nu_n * log_detn +
         0.5 * md * (std::log(prior.kappa0) - std::log(post.kappa_n)) - 0.5 * stats.n * md * kLogPi;
}

}  // namespace attractor::core
