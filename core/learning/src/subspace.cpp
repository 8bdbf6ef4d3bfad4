#include <Eigen/Eigenvalues>
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <string>
#include <utility>
#include <vector>

#include "attractor/model/error.hpp"
#include "attractor/model/format.hpp"
#include "subspace_internal.hpp"

namespace attractor::core::internal {
namespace {

// Four significant digits, for messages.
std::string Short(double v) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.4g", v);
  return buf;
}

}  // namespace

std::vector<int> StillCoordinates(const Eigen::VectorXd& lo, const Eigen::VectorXd& hi) {
  std::vector<int> still;
  const double extent = (hi - lo).norm();
  if (!(extent > 0.0)) return still;
  for (Eigen::Index d = 0; d < lo.size(); ++d) {
    if (hi(d) - lo(d) <= kStillRelativeSpread * extent) still.push_back(static_cast<int>(d));
  }
  return still;
}

double SharedStillVariance(const std::vector<Eigen::MatrixXd>& covariances) {
  double variance = 0.0;
  for (const Eigen::MatrixXd& c : covariances)
    variance += c.trace() / static_cast<double>(c.rows());
  return variance / static_cast<double>(std::max<std::size_t>(covariances.size(), 1));
}

MovingSubspace FindMovingSubspace(const Demonstrations& demos) {
  MovingSubspace s;
  s.m = demos.dim();
  const int m = s.m;
  Eigen::VectorXd lo = Eigen::VectorXd::Constant(m, std::numeric_limits<double>::infinity());
  Eigen::VectorXd hi = -lo;
  for (const Trajectory& t : demos.trajectories()) {
    lo = lo.cwiseMin(t.position.rowwise().minCoeff());
    hi = hi.cwiseMax(t.position.rowwise().maxCoeff());
  }
  s.extent = (hi - lo).norm();
  const double tol = kStillRelativeSpread * s.extent;
  s.still = StillCoordinates(lo, hi);
  for (int d = 0; d < m; ++d) {
    if (std::find(s.still.begin(), s.still.end(), d) != s.still.end()) {
      s.spread.push_back(hi(d) - lo(d));
    } else {
      s.moving.push_back(d);
    }
  }
  ATTRACTOR_THROW_UNLESS(!s.moving.empty() && s.extent > 0.0,
                         "the demonstrations do not move: every coordinate keeps its value (a "
                         "spread of at most " +
                             FormatNumber(tol) +
                             "): record a motion, or check the position columns");
  const int k = static_cast<int>(s.moving.size());
  // Directions among the moving coordinates: the eigenvectors of the positions' scatter.
  Eigen::VectorXd mean = Eigen::VectorXd::Zero(k);
  std::int64_t n = 0;
  for (const Trajectory& t : demos.trajectories()) {
    for (Eigen::Index j = 0; j < t.position.cols(); ++j) {
      for (int i = 0; i < k; ++i) mean(i) += t.position(s.moving[static_cast<std::size_t>(i)], j);
      ++n;
    }
  }
  mean /= static_cast<double>(n);
  Eigen::MatrixXd scatter = Eigen::MatrixXd::Zero(k, k);
  Eigen::VectorXd x(k);
  for (const Trajectory& t : demos.trajectories()) {
    for (Eigen::Index j = 0; j < t.position.cols(); ++j) {
      for (int i = 0; i < k; ++i)
        x(i) = t.position(s.moving[static_cast<std::size_t>(i)], j) - mean(i);
      scatter.noalias() += x * x.transpose();
    }
  }
  scatter /= static_cast<double>(n);
  const Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> eig(scatter);
  int rank = 0;
  for (int i = 0; i < k; ++i) {
    if (std::sqrt(std::max(eig.eigenvalues()(i), 0.0)) > tol) ++rank;
  }
  if (rank >= k) {
    s.basis = Eigen::MatrixXd::Identity(k, k);
    s.centre = Eigen::VectorXd::Zero(k);
  } else {
    ATTRACTOR_THROW_UNLESS(rank >= 1,
                           "the demonstrations do not move (no direction spreads more "
                           "than " +
                               FormatNumber(tol) + ")");
    s.rotated = true;
    s.basis = eig.eigenvectors().rightCols(rank);  // the largest eigenvalues
    s.centre = mean;
  }
  return s;
}

Eigen::VectorXd MovingSubspace::Reduce(const Eigen::VectorXd& x) const {
  Eigen::VectorXd v(static_cast<Eigen::Index>(moving.size()));
  for (std::size_t i = 0; i < moving.size(); ++i) v(static_cast<Eigen::Index>(i)) = x(moving[i]);
  return basis.transpose() * (v - centre);
}

