#pragma once
/// @file lpvds.hpp
/// The LPV dynamical system of paper eq. 1:
///   x_dot = f(x) = sum_k gamma_k(x) (A_k x + b_k),  b_k = -A_k x*,
///   gamma_k(x) = pi_k N(x | mu_k, Sigma_k) / sum_j pi_j N(x | mu_j, Sigma_j).
/// The gammas are computed in the log domain with log-sum-exp and precomputed Cholesky
/// factors: far from the data the component nearest in (prior-weighted) Mahalanobis terms takes
/// the weight; they are convex weights everywhere, which is all stability needs.
///
/// Model apart from workspace: LpvDs is immutable and may be shared between threads;
/// LpvDsWorkspace is per thread and makes Evaluate allocation-free.

#include <Eigen/Core>
#include <string>
#include <vector>

#include "attractor/model/mixture.hpp"

namespace attractor::core {

/// Which Lyapunov function certifies stability.
enum class LyapunovType {
  kQlf,   ///< V = (x - x*)^T (x - x*): A_k + A_k^T < 0 (variant O1)
  kPqlf,  ///< V = (x - x*)^T P (x - x*): A_k^T P + P A_k < 0 (variants O2, O3)
};
std::string_view ToString(LyapunovType type);  ///< "qlf", "pqlf"

/// Everything that defines a model; plain data, checked by LpvDs's constructor.
struct LpvDsParameters {
  Mixture mixture;                 ///< K components over positions.
  std::vector<Eigen::MatrixXd> a;  ///< K matrices M x M.
  std::vector<Eigen::VectorXd> b;  ///< K vectors, b_k = -A_k x*.
  Eigen::VectorXd attractor;       ///< x*, size M.
  LyapunovType lyapunov = LyapunovType::kQlf;
  Eigen::MatrixXd p;  ///< M x M symmetric positive definite (identity for kQlf).
  /// Required margin eps: the stability condition is lambda_max(sym) <= -eps.
  double stability_margin = 1e-3;

  int dim() const { return static_cast<int>(attractor.size()); }
  int size() const { return mixture.size(); }
};

/// Per-component result of the stability check.
struct StabilityReport {
  bool stable = false;
  /// Per k: the largest eigenvalue of A_k + A_k^T (QLF) or of A_k^T P + P A_k (P-QLF).
  std::vector<double> max_eigenvalue;
  /// Largest of max_eigenvalue (-inf for K = 0).
  double worst = 0.0;
  /// Per k: ||b_k + A_k x*|| (must be ~0: the attractor is the equilibrium of every component).
  std::vector<double> equilibrium_error;
  std::string message;  ///< Names the failing components and the rule, empty when stable.
};

/// Checks every component against the margin: worst <= -margin and equilibrium errors below
/// 1e-9 * (1 + |A_k| |x*|). Pure function of the parameters.
StabilityReport CheckStability(const LpvDsParameters& params);

class LpvDsWorkspace;

class LpvDs {
 public:
  /// Validates sizes, finiteness, the mixture, P (symmetric positive definite) and precomputes
  /// the Cholesky factors. Does not require stability (use CheckStability; publishers must).
  /// @throws InvalidArgument naming the component and field.
  explicit LpvDs(LpvDsParameters params);

  const LpvDsParameters& parameters() const { return params_; }
  int dim() const { return params_.dim(); }
  int size() const { return params_.size(); }

  /// f(x) into xdot; allocation-free, noexcept. x, xdot of size dim(); ws made for this model.
  /// For M = 2 and 3 the components are evaluated side by side (Highway SIMD, lpvds_simd.hpp).
  void Evaluate(const Eigen::Ref<const Eigen::VectorXd>& x, LpvDsWorkspace& ws,
                Eigen::Ref<Eigen::VectorXd> xdot) const noexcept;
  /// f at every column of x (M x N) into xdot (M x N): the batch form of Evaluate,
  /// allocation-free and noexcept. xdot may be x.
  void EvaluateMany(const Eigen::Ref<const Eigen::MatrixXd>& x, LpvDsWorkspace& ws,
                    Eigen::Ref<Eigen::MatrixXd> xdot) const noexcept;
  /// gamma(x) into gamma (size K); allocation-free, noexcept.
  void Gammas(const Eigen::Ref<const Eigen::VectorXd>& x, LpvDsWorkspace& ws,
              Eigen::Ref<Eigen::VectorXd> gamma) const noexcept;

  /// Convenience forms that allocate.
  Eigen::VectorXd Evaluate(const Eigen::VectorXd& x) const;
  /// f at every column of x (M x N) -> M x N.
  Eigen::MatrixXd EvaluateAll(const Eigen::MatrixXd& x) const;
  /// gammas at every column of x -> K x N.
  Eigen::MatrixXd GammasAll(const Eigen::MatrixXd& x) const;

  /// V(x) = (x - x*)^T P (x - x*) and its time derivative along f.
  double Lyapunov(const Eigen::VectorXd& x) const;
  double LyapunovDerivative(const Eigen::VectorXd& x) const;

  StabilityReport CheckStability() const { return attractor::core::CheckStability(params_); }

  /// The components the SIMD evaluator lays out side by side for a model of this dimension:
  /// K rounded up to a multiple of 4 for M = 2 and 3 (the padding weighs 0), 0 for other M
  /// (evaluated by the scalar path).
  static int PackedComponents(int dim, int components) {
    return dim == 2 || dim == 3 ? (components + 3) / 4 * 4 : 0;
  }

 private:
  friend class LpvDsWorkspace;
  // Whether the packed SIMD kernels (lpvds_simd.hpp) evaluate at x: M = 2 or 3 and x finite.
  bool Packed(const double* x) const noexcept;
  // f(x) into xdot (dim() doubles, may be x); the checks are the caller's.
  void EvaluateRaw(const double* x, LpvDsWorkspace& ws, double* xdot) const noexcept;
  void GammasScalar(const double* x, LpvDsWorkspace& ws, double* gamma) const noexcept;
  void EvaluateScalar(const double* x, LpvDsWorkspace& ws, double* out) const noexcept;

  LpvDsParameters params_;
  // Precomputed per component: inverse Cholesky factor L_k^-1 and log(pi_k) - 0.5 log det Sigma_k.
  std::vector<Eigen::MatrixXd> inv_chol_;
  Eigen::VectorXd log_weight_;
  // For M = 2, 3: the components side by side, one row per parameter over the padded K (rows:
  // mu_i; the lower triangle of L^-1 row by row; log_weight; A_ij column-major; b_i), so that
  // each step of the evaluator is one vector operation over k.
  int padded_ = 0;
  Eigen::ArrayXd packed_;
};

/// Scratch memory for one thread evaluating one model (or any model of the same K and M).
class LpvDsWorkspace {
 public:
  explicit LpvDsWorkspace(const LpvDs& model);
  LpvDsWorkspace(int dim, int components);

 private:
  friend class LpvDs;
  Eigen::VectorXd diff_, tmp_, log_gamma_, gamma_, xt_;
  Eigen::ArrayXd log_w_, w_;  // the packed evaluator's, of the padded K
};

}  // namespace attractor::core
