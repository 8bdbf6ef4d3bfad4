// EstimateLyapunovP: the P of a P-QLF fitted to demonstrations (optimize.hpp documents the
// program; ipopt_lyapunov_nlp.hpp holds its derivatives).

#include <Eigen/Eigenvalues>
#include <chrono>
#include <cmath>
#include <limits>
#include <string>
#include <utility>

#include "attractor/learning/optimize.hpp"
#include "attractor/model/error.hpp"
#include "attractor/model/format.hpp"
#include "ipopt_lyapunov_nlp.hpp"
#include "ipopt_solver.hpp"
#include "optimize_internal.hpp"

namespace attractor::core {
namespace {

double UphillFraction(const Eigen::VectorXd& cosines) {
  return (cosines.array() > 0.0).cast<double>().mean();
}

void FillEigenvalues(const Eigen::MatrixXd& p, LyapunovPSummary* summary) {
  const Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> eig(p, Eigen::EigenvaluesOnly);
  summary->min_eigenvalue = eig.eigenvalues().minCoeff();
  summary->max_eigenvalue = eig.eigenvalues().maxCoeff();
}

}  // namespace

void LyapunovPOptions::Validate() const {
  ATTRACTOR_THROW_UNLESS(
      std::isfinite(min_eigenvalue) && min_eigenvalue > 0.0 && min_eigenvalue <= 1.0,
      "LyapunovPOptions.min_eigenvalue = " + FormatNumber(min_eigenvalue) + ": must be in (0, 1]");
  ATTRACTOR_THROW_UNLESS(
      std::isfinite(regularization) && regularization >= 0.0,
      "LyapunovPOptions.regularization = " + FormatNumber(regularization) + ": must be >= 0");
  ATTRACTOR_THROW_UNLESS(
      std::isfinite(downhill_margin) && downhill_margin >= 0.0 && downhill_margin < 1.0,
      "LyapunovPOptions.downhill_margin = " + FormatNumber(downhill_margin) +
          ": must be in [0, 1)");
  ATTRACTOR_THROW_UNLESS(
      std::isfinite(min_relative_norm) && min_relative_norm >= 0.0 && min_relative_norm < 1.0,
      "LyapunovPOptions.min_relative_norm = " + FormatNumber(min_relative_norm) +
          ": must be in [0, 1)");
  solver.Validate();
}

LyapunovPResult EstimateLyapunovP(const PointSet& points, const Eigen::VectorXd& attractor,
                                  const LyapunovPOptions& options) {
  const auto start = std::chrono::steady_clock::now();
  options.Validate();
  internal::ValidatePointsAndAttractor(points, attractor, "EstimateLyapunovP");
  const int m = points.dim();
  const Eigen::Index n = points.size();
  const Eigen::MatrixXd xt = points.position.colwise() - attractor;
  const Eigen::VectorXd dist = xt.colwise().norm().transpose();
  const Eigen::VectorXd speed = points.velocity.colwise().norm().transpose();
  const double rms_x = std::sqrt(dist.squaredNorm() / static_cast<double>(n));
  const double rms_v = std::sqrt(speed.squaredNorm() / static_cast<double>(n));

  // S_n = sym(d_n u_n^T) of the points with a direction, as columns vec(S_n).
  Eigen::MatrixXd s(static_cast<Eigen::Index>(m) * m, n);
  Eigen::Index used = 0;
  for (Eigen::Index i = 0; i < n; ++i) {
    if (!(dist(i) > options.min_relative_norm * rms_x) || !(dist(i) > 0.0) ||
        !(speed(i) > options.min_relative_norm * rms_v) || !(speed(i) > 0.0)) {
      continue;
    }
    const Eigen::VectorXd d = xt.col(i) / dist(i);
    const Eigen::VectorXd u = points.velocity.col(i) / speed(i);
    const Eigen::MatrixXd sym = 0.5 * (d * u.transpose() + u * d.transpose());
    s.col(used++) = Eigen::Map<const Eigen::VectorXd>(sym.data(), sym.size());
  }
  ATTRACTOR_THROW_UNLESS(used > 0, "EstimateLyapunovP: none of the " + std::to_string(n) +
                                       " points has both a nonzero velocity and a position away "
                                       "from the attractor: P is undetermined");
  s.conservativeResize(Eigen::NoChange, used);

  LyapunovPResult result;
  LyapunovPSummary& summary = result.summary;
  summary.points_used = static_cast<int>(used);
  summary.points_total = static_cast<int>(n);
  const Eigen::MatrixXd id = Eigen::MatrixXd::Identity(m, m);
  const Eigen::VectorXd cos_identity =
      s.transpose() * Eigen::Map<const Eigen::VectorXd>(id.data(), id.size());
  summary.uphill_fraction_identity = UphillFraction(cos_identity);

  const auto finish = [&](Eigen::MatrixXd p) {
    result.p = 0.5 * (p + p.transpose());
    const Eigen::VectorXd cosines =
        s.transpose() * Eigen::Map<const Eigen::VectorXd>(result.p.data(), result.p.size());
    summary.uphill_fraction = UphillFraction(cosines);
    FillEigenvalues(result.p, &summary);
    summary.seconds =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    return result;
  };

  if (options.min_eigenvalue >= 1.0) {
    summary.termination = OptimizeTermination::kConverged;
    summary.message = "min_eigenvalue = 1 leaves only P = I";
    const double hinge =
        (cos_identity.array() + options.downhill_margin).cwiseMax(0.0).matrix().squaredNorm() /
        static_cast<double>(used);
    summary.objective_identity = summary.objective = hinge;
    return finish(id);
  }

  const internal::LyapunovPNlp nlp(s, m, options.min_eigenvalue, options.regularization,
                                   options.downhill_margin);
  summary.objective_identity = nlp.ObjectiveAt(id);
  const internal::NlpOutcome outcome = internal::SolveWithIpopt(nlp, options.solver);
  summary.solver_status = outcome.status_name;
  summary.iterations = outcome.iterations;

  Eigen::MatrixXd p = nlp.Decode(outcome.z);
  p = 0.5 * (p + p.transpose());
  p *= static_cast<double>(m) / p.trace();  // exact normalization against the solver's tolerance
  const Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> eig(p, Eigen::EigenvaluesOnly);
  const bool valid = p.allFinite() && eig.eigenvalues().minCoeff() > 0.0;
  const double objective = valid ? nlp.ObjectiveAt(p) : std::numeric_limits<double>::infinity();
  // P = I is the start and is feasible: a solution worse than it is not a solution.
  const double worse = objective - summary.objective_identity;
  if (outcome.status == internal::NlpStatus::kFailed || !valid ||
      worse > 1e-9 * (1.0 + summary.objective_identity)) {
    summary.termination = OptimizeTermination::kFallback;
    summary.message = "P estimation failed (Ipopt: " + outcome.status_name +
                      (valid ? ", objective " + FormatNumber(objective) + " vs " +
                                   FormatNumber(summary.objective_identity) + " at P = I"
                             : ", no positive definite P") +
                      "); using P = I";
    summary.objective = summary.objective_identity;
    return finish(id);
  }
  summary.objective = objective;
  summary.termination = outcome.status == internal::NlpStatus::kSolved
                            ? OptimizeTermination::kConverged
                            : OptimizeTermination::kAcceptable;
  summary.message =
      "P estimated from " + std::to_string(used) + " points (Ipopt: " + outcome.status_name + ")";
  return finish(p);
}

}  // namespace attractor::core
