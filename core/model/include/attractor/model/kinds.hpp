#pragma once
/// @file kinds.hpp
/// The names a model file records about how it was learned: the clustering method of its
/// mixture and the stability variant of its A_k. Declared here, with the model, so that reading
/// a model needs none of the learning code; the learning library's options use the same enums.

#include <string_view>

namespace attractor::core {

/// How the mixture was fitted (clustering.hpp).
enum class ClusterMethod { kPcgmm, kEm, kCrp };
/// "pcgmm", "em", "crp".
std::string_view ToString(ClusterMethod method);
/// @throws InvalidArgument for anything but "pcgmm", "em", "crp".
ClusterMethod ParseClusterMethod(std::string_view text);

/// The stability constraint variants of paper eq. 9 (optimize.hpp).
enum class StabilityVariant {
  kO1,  ///< QLF: A_k + A_k^T <= -eps I (convex); the model's P is the identity.
  kO2,  ///< P-QLF with P unknown, optimized jointly with the A_k (nonconvex).
  kO3,  ///< P-QLF with P estimated from the data first (EstimateLyapunovP).
};
/// "o1", "o2", "o3".
std::string_view ToString(StabilityVariant variant);
/// Accepts "o1", "o2", "o3" (case-insensitive). @throws InvalidArgument otherwise.
StabilityVariant ParseStabilityVariant(std::string_view text);

}  // namespace attractor::core
