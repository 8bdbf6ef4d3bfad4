#pragma once
// Private: the A_k (and, for O2, P) program of OptimizeLpvDs as a DenseNlp.
//
// Normalized coordinates: x^ = (x - x*) / sx, v^ = v / sv with sx = rms|x - x*|, sv = rms|v|, and
// A^ = A sx / sv (scalar scaling keeps every matrix inequality, with eps^ = eps sx / sv). Then
//   J(A^) = (1/N) sum_n |v^_n - Theta phi_n|^2 = tr(Theta G Theta^T) - 2 tr(Theta C) + v2,
// Theta = [A^_1 .. A^_K] (M x KM), phi_n[k M + j] = gamma_kn x^_nj, G = (1/N) sum phi phi^T,
// C = (1/N) sum phi v^T: the Gram data, computed once; J equals sum|v - f|^2 / sum|v|^2.
//
// Variables per free component k: W_k (skew, its M(M-1)/2 strict-lower entries) and L_k (lower
// triangular, M(M+1)/2 entries), with
//   Y_k = W_k - L_k L_k^T - (margin/2) I,   A_k = P^-1 Y_k,
// so P A_k + A_k^T P = Y_k + Y_k^T = -2 L_k L_k^T - margin I <= -margin I for every z: the LMI
// holds by construction, the program is unconstrained (O1: P = I; O3: P fixed). O2 adds P's
// factor: P = c I + L_P L_P^T (lower triangular L_P, first in z) and one equality trace(P) = M.
// Why this encoding (ALGORITHM.md (a)) rather than equality constraints (b): it has exactly M^2
// unknowns per component (as many as A_k), no constraint Jacobian to keep regular, every iterate
// is feasible (a stopped solve still returns a stable model), and with a square factor L_k the
// factored problem of the convex O1/O3 has no spurious local minima (a rank-deficient local
// minimum of f(L L^T) is a global one), so Newton's method from an interior start is reliable.

#include <Eigen/Core>
#include <vector>

#include "ipopt_solver.hpp"

namespace attractor::core::internal {

struct LpvDsGram {
  int dim = 0;
  int components = 0;
  int points = 0;
  double position_scale = 1.0;  // sx
  double velocity_scale = 1.0;  // sv
  Eigen::MatrixXd g;            // KM x KM
  Eigen::MatrixXd c;            // KM x M
  double v2 = 0.0;              // (1/N) sum |v^|^2 (1 by construction)
};

/// gamma K x N, xt = x - x* (M x N), v (M x N). One pass over the points, in chunks.
/// Requires sx > 0 and sv > 0 (the caller checks).
LpvDsGram ComputeLpvDsGram(const Eigen::MatrixXd& gamma, const Eigen::MatrixXd& xt,
                           const Eigen::MatrixXd& v);

/// The normalized data term J of the K normalized matrices a_hat.
double DataTerm(const LpvDsGram& gram, const std::vector<Eigen::MatrixXd>& a_hat);

/// Unconstrained least squares for the free components with the others fixed (+ ridge, and a
/// tiny extra regularization when G is singular). Returns all K matrices (fixed ones copied).
std::vector<Eigen::MatrixXd> LeastSquares(const LpvDsGram& gram, const std::vector<int>& free,
                                          const std::vector<Eigen::MatrixXd>& a_fixed,
                                          double ridge);

struct LpvDsNlpSpec {
  const LpvDsGram* gram = nullptr;
  std::vector<int> free;                 // indices of the optimized components, ascending
  std::vector<Eigen::MatrixXd> a_fixed;  // K normalized matrices; read for fixed components
  double margin = 0.0;                   // normalized eps of P A + A^T P <= -margin I
  double ridge = 0.0;                    // weight of sum_free |A^_k|_F^2
  Eigen::MatrixXd p;                     // P (O1/O3), or O2's starting P
  bool optimize_p = false;               // O2
  double p_min_eigenvalue = 0.1;         // O2: P = c I + L_P L_P^T, trace(P) = M, c in (0, 1)
};

class LpvDsNlp final : public DenseNlp {
 public:
  /// a_start: K normalized matrices; the free ones are the warm start, moved into the strict
  /// interior (eigenvalues of sym(P A_k) clipped at -(margin/2 + interior)); O2 also moves P to
  /// P >= (c + interior(1 - c)) I-ish with trace M.
  LpvDsNlp(LpvDsNlpSpec spec, const std::vector<Eigen::MatrixXd>& a_start, double interior);

  int num_variables() const override { return n_; }
  int num_constraints() const override { return spec_.optimize_p ? 1 : 0; }
  Eigen::VectorXd StartingPoint() const override { return start_; }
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

  /// z -> the K normalized A^_k (fixed ones as given) and P.
  void Decode(const Eigen::Ref<const Eigen::VectorXd>& z, std::vector<Eigen::MatrixXd>* a,
              Eigen::MatrixXd* p) const;
  /// (A^, P) -> z after moving them into the strict interior (see the constructor). O1/O3 ignore
  /// `p` and use spec.p.
  Eigen::VectorXd Encode(const std::vector<Eigen::MatrixXd>& a, const Eigen::MatrixXd& p,
                         double interior) const;
  /// The data term (without the ridge) at z.
  double DataTermAt(const Eigen::Ref<const Eigen::VectorXd>& z) const;

 private:
  enum class Kind { kP, kW, kL };
  struct Variable {
    Kind kind;
    int slot;  // index into spec_.free (-1 for P)
    int i;
    int j;
  };
  struct State {
    Eigen::MatrixXd p, p_inv, l_p;
    std::vector<Eigen::MatrixXd> a;  // K
    std::vector<Eigen::MatrixXd> l;  // per free slot
    Eigen::MatrixXd theta;           // M x KM
  };
  State Evaluate(const Eigen::Ref<const Eigen::VectorXd>& z) const;
  // dJ/dTheta (M x KM), ridge included.
  Eigen::MatrixXd ThetaGradient(const State& s) const;
  // dTheta/dz_a for every variable a.
  std::vector<Eigen::MatrixXd> ThetaJacobian(const State& s) const;
  // dY_k/dz_a for a W or L variable; dP/dz_a for a P variable.
  Eigen::MatrixXd Basis(const Variable& v, const State& s) const;

  LpvDsNlpSpec spec_;
  int m_ = 0;  // state dimension M
  int k_ = 0;  // components K
  int n_p_ = 0;
  int n_ = 0;
  std::vector<Variable> vars_;
  std::vector<int> slot_offset_;  // first variable of each free slot
  Eigen::MatrixXd fixed_p_inv_;
  Eigen::VectorXd start_;
};

}  // namespace attractor::core::internal
