#pragma once
/// @file optimize.hpp
/// Learning the linear DS parameters theta_f = {A_k, b_k} of an LPV-DS for a given mixture
/// (paper section 3, eq. 8-9, appendices A-B):
///
///   min_A  J = sum_n || v_n - sum_k gamma_k(x_n) A_k (x_n - x*) ||^2,   b_k = -A_k x*,
///   (O1)  A_k^T + A_k <= -eps I                        (QLF V = x~^T x~)
///   (O3)  A_k^T P + P A_k <= -eps I, P estimated first  (P-QLF, EstimateLyapunovP)
///   (O2)  A_k^T P + P A_k <= -eps I, P optimized jointly (nonconvex; warm-started from O3)
///
/// with x~ = x - x*. The margin eps (by default relative to the data's rate, see
/// OptimizeOptions::stability_margin) is LpvDsParameters::stability_margin and CheckStability's
/// rule: the largest eigenvalue of A_k + A_k^T (O1), or of A_k^T P + P A_k (O2, O3), is <= -eps.
///
/// How it is solved (details in core/learning/src/ipopt_lpvds_nlp.hpp): gammas and the Gram data of
/// the quadratic data term are computed once in one pass over the N points; every solver iteration
/// then costs a function of K and M only, independent of N. The data term is normalized by
/// sum_n ||v_n||^2 and positions/velocities by their rms, so the solver's tolerances are
/// relative. The semidefinite constraints are encoded exactly by the
/// parametrization P A_k = W_k - L_k L_k^T - eps/2 I (W_k skew, L_k lower triangular), so every
/// iterate is stable by construction; the problem is handed to Ipopt with exact first and second
/// derivatives. After the solve every component is verified again in double precision; a
/// rounding-level violation is repaired and counted, anything else is a failure.
///
/// O2 is the joint solve over (P, A_k) from the O3 solution, with P >= c I and trace(P) = M.
/// It is kept only if Ipopt did not fail, every component verifies, trace(P) holds and its data
/// term is no worse than O3's; otherwise the O3 solution is returned (kFallback, with the reason
/// in the message). On the 20 LASA shapes (PC-GMM mixtures, K = 16-22) it was kept 20 times out
/// of 20 and lowered the mean normalized data term from 0.0748 (O3) to 0.0604.
///
/// Thread safety: the functions may be called from any thread; the Ipopt solves themselves are
/// serialized by an internal mutex (the MUMPS linear solver keeps global state). Ipopt never
/// writes to stdout: its output goes to spdlog at debug level when NlpSolverOptions::log_level
/// > 0, nowhere otherwise.

#include <Eigen/Core>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "attractor/model/demonstrations.hpp"
#include "attractor/model/kinds.hpp"
#include "attractor/model/lpvds.hpp"
#include "attractor/model/mixture.hpp"

