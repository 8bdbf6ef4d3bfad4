#pragma once
// Private helpers shared by optimize.cpp and lyapunov_p.cpp.

#include <Eigen/Core>
#include <string>

#include "attractor/model/demonstrations.hpp"

namespace attractor::core::internal {

/// Checks positions and velocities (M x N each, M >= 1, N >= 1, finite) and the attractor (size
/// M, finite). `who` prefixes the messages, e.g. "OptimizeLpvDs".
/// @throws InvalidArgument naming the field, the value and the rule.
void ValidatePointsAndAttractor(const PointSet& points, const Eigen::VectorXd& attractor,
                                const std::string& who);

}  // namespace attractor::core::internal
