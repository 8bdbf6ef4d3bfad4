#pragma once
/// @file pipeline.hpp
/// The offline learning pipeline: demonstrations -> attractor and alignment -> mixture
/// (PC-GMM, EM or CRP) -> A_k, b_k (O1, O2 or O3 through Ipopt) -> stability check -> metrics.
/// The command line and the daemon both learn through FitModel, so the same inputs and seed give
/// the same model everywhere.

#include <Eigen/Core>
#include <optional>
#include <string>

#include "attractor/core/clustering.hpp"
#include "attractor/core/demonstrations.hpp"
#include "attractor/core/lpvds.hpp"
#include "attractor/core/metrics.hpp"
#include "attractor/core/optimize.hpp"

namespace attractor::core {

struct FitOptions {
  ClusterMethod method = ClusterMethod::kPcgmm;
  PcgmmOptions pcgmm;
  EmOptions em;
  CrpOptions crp;
  /// The A_k solve. Unless optimize.stability_margin is set, its margin is resolved
  /// (ResolveStabilityMargin) on the points fitted: the aligned, sub-sampled demonstrations.
  OptimizeOptions optimize;
  /// Seed of the clustering (overrides the per-method options' seeds).
  std::uint64_t seed = 1;
  /// Train on every subsample-th sample (and the last) of each demonstration. >= 1.
  int subsample = 1;
  /// The attractor x*; unset = the mean of the demonstrations' final points.
  std::optional<Eigen::VectorXd> attractor;
  /// Translate each demonstration so that it ends exactly at x* before learning.
  bool align_endpoints = true;
  /// Compute the metrics on the (full-resolution, aligned) training demonstrations.
  bool compute_train_metrics = true;
  MetricsOptions metrics;
  /// @throws InvalidArgument naming the field.
  void Validate() const;
};

enum class FitTermination {
  kStable,    ///< a model that passed its stability check
  kUnstable,  ///< the optimizer's result failed the check: never publish it
  kFailed,    ///< no model (clustering or optimization failed; see message)
};
std::string_view ToString(FitTermination termination);  ///< "stable", "unstable", "failed"

struct FitSummary {
  FitTermination termination = FitTermination::kFailed;
  std::string message;
  ClusterSummary cluster;
  OptimizeSummary optimize;
  StabilityReport stability;
  /// Present when FitOptions::compute_train_metrics.
  std::optional<Metrics> train;
  int n_demos = 0;
  int n_points = 0;  ///< points clustered and fitted (after sub-sampling)
  double seconds_cluster = 0.0;
  double seconds_optimize = 0.0;
  double seconds_metrics = 0.0;
  double seconds_total = 0.0;
};

struct FitResult {
  LpvDsParameters parameters;
  /// The demonstrations as learned from: aligned to x* when align_endpoints, full resolution.
  Demonstrations aligned;
  FitSummary summary;
};

/// Learns a model from demonstrations. Expected failures (unstable, solver failure) are in the
/// summary; bad input throws InvalidArgument.
FitResult FitModel(const Demonstrations& demos, const FitOptions& options = {});

/// Clusters a point set with the method and seed of `options`.
ClusterResult ClusterPoints(const PointSet& points, const FitOptions& options);

}  // namespace attractor::core