Demonstrations MovingSubspace::Reduce(const Demonstrations& demos) const {
  std::vector<Trajectory> out;
  out.reserve(demos.trajectories().size());
  const auto k = static_cast<Eigen::Index>(moving.size());
  for (const Trajectory& t : demos.trajectories()) {
    Eigen::MatrixXd p(k, t.position.cols());
    Eigen::MatrixXd v(k, t.position.cols());
    for (Eigen::Index i = 0; i < k; ++i) {
      p.row(i) = t.position.row(moving[static_cast<std::size_t>(i)]);
      v.row(i) = t.velocity.row(moving[static_cast<std::size_t>(i)]);
    }
    Trajectory r;
    r.id = t.id;
    r.time = t.time;
    r.position = basis.transpose() * (p.colwise() - centre);
    r.velocity = basis.transpose() * v;
    out.push_back(std::move(r));
  }
  return Demonstrations(std::move(out));
}

LpvDsParameters MovingSubspace::Lift(const LpvDsParameters& r,
                                     const Eigen::VectorXd& attractor) const {
  const int rr = rank();
  // Q (M x r): the reduced coordinates' directions in M; the complement R = I - Q Q^T.
  Eigen::MatrixXd q = Eigen::MatrixXd::Zero(m, rr);
  Eigen::VectorXd origin = Eigen::VectorXd::Zero(m);
  for (std::size_t i = 0; i < moving.size(); ++i) {
    q.row(moving[i]) = basis.row(static_cast<Eigen::Index>(i));
    origin(moving[i]) = centre(static_cast<Eigen::Index>(i));
  }
  for (const int d : still) origin(d) = attractor(d);
  const Eigen::MatrixXd complement = Eigen::MatrixXd::Identity(m, m) - q * q.transpose();
  const auto lift = [&](const Eigen::VectorXd& u) -> Eigen::VectorXd { return origin + q * u; };

  LpvDsParameters out;
  out.lyapunov = r.lyapunov;
  out.stability_margin = r.stability_margin;
  out.attractor = lift(r.attractor);
  // The still directions contract at the components' mean rate (|trace A_k| / r), at least
  // twice the margin: stable, decoupled, and as quick as the motion itself.
  double rate = 0.0;
  for (const Eigen::MatrixXd& a : r.a) rate += std::abs(a.trace()) / rr;
  rate = std::max(rate / static_cast<double>(std::max<std::size_t>(r.a.size(), 1)),
                  2.0 * r.stability_margin);
  // Their variance in every Gaussian: the same for all components, so that it cancels in the
  // activations gamma_k(x) (the moving directions alone decide them).
  const double variance = SharedStillVariance(r.mixture.covariances);
  out.mixture.priors = r.mixture.priors;
  for (int k = 0; k < r.size(); ++k) {
    const auto i = static_cast<std::size_t>(k);
    out.mixture.means.push_back(lift(r.mixture.means[i]));
    out.mixture.covariances.push_back(q * r.mixture.covariances[i] * q.transpose() +
                                      variance * complement);
    const Eigen::MatrixXd a = q * r.a[i] * q.transpose() - rate * complement;
    out.a.push_back(a);
    out.b.push_back(-a * out.attractor);
  }
  double p_scale = 1.0;
  if (r.p.size() > 0) p_scale = r.p.trace() / rr;
  out.p = r.p.size() > 0 ? Eigen::MatrixXd(q * r.p * q.transpose() + p_scale * complement)
                         : Eigen::MatrixXd::Identity(m, m);
  return out;
}

std::string MovingSubspace::Describe() const {
  std::string out;
  if (!still.empty()) {
    out += still.size() == 1 ? "axis " : "axes ";
    for (std::size_t i = 0; i < still.size(); ++i) {
      out += (i == 0 ? "" : ", ") + std::to_string(still[i] + 1) + " (spread " + Short(spread[i]) +
             ")";
    }
    out += std::string(still.size() == 1 ? " is" : " are") + " still (extent of the data " +
           Short(extent) + ")";
  }
  if (rotated) {
    out += std::string(out.empty() ? "" : "; ") + "the moving axes move along " +
           std::to_string(rank()) + " direction" + (rank() == 1 ? "" : "s") + " only (some " +
           "move in proportion)";
  }
  return out + ": learned on the " + std::to_string(rank()) + " moving direction" +
         (rank() == 1 ? "" : "s") +
         "; the model holds the others at x*, returning to them from "
         "any start";
}

}  // namespace attractor::core::internal
