#pragma once
/// @file mixture.hpp
/// A Gaussian mixture over positions: the GMM part of a model (theta_gamma in the paper).

#include <Eigen/Core>
#include <vector>

namespace attractor::core {

/// K weighted Gaussians in M dimensions.
struct Mixture {
  Eigen::VectorXd priors;                    ///< K mixing weights, positive, summing to 1.
  std::vector<Eigen::VectorXd> means;        ///< K means of size M.
  std::vector<Eigen::MatrixXd> covariances;  ///< K symmetric positive-definite M x M matrices.

  int size() const { return static_cast<int>(priors.size()); }
  int dim() const { return means.empty() ? 0 : static_cast<int>(means.front().size()); }

  /// Checks sizes, finiteness, priors (each > 0, sum 1 within 1e-9) and that every covariance is
  /// symmetric positive definite. @throws InvalidArgument naming the component and field.
  void Validate() const;
};

/// Raises the small eigenvalues of a symmetric matrix so that smallest/largest >= min_ratio and
/// smallest >= abs_floor; returns the conditioned matrix (symmetric by construction).
Eigen::MatrixXd FloorEigenvalues(const Eigen::MatrixXd& covariance, double min_ratio,
                                 double abs_floor);

}  // namespace attractor::core
