#pragma once
// Private: a dense nonlinear program and its solution with Ipopt. This header includes no Ipopt
// header (tests include it without Ipopt's include path); ipopt_solver.cpp holds the adapter.
//
//   min_z f(z)  s.t.  g_lower <= g(z) <= g_upper,  z free,
// with dense derivatives: the gradient, the m x n Jacobian and the full symmetric n x n Hessian of
// the Lagrangian obj_factor * f + lambda^T g (Ipopt's convention).

#include <Eigen/Core>
#include <string>

#include "attractor/learning/optimize.hpp"

namespace attractor::core::internal {

class DenseNlp {
 public:
  virtual ~DenseNlp() = default;
  virtual int num_variables() const = 0;
  virtual int num_constraints() const { return 0; }
  virtual Eigen::VectorXd StartingPoint() const = 0;
  /// Sizes num_constraints(); equal entries make an equality.
  virtual Eigen::VectorXd ConstraintLower() const { return Eigen::VectorXd(); }
  virtual Eigen::VectorXd ConstraintUpper() const { return Eigen::VectorXd(); }

  virtual double Objective(const Eigen::Ref<const Eigen::VectorXd>& z) const = 0;
  virtual void Gradient(const Eigen::Ref<const Eigen::VectorXd>& z,
                        Eigen::Ref<Eigen::VectorXd> grad) const = 0;
  virtual void Constraints(const Eigen::Ref<const Eigen::VectorXd>& /*z*/,
                           Eigen::Ref<Eigen::VectorXd> /*g*/) const {}
  /// m x n.
  virtual void Jacobian(const Eigen::Ref<const Eigen::VectorXd>& /*z*/,
                        Eigen::Ref<Eigen::MatrixXd> /*jac*/) const {}
  /// Full symmetric n x n matrix obj_factor * Hess f + sum_i lambda_i Hess g_i.
  virtual void LagrangianHessian(const Eigen::Ref<const Eigen::VectorXd>& z, double obj_factor,
                                 const Eigen::Ref<const Eigen::VectorXd>& lambda,
                                 Eigen::Ref<Eigen::MatrixXd> hess) const = 0;
};

/// How an Ipopt solve ended, reduced to what the callers act on.
enum class NlpStatus {
  kSolved,      // Solve_Succeeded
  kAcceptable,  // Solved_To_Acceptable_Level, Maximum_Iterations_Exceeded, time limit
  kFailed,      // anything else (the iterate may still be usable: callers verify it)
};

struct NlpOutcome {
  NlpStatus status = NlpStatus::kFailed;
  std::string status_name;  // Ipopt's ApplicationReturnStatus name, or "Time_Limit_Exceeded"
  int iterations = 0;
  double objective = 0.0;
  // The final iterate (Ipopt's), or the starting point if Ipopt never reported one. Always finite.
  Eigen::VectorXd z;
  double seconds = 0.0;
};

/// Solves the program with Ipopt (exact Hessian, silent unless options.log_level > 0, then into
/// spdlog). Serialized by a process-wide mutex. Never throws for solver trouble.
NlpOutcome SolveWithIpopt(const DenseNlp& nlp, const NlpSolverOptions& options);

}  // namespace attractor::core::internal
