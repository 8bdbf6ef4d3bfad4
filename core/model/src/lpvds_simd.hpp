#pragma once
// The SIMD kernels of LpvDs::Evaluate and LpvDs::Gammas for M = 2 and 3 (lpvds_simd.cpp):
// Highway code compiled for every x86 target (SSE4, AVX2, AVX-512, and a portable baseline),
// the best one the CPU supports chosen at the first call. They read the model's components laid
// out side by side (LpvDs's packed_: one row of `padded` doubles per parameter, rows mu_i; the
// lower triangle of L^-1 row by row; log weight; A_ij column-major; b_i) and are noexcept,
// lock-free and allocation-free.

#include <cstddef>

namespace attractor::core::internal {

// The unnormalised weights w_k = exp(log_w_k - max_j log_w_j) into w (size padded; 0 below
// exp's underflow and for the padding), log_w_k = log(pi_k N(x | mu_k, Sigma_k)) + const, with
// lg as scratch (size padded). Returns sum_k w_k (>= 1), or 0 when no log weight is finite (x
// far beyond the mixture): the caller falls back to the priors. x must be finite.
double PackedWeights(int m, const double* packed, std::size_t padded, const double* x, double* lg,
                     double* w) noexcept;

// f(x) = sum_k w_k (A_k x + b_k) / sum_k w_k into out (size m). Returns false, out untouched,
// when no log weight is finite (the caller falls back). x must be finite; lg is scratch.
bool PackedEvaluate(int m, const double* packed, std::size_t padded, const double* x, double* lg,
                    double* out) noexcept;

}  // namespace attractor::core::internal
