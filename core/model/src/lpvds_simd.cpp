// The SIMD kernels of the LPV-DS evaluator (lpvds_simd.hpp). Highway's foreach_target.h compiles
// this file once per target, each into its own namespace, and HWY_DYNAMIC_DISPATCH calls the best
// one the CPU supports.

#undef HWY_TARGET_INCLUDE
#define HWY_TARGET_INCLUDE "lpvds_simd.cpp"
#include <hwy/foreach_target.h>  // IWYU pragma: keep
// (foreach_target.h must come before highway.h.)
#include <hwy/contrib/math/math-inl.h>
#include <hwy/highway.h>

#include <cstddef>
#include <limits>

#include "lpvds_simd.hpp"

HWY_BEFORE_NAMESPACE();
namespace attractor::core::internal::HWY_NAMESPACE {
namespace hn = hwy::HWY_NAMESPACE;

// At most 4 lanes: the padding of K is a multiple of 4 (AVX-512 runs 256-bit vectors here).
using Tag = hn::CappedTag<double, 4>;
constexpr double kNegInf = -std::numeric_limits<double>::infinity();
constexpr double kUnderflow = -746.0;  // exp is exactly 0 below -745

// log w_k (up to a constant shared by every k) into lg; returns the largest.
template <int M>
HWY_INLINE double LogWeights(const double* HWY_RESTRICT packed, std::size_t kp,
                             const double* HWY_RESTRICT x, double* HWY_RESTRICT lg) {
  const Tag d;
  const std::size_t n = hn::Lanes(d);
  const double* mu = packed;
  const double* inv_l = packed + M * kp;  // (i, j <= i) at row i (i + 1) / 2 + j
  const double* log_weight = packed + (M + M * (M + 1) / 2) * kp;
  const auto half = hn::Set(d, 0.5);
  auto vmax = hn::Set(d, kNegInf);
  for (std::size_t k = 0; k < kp; k += n) {
    // z = L^-1 (x - mu_k), q = ||z||^2.
    const auto d0 = hn::Sub(hn::Set(d, x[0]), hn::LoadU(d, mu + k));
    const auto d1 = hn::Sub(hn::Set(d, x[1]), hn::LoadU(d, mu + kp + k));
    const auto z0 = hn::Mul(hn::LoadU(d, inv_l + k), d0);
    const auto z1 =
        hn::MulAdd(hn::LoadU(d, inv_l + kp + k), d0, hn::Mul(hn::LoadU(d, inv_l + 2 * kp + k), d1));
    auto q = hn::MulAdd(z0, z0, hn::Mul(z1, z1));
    if constexpr (M == 3) {
      const auto d2 = hn::Sub(hn::Set(d, x[2]), hn::LoadU(d, mu + 2 * kp + k));
      const auto z2 = hn::MulAdd(hn::LoadU(d, inv_l + 3 * kp + k), d0,
                                 hn::MulAdd(hn::LoadU(d, inv_l + 4 * kp + k), d1,
                                            hn::Mul(hn::LoadU(d, inv_l + 5 * kp + k), d2)));
      q = hn::MulAdd(z2, z2, q);
    }
    const auto v = hn::NegMulAdd(half, q, hn::LoadU(d, log_weight + k));
    hn::StoreU(v, d, lg + k);
    vmax = hn::Max(vmax, v);
  }
  return hn::GetLane(hn::MaxOfLanes(d, vmax));
}

// exp(lg_k - max), 0 below the underflow.
template <class V>
HWY_INLINE V Weight(Tag d, V shifted) {
  return hn::IfThenZeroElse(hn::Lt(shifted, hn::Set(d, kUnderflow)), hn::Exp(d, shifted));
}

template <int M>
double WeightsM(const double* HWY_RESTRICT packed, std::size_t kp, const double* HWY_RESTRICT x,
                double* HWY_RESTRICT lg, double* HWY_RESTRICT w) {
  const double max_log = LogWeights<M>(packed, kp, x, lg);
  if (!(max_log > kNegInf)) return 0.0;
  const Tag d;
  const std::size_t n = hn::Lanes(d);
  const auto shift = hn::Set(d, max_log);
  auto sum = hn::Zero(d);
  for (std::size_t k = 0; k < kp; k += n) {
    const auto wk = Weight(d, hn::Sub(hn::LoadU(d, lg + k), shift));
    hn::StoreU(wk, d, w + k);
    sum = hn::Add(sum, wk);
  }
  return hn::GetLane(hn::SumOfLanes(d, sum));
}

template <int M>
bool EvaluateM(const double* HWY_RESTRICT packed, std::size_t kp, const double* HWY_RESTRICT x,
               double* HWY_RESTRICT lg, double* HWY_RESTRICT out) {
  const double max_log = LogWeights<M>(packed, kp, x, lg);
  if (!(max_log > kNegInf)) return false;
  const Tag d;
  const std::size_t n = hn::Lanes(d);
  const double* a = packed + (M + M * (M + 1) / 2 + 1) * kp;  // A_ij at row i + j M
  const double* b = a + static_cast<std::size_t>(M * M) * kp;
  const auto shift = hn::Set(d, max_log);
  const auto x0 = hn::Set(d, x[0]);
  const auto x1 = hn::Set(d, x[1]);
  const auto x2 = hn::Set(d, M == 3 ? x[2] : 0.0);
  auto sum = hn::Zero(d);
  auto acc0 = hn::Zero(d);
  auto acc1 = hn::Zero(d);
  auto acc2 = hn::Zero(d);
  for (std::size_t k = 0; k < kp; k += n) {
    const auto wk = Weight(d, hn::Sub(hn::LoadU(d, lg + k), shift));
    sum = hn::Add(sum, wk);
    // Row i of each component's A_k x + b_k, summed as the scalar path does: b_i + A_i0 x_0 + ...
    const auto affine = [&](int i) {
      auto s = hn::MulAdd(hn::LoadU(d, a + i * kp + k), x0, hn::LoadU(d, b + i * kp + k));
      s = hn::MulAdd(hn::LoadU(d, a + (i + M) * kp + k), x1, s);
      if constexpr (M == 3) s = hn::MulAdd(hn::LoadU(d, a + (i + 2 * M) * kp + k), x2, s);
      return s;
    };
    acc0 = hn::MulAdd(wk, affine(0), acc0);
    acc1 = hn::MulAdd(wk, affine(1), acc1);
    if constexpr (M == 3) acc2 = hn::MulAdd(wk, affine(2), acc2);
  }
  const double total = hn::GetLane(hn::SumOfLanes(d, sum));
  out[0] = hn::GetLane(hn::SumOfLanes(d, acc0)) / total;
  out[1] = hn::GetLane(hn::SumOfLanes(d, acc1)) / total;
  if constexpr (M == 3) out[2] = hn::GetLane(hn::SumOfLanes(d, acc2)) / total;
  return true;
}

double Weights(int m, const double* HWY_RESTRICT packed, std::size_t kp,
               const double* HWY_RESTRICT x, double* HWY_RESTRICT lg, double* HWY_RESTRICT w) {
  return m == 2 ? WeightsM<2>(packed, kp, x, lg, w) : WeightsM<3>(packed, kp, x, lg, w);
}

bool Evaluate(int m, const double* HWY_RESTRICT packed, std::size_t kp,
              const double* HWY_RESTRICT x, double* HWY_RESTRICT lg, double* HWY_RESTRICT out) {
  return m == 2 ? EvaluateM<2>(packed, kp, x, lg, out) : EvaluateM<3>(packed, kp, x, lg, out);
}

}  // namespace attractor::core::internal::HWY_NAMESPACE
HWY_AFTER_NAMESPACE();

#if HWY_ONCE
namespace attractor::core::internal {

HWY_EXPORT(Weights);
HWY_EXPORT(Evaluate);

double PackedWeights(int m, const double* packed, std::size_t padded, const double* x, double* lg,
                     double* w) noexcept {
  return HWY_DYNAMIC_DISPATCH(Weights)(m, packed, padded, x, lg, w);
}

bool PackedEvaluate(int m, const double* packed, std::size_t padded, const double* x, double* lg,
                    double* out) noexcept {
  return HWY_DYNAMIC_DISPATCH(Evaluate)(m, packed, padded, x, lg, out);
}

}  // namespace attractor::core::internal
#endif  // HWY_ONCE
