#pragma once
/// @file pipeline.hpp
/// The offline learning pipeline: demonstrations -> attractor and alignment -> mixture
/// (PC-GMM, EM or CRP) -> A_k, b_k (O1, O2 or O3 through Ipopt) -> stability check -> metrics.
/// The command line and the daemon both learn through FitModel, so the same inputs and seed give
/// the same model everywhere.

#include <Eigen/Core>
#include <optional>
#include <string>
#include <vector>

#include "attractor/learning/clustering.hpp"
#include "attractor/learning/metrics.hpp"
#include "attractor/learning/optimize.hpp"
#include "attractor/learning/stop.hpp"
#include "attractor/model/demonstrations.hpp"
#include "attractor/model/lpvds.hpp"
#include "attractor/model/model_io.hpp"

namespace attractor::core {

struct FitOptions {
  /// The mixture: method, data budget, the method's options and the seed (Cluster()). The
  /// clustering sees the budget's points; the optimizer fits every point.
  ClusteringOptions clustering;
  /// The A_k solve. Unless optimize.stability_margin is set, its margin is resolved
  /// (ResolveStabilityMargin) on the points fitted: the aligned, sub-sampled demonstrations.
  OptimizeOptions optimize;
  /// Train on every subsample-th sample (and the last) of each demonstration. >= 1. The data
  /// budget makes this unnecessary for the clustering; it still thins what the optimizer fits.
  int subsample = 1;
  /// The attractor x*; unset = the mean of the demonstrations' final points.
  std::optional<Eigen::VectorXd> attractor;
  /// Translate each demonstration so that it ends exactly at x* before learning.
  bool align_endpoints = true;
  /// Compute the metrics on the (full-resolution, aligned) training demonstrations.
  bool compute_train_metrics = true;
  MetricsOptions metrics;
  /// Stops the fit early (a raised flag, a time budget): it then fails with
  /// FitSummary::stopped set. Default: never.
  StopToken stop;
  /// Told of the progress of the clustering, the solver and the metrics (stop.hpp). Default:
  /// none.
  ProgressFn progress;
  /// @throws InvalidArgument naming the field.
  void Validate() const;
};

enum class FitTermination {
  kStable,    ///< a model that passed its stability check
  kUnstable,  ///< the optimizer's result failed the check: never publish it
  kFailed,    ///< no model (clustering or optimization failed; see message)
};
std::string_view ToString(FitTermination termination);  ///< "stable", "unstable", "failed"

/// Something the user of a fit or an update needs to know: a cap the computation ran into, or
/// data that does not look like what the model assumes.
struct FitWarning {
  /// Stable identifier for scripts: optimizer_time_limit, optimizer_iteration_limit,
  /// optimizer_acceptable, optimizer_fallback, em_k_max, em_max_iterations, data_budget_capped,
  /// endpoints_differ, starts_at_attractor, reproduction_left_data, not_converged,
  /// batch_unlike_model.
  std::string code;
  std::string message;  ///< What happened, with the figures, and what to do.
  /// A cap (a solver limit, EM's largest K or its iteration limit): the result is usable (a
  /// model is still checked stable) but not what the method would give without the cap. Callers
  /// treat it as a failure unless best effort was asked for.
  bool cap = false;
};

/// The warnings of an optimizer's and a clustering's summaries (codes optimizer_*, em_*,
/// data_budget_capped). `clustering` gives the caps (EM's k_max, the data budget's max_points).
std::vector<FitWarning> SolveWarnings(const OptimizeSummary& optimize,
                                      const ClusterSummary& cluster,
                                      const ClusteringOptions& clustering);

/// The warnings of metrics: reproductions that left the data's region (reproduction_left_data)
/// or did not converge (not_converged).
std::vector<FitWarning> MetricsWarnings(const Metrics& metrics);

/// The warnings of a batch unlike its model: in other units or elsewhere (batch_other_units,
/// BatchResemblance::other_units), another motion (batch_unlike_model, ::unlike); none when it
/// looks like the model's motion.
std::vector<FitWarning> ResemblanceWarnings(const BatchResemblance& resemblance);

/// "the <what>'s extent is E, the model's F (R times...): is it in other units ...": the reason
/// of batch_other_units (what = "batch") and of eval's data_other_units (what = "data").
std::string OtherUnitsText(const BatchResemblance& resemblance, std::string_view what);

/// Whether any of the warnings is a cap.
bool AnyCap(const std::vector<FitWarning>& warnings);

struct FitSummary {
  FitTermination termination = FitTermination::kFailed;
  std::string message;
  /// Why the fit was stopped early (StopToken::reason()), "" when it ran to its end.
  std::string stopped;
  ClusterSummary cluster;
  OptimizeSummary optimize;
  StabilityReport stability;
  /// Present when FitOptions::compute_train_metrics.
  std::optional<Metrics> train;
  /// Caps hit and doubts about the data (FitWarning), in the order found.
  std::vector<FitWarning> warnings;
  int n_demos = 0;
  int n_points = 0;            ///< points fitted by the optimizer (after sub-sampling)
  int n_points_clustered = 0;  ///< points the clustering saw (the data budget's)
  double seconds_cluster = 0.0;
  double seconds_optimize = 0.0;
  double seconds_metrics = 0.0;
  double seconds_total = 0.0;
};

struct FitResult {
  LpvDsParameters parameters;
  /// The points fitted (aligned, sub-sampled, flattened) and, per point, its component; the
  /// indices of those the clustering saw (the data budget's), increasing.
  PointSet points;
  std::vector<int> labels;
  std::vector<int> clustered;
  /// The demonstrations as learned from: aligned to x* when align_endpoints, full resolution.
  Demonstrations aligned;
  FitSummary summary;
};

/// The model file of a fit: its parameters and the metadata FitModel knows (method, variant
/// used, seed, the points behind the mixture, the data budget's spacing, training metrics and
/// fit time). Skill, version and creation time are the caller's.
ModelFile ModelFileFromFit(const FitResult& fit, const FitOptions& options);

/// Learns a model from demonstrations. Expected failures (unstable, solver failure) are in the
/// summary; bad input throws InvalidArgument.
FitResult FitModel(const Demonstrations& demos, const FitOptions& options = {});

}  // namespace attractor::core
