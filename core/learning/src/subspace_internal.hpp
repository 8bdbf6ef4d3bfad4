#pragma once
// Motions that do not use every axis: a still coordinate (a table-top motion recorded in 3-D, a
// joint held still, a locked tool axis) or axes moving in proportion (a motion along a line in
// 3-D). Their positions span fewer directions than M, which no Gaussian of full rank can fit.
// FitModel learns them on the directions that move and lifts the model back to M dimensions:
// each still direction is held at x*'s coordinate (a stable, decoupled contraction), so that the
// model is stable in all M dimensions and a reproduction from a start off the motion's subspace
// returns to it.
#include <Eigen/Core>
#include <string>
#include <vector>

#include "attractor/model/demonstrations.hpp"
#include "attractor/model/lpvds.hpp"

namespace attractor::core::internal {

// Relative spread below which a direction counts as still: 1e-6 of the data's extent.
constexpr double kStillRelativeSpread = 1e-6;

struct MovingSubspace {
  int m = 0;                   // the data's dimension M
  std::vector<int> still;      // still coordinates, 0-based
  std::vector<double> spread;  // their spread (max - min)
  double extent = 0.0;         // the positions' bounding-box diagonal
  std::vector<int> moving;     // the other coordinates
  bool rotated = false;        // the moving coordinates span fewer directions: PCA basis
  Eigen::MatrixXd basis;       // |moving| x r: reduced = basis^T (x_moving - centre)
  Eigen::VectorXd centre;      // |moving| (zero unless rotated)

  bool reduced() const { return !still.empty() || rotated; }
  int rank() const { return static_cast<int>(basis.cols()); }
  Eigen::VectorXd Reduce(const Eigen::VectorXd& x) const;
  Demonstrations Reduce(const Demonstrations& demos) const;
  // The M-dimensional model of a model of the reduced coordinates, x* from `attractor` on the
  // still coordinates.
  LpvDsParameters Lift(const LpvDsParameters& reduced, const Eigen::VectorXd& attractor) const;
  // For users: which axes are still (with their spread against the extent) or proportional,
  // and what the model does with them.
  std::string Describe() const;
};

// The coordinates whose range [lo, hi] is at most kStillRelativeSpread of the box's diagonal
// (none when the box is a point: nothing moves at all).
std::vector<int> StillCoordinates(const Eigen::VectorXd& lo, const Eigen::VectorXd& hi);

// The variance a lifted mixture gives its still directions in every component: the mean of the
// components' per-direction variances (the same for all, so it cancels in gamma_k(x)).
double SharedStillVariance(const std::vector<Eigen::MatrixXd>& covariances);

// The directions the demonstrations move along. @throws InvalidArgument when nothing moves.
MovingSubspace FindMovingSubspace(const Demonstrations& demos);

}  // namespace attractor::core::internal
