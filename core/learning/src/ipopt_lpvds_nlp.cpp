#include "ipopt_lpvds_nlp.hpp"

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>
#include <algorithm>
#include <cmath>
#include <limits>
#include <utility>

#include "attractor/model/error.hpp"
#include "stop_internal.hpp"

namespace attractor::core::internal {
namespace {

// Points per chunk of the Gram pass (bounds the feature block to KM x kChunk doubles).
constexpr Eigen::Index kChunk = 2048;

Eigen::MatrixXd Theta(const std::vector<Eigen::MatrixXd>& a, int m) {
  Eigen::MatrixXd theta(m, m * static_cast<int>(a.size()));
  for (size_t k = 0; k < a.size(); ++k)
    theta.middleCols(static_cast<Eigen::Index>(k) * m, m) = a[k];
  return theta;
}

// e_i e_j^T F^T + F e_j e_i^T: the derivative of F F^T with respect to F(i, j).
Eigen::MatrixXd FactorDerivative(const Eigen::MatrixXd& f, int i, int j) {
  const Eigen::Index m = f.rows();
  Eigen::MatrixXd d = Eigen::MatrixXd::Zero(m, m);
  d.row(i) += f.col(j).transpose();
  d.col(i) += f.col(j);
  return d;
}

// Eigenvalues of the symmetric matrix s clipped into [lo, hi].
Eigen::MatrixXd ClipEigenvalues(const Eigen::MatrixXd& s, double lo, double hi) {
  const Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> eig(0.5 * (s + s.transpose()));
  const Eigen::VectorXd values = eig.eigenvalues().cwiseMax(lo).cwiseMin(hi);
  Eigen::MatrixXd out = eig.eigenvectors() * values.asDiagonal() * eig.eigenvectors().transpose();
  return 0.5 * (out + out.transpose());
}

}  // namespace

LpvDsGram ComputeLpvDsGram(const Eigen::MatrixXd& gamma, const Eigen::MatrixXd& xt,
                           const Eigen::MatrixXd& v) {
  LpvDsGram gram;
  const Eigen::Index k = gamma.rows();
  const Eigen::Index m = xt.rows();
  const Eigen::Index n = xt.cols();
  ATTRACTOR_DEMAND(gamma.cols() == n && v.rows() == m && v.cols() == n && n > 0);
  gram.dim = static_cast<int>(m);
  gram.components = static_cast<int>(k);
  gram.points = static_cast<int>(n);
  const double inv_n = 1.0 / static_cast<double>(n);
  gram.position_scale = std::sqrt(xt.squaredNorm() * inv_n);
  gram.velocity_scale = std::sqrt(v.squaredNorm() * inv_n);
  ATTRACTOR_DEMAND(gram.position_scale > 0.0 && gram.velocity_scale > 0.0);
  const double inv_sx = 1.0 / gram.position_scale;
  const double inv_sv = 1.0 / gram.velocity_scale;

  gram.g = Eigen::MatrixXd::Zero(k * m, k * m);
  gram.c = Eigen::MatrixXd::Zero(k * m, m);
  Eigen::MatrixXd phi(k * m, std::min(kChunk, n));
  Eigen::MatrixXd x_hat(m, phi.cols());
  for (Eigen::Index start = 0; start < n; start += kChunk) {
    // A stop within ~64 chunks (the pass over a million points takes a few tenths of a second).
    if ((start / kChunk) % 64 == 63) CheckStop();
    const Eigen::Index b = std::min(kChunk, n - start);
    x_hat.leftCols(b) = xt.middleCols(start, b) * inv_sx;
    for (Eigen::Index c = 0; c < k; ++c) {
      phi.block(c * m, 0, m, b) =
          (x_hat.leftCols(b).array().rowwise() * gamma.row(c).segment(start, b).array()).matrix();
    }
    gram.g.selfadjointView<Eigen::Lower>().rankUpdate(phi.leftCols(b));
    gram.c.noalias() += phi.leftCols(b) * (v.middleCols(start, b) * inv_sv).transpose();
  }
  gram.g = gram.g.selfadjointView<Eigen::Lower>();
  gram.g *= inv_n;
  gram.c *= inv_n;
  gram.v2 = (v * inv_sv).squaredNorm() * inv_n;
  return gram;
}

double DataTerm(const LpvDsGram& gram, const std::vector<Eigen::MatrixXd>& a_hat) {
  const Eigen::MatrixXd theta = Theta(a_hat, gram.dim);
  const double quad = (theta * gram.g).cwiseProduct(theta).sum();
  const double lin = (theta * gram.c).trace();
  // Clamp the rounding below zero: J is a sum of squares.
  return std::max(0.0, quad - 2.0 * lin + gram.v2);
}

std::vector<Eigen::MatrixXd> LeastSquares(const LpvDsGram& gram, const std::vector<int>& free,
                                          const std::vector<Eigen::MatrixXd>& a_fixed,
                                          double ridge) {
  const int m = gram.dim;
  const int k = gram.components;
  std::vector<Eigen::MatrixXd> a = a_fixed;
  a.resize(static_cast<size_t>(k), Eigen::MatrixXd::Zero(m, m));
  if (free.empty()) return a;
  std::vector<bool> is_free(static_cast<size_t>(k), false);
  for (const int c : free) is_free[static_cast<size_t>(c)] = true;
  std::vector<int> cols_f;
  std::vector<int> cols_x;
  for (int c = 0; c < k; ++c) {
    for (int j = 0; j < m; ++j)
      (is_free[static_cast<size_t>(c)] ? cols_f : cols_x).push_back(c * m + j);
  }
  Eigen::MatrixXd h = gram.g(cols_f, cols_f);
  Eigen::MatrixXd rhs = gram.c(cols_f, Eigen::all);  // |f| M x M
  if (!cols_x.empty()) {
    std::vector<Eigen::MatrixXd> fixed_only;
    Eigen::MatrixXd theta_x(m, static_cast<Eigen::Index>(cols_x.size()));
    Eigen::Index col = 0;
    for (int c = 0; c < k; ++c) {
      if (is_free[static_cast<size_t>(c)]) continue;
      theta_x.middleCols(col, m) = a[static_cast<size_t>(c)];
      col += m;
    }
    rhs -= gram.g(cols_f, cols_x) * theta_x.transpose();
  }
  // Singular G (components without data, points on a line): a tiny extra ridge keeps the warm
  // start finite; the solver itself sees only `ridge`.
  const double scale = std::max(h.trace() / static_cast<double>(h.rows()), 1e-300);
  h.diagonal().array() += ridge + 1e-10 * scale;
  const Eigen::MatrixXd theta_f_t = h.ldlt().solve(rhs);  // |f| M x M
  Eigen::Index row = 0;
  for (const int c : free) {
    a[static_cast<size_t>(c)] = theta_f_t.middleRows(row, m).transpose();
    row += m;
  }
  return a;
}

LpvDsNlp::LpvDsNlp(LpvDsNlpSpec spec, const std::vector<Eigen::MatrixXd>& a_start, double interior)
    : spec_(std::move(spec)) {
  ATTRACTOR_DEMAND(spec_.gram != nullptr);
  m_ = spec_.gram->dim;
  k_ = spec_.gram->components;
  ATTRACTOR_DEMAND(static_cast<int>(spec_.a_fixed.size()) == k_);
  ATTRACTOR_DEMAND(static_cast<int>(a_start.size()) == k_);
  ATTRACTOR_DEMAND(spec_.p.rows() == m_ && spec_.p.cols() == m_);
  n_p_ = spec_.optimize_p ? m_ * (m_ + 1) / 2 : 0;
  if (spec_.optimize_p) {
    for (int j = 0; j < m_; ++j) {
      for (int i = j; i < m_; ++i) vars_.push_back({Kind::kP, -1, i, j});
    }
  }
  for (int s = 0; s < static_cast<int>(spec_.free.size()); ++s) {
    slot_offset_.push_back(static_cast<int>(vars_.size()));
    for (int j = 0; j < m_; ++j) {
      for (int i = j + 1; i < m_; ++i) vars_.push_back({Kind::kW, s, i, j});
    }
    for (int j = 0; j < m_; ++j) {
      for (int i = j; i < m_; ++i) vars_.push_back({Kind::kL, s, i, j});
    }
  }
  n_ = static_cast<int>(vars_.size());
  fixed_p_inv_ = spec_.p.llt().solve(Eigen::MatrixXd::Identity(m_, m_));
  start_ = Encode(a_start, spec_.p, interior);
}

Eigen::VectorXd LpvDsNlp::ConstraintLower() const {
  return Eigen::VectorXd::Constant(num_constraints(), static_cast<double>(m_));
}
Eigen::VectorXd LpvDsNlp::ConstraintUpper() const { return ConstraintLower(); }

Eigen::VectorXd LpvDsNlp::Encode(const std::vector<Eigen::MatrixXd>& a, const Eigen::MatrixXd& p,
                                 double interior) const {
  Eigen::VectorXd z(n_);
  const Eigen::MatrixXd id = Eigen::MatrixXd::Identity(m_, m_);
  Eigen::MatrixXd p_use = spec_.p;
  if (spec_.optimize_p) {
    // P - c I with its eigenvalues at least interior (1 - c), rescaled to trace M (1 - c).
    const double c = spec_.p_min_eigenvalue;
    const double budget = static_cast<double>(m_) * (1.0 - c);
    Eigen::MatrixXd q =
        ClipEigenvalues(p - c * id, interior * (1.0 - c), std::numeric_limits<double>::infinity());
    q *= budget / q.trace();
    const Eigen::MatrixXd l_p = q.llt().matrixL();
    int e = 0;
    for (int j = 0; j < m_; ++j) {
      for (int i = j; i < m_; ++i) z(e++) = l_p(i, j);
    }
    p_use = c * id + l_p * l_p.transpose();
  }
  const double half = 0.5 * spec_.margin;
  for (int s = 0; s < static_cast<int>(spec_.free.size()); ++s) {
    const Eigen::MatrixXd y = p_use * a[static_cast<size_t>(spec_.free[static_cast<size_t>(s)])];
    const Eigen::MatrixXd skew = 0.5 * (y - y.transpose());
    const Eigen::MatrixXd sym =
        ClipEigenvalues(y, -std::numeric_limits<double>::infinity(), -(half + interior));
    const Eigen::MatrixXd l = Eigen::MatrixXd(-sym - half * id).llt().matrixL();
    int e = slot_offset_[static_cast<size_t>(s)];
    for (int j = 0; j < m_; ++j) {
      for (int i = j + 1; i < m_; ++i) z(e++) = skew(i, j);
    }
    for (int j = 0; j < m_; ++j) {
      for (int i = j; i < m_; ++i) z(e++) = l(i, j);
    }
  }
  return z;
}

LpvDsNlp::State LpvDsNlp::Evaluate(const Eigen::Ref<const Eigen::VectorXd>& z) const {
  State s;
  const Eigen::MatrixXd id = Eigen::MatrixXd::Identity(m_, m_);
  if (spec_.optimize_p) {
    s.l_p = Eigen::MatrixXd::Zero(m_, m_);
    for (int e = 0; e < n_p_; ++e) s.l_p(vars_[e].i, vars_[e].j) = z(e);
    s.p = spec_.p_min_eigenvalue * id + s.l_p * s.l_p.transpose();
    s.p_inv = s.p.llt().solve(id);
  } else {
    s.p = spec_.p;
    s.p_inv = fixed_p_inv_;
  }
  s.a = spec_.a_fixed;
  s.l.assign(spec_.free.size(), Eigen::MatrixXd::Zero(m_, m_));
  for (int sl = 0; sl < static_cast<int>(spec_.free.size()); ++sl) {
    Eigen::MatrixXd w = Eigen::MatrixXd::Zero(m_, m_);
    Eigen::MatrixXd& l = s.l[static_cast<size_t>(sl)];
    const int end = sl + 1 < static_cast<int>(slot_offset_.size())
                        ? slot_offset_[static_cast<size_t>(sl) + 1]
                        : n_;
    for (int e = slot_offset_[static_cast<size_t>(sl)]; e < end; ++e) {
      const Variable& v = vars_[static_cast<size_t>(e)];
      if (v.kind == Kind::kW) {
        w(v.i, v.j) = z(e);
        w(v.j, v.i) = -z(e);
      } else {
        l(v.i, v.j) = z(e);
      }
    }
    const Eigen::MatrixXd y = w - l * l.transpose() - 0.5 * spec_.margin * id;
    s.a[static_cast<size_t>(spec_.free[static_cast<size_t>(sl)])] = s.p_inv * y;
  }
  s.theta = Theta(s.a, m_);
  return s;
}

void LpvDsNlp::Decode(const Eigen::Ref<const Eigen::VectorXd>& z, std::vector<Eigen::MatrixXd>* a,
                      Eigen::MatrixXd* p) const {
  State s = Evaluate(z);
  if (a != nullptr) *a = std::move(s.a);
  if (p != nullptr) *p = std::move(s.p);
}

double LpvDsNlp::DataTermAt(const Eigen::Ref<const Eigen::VectorXd>& z) const {
  return DataTerm(*spec_.gram, Evaluate(z).a);
}

double LpvDsNlp::Objective(const Eigen::Ref<const Eigen::VectorXd>& z) const {
  const State s = Evaluate(z);
  const double quad = (s.theta * spec_.gram->g).cwiseProduct(s.theta).sum();
  const double lin = (s.theta * spec_.gram->c).trace();
  double ridge = 0.0;
  for (const int c : spec_.free) ridge += s.a[static_cast<size_t>(c)].squaredNorm();
  return quad - 2.0 * lin + spec_.gram->v2 + spec_.ridge * ridge;
}

Eigen::MatrixXd LpvDsNlp::ThetaGradient(const State& s) const {
  Eigen::MatrixXd e = 2.0 * (s.theta * spec_.gram->g - spec_.gram->c.transpose());
  for (const int c : spec_.free)
    e.middleCols(static_cast<Eigen::Index>(c) * m_, m_) +=
        2.0 * spec_.ridge * s.a[static_cast<size_t>(c)];
  return e;
}

Eigen::MatrixXd LpvDsNlp::Basis(const Variable& v, const State& s) const {
  switch (v.kind) {
    case Kind::kP:
      return FactorDerivative(s.l_p, v.i, v.j);
    case Kind::kW: {
      Eigen::MatrixXd d = Eigen::MatrixXd::Zero(m_, m_);
      d(v.i, v.j) = 1.0;
      d(v.j, v.i) = -1.0;
      return d;
    }
    case Kind::kL:
      return -FactorDerivative(s.l[static_cast<size_t>(v.slot)], v.i, v.j);
  }
  return Eigen::MatrixXd();
}

std::vector<Eigen::MatrixXd> LpvDsNlp::ThetaJacobian(const State& s) const {
  std::vector<Eigen::MatrixXd> d(static_cast<size_t>(n_),
                                 Eigen::MatrixXd::Zero(m_, static_cast<Eigen::Index>(k_) * m_));
  for (int a = 0; a < n_; ++a) {
    const Variable& v = vars_[static_cast<size_t>(a)];
    const Eigen::MatrixXd basis = Basis(v, s);
    if (v.kind == Kind::kP) {
      const Eigen::MatrixXd left = s.p_inv * basis;
      for (const int c : spec_.free) {
        d[static_cast<size_t>(a)].middleCols(static_cast<Eigen::Index>(c) * m_, m_) =
            -left * s.a[static_cast<size_t>(c)];
      }
    } else {
      const int c = spec_.free[static_cast<size_t>(v.slot)];
      d[static_cast<size_t>(a)].middleCols(static_cast<Eigen::Index>(c) * m_, m_) = s.p_inv * basis;
    }
  }
  return d;
}

void LpvDsNlp::Gradient(const Eigen::Ref<const Eigen::VectorXd>& z,
                        Eigen::Ref<Eigen::VectorXd> grad) const {
  const State s = Evaluate(z);
  const Eigen::MatrixXd e = ThetaGradient(s);
  const std::vector<Eigen::MatrixXd> d = ThetaJacobian(s);
  for (int a = 0; a < n_; ++a) grad(a) = e.cwiseProduct(d[static_cast<size_t>(a)]).sum();
}

void LpvDsNlp::Constraints(const Eigen::Ref<const Eigen::VectorXd>& z,
                           Eigen::Ref<Eigen::VectorXd> g) const {
  if (!spec_.optimize_p) return;
  g(0) = spec_.p_min_eigenvalue * m_ + z.head(n_p_).squaredNorm();
}

void LpvDsNlp::Jacobian(const Eigen::Ref<const Eigen::VectorXd>& z,
                        Eigen::Ref<Eigen::MatrixXd> jac) const {
  if (!spec_.optimize_p) return;
  jac.setZero();
  jac.row(0).head(n_p_) = 2.0 * z.head(n_p_).transpose();
}

void LpvDsNlp::LagrangianHessian(const Eigen::Ref<const Eigen::VectorXd>& z, double obj_factor,
                                 const Eigen::Ref<const Eigen::VectorXd>& lambda,
                                 Eigen::Ref<Eigen::MatrixXd> hess) const {
  const State s = Evaluate(z);
  const Eigen::MatrixXd e = ThetaGradient(s);
  const std::vector<Eigen::MatrixXd> d = ThetaJacobian(s);
  const Eigen::Index cols = static_cast<Eigen::Index>(m_) * k_ * m_;

  // First-order part: 2 tr(dTheta_a G dTheta_b^T) + 2 ridge <dTheta_a, dTheta_b> (the fixed
  // blocks of dTheta are zero, so the ridge sum over all blocks is the sum over free ones).
  Eigen::MatrixXd rows(n_, cols);
  Eigen::MatrixXd rows_g(n_, cols);
  for (int a = 0; a < n_; ++a) {
    rows.row(a) = Eigen::Map<const Eigen::RowVectorXd>(d[static_cast<size_t>(a)].data(), cols);
    const Eigen::MatrixXd dg = d[static_cast<size_t>(a)] * spec_.gram->g;
    rows_g.row(a) = Eigen::Map<const Eigen::RowVectorXd>(dg.data(), cols);
  }
  Eigen::MatrixXd h = 2.0 * rows_g * rows.transpose() + 2.0 * spec_.ridge * rows * rows.transpose();

  // Second-order part: <dJ/dTheta, d2 Theta / dz_a dz_b>.
  std::vector<Eigen::MatrixXd> f(spec_.free.size());  // P^-1 E_k per free slot
  Eigen::MatrixXd r = Eigen::MatrixXd::Zero(m_, m_);  // sum_k P^-1 E_k A_k^T
  for (size_t sl = 0; sl < spec_.free.size(); ++sl) {
    const int c = spec_.free[sl];
    f[sl] = s.p_inv * e.middleCols(static_cast<Eigen::Index>(c) * m_, m_);
    r += f[sl] * s.a[static_cast<size_t>(c)].transpose();
  }
  std::vector<Eigen::MatrixXd> basis(static_cast<size_t>(n_));
  for (int a = 0; a < n_; ++a)
    basis[static_cast<size_t>(a)] = Basis(vars_[static_cast<size_t>(a)], s);

  for (int a = 0; a < n_; ++a) {
    const Variable& va = vars_[static_cast<size_t>(a)];
    for (int b = 0; b <= a; ++b) {
      const Variable& vb = vars_[static_cast<size_t>(b)];
      double t = 0.0;
      if (va.kind == Kind::kL && vb.kind == Kind::kL && va.slot == vb.slot && va.j == vb.j) {
        // d2 Y = -(e_i e_p^T + e_p e_i^T) for L(i, j), L(p, j).
        const Eigen::MatrixXd& fk = f[static_cast<size_t>(va.slot)];
        t = -(fk(va.i, vb.i) + fk(vb.i, va.i));
      } else if (va.kind == Kind::kP && vb.kind == Kind::kP) {
        const Eigen::MatrixXd& pa = basis[static_cast<size_t>(a)];
        const Eigen::MatrixXd& pb = basis[static_cast<size_t>(b)];
        t = r.cwiseProduct(pb * s.p_inv * pa + pa * s.p_inv * pb).sum();
        if (va.j == vb.j) t -= r(va.i, vb.i) + r(vb.i, va.i);
      } else if ((va.kind == Kind::kP) != (vb.kind == Kind::kP)) {
        const int pv = va.kind == Kind::kP ? a : b;
        const int yv = va.kind == Kind::kP ? b : a;
        const Eigen::MatrixXd& fk = f[static_cast<size_t>(vars_[static_cast<size_t>(yv)].slot)];
        t = -fk.cwiseProduct(basis[static_cast<size_t>(pv)] * s.p_inv *
                             basis[static_cast<size_t>(yv)])
                 .sum();
      }
      h(a, b) += t;
      if (b != a) h(b, a) += t;
    }
  }
  hess = obj_factor * h;
  if (spec_.optimize_p && lambda.size() > 0) {
    hess.diagonal().head(n_p_).array() += 2.0 * lambda(0);
  }
}

}  // namespace attractor::core::internal
