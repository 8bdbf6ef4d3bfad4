// OptimizeLpvDs: A_k, b_k of an LPV-DS by O1, O3 or O2 (optimize.hpp). The program and its
// derivatives are in ipopt_lpvds_nlp.{hpp,cpp}; this file does the validation, the O(N)
// precompute, the warm start, the solves, the verification and the bookkeeping.

#include "attractor/learning/optimize.hpp"

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>
#include <algorithm>
#include <cctype>
#include <chrono>
#include <cmath>
#include <limits>
#include <sstream>
#include <string>
#include <utility>
#include <vector>

#include "attractor/learning/gaussian.hpp"
#include "attractor/model/error.hpp"
#include "attractor/model/format.hpp"
#include "ipopt_lpvds_nlp.hpp"
#include "ipopt_solver.hpp"
#include "optimize_internal.hpp"
#include "stop_internal.hpp"

namespace attractor::core {

namespace internal {
void ValidatePointsAndAttractor(const PointSet& points, const Eigen::VectorXd& attractor,
                                const std::string& who) {
  const Eigen::Index m = points.position.rows();
  const Eigen::Index n = points.position.cols();
  ATTRACTOR_THROW_UNLESS(m >= 1 && n >= 1, who + ": points.position is " + std::to_string(m) + "x" +
                                               std::to_string(n) +
                                               ", expected M x N with M >= 1 and N >= 1");
  ATTRACTOR_THROW_UNLESS(points.velocity.rows() == m && points.velocity.cols() == n,
                         who + ": points.velocity is " + std::to_string(points.velocity.rows()) +
                             "x" + std::to_string(points.velocity.cols()) + ", expected " +
                             std::to_string(m) + "x" + std::to_string(n) +
                             " (the size of points.position)");
  ATTRACTOR_THROW_UNLESS(points.position.allFinite(),
                         who + ": points.position has a non-finite entry");
  ATTRACTOR_THROW_UNLESS(points.velocity.allFinite(),
                         who + ": points.velocity has a non-finite entry");
  ATTRACTOR_THROW_UNLESS(attractor.size() == m,
                         who + ": attractor has size " + std::to_string(attractor.size()) +
                             ", expected " + std::to_string(m) + " (the dimension of the points)");
  ATTRACTOR_THROW_UNLESS(attractor.allFinite(), who + ": attractor has a non-finite entry");
}

}  // namespace internal

namespace {

// The solve uses the margin eps (1 + kMarginGuard): headroom for the rounding of A = P^-1 Y and of
// the verification, so that the verified eigenvalues land at or below -eps.
constexpr double kMarginGuard = 1e-6;
// Warm starts are moved this far (normalized units: rates of order 1) into the interior of the
// constraint: a factor L_k that starts singular would be a saddle the solver cannot leave.
constexpr double kWarmStartInterior = 1e-2;
// O2 starts from the converged O3 solution: a much smaller step into the interior.
constexpr double kO2Interior = 1e-4;
// Extra shift of a repaired component beyond its violation, relative to its matrix's scale.
constexpr double kRepairExtra = 1e-9;
// O2 keeps its solution only if trace(P) = M holds to this relative accuracy. P is returned as
// solved (not rescaled), so the certificate A^T P + P A <= -eps I holds exactly for it; the
// trace is only the normalization that gives eps its meaning.
constexpr double kTraceTolerance = 1e-4;
// lambda_max and max |lambda| of A^T P + P A.
std::pair<double, double> LyapunovEigen(const Eigen::MatrixXd& a, const Eigen::MatrixXd& p) {
  const Eigen::MatrixXd q = a.transpose() * p + p * a;
  const Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> eig(0.5 * (q + q.transpose()),
                                                           Eigen::EigenvaluesOnly);
  return {eig.eigenvalues().maxCoeff(), eig.eigenvalues().cwiseAbs().maxCoeff()};
}

struct Verification {
  std::vector<double> max_eigenvalue;
  double worst = -std::numeric_limits<double>::infinity();
  int repaired = 0;
  double max_violation_repaired = 0.0;
  std::string failure;  // empty when every component passes
};

// Checks lambda_max(A_k^T P + P A_k) <= -eps for every k (original units). A free component that
// misses by a rounding-level amount is shifted, A_k -= s P^-1 (which moves A^T P + P A by -2 s I
// exactly), and checked again.
Verification VerifyAndRepair(std::vector<Eigen::MatrixXd>* a, const Eigen::MatrixXd& p, double eps,
                             double repair_tolerance, const std::vector<bool>& free) {
  Verification v;
  const Eigen::MatrixXd p_inv = p.llt().solve(Eigen::MatrixXd::Identity(p.rows(), p.cols()));
  for (size_t k = 0; k < a->size(); ++k) {
    Eigen::MatrixXd& ak = (*a)[k];
    auto [lambda, scale] = LyapunovEigen(ak, p);
    if (!ak.allFinite() || !std::isfinite(lambda)) {
      v.failure += " component " + std::to_string(k) + ": non-finite A_k;";
      v.max_eigenvalue.push_back(std::numeric_limits<double>::infinity());
      v.worst = std::numeric_limits<double>::infinity();
      continue;
    }
    if (lambda > -eps) {
      const double violation = lambda + eps;
      const double reference = std::max(eps, scale);
      if (free[k] && violation <= repair_tolerance * reference) {
        ak -= 0.5 * (violation + kRepairExtra * reference) * p_inv;
        lambda = LyapunovEigen(ak, p).first;
        ++v.repaired;
        v.max_violation_repaired = std::max(v.max_violation_repaired, violation);
      }
      if (lambda > -eps) {
        v.failure += " component " + std::to_string(k) + ": lambda_max = " + FormatNumber(lambda) +
                     " > -" + FormatNumber(eps) + ";";
      }
    }
    v.max_eigenvalue.push_back(lambda);
    v.worst = std::max(v.worst, lambda);
  }
  return v;
}

std::string LyapunovName(StabilityVariant variant) {
  return variant == StabilityVariant::kO1 ? "lambda_max(A_k + A_k^T)"
                                          : "lambda_max(A_k^T P + P A_k)";
}

void CheckKnown(const KnownParameters& known, const OptimizeOptions& options, double eps, int k,
                int m) {
  const std::string variant(ToString(options.variant));
  ATTRACTOR_THROW_UNLESS(known.fixed_a.size() == known.fixed.size(),
                         "KnownParameters.fixed_a has " + std::to_string(known.fixed_a.size()) +
                             " matrices, expected " + std::to_string(known.fixed.size()) +
                             " (one per entry of KnownParameters.fixed)");
  std::vector<bool> seen(static_cast<size_t>(k), false);
  for (size_t i = 0; i < known.fixed.size(); ++i) {
    const int c = known.fixed[i];
    ATTRACTOR_THROW_UNLESS(
        c >= 0 && c < k, "KnownParameters.fixed[" + std::to_string(i) + "] = " + std::to_string(c) +
                             ": must be a component index in [0, " + std::to_string(k) + ")");
    ATTRACTOR_THROW_UNLESS(!seen[static_cast<size_t>(c)],
                           "KnownParameters.fixed[" + std::to_string(i) +
                               "] = " + std::to_string(c) + ": repeated component index");
    seen[static_cast<size_t>(c)] = true;
    const Eigen::MatrixXd& a = known.fixed_a[i];
    ATTRACTOR_THROW_UNLESS(a.rows() == m && a.cols() == m,
                           "KnownParameters.fixed_a[" + std::to_string(i) + "] is " +
                               std::to_string(a.rows()) + "x" + std::to_string(a.cols()) +
                               ", expected " + std::to_string(m) + "x" + std::to_string(m));
    ATTRACTOR_THROW_UNLESS(
        a.allFinite(), "KnownParameters.fixed_a[" + std::to_string(i) + "] has a non-finite entry");
  }
  ATTRACTOR_THROW_UNLESS(known.fixed.empty() || options.variant != StabilityVariant::kO2,
                         "KnownParameters.fixed has " + std::to_string(known.fixed.size()) +
                             " entries with variant o2: fixed components require o1 or o3 "
                             "(O2 changes P, which would void their certificates)");
  if (known.p.size() != 0) {
    ATTRACTOR_THROW_UNLESS(
        options.variant == StabilityVariant::kO3,
        "KnownParameters.p is given with variant " + variant + ": a given P is only used by o3");
    ATTRACTOR_THROW_UNLESS(known.p.rows() == m && known.p.cols() == m,
                           "KnownParameters.p is " + std::to_string(known.p.rows()) + "x" +
                               std::to_string(known.p.cols()) + ", expected " + std::to_string(m) +
                               "x" + std::to_string(m));
    ATTRACTOR_THROW_UNLESS(known.p.allFinite(), "KnownParameters.p has a non-finite entry");
    const double asym = (known.p - known.p.transpose()).cwiseAbs().maxCoeff();
    ATTRACTOR_THROW_UNLESS(
        asym <= 1e-9 * known.p.cwiseAbs().maxCoeff(),
        "KnownParameters.p is not symmetric (max |P - P^T| = " + FormatNumber(asym) + ")");
    const Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> eig(known.p, Eigen::EigenvaluesOnly);
    ATTRACTOR_THROW_UNLESS(eig.eigenvalues().minCoeff() > 0.0,
                           "KnownParameters.p is not positive definite (smallest eigenvalue " +
                               FormatNumber(eig.eigenvalues().minCoeff()) + ")");
  } else {
    ATTRACTOR_THROW_UNLESS(known.fixed.empty() || options.variant != StabilityVariant::kO3,
                           "KnownParameters.p is empty with " + std::to_string(known.fixed.size()) +
                               " fixed components under o3: give the P their A_k are certified "
                               "against");
  }
  const Eigen::MatrixXd p =
      known.p.size() != 0 ? known.p : Eigen::MatrixXd(Eigen::MatrixXd::Identity(m, m));
  for (size_t i = 0; i < known.fixed.size(); ++i) {
    const double lambda = LyapunovEigen(known.fixed_a[i], p).first;
    ATTRACTOR_THROW_UNLESS(lambda <= -eps, "KnownParameters.fixed_a[" + std::to_string(i) +
                                               "] (component " + std::to_string(known.fixed[i]) +
                                               "): " + LyapunovName(options.variant) + " = " +
                                               FormatNumber(lambda) + ", must be <= -" +
                                               FormatNumber(eps) + " (the stability margin)");
  }
}

// One A_k solve (O1/O3 with P fixed, or O2 with P free) and its verification.
struct SolveOutcome {
  internal::NlpOutcome nlp;
  std::vector<Eigen::MatrixXd> a;  // original units
  Eigen::MatrixXd p;
  Verification verification;
  double objective_initial = 0.0;
  double objective = 0.0;
  int variables = 0;
  double seconds = 0.0;
};

SolveOutcome SolveAndVerify(const internal::LpvDsNlpSpec& spec,
                            const std::vector<Eigen::MatrixXd>& a_start_hat, double interior,
                            const OptimizeOptions& options, double eps,
                            const std::vector<bool>& free,
                            const std::vector<Eigen::MatrixXd>& a_fixed) {
  const auto start = std::chrono::steady_clock::now();
  const internal::LpvDsGram& gram = *spec.gram;
  const double to_original = gram.velocity_scale / gram.position_scale;
  SolveOutcome out;
  const internal::LpvDsNlp nlp(spec, a_start_hat, interior);
  out.variables = nlp.num_variables();
  out.objective_initial = nlp.DataTermAt(nlp.StartingPoint());
  std::vector<Eigen::MatrixXd> a_hat;
  if (nlp.num_variables() > 0) {
    out.nlp = internal::SolveWithIpopt(nlp, options.solver);
    Eigen::VectorXd z = out.nlp.z;
    // Every iterate is stable by construction; a failed solve that ended worse than where it
    // started returns the (feasible) warm start instead.
    if (out.nlp.status == internal::NlpStatus::kFailed &&
        !(nlp.Objective(z) <= nlp.Objective(nlp.StartingPoint()))) {
      z = nlp.StartingPoint();
    }
    nlp.Decode(z, &a_hat, &out.p);
  } else {
    out.nlp.status = internal::NlpStatus::kSolved;
    out.nlp.status_name = "";
    nlp.Decode(nlp.StartingPoint(), &a_hat, &out.p);
  }
  out.a.resize(a_hat.size());
  for (size_t k = 0; k < a_hat.size(); ++k) {
    // Fixed components are returned bit for bit as given (not through the normalization).
    out.a[k] = free[k] ? Eigen::MatrixXd(a_hat[k] * to_original) : a_fixed[k];
  }
  out.verification = VerifyAndRepair(&out.a, out.p, eps, options.repair_tolerance, free);
  for (size_t k = 0; k < a_hat.size(); ++k) a_hat[k] = out.a[k] / to_original;
  out.objective = internal::DataTerm(gram, a_hat);
  out.seconds = SecondsSince(start);
  return out;
}

// The data's rate rms ||v|| / rms ||x~|| and the margin eps of `options` for it (optimize.hpp).
struct Margin {
  double rate = 0.0;
  double eps = 0.0;
};

Margin ResolveMargin(const OptimizeOptions& options, const Eigen::MatrixXd& xt,
                     const Eigen::MatrixXd& velocity, const std::string& who) {
  ATTRACTOR_THROW_UNLESS(xt.squaredNorm() > 0.0,
                         who + ": every point is at the attractor: A_k is undetermined");
  ATTRACTOR_THROW_UNLESS(velocity.squaredNorm() > 0.0,
                         who + ": every velocity is zero: A_k is undetermined");
  Margin margin;
  margin.rate = std::sqrt(velocity.squaredNorm() / xt.squaredNorm());
  margin.eps = options.stability_margin ? *options.stability_margin
                                        : options.relative_stability_margin * margin.rate;
  ATTRACTOR_THROW_UNLESS(std::isfinite(margin.eps) && margin.eps > 0.0,
                         who + ": the stability margin resolved to " + FormatNumber(margin.eps) +
                             " (data rate " + FormatNumber(margin.rate) +
                             "): must be finite and > 0");
  return margin;
}

OptimizeTermination TerminationOf(const SolveOutcome& s) {
  if (!s.verification.failure.empty()) return OptimizeTermination::kFailed;
  return s.nlp.status == internal::NlpStatus::kSolved ? OptimizeTermination::kConverged
                                                      : OptimizeTermination::kAcceptable;
}

}  // namespace

std::string_view ToString(OptimizeTermination termination) {
  switch (termination) {
    case OptimizeTermination::kConverged:
      return "converged";
    case OptimizeTermination::kAcceptable:
      return "acceptable";
    case OptimizeTermination::kFallback:
      return "fallback";
    case OptimizeTermination::kFailed:
      return "failed";
  }
  return "unknown";
}

void NlpSolverOptions::Validate() const {
  ATTRACTOR_THROW_UNLESS(
      std::isfinite(tolerance) && tolerance > 0.0,
      "NlpSolverOptions.tolerance = " + FormatNumber(tolerance) + ": must be > 0");
  ATTRACTOR_THROW_UNLESS(
      max_iterations >= 1,
      "NlpSolverOptions.max_iterations = " + std::to_string(max_iterations) + ": must be >= 1");
  ATTRACTOR_THROW_UNLESS(
      !std::isnan(max_seconds) && max_seconds > 0.0,
      "NlpSolverOptions.max_seconds = " + FormatNumber(max_seconds) + ": must be > 0");
  ATTRACTOR_THROW_UNLESS(std::isfinite(objective_tolerance) && objective_tolerance >= 0.0,
                         "NlpSolverOptions.objective_tolerance = " +
                             FormatNumber(objective_tolerance) + ": must be >= 0");
  ATTRACTOR_THROW_UNLESS(
      stall_iterations >= 1,
      "NlpSolverOptions.stall_iterations = " + std::to_string(stall_iterations) + ": must be >= 1");
  ATTRACTOR_THROW_UNLESS(mumps_mem_percent >= 0, "NlpSolverOptions.mumps_mem_percent = " +
                                                     std::to_string(mumps_mem_percent) +
                                                     ": must be >= 0");
  ATTRACTOR_THROW_UNLESS(
      log_level >= 0 && log_level <= 12,
      "NlpSolverOptions.log_level = " + std::to_string(log_level) + ": must be in [0, 12]");
}

void OptimizeOptions::Validate() const {
  ATTRACTOR_THROW_UNLESS(variant == StabilityVariant::kO1 || variant == StabilityVariant::kO2 ||
                             variant == StabilityVariant::kO3,
                         "OptimizeOptions.variant = " + std::to_string(static_cast<int>(variant)) +
                             ": must be kO1, kO2 or kO3");
  if (stability_margin) {
    ATTRACTOR_THROW_UNLESS(
        std::isfinite(*stability_margin) && *stability_margin > 0.0,
        "OptimizeOptions.stability_margin = " + FormatNumber(*stability_margin) + ": must be > 0");
  }
  ATTRACTOR_THROW_UNLESS(
      std::isfinite(relative_stability_margin) && relative_stability_margin > 0.0,
      "OptimizeOptions.relative_stability_margin = " + FormatNumber(relative_stability_margin) +
          ": must be > 0");
  ATTRACTOR_THROW_UNLESS(std::isfinite(ridge) && ridge >= 0.0,
                         "OptimizeOptions.ridge = " + FormatNumber(ridge) + ": must be >= 0");
  ATTRACTOR_THROW_UNLESS(
      std::isfinite(repair_tolerance) && repair_tolerance >= 0.0 && repair_tolerance <= 1e-2,
      "OptimizeOptions.repair_tolerance = " + FormatNumber(repair_tolerance) +
          ": must be in [0, 1e-2]");
  lyapunov.Validate();
  solver.Validate();
}

double ResolveStabilityMargin(const OptimizeOptions& options, const PointSet& points,
                              const Eigen::VectorXd& attractor) {
  options.Validate();
  internal::ValidatePointsAndAttractor(points, attractor, "ResolveStabilityMargin");
  const Eigen::MatrixXd xt = points.position.colwise() - attractor;
  return ResolveMargin(options, xt, points.velocity, "ResolveStabilityMargin").eps;
}

OptimizeResult OptimizeLpvDs(const Mixture& mixture, const PointSet& points,
                             const Eigen::VectorXd& attractor, const OptimizeOptions& options,
                             const KnownParameters& known) {
  const auto start_total = std::chrono::steady_clock::now();
  options.Validate();
  internal::ValidatePointsAndAttractor(points, attractor, "OptimizeLpvDs");
  mixture.Validate();
  const int m = points.dim();
  const int k = mixture.size();
  const int n = points.size();
  ATTRACTOR_THROW_UNLESS(k >= 1, "OptimizeLpvDs: the mixture has no component");
  ATTRACTOR_THROW_UNLESS(mixture.dim() == m, "OptimizeLpvDs: the mixture has dimension " +
                                                 std::to_string(mixture.dim()) + ", expected " +
                                                 std::to_string(m) +
                                                 " (the dimension of the points)");
  const Eigen::MatrixXd xt = points.position.colwise() - attractor;
  const Margin margin = ResolveMargin(options, xt, points.velocity, "OptimizeLpvDs");
  const double eps = margin.eps;
  CheckKnown(known, options, eps, k, m);

  OptimizeResult result;
  OptimizeSummary& summary = result.summary;
  summary.variant = options.variant;
  summary.variant_used = options.variant;
  summary.stability_margin = eps;
  summary.data_rate = margin.rate;
  summary.components = k;
  summary.fixed_components = static_cast<int>(known.fixed.size());
  summary.points = n;
  summary.dim = m;

  // The only O(N) work: gammas and the Gram data.
  const auto start_pre = std::chrono::steady_clock::now();
  const Eigen::MatrixXd gamma = Responsibilities(mixture, points.position);
  internal::CheckStop();
  const internal::LpvDsGram gram = internal::ComputeLpvDsGram(gamma, xt, points.velocity);
  const double to_hat = gram.position_scale / gram.velocity_scale;

  std::vector<bool> free(static_cast<size_t>(k), true);
  std::vector<Eigen::MatrixXd> a_fixed(static_cast<size_t>(k), Eigen::MatrixXd::Zero(m, m));
  std::vector<Eigen::MatrixXd> a_fixed_hat = a_fixed;
  for (size_t i = 0; i < known.fixed.size(); ++i) {
    const auto c = static_cast<size_t>(known.fixed[i]);
    free[c] = false;
    a_fixed[c] = known.fixed_a[i];
    a_fixed_hat[c] = known.fixed_a[i] * to_hat;
  }
  std::vector<int> free_list;
  for (int c = 0; c < k; ++c) {
    if (free[static_cast<size_t>(c)]) free_list.push_back(c);
  }
  const std::vector<Eigen::MatrixXd> a_ls =
      internal::LeastSquares(gram, free_list, a_fixed_hat, options.ridge);
  summary.objective_unconstrained = internal::DataTerm(gram, a_ls);
  summary.seconds_precompute = SecondsSince(start_pre);

  // P: identity (O1), given or estimated (O3, and O2's start).
  Eigen::MatrixXd p = Eigen::MatrixXd::Identity(m, m);
  if (options.variant == StabilityVariant::kO1) {
    summary.lyapunov.message = "not run: O1 uses P = I";
  } else {
    if (known.p.size() != 0) {
      summary.lyapunov.message = "not run: P given (KnownParameters.p)";
      p = 0.5 * (known.p + known.p.transpose());
    } else {
      const auto start_p = std::chrono::steady_clock::now();
      LyapunovPResult estimate = EstimateLyapunovP(points, attractor, options.lyapunov);
      summary.lyapunov = std::move(estimate.summary);
      p = std::move(estimate.p);
      summary.seconds_lyapunov = SecondsSince(start_p);
    }
  }

  internal::LpvDsNlpSpec spec;
  spec.gram = &gram;
  spec.free = free_list;
  spec.a_fixed = a_fixed_hat;
  spec.margin = eps * (1.0 + kMarginGuard) * to_hat;
  spec.ridge = options.ridge;
  spec.p = p;
  SolveOutcome first = SolveAndVerify(spec, a_ls, kWarmStartInterior, options, eps, free, a_fixed);
  summary.iterations = first.nlp.iterations;
  summary.seconds_solve = first.seconds;
  summary.objective_initial = first.objective_initial;
  summary.variables = first.variables;
  SolveOutcome* chosen = &first;
  const StabilityVariant first_variant =
      options.variant == StabilityVariant::kO1 ? StabilityVariant::kO1 : StabilityVariant::kO3;
  summary.termination = TerminationOf(first);
  std::string message =
      std::string(ToString(first_variant)) + ": " +
      (free_list.empty() ? std::string("all components fixed, nothing to solve")
                         : "Ipopt " + first.nlp.status_name + " after " +
                               std::to_string(first.nlp.iterations) + " iterations");

  SolveOutcome second;
  if (options.variant == StabilityVariant::kO2) {
    summary.variant_used = StabilityVariant::kO3;
    std::string reason;
    if (summary.termination == OptimizeTermination::kFailed) {
      reason = "the O3 start failed its checks";
    } else if (options.lyapunov.min_eigenvalue >= 1.0) {
      reason = "lyapunov.min_eigenvalue = 1 fixes P = I";
    } else {
      internal::LpvDsNlpSpec spec2 = spec;
      spec2.p = first.p;
      spec2.optimize_p = true;
      spec2.p_min_eigenvalue = options.lyapunov.min_eigenvalue;
      std::vector<Eigen::MatrixXd> start_hat(first.a.size());
      for (size_t c = 0; c < first.a.size(); ++c) start_hat[c] = first.a[c] * to_hat;
      second = SolveAndVerify(spec2, start_hat, kO2Interior, options, eps, free, a_fixed);
      summary.iterations += second.nlp.iterations;
      summary.iterations_o2 = second.nlp.iterations;
      summary.objective_o2 = second.objective;
      summary.seconds_solve += second.seconds;
      const double trace_error =
          std::abs(second.p.trace() - static_cast<double>(m)) / static_cast<double>(m);
      if (second.nlp.status == internal::NlpStatus::kFailed) {
        reason = "Ipopt " + second.nlp.status_name;
      } else if (!second.verification.failure.empty()) {
        reason = "verification failed:" + second.verification.failure;
      } else if (!(trace_error <= kTraceTolerance)) {
        reason = "trace(P) = " + FormatNumber(second.p.trace()) + " misses " + std::to_string(m);
      } else if (!(second.objective <= first.objective * (1.0 + 1e-9) + 1e-15)) {
        reason = "objective " + FormatNumber(second.objective) + " is worse than O3's " +
                 FormatNumber(first.objective);
      }
      if (reason.empty()) {
        chosen = &second;
        summary.variant_used = StabilityVariant::kO2;
        summary.termination = TerminationOf(second);
        summary.variables = second.variables;
        message = "o2: Ipopt " + second.nlp.status_name + " after " +
                  std::to_string(second.nlp.iterations) + " iterations from the O3 solution (" +
                  first.nlp.status_name + ", " + std::to_string(first.nlp.iterations) +
                  " iterations); objective " + FormatNumber(second.objective) + " vs O3's " +
                  FormatNumber(first.objective);
      }
    }
    if (!reason.empty() && summary.termination != OptimizeTermination::kFailed) {
      summary.termination = OptimizeTermination::kFallback;
      message =
          "o2 failed its checks (" + reason + "); returning the O3 solution (" + message + ")";
    } else if (!reason.empty()) {
      message = "o2 not attempted: " + reason + "; " + message;
    }
  }
  summary.solver_status = chosen->nlp.status_name;

  const Verification& verification = chosen->verification;
  summary.max_eigenvalue = verification.max_eigenvalue;
  summary.worst_eigenvalue = verification.worst;
  summary.repaired_components = verification.repaired;
  summary.max_violation_repaired = verification.max_violation_repaired;
  summary.objective = chosen->objective;
  summary.rmse = std::sqrt(chosen->objective) * gram.velocity_scale;

  LpvDsParameters& params = result.parameters;
  params.mixture = mixture;
  params.a = chosen->a;
  params.b.resize(params.a.size());
  for (size_t c = 0; c < params.a.size(); ++c) params.b[c] = -params.a[c] * attractor;
  params.attractor = attractor;
  params.lyapunov =
      summary.variant_used == StabilityVariant::kO1 ? LyapunovType::kQlf : LyapunovType::kPqlf;
  params.p = summary.variant_used == StabilityVariant::kO1
                 ? Eigen::MatrixXd(Eigen::MatrixXd::Identity(m, m))
                 : Eigen::MatrixXd(0.5 * (chosen->p + chosen->p.transpose()));
  params.stability_margin = eps;

  // The project's single definition of the rule, as a last gate.
  if (summary.termination != OptimizeTermination::kFailed) {
    const StabilityReport report = CheckStability(params);
    if (!report.stable) {
      summary.termination = OptimizeTermination::kFailed;
      message += "; CheckStability rejected the result: " + report.message;
    }
  }
  std::ostringstream tail;
  tail.precision(6);
  if (summary.termination == OptimizeTermination::kFailed) {
    tail << "; FAILED:" << verification.failure;
  } else {
    tail << "; all " << k << " components verified, worst " << LyapunovName(summary.variant_used)
         << " = " << summary.worst_eigenvalue << " <= -" << eps;
    if (verification.repaired > 0) {
      tail << " (" << verification.repaired << " repaired, largest violation "
           << verification.max_violation_repaired << ")";
    }
  }
  if (summary.lyapunov.termination == OptimizeTermination::kFallback) {
    message = "P estimation fell back to P = I (" + summary.lyapunov.message + "); " + message;
  }
  summary.message = message + tail.str();
  summary.seconds_total = SecondsSince(start_total);
  return result;
}

}  // namespace attractor::core