namespace attractor::core {

/// How a solve ended. Only kFailed results must not be used.
enum class OptimizeTermination {
  kConverged,   ///< The solver met its tolerance or its stall test (NlpSolverOptions::
                ///< objective_tolerance); every constraint verified.
  kAcceptable,  ///< Stopped early (iteration or time limit, Ipopt's acceptable level, or an
                ///< Ipopt error) at a point that is verified stable (every iterate is stable
                ///< by construction; after an error that left it worse than the warm start,
                ///< the warm start is returned): usable but possibly suboptimal.
  kFallback,    ///< The requested solve failed its checks and a safe alternative is returned:
                ///< O2 -> the O3 solution; P estimation -> P = identity. See the message.
  kFailed,      ///< No verified solution; the returned parameters must not be used.
};
/// "converged", "acceptable", "fallback", "failed".
std::string_view ToString(OptimizeTermination termination);

/// Settings of the nonlinear programming solver (Ipopt), shared by every solve here.
struct NlpSolverOptions {
  /// Ipopt's convergence tolerance `tol` on the scaled problem (the data term is normalized by
  /// sum_n ||v_n||^2, so this is relative). > 0.
  double tolerance = 1e-9;
  /// Iteration limit per solve (Ipopt `max_iter`). >= 1.
  int max_iterations = 1000;
  /// Stall test, beside Ipopt's own: the solve stops as converged (status "Objective_Stalled")
  /// when the best objective of the feasible iterates has not improved by more than this over
  /// `stall_iterations` iterations and the current iterate is feasible and within this of the
  /// best. The objectives are normalized (the A_k data term is 1 at A = 0), so this is relative.
  /// Needed because the factored encoding makes the last digits converge slowly where a
  /// constraint is active. 0 disables the test. >= 0.
  double objective_tolerance = 1e-10;
  /// See objective_tolerance. >= 1.
  int stall_iterations = 10;
  /// Wall-clock limit per solve in seconds; the best iterate so far is returned (it is stable by
  /// construction) with termination kAcceptable. > 0.
  double max_seconds = 60.0;
  /// MUMPS working-space increase over its estimate in percent (Ipopt `mumps_mem_percent`;
  /// Ipopt's default 1000 is wasteful for these small dense problems). >= 0.
  int mumps_mem_percent = 100;
  /// 0: Ipopt is silent. 1..12: Ipopt's output at this print level is forwarded to spdlog at
  /// debug level (never to stdout). In [0, 12].
  int log_level = 0;
  /// @throws InvalidArgument naming the field, the value and the rule.
  void Validate() const;
};

/// Estimating the P of a P-QLF V(x) = (x - x*)^T P (x - x*) from demonstrations (O3's prior,
/// ALGORITHM.md section 5). With unit vectors d_n = x~_n/|x~_n| and u_n = v_n/|v_n|, the cosine
/// proxy c_n = d_n^T P u_n is the derivative of V along the demonstrated direction (up to the
/// positive factor 2 |x~_n| |v_n|). P solves the convex program
///   min_P  (1/N') sum_n max(0, c_n + downhill_margin)^2 + regularization ||P - I||_F^2
///   s.t.   P >= min_eigenvalue I,  trace(P) = M,
/// over the N' points with a direction. The normalization by |x~| |v| (instead of the true cosine's
/// |P x~| |v|) keeps the program convex; both have the same sign and differ by a factor within
/// [lambda_min(P), lambda_max(P)]. With downhill_margin 0, P = I is returned when it explains the
/// data (O3 = O1).
///
/// Measured on the 20 LASA shapes (demos 0-3, sub-sampled by 2, PC-GMM seed 1, eps 1e-3), mean
/// normalized data term: O1 0.117; O3 with downhill_margin 0 / 0.1 / 0.2: 0.0767 / 0.0748 /
/// 0.0745 (min_eigenvalue 0.05 / 0.1 / 0.2 at margin 0: 0.0762 / 0.0767 / 0.0808); O2 0.0604.
struct LyapunovPOptions {
  /// Smallest allowed eigenvalue of P relative to its mean eigenvalue (trace(P) = M): keeps P's
  /// eigenvalues balanced, as O3 needs. In (0, 1]; 1 forces P = I.
  double min_eigenvalue = 0.1;
  /// Weight of ||P - I||_F^2: makes P unique and prefers the plain QLF. >= 0.
  double regularization = 1e-3;
  /// Penalize c_n > -downhill_margin instead of c_n > 0 (asks for a strict descent; see the
  /// measurements above). In [0, 1).
  double downhill_margin = 0.1;
  /// Points with |v_n| <= min_relative_norm * rms|v| or |x~_n| <= min_relative_norm * rms|x~|
  /// carry no direction and are ignored. In [0, 1).
  double min_relative_norm = 1e-6;
  NlpSolverOptions solver;
  /// @throws InvalidArgument naming the field, the value and the rule.
  void Validate() const;
};

struct LyapunovPSummary {
  OptimizeTermination termination = OptimizeTermination::kFailed;
  std::string message;
  /// Ipopt's return status, e.g. "Solve_Succeeded".
  std::string solver_status;
  int iterations = 0;
  /// Points with a direction (N') out of all points.
  int points_used = 0;
  int points_total = 0;
  /// Objective value at P = I and at the returned P.
  double objective_identity = 0.0;
  double objective = 0.0;
  /// Fraction of the N' points moving uphill (c_n > 0) under P = I and under the returned P.
  double uphill_fraction_identity = 0.0;
  double uphill_fraction = 0.0;
  /// Extreme eigenvalues of the returned P.
  double min_eigenvalue = 0.0;
  double max_eigenvalue = 0.0;
  double seconds = 0.0;
};

struct LyapunovPResult {
  /// M x M symmetric positive definite, trace M.
  Eigen::MatrixXd p;
  LyapunovPSummary summary;
};

/// Fits P from the points (positions and velocities M x N) and the attractor x* (size M).
/// A solver failure is not an exception: P = I is returned with termination kFallback.
/// @throws InvalidArgument for invalid options, sizes, non-finite values, an attractor of the
/// wrong size, or no point with a direction.
LyapunovPResult EstimateLyapunovP(const PointSet& points, const Eigen::VectorXd& attractor,
                                  const LyapunovPOptions& options = {});

/// The default OptimizeOptions::relative_stability_margin (chosen on the LASA and PC-GMM 2-D
/// data; the README's LASA evaluation gives the measurements).
inline constexpr double kDefaultRelativeStabilityMargin = 0.01;

/// Settings of OptimizeLpvDs.
struct OptimizeOptions {
  StabilityVariant variant = StabilityVariant::kO3;
  /// The absolute margin eps [1/time unit of the data]: lambda_max(A_k + A_k^T) or
  /// lambda_max(A_k^T P + P A_k) <= -eps. When set it is used as is (> 0); when unset (the
  /// default) eps is relative_stability_margin times the data's own rate (see
  /// ResolveStabilityMargin). The reference code's fixed 1e-3 means nothing for data whose rates
  /// differ from LASA's (O(1) 1/s), and is nearly marginal even there.
  std::optional<double> stability_margin;
  /// Used when stability_margin is unset: eps = relative_stability_margin * r with the data's
  /// rate r = rms_n ||v_n|| / rms_n ||x_n - x*|| [1/time unit] over the points. It is the margin
  /// in the solver's normalized units: a change of length unit leaves eps as it is, a change of
  /// time unit rescales eps with the velocities, and the learned f rescales with them. > 0.
  double relative_stability_margin = kDefaultRelativeStabilityMargin;
  /// Weight of sum_k ||A_k||_F^2 (A in normalized units, relative to the normalized data term
  /// which is 1 at A = 0). 0 fits the data exactly (a linear system is recovered to rounding);
  /// > 0 makes the A_k of components without data unique (they stay near their warm start
  /// otherwise, which is stable too). >= 0.
  double ridge = 0.0;
  /// Largest violation of the margin, relative to max(eps, ||A_k^T P + P A_k||), that the
  /// post-solve repair may fix by shifting the symmetric part (rounding-level; anything larger is
  /// a failure). In [0, 1e-2].
  double repair_tolerance = 1e-6;
  /// P estimation (O2 and O3 unless KnownParameters::p is given); its min_eigenvalue also bounds
  /// P in O2 (P >= min_eigenvalue I, trace(P) = M).
  LyapunovPOptions lyapunov;
  /// Solver of the A_k (and, for O2, P) problem.
  NlpSolverOptions solver;
  /// @throws InvalidArgument naming the field, the value and the rule.
  void Validate() const;
};

/// What is known before the solve (incremental learning, paper section 5 and ALGORITHM.md
/// section 7). Empty means nothing is known.
struct KnownParameters {
  /// Components kept fixed: distinct indices in [0, K). Their A_k stay exactly as given and their
  /// terms enter the data fit; only the other components are optimized. Requires O1 or O3.
  std::vector<int> fixed;
  /// One M x M matrix per entry of `fixed`, in the same order. Each must already satisfy the
  /// variant's condition with the margin (with P for O3).
  std::vector<Eigen::MatrixXd> fixed_a;
  /// O3 only: use this P (M x M symmetric positive definite) instead of estimating one; required
  /// when components are fixed under O3 (their A_k are certified against it). Empty otherwise.
  Eigen::MatrixXd p;
};

struct OptimizeSummary {
  OptimizeTermination termination = OptimizeTermination::kFailed;
  /// What happened, in words; names failing components and the fallback reason.
  std::string message;
  /// The variant requested and the one whose solution is returned (O3 after an O2 fallback).
  StabilityVariant variant = StabilityVariant::kO3;
  StabilityVariant variant_used = StabilityVariant::kO3;
  /// Ipopt's return status of the last solve, e.g. "Solve_Succeeded" ("" if none ran).
  std::string solver_status;
  double stability_margin = 0.0;  ///< eps used (resolved: ResolveStabilityMargin)
  int components = 0;             ///< K
  int fixed_components = 0;
  int points = 0;     ///< N
  int dim = 0;        ///< M
  int variables = 0;  ///< unknowns of the (last) solve
  /// Ipopt iterations over all A_k solves (O2: the O3 solve plus the O2 solve).
  int iterations = 0;
  /// O2 only: iterations of the joint solve and its objective (also when it fell back).
  int iterations_o2 = 0;
  double objective_o2 = 0.0;
  /// Normalized data term sum_n ||v_n - f(x_n)||^2 / sum_n ||v_n||^2 at the warm start (the
  /// projected least-squares solution) and at the returned solution.
  double objective_initial = 0.0;
  double objective = 0.0;
  /// Unconstrained least squares' normalized data term: a lower bound of `objective`.
  double objective_unconstrained = 0.0;
  /// sqrt(mean_n ||v_n - f(x_n)||^2) at the returned solution [velocity units].
  double rmse = 0.0;
  /// Per k: lambda_max(A_k + A_k^T) (QLF) or lambda_max(A_k^T P + P A_k) (P-QLF), after repair.
  std::vector<double> max_eigenvalue;
  double worst_eigenvalue = 0.0;  ///< largest entry of max_eigenvalue
  /// Components whose rounding-level violation was repaired, and the largest violation repaired.
  int repaired_components = 0;
  double max_violation_repaired = 0.0;
  /// The data's rate rms_n ||v_n|| / rms_n ||x_n - x*|| [1/time unit]; stability_margin /
  /// data_rate is the margin relative to it (OptimizeOptions::relative_stability_margin when no
  /// absolute margin was given).
  double data_rate = 0.0;
  /// P estimation (O2, O3 when P was not given). When it did not run, it is default-constructed
  /// apart from a message starting with "not run".
  LyapunovPSummary lyapunov;
  double seconds_precompute = 0.0;  ///< gammas + Gram data (the only O(N) part) + warm start
  double seconds_lyapunov = 0.0;    ///< P estimation
  double seconds_solve = 0.0;       ///< Ipopt solves (O2: both)
  double seconds_total = 0.0;
};

struct OptimizeResult {
  /// mixture, a, b = -A x*, attractor, lyapunov (kQlf for O1, kPqlf otherwise), p (identity for
  /// O1) and stability_margin = eps.
  LpvDsParameters parameters;
  OptimizeSummary summary;
};

/// The margin eps [1/time unit] that OptimizeLpvDs uses for these points (positions and
/// velocities M x N) and attractor x* (size M): options.stability_margin when set, otherwise
/// options.relative_stability_margin * rms_n ||v_n|| / rms_n ||x_n - x*||.
/// @throws InvalidArgument for invalid options, sizes that disagree, non-finite values, all-zero
/// velocities or positions all at x*.
double ResolveStabilityMargin(const OptimizeOptions& options, const PointSet& points,
                              const Eigen::VectorXd& attractor);

/// Learns A_k, b_k for `mixture` from the points (positions and velocities M x N) and the
/// attractor x* (size M). Deterministic. Expected outcomes (no convergence, fallback) are in the
/// summary, never exceptions.
/// @throws InvalidArgument for invalid options, an invalid mixture, sizes that disagree,
/// non-finite values, all-zero velocities or positions all at x*, and invalid KnownParameters
/// (bad index or size, a fixed A_k violating the condition, fixed components under O2, p given
/// for O1/O2 or missing for fixed components under O3).
OptimizeResult OptimizeLpvDs(const Mixture& mixture, const PointSet& points,
                             const Eigen::VectorXd& attractor, const OptimizeOptions& options = {},
                             const KnownParameters& known = {});

}  // namespace attractor::core
