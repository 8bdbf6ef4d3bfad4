#pragma once
// Private: the P estimation program of EstimateLyapunovP (optimize.hpp) as a DenseNlp.
//
//   min  (1/N') sum_n max(0, <P, S_n> + delta)^2 + rho |P - I|_F^2,   S_n = sym(d_n u_n^T),
//   P = c I + L L^T (L lower triangular: P >= c I by construction),  trace(P) = M (equality),
// with d_n, u_n the unit position offset and velocity of point n. Convex in P; the square factor
// keeps the factored program free of spurious local minima.

#include <Eigen/Core>

#include "ipopt_solver.hpp"

namespace attractor::core::internal {

class LyapunovPNlp final : public DenseNlp {
 public:
  /// s: M^2 x N' matrix of vec(S_n) (column-major vec). c in (0, 1).
  LyapunovPNlp(Eigen::MatrixXd s, int dim, double min_eigenvalue, double regularization,
               double margin);

  int num_variables() const override { return n_; }
  int num_constraints() const override { return 1; }
  Eigen::VectorXd StartingPoint() const override;
  Eigen::VectorXd ConstraintLower() const override;
  Eigen::VectorXd ConstraintUpper() const override;
  double Objective(const Eigen::Ref<const Eigen::VectorXd>& z) const override;
  void Gradient(const Eigen::Ref<const Eigen::VectorXd>& z,
                Eigen::Ref<Eigen::VectorXd> grad) const override;
  void Constraints(const Eigen::Ref<const Eigen::VectorXd>& z,
                   Eigen::Ref<Eigen::VectorXd> g) const override;
  void Jacobian(const Eigen::Ref<const Eigen::VectorXd>& z,
                Eigen::Ref<Eigen::MatrixXd> jac) const override;
  void LagrangianHessian(const Eigen::Ref<const Eigen::VectorXd>& z, double obj_factor,
                         const Eigen::Ref<const Eigen::VectorXd>& lambda,
                         Eigen::Ref<Eigen::MatrixXd> hess) const override;

  /// P = c I + L L^T of z (not renormalized).
  Eigen::MatrixXd Decode(const Eigen::Ref<const Eigen::VectorXd>& z) const;
  /// The objective at a given P (no factorization needed).
  double ObjectiveAt(const Eigen::MatrixXd& p) const;
  /// c_n = <P, S_n> for every point.
  Eigen::VectorXd Cosines(const Eigen::MatrixXd& p) const;

 private:
  Eigen::MatrixXd Factor(const Eigen::Ref<const Eigen::VectorXd>& z) const;
  // Gradient of the objective with respect to P (symmetric M x M) and the hinge values.
  Eigen::MatrixXd PGradient(const Eigen::MatrixXd& p, Eigen::VectorXd* hinge) const;

  Eigen::MatrixXd s_;
  int m_;
  int n_;
  double c_;
  double rho_;
  double delta_;
};

}  // namespace attractor::core::internal
