#include "ipopt_lyapunov_nlp.hpp"

#include <cmath>
#include <utility>
#include <vector>

#include "attractor/model/error.hpp"

namespace attractor::core::internal {

LyapunovPNlp::LyapunovPNlp(Eigen::MatrixXd s, int dim, double min_eigenvalue, double regularization,
                           double margin)
    : s_(std::move(s)),
      m_(dim),
      n_(dim * (dim + 1) / 2),
      c_(min_eigenvalue),
      rho_(regularization),
      delta_(margin) {
  ATTRACTOR_DEMAND(s_.rows() == static_cast<Eigen::Index>(m_) * m_ && s_.cols() > 0);
  ATTRACTOR_DEMAND(c_ > 0.0 && c_ < 1.0);
}

Eigen::MatrixXd LyapunovPNlp::Factor(const Eigen::Ref<const Eigen::VectorXd>& z) const {
  Eigen::MatrixXd l = Eigen::MatrixXd::Zero(m_, m_);
  int e = 0;
  for (int j = 0; j < m_; ++j) {
    for (int i = j; i < m_; ++i) l(i, j) = z(e++);
  }
  return l;
}

Eigen::VectorXd LyapunovPNlp::StartingPoint() const {
  // P = I.
  Eigen::VectorXd z = Eigen::VectorXd::Zero(n_);
  int e = 0;
  for (int j = 0; j < m_; ++j) {
    for (int i = j; i < m_; ++i, ++e) {
      if (i == j) z(e) = std::sqrt(1.0 - c_);
    }
  }
  return z;
}

Eigen::VectorXd LyapunovPNlp::ConstraintLower() const {
  return Eigen::VectorXd::Constant(1, static_cast<double>(m_));
}
Eigen::VectorXd LyapunovPNlp::ConstraintUpper() const { return ConstraintLower(); }

Eigen::MatrixXd LyapunovPNlp::Decode(const Eigen::Ref<const Eigen::VectorXd>& z) const {
  const Eigen::MatrixXd l = Factor(z);
  return c_ * Eigen::MatrixXd::Identity(m_, m_) + l * l.transpose();
}

Eigen::VectorXd LyapunovPNlp::Cosines(const Eigen::MatrixXd& p) const {
  return s_.transpose() * Eigen::Map<const Eigen::VectorXd>(p.data(), p.size());
}

double LyapunovPNlp::ObjectiveAt(const Eigen::MatrixXd& p) const {
  const Eigen::VectorXd hinge = (Cosines(p).array() + delta_).cwiseMax(0.0).matrix();
  return hinge.squaredNorm() / static_cast<double>(s_.cols()) +
         rho_ * (p - Eigen::MatrixXd::Identity(m_, m_)).squaredNorm();
}

double LyapunovPNlp::Objective(const Eigen::Ref<const Eigen::VectorXd>& z) const {
  return ObjectiveAt(Decode(z));
}

Eigen::MatrixXd LyapunovPNlp::PGradient(const Eigen::MatrixXd& p, Eigen::VectorXd* hinge) const {
  *hinge = (Cosines(p).array() + delta_).cwiseMax(0.0).matrix();
  const Eigen::VectorXd sum = s_ * *hinge;
  Eigen::MatrixXd grad = (2.0 / static_cast<double>(s_.cols())) *
                         Eigen::Map<const Eigen::MatrixXd>(sum.data(), m_, m_);
  grad += 2.0 * rho_ * (p - Eigen::MatrixXd::Identity(m_, m_));
  return 0.5 * (grad + grad.transpose());
}

void LyapunovPNlp::Gradient(const Eigen::Ref<const Eigen::VectorXd>& z,
                            Eigen::Ref<Eigen::VectorXd> grad) const {
  const Eigen::MatrixXd l = Factor(z);
  Eigen::VectorXd hinge;
  const Eigen::MatrixXd gp = PGradient(Decode(z), &hinge);
  // d/dL(i,j) <Gp, L L^T> = 2 (Gp L)(i, j) for symmetric Gp.
  const Eigen::MatrixXd gl = 2.0 * gp * l;
  int e = 0;
  for (int j = 0; j < m_; ++j) {
    for (int i = j; i < m_; ++i) grad(e++) = gl(i, j);
  }
}

void LyapunovPNlp::Constraints(const Eigen::Ref<const Eigen::VectorXd>& z,
                               Eigen::Ref<Eigen::VectorXd> g) const {
  g(0) = c_ * m_ + z.squaredNorm();
}

void LyapunovPNlp::Jacobian(const Eigen::Ref<const Eigen::VectorXd>& z,
                            Eigen::Ref<Eigen::MatrixXd> jac) const {
  jac.row(0) = 2.0 * z.transpose();
}

void LyapunovPNlp::LagrangianHessian(const Eigen::Ref<const Eigen::VectorXd>& z, double obj_factor,
                                     const Eigen::Ref<const Eigen::VectorXd>& lambda,
                                     Eigen::Ref<Eigen::MatrixXd> hess) const {
  const Eigen::MatrixXd l = Factor(z);
  Eigen::VectorXd hinge;
  const Eigen::MatrixXd gp = PGradient(Decode(z), &hinge);
  const Eigen::Index points = s_.cols();

  // w_a(n) = <S_n, dP/dz_a> = 2 (S_n L)(i, j); only points on the active side of the hinge
  // contribute curvature (the squared hinge's second derivative is 2 there, 0 elsewhere).
  std::vector<std::pair<int, int>> index;
  for (int j = 0; j < m_; ++j) {
    for (int i = j; i < m_; ++i) index.emplace_back(i, j);
  }
  Eigen::MatrixXd w = Eigen::MatrixXd::Zero(n_, points);
  for (int a = 0; a < n_; ++a) {
    const auto [i, j] = index[static_cast<size_t>(a)];
    for (int r = 0; r < m_; ++r) w.row(a) += 2.0 * l(r, j) * s_.row(i + r * m_);
  }
  const Eigen::VectorXd active = (hinge.array() > 0.0).cast<double>().matrix();
  Eigen::MatrixXd h =
      (2.0 / static_cast<double>(points)) * (w * active.asDiagonal() * w.transpose());
  for (int a = 0; a < n_; ++a) {
    const int ia = index[static_cast<size_t>(a)].first;   // no structured binding: a lambda
    const int ja = index[static_cast<size_t>(a)].second;  // captures these (clang 14)
    const Eigen::MatrixXd dpa = [&] {
      Eigen::MatrixXd d = Eigen::MatrixXd::Zero(m_, m_);
      d.row(ia) += l.col(ja).transpose();
      d.col(ia) += l.col(ja);
      return d;
    }();
    for (int b = 0; b < n_; ++b) {
      const auto [ib, jb] = index[static_cast<size_t>(b)];
      Eigen::MatrixXd dpb = Eigen::MatrixXd::Zero(m_, m_);
      dpb.row(ib) += l.col(jb).transpose();
      dpb.col(ib) += l.col(jb);
      h(a, b) += 2.0 * rho_ * dpa.cwiseProduct(dpb).sum();
      if (ja == jb) h(a, b) += 2.0 * gp(ia, ib);
    }
  }
  hess = obj_factor * h;
  if (lambda.size() > 0) hess.diagonal().array() += 2.0 * lambda(0);
}

}  // namespace attractor::core::internal
