#pragma once
/// @file gaussian.hpp
/// Gaussian and Normal-Inverse-Wishart utilities: log densities via Cholesky factors, log-sum-exp,
/// KL divergence, moment matching, sufficient statistics and the NIW marginal likelihood.

#include <Eigen/Cholesky>
#include <Eigen/Core>

#include "attractor/model/mixture.hpp"

namespace attractor::core {

/// log(sum(exp(v))) computed stably; -inf for an empty vector or all -inf entries.
double LogSumExp(const Eigen::Ref<const Eigen::VectorXd>& v);

/// A Gaussian with its Cholesky factor precomputed, for repeated density evaluation.
class GaussianDensity {
 public:
  /// @throws InvalidArgument when sizes differ, values are not finite or covariance is not
  /// symmetric positive definite.
  GaussianDensity(const Eigen::VectorXd& mean, const Eigen::MatrixXd& covariance);

  /// log N(x | mean, covariance). x has size dim().
  double LogDensity(const Eigen::Ref<const Eigen::VectorXd>& x) const;
  /// Squared Mahalanobis distance (x - mean)^T covariance^-1 (x - mean).
  double Mahalanobis2(const Eigen::Ref<const Eigen::VectorXd>& x) const;

  int dim() const { return static_cast<int>(mean_.size()); }
  const Eigen::VectorXd& mean() const { return mean_; }
  /// Lower-triangular L with covariance = L L^T.
  const Eigen::MatrixXd& cholesky_l() const { return l_; }
  /// log det(covariance).
  double log_det() const { return log_det_; }

 private:
  Eigen::VectorXd mean_;
  Eigen::MatrixXd l_;
  double log_det_ = 0.0;
};

/// K x N matrix of responsibilities p(k | x_n) of a mixture for the columns of X (M x N),
/// computed in the log domain (finite far from the data: the component nearest in Mahalanobis
/// terms, weighted by its prior, takes the weight).
Eigen::MatrixXd Responsibilities(const Mixture& mixture, const Eigen::MatrixXd& x);

/// Log-likelihood sum_n log p(x_n) of a mixture.
double LogLikelihood(const Mixture& mixture, const Eigen::MatrixXd& x);

/// KL(N(mu_p, S_p) || N(mu_q, S_q)) in nats. @throws InvalidArgument on size mismatch or a
/// covariance that is not positive definite.
double KlDivergence(const Eigen::VectorXd& mu_p, const Eigen::MatrixXd& cov_p,
                    const Eigen::VectorXd& mu_q, const Eigen::MatrixXd& cov_q);

/// Moment-matched single Gaussian of the two-component mixture w_a N(a) + w_b N(b), with
/// weights normalized to sum 1 (w_a, w_b >= 0, not both 0). Returns (mean, covariance).
std::pair<Eigen::VectorXd, Eigen::MatrixXd> MomentMatch(double w_a, const Eigen::VectorXd& mu_a,
                                                        const Eigen::MatrixXd& cov_a, double w_b,
                                                        const Eigen::VectorXd& mu_b,
                                                        const Eigen::MatrixXd& cov_b);

/// Sufficient statistics of a set of points: count, sum and sum of outer products.
struct SufficientStats {
  double n = 0.0;
  Eigen::VectorXd sum;    ///< sum x
  Eigen::MatrixXd outer;  ///< sum x x^T

  explicit SufficientStats(int dim = 0)
      : sum(Eigen::VectorXd::Zero(dim)), outer(Eigen::MatrixXd::Zero(dim, dim)) {}
  static SufficientStats Of(const Eigen::MatrixXd& points);  ///< points M x N.
  void Add(const Eigen::Ref<const Eigen::VectorXd>& x);
  void Remove(const Eigen::Ref<const Eigen::VectorXd>& x);
  void Merge(const SufficientStats& other);
  int dim() const { return static_cast<int>(sum.size()); }
  Eigen::VectorXd Mean() const;     ///< requires n > 0
  Eigen::MatrixXd Scatter() const;  ///< sum (x - mean)(x - mean)^T, requires n > 0
};

/// Hyper-parameters lambda = {mu0, kappa0, Lambda0, nu0} of the Normal-Inverse-Wishart prior.
struct NiwPrior {
  Eigen::VectorXd mu0;
  double kappa0 = 1.0;
  double nu0 = 0.0;  ///< > M - 1
  Eigen::MatrixXd lambda0;

  /// The reference defaults: mu0 = data mean, kappa0 = 1, nu0 = M, Lambda0 = diag(cov(X)).
  /// x is M x N with N >= 2.
  static NiwPrior FromData(const Eigen::MatrixXd& x, double kappa0 = 1.0, double nu0 = 0.0);
  /// @throws InvalidArgument naming the field and rule (kappa0 > 0, nu0 > M - 1, Lambda0 SPD,
  /// sizes consistent, finite).
  void Validate() const;
  int dim() const { return static_cast<int>(mu0.size()); }
};

/// Parameters of the NIW posterior after observing the statistics (paper eq. 21).
struct NiwPosterior {
  Eigen::VectorXd mu_n;
  double kappa_n = 0.0;
  double nu_n = 0.0;
  Eigen::MatrixXd lambda_n;
  /// Posterior mean of Sigma: Lambda_n / (nu_n - M - 1), defined for nu_n > M + 1.
  Eigen::MatrixXd MeanCovariance() const;
  /// Posterior mode of Sigma: Lambda_n / (nu_n + M + 1).
  Eigen::MatrixXd ModeCovariance() const;
};

NiwPosterior Posterior(const NiwPrior& prior, const SufficientStats& stats);

/// log Gamma_M(a), the multivariate log-gamma function.
double LogMultiGamma(int dim, double a);

/// log p(X | lambda), the NIW marginal likelihood of the points behind `stats`
/// (ALGORITHM.md section 3 gives the closed form). 0 for n = 0.
double NiwLogMarginal(const NiwPrior& prior, const SufficientStats& stats);

}  // namespace attractor::core
