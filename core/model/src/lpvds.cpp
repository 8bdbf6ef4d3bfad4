#include "attractor/model/lpvds.hpp"

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>
#include <algorithm>
#include <cmath>
#include <limits>
#include <sstream>
#include <string>
#include <utility>

#include "attractor/model/error.hpp"
#include "attractor/model/format.hpp"
#include "lpvds_simd.hpp"

namespace attractor::core {
namespace {

// Relative symmetry tolerance for P, as Mixture::Validate uses for covariances.
constexpr double kSymmetryTolerance = 1e-9;
// How close to the identity P must be for a QLF model (absolute, entry-wise).
constexpr double kIdentityTolerance = 1e-12;
// Equilibrium rule of CheckStability: ||b_k + A_k x*|| <= kEquilibriumTolerance (1 + |A_k| |x*|).
constexpr double kEquilibriumTolerance = 1e-9;
constexpr double kInf = std::numeric_limits<double>::infinity();
// exp underflows to exactly 0 below -745: a weight there is 0.
constexpr double kUnderflow = -746.0;
std::string Index(const char* field, int k) {
  return std::string("LpvDsParameters.") + field + "[" + std::to_string(k) + "]";
}

// Checks the sizes of a, b, attractor and p (the structure CheckStability needs).
void CheckShapes(const LpvDsParameters& params) {
  const int m = params.dim();
  ATTRACTOR_THROW_UNLESS(m >= 1, "LpvDsParameters.attractor is empty: dimension must be >= 1");
  ATTRACTOR_THROW_UNLESS(params.b.size() == params.a.size(),
                         "LpvDsParameters.b has " + std::to_string(params.b.size()) +
                             " entries, expected " + std::to_string(params.a.size()) +
                             " (one per A_k)");
  for (int k = 0; k < static_cast<int>(params.a.size()); ++k) {
    const Eigen::MatrixXd& a = params.a[static_cast<size_t>(k)];
    ATTRACTOR_THROW_UNLESS(a.rows() == m && a.cols() == m,
                           Index("a", k) + " is " + FormatShape((a).rows(), (a).cols()) +
                               ", expected " + std::to_string(m) + "x" + std::to_string(m) +
                               " (M = attractor size)");
    const Eigen::VectorXd& b = params.b[static_cast<size_t>(k)];
    ATTRACTOR_THROW_UNLESS(b.size() == m, Index("b", k) + " has size " + std::to_string(b.size()) +
                                              ", expected " + std::to_string(m) +
                                              " (M = attractor size)");
  }
  if (params.lyapunov == LyapunovType::kPqlf || params.p.size() != 0) {
    ATTRACTOR_THROW_UNLESS(params.p.rows() == m && params.p.cols() == m,
                           "LpvDsParameters.p is " +
                               FormatShape((params.p).rows(), (params.p).cols()) + ", expected " +
                               std::to_string(m) + "x" + std::to_string(m) +
                               (params.lyapunov == LyapunovType::kQlf ? " or empty" : ""));
  }
}

// Why P is not symmetric positive definite, or empty when it is.
std::string SpdProblem(const Eigen::MatrixXd& p) {
  if (!p.allFinite()) return "has a non-finite entry";
  const double scale = p.cwiseAbs().maxCoeff();
  const double asym = (p - p.transpose()).cwiseAbs().maxCoeff();
  if (asym > kSymmetryTolerance * scale) {
    return "is not symmetric (max |P - P^T| = " + FormatNumber(asym) + ")";
  }
  const Eigen::MatrixXd sym = 0.5 * (p + p.transpose());
  const Eigen::LLT<Eigen::MatrixXd> llt(sym);
  if (llt.info() != Eigen::Success) return "is not positive definite";
  const Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> eig(sym, Eigen::EigenvaluesOnly);
  if (!(eig.eigenvalues().minCoeff() > 0.0)) {
    return "is not positive definite (smallest eigenvalue " +
           FormatNumber(eig.eigenvalues().minCoeff()) + ")";
  }
  return {};
}

std::string JoinIndices(const std::vector<int>& indices) {
  std::string out;
  for (size_t i = 0; i < indices.size(); ++i) {
    if (i > 0) out += ", ";
    out += std::to_string(indices[i]);
  }
  return out;
}

}  // namespace

std::string_view ToString(LyapunovType type) {
  switch (type) {
    case LyapunovType::kQlf:
      return "qlf";
    case LyapunovType::kPqlf:
      return "pqlf";
  }
  return "unknown";
}

StabilityReport CheckStability(const LpvDsParameters& params) {
  CheckShapes(params);
  ATTRACTOR_THROW_UNLESS(std::isfinite(params.stability_margin) && params.stability_margin >= 0.0,
                         "LpvDsParameters.stability_margin = " +
                             FormatNumber(params.stability_margin) + ": must be finite and >= 0");
  const int m = params.dim();
  const int k_count = static_cast<int>(params.a.size());
  const bool pqlf = params.lyapunov == LyapunovType::kPqlf;
  const Eigen::MatrixXd p =
      (params.p.size() == 0) ? Eigen::MatrixXd::Identity(m, m) : Eigen::MatrixXd(params.p);

  StabilityReport report;
  report.max_eigenvalue.assign(static_cast<size_t>(k_count), 0.0);
  report.equilibrium_error.assign(static_cast<size_t>(k_count), 0.0);
  report.worst = -std::numeric_limits<double>::infinity();

  std::vector<std::string> problems;
  if (!params.attractor.allFinite()) problems.push_back("attractor has a non-finite entry");
  if (pqlf) {
    const std::string spd = SpdProblem(p);
    if (!spd.empty())
      problems.push_back("p " + spd + ": the P-QLF needs P symmetric positive definite");
  }

  std::vector<int> unstable;
  std::vector<int> off_equilibrium;
  std::string unstable_detail;
  std::string equilibrium_detail;
  for (int k = 0; k < k_count; ++k) {
    const Eigen::MatrixXd& a = params.a[static_cast<size_t>(k)];
    const Eigen::VectorXd& b = params.b[static_cast<size_t>(k)];
    double lambda = std::numeric_limits<double>::quiet_NaN();
    if (a.allFinite() && p.allFinite()) {
      const Eigen::MatrixXd sym =
          pqlf ? Eigen::MatrixXd(a.transpose() * p + p * a) : Eigen::MatrixXd(a + a.transpose());
      const Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> eig(sym, Eigen::EigenvaluesOnly);
      lambda = eig.eigenvalues().maxCoeff();
    }
    report.max_eigenvalue[static_cast<size_t>(k)] = lambda;
    // NaN compares false: a non-finite component is never stable and makes worst NaN.
    if (std::isnan(lambda) || lambda > report.worst) report.worst = lambda;
    if (!(lambda <= -params.stability_margin)) {
      unstable.push_back(k);
      unstable_detail += " k=" + std::to_string(k) + ": " + FormatNumber(lambda) + ";";
    }

    double error = std::numeric_limits<double>::quiet_NaN();
    if (a.allFinite() && b.allFinite() && params.attractor.allFinite()) {
      error = (b + a * params.attractor).norm();
    }
    report.equilibrium_error[static_cast<size_t>(k)] = error;
    const double bound = kEquilibriumTolerance * (1.0 + a.norm() * params.attractor.norm());
    if (!(error <= bound)) {
      off_equilibrium.push_back(k);
      equilibrium_detail += " k=" + std::to_string(k) + ": " + FormatNumber(error) + ";";
    }
  }

  if (!unstable.empty()) {
    const char* rule = pqlf ? "lambda_max(A_k^T P + P A_k)" : "lambda_max(A_k + A_k^T)";
    problems.push_back("components " + JoinIndices(unstable) + " break the " +
                       std::string(ToString(params.lyapunov)) + " condition " + rule +
                       " <= -margin = " + FormatNumber(-params.stability_margin) + " (" +
                       unstable_detail.substr(1, unstable_detail.size() - 2) + ")");
  }
  if (!off_equilibrium.empty()) {
    problems.push_back("components " + JoinIndices(off_equilibrium) +
                       " do not have x* as equilibrium: ||b_k + A_k x*|| must be <= 1e-9 (1 + "
                       "|A_k| |x*|) (" +
                       equilibrium_detail.substr(1, equilibrium_detail.size() - 2) + ")");
  }
  report.stable = problems.empty();
  for (size_t i = 0; i < problems.size(); ++i) {
    if (i > 0) report.message += "; ";
    report.message += problems[i];
  }
  return report;
}

LpvDs::LpvDs(LpvDsParameters params) : params_(std::move(params)) {
  const int m = params_.dim();
  ATTRACTOR_THROW_UNLESS(m >= 1, "LpvDsParameters.attractor is empty: dimension must be >= 1");
  ATTRACTOR_THROW_UNLESS(params_.attractor.allFinite(),
                         "LpvDsParameters.attractor has a non-finite entry");
  const int k_count = params_.size();
  ATTRACTOR_THROW_UNLESS(k_count >= 1,
                         "LpvDsParameters.mixture has K = 0 components: must have at least 1");
  ATTRACTOR_THROW_UNLESS(params_.mixture.dim() == m, "LpvDsParameters.mixture has dimension " +
                                                         std::to_string(params_.mixture.dim()) +
                                                         ", expected " + std::to_string(m) +
                                                         " (M = attractor size)");
  try {
    params_.mixture.Validate();
  } catch (const InvalidArgument& e) {
    throw InvalidArgument(std::string("LpvDsParameters.mixture: ") + e.what());
  }
  ATTRACTOR_THROW_UNLESS(static_cast<int>(params_.a.size()) == k_count,
                         "LpvDsParameters.a has " + std::to_string(params_.a.size()) +
                             " entries, expected K = " + std::to_string(k_count) +
                             " (mixture size)");
  CheckShapes(params_);
  for (int k = 0; k < k_count; ++k) {
    ATTRACTOR_THROW_UNLESS(params_.a[static_cast<size_t>(k)].allFinite(),
                           Index("a", k) + " has a non-finite entry");
    ATTRACTOR_THROW_UNLESS(params_.b[static_cast<size_t>(k)].allFinite(),
                           Index("b", k) + " has a non-finite entry");
  }
  if (params_.lyapunov == LyapunovType::kQlf) {
    if (params_.p.size() == 0) params_.p = Eigen::MatrixXd::Identity(m, m);
    ATTRACTOR_THROW_UNLESS(
        params_.p.allFinite() &&
            (params_.p - Eigen::MatrixXd::Identity(m, m)).cwiseAbs().maxCoeff() <=
                kIdentityTolerance,
        "LpvDsParameters.p must be the identity (or empty) for lyapunov = qlf; use pqlf for a "
        "general P");
  } else {
    const std::string spd = SpdProblem(params_.p);
    ATTRACTOR_THROW_UNLESS(spd.empty(),
                           "LpvDsParameters.p " + spd + ": must be symmetric positive definite");
  }
  ATTRACTOR_THROW_UNLESS(std::isfinite(params_.stability_margin) && params_.stability_margin >= 0.0,
                         "LpvDsParameters.stability_margin = " +
                             FormatNumber(params_.stability_margin) + ": must be finite and >= 0");

  inv_chol_.reserve(static_cast<size_t>(k_count));
  log_weight_.resize(k_count);
  for (int k = 0; k < k_count; ++k) {
    const Eigen::MatrixXd& cov = params_.mixture.covariances[static_cast<size_t>(k)];
    const Eigen::LLT<Eigen::MatrixXd> llt(0.5 * (cov + cov.transpose()));
    ATTRACTOR_THROW_UNLESS(llt.info() == Eigen::Success,
                           Index("mixture.covariances", k) + " is not positive definite");
    const Eigen::MatrixXd l = llt.matrixL();
    Eigen::MatrixXd inv = Eigen::MatrixXd::Identity(m, m);
    l.triangularView<Eigen::Lower>().solveInPlace(inv);
    // Keep the exact zeros above the diagonal so the triangular product reads only the factor.
    inv.triangularView<Eigen::StrictlyUpper>().setZero();
    ATTRACTOR_THROW_UNLESS(inv.allFinite(),
                           Index("mixture.covariances", k) + " is too ill-conditioned to invert");
    inv_chol_.push_back(std::move(inv));
    const double half_log_det = l.diagonal().array().log().sum();
    log_weight_(k) = std::log(params_.mixture.priors(k)) - half_log_det;
  }
  padded_ = PackedComponents(m, k_count);
  if (padded_ > 0) {
    // Padding components: mean 0, L^-1 = 0, log weight -inf (weight exactly 0), A = 0, b = 0.
    const int rows = m + m * (m + 1) / 2 + 1 + m * m + m;
    packed_ = Eigen::ArrayXd::Zero(static_cast<Eigen::Index>(rows) * padded_);
    const auto at = [&](int row, int k) -> double& {
      return packed_(static_cast<Eigen::Index>(row) * padded_ + k);
    };
    for (int k = 0; k < padded_; ++k) at(m + m * (m + 1) / 2, k) = -kInf;
    for (int k = 0; k < k_count; ++k) {
      const size_t sk = static_cast<size_t>(k);
      int row = 0;
      for (int i = 0; i < m; ++i) at(row++, k) = params_.mixture.means[sk](i);
      for (int i = 0; i < m; ++i) {
        for (int j = 0; j <= i; ++j) at(row++, k) = inv_chol_[sk](i, j);
      }
      at(row++, k) = log_weight_(k);
      for (int j = 0; j < m; ++j) {
        for (int i = 0; i < m; ++i) at(row + i + j * m, k) = params_.a[sk](i, j);
      }
      row += m * m;
      for (int i = 0; i < m; ++i) at(row++, k) = params_.b[sk](i);
    }
  }
}

// The scalar loops below are written on raw column-major storage: for any M they avoid Eigen's
// per-call dispatch of dynamic-size kernels, and they touch only the model and the workspace (no
// allocation). Ref<const VectorXd> has unit inner stride. M = 2 and 3 take the packed path.
void LpvDs::GammasScalar(const double* xp, LpvDsWorkspace& ws, double* gamma) const noexcept {
  const int k_count = size();
  const int m = dim();
  double* d = ws.diff_.data();
  double* log_gamma = ws.log_gamma_.data();
  double max_log = -kInf;
  for (int k = 0; k < k_count; ++k) {
    const double* mu = params_.mixture.means[static_cast<size_t>(k)].data();
    const double* inv_l = inv_chol_[static_cast<size_t>(k)].data();
    for (int i = 0; i < m; ++i) d[i] = xp[i] - mu[i];
    // Squared Mahalanobis distance ||L^-1 (x - mu)||^2, L^-1 lower triangular.
    double q = 0.0;
    for (int i = 0; i < m; ++i) {
      double z = 0.0;
      for (int j = 0; j <= i; ++j) z += inv_l[i + j * m] * d[j];
      q += z * z;
    }
    const double lg = log_weight_(k) - 0.5 * q;
    log_gamma[k] = lg;
    if (lg > max_log) max_log = lg;
  }
  if (!(max_log > -kInf)) {
    // Every squared Mahalanobis distance overflowed (|x| ~ 1e154 and beyond) or x is not
    // finite: fall back to the priors, still convex weights.
    for (int k = 0; k < k_count; ++k) gamma[k] = params_.mixture.priors(k);
    return;
  }
  double sum = 0.0;
  for (int k = 0; k < k_count; ++k) {
    const double shifted = log_gamma[k] - max_log;
    const double w = shifted < kUnderflow ? 0.0 : std::exp(shifted);
    gamma[k] = w;
    sum += w;
  }
  for (int k = 0; k < k_count; ++k) gamma[k] /= sum;  // sum >= 1: the largest term is exp(0).
}

void LpvDs::EvaluateScalar(const double* xp, LpvDsWorkspace& ws, double* out) const noexcept {
  const int m = dim();
  double* gamma = ws.gamma_.data();
  GammasScalar(xp, ws, gamma);
  for (int i = 0; i < m; ++i) out[i] = 0.0;
  for (int k = 0; k < size(); ++k) {
    const double g = gamma[k];
    if (g == 0.0) continue;
    const double* a = params_.a[static_cast<size_t>(k)].data();
    const double* b = params_.b[static_cast<size_t>(k)].data();
    for (int i = 0; i < m; ++i) {
      double s = b[i];
      for (int j = 0; j < m; ++j) s += a[i + j * m] * xp[j];
      out[i] += g * s;
    }
  }
}

bool LpvDs::Packed(const double* x) const noexcept {
  const int m = dim();
  if (padded_ == 0) return false;
  for (int i = 0; i < m; ++i) {
    if (!std::isfinite(x[i])) return false;
  }
  return true;
}

void LpvDs::Gammas(const Eigen::Ref<const Eigen::VectorXd>& x, LpvDsWorkspace& ws,
                   Eigen::Ref<Eigen::VectorXd> gamma) const noexcept {
  const int k_count = size();
  const int m = dim();
  ATTRACTOR_DEMAND(x.size() == m && gamma.size() == k_count && ws.diff_.size() == m &&
                   ws.log_gamma_.size() == k_count && ws.w_.size() == padded_);
  const double* xp = x.data();
  const double sum = Packed(xp)
                         ? internal::PackedWeights(m, packed_.data(), static_cast<size_t>(padded_),
                                                   xp, ws.log_w_.data(), ws.w_.data())
                         : 0.0;
  if (sum == 0.0) {
    GammasScalar(xp, ws, gamma.data());
    return;
  }
  for (int k = 0; k < k_count; ++k) gamma(k) = ws.w_(k) / sum;
}

void LpvDs::Evaluate(const Eigen::Ref<const Eigen::VectorXd>& x, LpvDsWorkspace& ws,
                     Eigen::Ref<Eigen::VectorXd> xdot) const noexcept {
  const int m = dim();
  ATTRACTOR_DEMAND(x.size() == m && xdot.size() == m && ws.gamma_.size() == size() &&
                   ws.xt_.size() == m && ws.w_.size() == padded_);
  EvaluateRaw(x.data(), ws, xdot.data());
}

void LpvDs::EvaluateRaw(const double* x, LpvDsWorkspace& ws, double* xdot) const noexcept {
  double* out = ws.xt_.data();  // accumulate here: xdot may alias x
  if (!Packed(x) || !internal::PackedEvaluate(dim(), packed_.data(), static_cast<size_t>(padded_),
                                              x, ws.log_w_.data(), out)) {
    EvaluateScalar(x, ws, out);
  }
  for (int i = 0; i < dim(); ++i) xdot[i] = out[i];
}

void LpvDs::EvaluateMany(const Eigen::Ref<const Eigen::MatrixXd>& x, LpvDsWorkspace& ws,
                         Eigen::Ref<Eigen::MatrixXd> xdot) const noexcept {
  ATTRACTOR_DEMAND(x.rows() == dim() && xdot.rows() == dim() && xdot.cols() == x.cols() &&
                   ws.gamma_.size() == size() && ws.xt_.size() == dim() && ws.w_.size() == padded_);
  const double* in = x.data();
  double* out = xdot.data();
  for (Eigen::Index n = 0; n < x.cols(); ++n) {
    EvaluateRaw(in + n * x.outerStride(), ws, out + n * xdot.outerStride());
  }
}

Eigen::VectorXd LpvDs::Evaluate(const Eigen::VectorXd& x) const {
  ATTRACTOR_THROW_UNLESS(x.size() == dim(), "LpvDs::Evaluate: x has size " +
                                                std::to_string(x.size()) + ", expected " +
                                                std::to_string(dim()));
  LpvDsWorkspace ws(*this);
  Eigen::VectorXd xdot(dim());
  Evaluate(x, ws, xdot);
  return xdot;
}

Eigen::MatrixXd LpvDs::EvaluateAll(const Eigen::MatrixXd& x) const {
  ATTRACTOR_THROW_UNLESS(x.rows() == dim(), "LpvDs::EvaluateAll: x has " +
                                                std::to_string(x.rows()) + " rows, expected " +
                                                std::to_string(dim()));
  LpvDsWorkspace ws(*this);
  Eigen::MatrixXd out(dim(), x.cols());
  EvaluateMany(x, ws, out);
  return out;
}

Eigen::MatrixXd LpvDs::GammasAll(const Eigen::MatrixXd& x) const {
  ATTRACTOR_THROW_UNLESS(x.rows() == dim(), "LpvDs::GammasAll: x has " + std::to_string(x.rows()) +
                                                " rows, expected " + std::to_string(dim()));
  LpvDsWorkspace ws(*this);
  Eigen::MatrixXd out(size(), x.cols());
  for (Eigen::Index n = 0; n < x.cols(); ++n) Gammas(x.col(n), ws, out.col(n));
  return out;
}

double LpvDs::Lyapunov(const Eigen::VectorXd& x) const {
  ATTRACTOR_THROW_UNLESS(x.size() == dim(), "LpvDs::Lyapunov: x has size " +
                                                std::to_string(x.size()) + ", expected " +
                                                std::to_string(dim()));
  const Eigen::VectorXd d = x - params_.attractor;
  return d.dot(params_.p * d);
}

double LpvDs::LyapunovDerivative(const Eigen::VectorXd& x) const {
  ATTRACTOR_THROW_UNLESS(x.size() == dim(), "LpvDs::LyapunovDerivative: x has size " +
                                                std::to_string(x.size()) + ", expected " +
                                                std::to_string(dim()));
  // dV/dt = d^T (P + P^T) f(x) = 2 d^T P f(x) for the symmetric P the constructor checked.
  const Eigen::VectorXd d = x - params_.attractor;
  return 2.0 * d.dot(params_.p * Evaluate(x));
}

LpvDsWorkspace::LpvDsWorkspace(const LpvDs& model) : LpvDsWorkspace(model.dim(), model.size()) {}

LpvDsWorkspace::LpvDsWorkspace(int dim, int components) {
  ATTRACTOR_THROW_UNLESS(dim >= 1,
                         "LpvDsWorkspace: dim = " + std::to_string(dim) + ": must be >= 1");
  ATTRACTOR_THROW_UNLESS(components >= 1, "LpvDsWorkspace: components = " +
                                              std::to_string(components) + ": must be >= 1");
  diff_ = Eigen::VectorXd::Zero(dim);
  tmp_ = Eigen::VectorXd::Zero(dim);
  xt_ = Eigen::VectorXd::Zero(dim);
  log_gamma_ = Eigen::VectorXd::Zero(components);
  gamma_ = Eigen::VectorXd::Zero(components);
  // The packed evaluator's buffers (empty where the model has no packed layout).
  const Eigen::Index padded = LpvDs::PackedComponents(dim, components);
  log_w_ = Eigen::ArrayXd::Zero(padded);
  w_ = Eigen::ArrayXd::Zero(padded);
}

}  // namespace attractor::core
