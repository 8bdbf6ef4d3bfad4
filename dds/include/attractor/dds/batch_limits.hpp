#pragma once
/// @file batch_limits.hpp
/// The daemon's limits on what it takes from the wire: batches (ingest) and imported models.
/// A plain header (no Cyclone, no generated types), for the daemon's configuration and its
/// includers; dds::FromWire (convert.hpp) applies the batch limits.

#include <cstdint>

namespace attractor::dds {

/// Size limits of an incoming batch (the daemon's ingest limits; also a guard for clients).
struct BatchLimits {
  int max_dim = 32;                                     ///< Largest M. >= 1.
  int max_trajectories = 1000;                          ///< Per batch. >= 1.
  std::int64_t max_samples_per_trajectory = 1'000'000;  ///< Largest T. >= min_samples.
  std::int64_t max_total_samples = 5'000'000;           ///< Sum of T over the batch. >= 1.
  int min_samples = 2;                                  ///< Smallest T. >= 2.
  /// Largest K of a model the daemon takes from outside (IMPORT). In [1, 100000] (the wire's).
  int max_components = 1000;
  /// Largest |eigenvalue| of an imported model's A_k [1/s]: a controller integrating the model
  /// at control period dt needs |lambda| dt well below 2 (explicit steps), so A = -1e6 I is
  /// refused although it is stable. > 0.
  double max_rate = 1000.0;
  /// @throws core::InvalidArgument naming the field, the value and the rule.
  void Validate() const;
};

}  // namespace attractor::dds
