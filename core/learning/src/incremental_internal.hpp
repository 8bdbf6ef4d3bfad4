#pragma once
// Helpers of the incremental learner shared by incremental.cpp and incremental_io.cpp.
#include <Eigen/Core>
#include <cmath>

#include "attractor/model/lpvds.hpp"

namespace attractor::core::internal {

/// Adds v/|v| to `sum` (nothing for a zero or non-finite velocity: it has no direction).
inline void AddDirection(Eigen::VectorXd& sum, const Eigen::Ref<const Eigen::VectorXd>& v) {
  const double norm = v.norm();
  if (norm > 0.0 && std::isfinite(norm)) sum += v / norm;
}

/// The direction record of component k of a model without data: n times the unit vector of
/// the component's own velocity at its mean, A_k (mu_k - x*) (zero when that is zero).
inline Eigen::VectorXd DirectionFromModel(const LpvDsParameters& p, int k, double n) {
  const auto sk = static_cast<size_t>(k);
  const Eigen::VectorXd v = p.a[sk] * (p.mixture.means[sk] - p.attractor);
  const double norm = v.norm();
  return norm > 0.0 && std::isfinite(norm) ? Eigen::VectorXd(n * v / norm)
                                           : Eigen::VectorXd::Zero(v.size());
}

}  // namespace attractor::core::internal
