#include "attractor/core/pipeline.hpp"

#include <chrono>
#include <cmath>

#include "attractor/core/error.hpp"
#include "attractor/core/format.hpp"
#include "stop_internal.hpp"

namespace attractor::core {

namespace {}  // namespace

std::string_view ToString(FitTermination termination) {
  switch (termination) {
    case FitTermination::kStable:
      return "stable";
    case FitTermination::kUnstable:
      return "unstable";
    case FitTermination::kFailed:
      return "failed";
  }
  return "unknown";
}

void FitOptions::Validate() const {
  ATTRACTOR_THROW_UNLESS(subsample >= 1,
                         "FitOptions.subsample = " + std::to_string(subsample) + ": must be >= 1");
  if (attractor) {
    ATTRACTOR_THROW_UNLESS(attractor->size() >= 1 && attractor->allFinite(),
                           "FitOptions.attractor: must be a finite vector of size M");
  }
  clustering.Validate();
  optimize.Validate();
  metrics.Validate();
}

ModelFile ModelFileFromFit(const FitResult& fit, const FitOptions& options) {
  ModelFile file;
  file.params = fit.parameters;
  ModelMetadata& m = file.metadata;
  m.method = options.clustering.method;
  m.variant = fit.summary.optimize.variant_used;
  m.seed = options.clustering.seed;
  m.n_points = static_cast<std::uint64_t>(fit.summary.n_points_clustered);
  if (fit.summary.cluster.budget_spacing > 0.0) {
    m.clustering_spacing = fit.summary.cluster.budget_spacing;
  }
  m.metrics.fit_time_s = fit.summary.seconds_cluster + fit.summary.seconds_optimize;
  if (fit.summary.train) {
    m.metrics.rmse = fit.summary.train->rmse;
    m.metrics.e_dot = fit.summary.train->e_dot;
    m.metrics.dtwd = fit.summary.train->dtwd;
    m.metrics.converged_fraction = fit.summary.train->converged_fraction;
    m.metrics.max_final_distance = fit.summary.train->max_final_distance;
  }
  return file;
}

namespace {

// The fit into `result`; throws internal::StopRequested at a check point when asked to stop.
void FitUntilStopped(const Demonstrations& demos, const FitOptions& options,
                     std::chrono::steady_clock::time_point t0, FitResult& result);

}  // namespace

FitResult FitModel(const Demonstrations& demos, const FitOptions& options) {
  const auto t0 = std::chrono::steady_clock::now();
  options.Validate();
  const internal::StopScope scope(options.stop);
  FitResult result;
  try {
    FitUntilStopped(demos, options, t0, result);
  } catch (const internal::StopRequested& e) {
    FitSummary& s = result.summary;
    s.termination = FitTermination::kFailed;
    s.stopped = e.what();
    s.message = std::string("stopped: ") + e.what();
    s.seconds_total = SecondsBetween(t0, std::chrono::steady_clock::now());
    result.parameters = {};
  }
  return result;
}

namespace {

void FitUntilStopped(const Demonstrations& demos, const FitOptions& options,
                     std::chrono::steady_clock::time_point t0, FitResult& result) {
  ATTRACTOR_THROW_UNLESS(!demos.empty(), "FitModel: no demonstrations");
  const int m = demos.dim();
  Eigen::VectorXd attractor = options.attractor ? *options.attractor : demos.EstimateAttractor();
  ATTRACTOR_THROW_UNLESS(attractor.size() == m, "FitOptions.attractor has size " +
                                                    std::to_string(attractor.size()) +
                                                    ", expected M = " + std::to_string(m));
  result.aligned = options.align_endpoints ? demos.AlignEndpoints(attractor) : demos;
  FitSummary& s = result.summary;
  s.n_demos = demos.size();
  const PointSet points = Flatten(result.aligned.Subsample(options.subsample));
  s.n_points = points.size();

  ClusterResult clusters = Cluster(points, options.clustering);
  s.n_points_clustered = clusters.summary.n_points;
  result.points = points;
  result.labels = clusters.labels;
  result.clustered = clusters.clustered;
  const auto t1 = std::chrono::steady_clock::now();
  s.cluster = clusters.summary;
  s.seconds_cluster = SecondsBetween(t0, t1);
  if (clusters.summary.termination == ClusterTermination::kFailed || clusters.mixture.size() == 0) {
    s.termination = FitTermination::kFailed;
    s.message = "clustering failed: " + clusters.summary.message;
    s.seconds_total = SecondsBetween(t0, t1);
    return;
  }

  OptimizeResult opt = OptimizeLpvDs(clusters.mixture, points, attractor, options.optimize);
  internal::CheckStop();  // the solver stops early when asked; its result is not a model
  const auto t2 = std::chrono::steady_clock::now();
  s.optimize = opt.summary;
  s.seconds_optimize = SecondsBetween(t1, t2);
  result.parameters = std::move(opt.parameters);
  s.stability = CheckStability(result.parameters);
  if (opt.summary.termination == OptimizeTermination::kFailed) {
    s.termination = FitTermination::kFailed;
    s.message = "optimization failed: " + opt.summary.message;
  } else if (!s.stability.stable) {
    s.termination = FitTermination::kUnstable;
    s.message = "stability check failed: " + s.stability.message;
  } else {
    s.termination = FitTermination::kStable;
    s.message = "stable model: K = " + std::to_string(result.parameters.size()) + ", " +
                std::string(ToString(result.parameters.lyapunov)) + ", margin " +
                std::to_string(result.parameters.stability_margin);
  }
  if (options.compute_train_metrics && s.termination != FitTermination::kFailed) {
    const LpvDs model(result.parameters);
    MetricsOptions mo = options.metrics;
    mo.keep_reproductions = false;
    s.train = ComputeMetrics(model, result.aligned, mo);
  }
  const auto t3 = std::chrono::steady_clock::now();
  s.seconds_metrics = SecondsBetween(t2, t3);
  s.seconds_total = SecondsBetween(t0, t3);
}

}  // namespace

}  // namespace attractor::core
