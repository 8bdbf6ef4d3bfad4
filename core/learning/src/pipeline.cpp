#include "attractor/learning/pipeline.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>

#include "attractor/model/error.hpp"
#include "attractor/model/format.hpp"
#include "stop_internal.hpp"
#include "subspace_internal.hpp"

namespace attractor::core {

namespace {

// Final points farther than this fraction of the extent from x* mean the demonstrations end at
// different points: a single-attractor model pulls them all to x*.
constexpr double kEndpointSpread = 0.05;

// "3,5,9".
std::string JoinIds(const std::vector<int>& list) {
  std::string text;
  for (const int id : list) {
    if (!text.empty()) text += ',';
    text += std::to_string(id);
  }
  return text;
}

// The warnings that need the data: ends apart, starts at x*, and the train metrics' verdicts.
void AddDataWarnings(const Demonstrations& demos, const Eigen::VectorXd& attractor,
                     const FitSummary& s, std::vector<FitWarning>* out) {
  const double extent = demos.Extent();
  double farthest = 0.0;
  int farthest_id = -1;
  for (const Trajectory& t : demos.trajectories()) {
    const double d = (t.position.col(t.size() - 1) - attractor).norm();
    if (d > farthest) {
      farthest = d;
      farthest_id = t.id;
    }
  }
  if (extent > 0.0 && farthest > kEndpointSpread * extent) {
    out->push_back({"endpoints_differ",
                    "the demonstrations end at different points: demo " +
                        std::to_string(farthest_id) + " ends " + FormatNumber(farthest) +
                        " from x* (" + FormatNumber(100.0 * farthest / extent) +
                        " % of the data's extent; more than " +
                        FormatNumber(100.0 * kEndpointSpread) +
                        " % is flagged). The model has one attractor, at the mean end point, and "
                        "each demonstration was moved to end there: fit demonstrations of "
                        "different targets as separate skills",
                    false});
  }
  if (!s.train) return;
  const Metrics& m = *s.train;
  std::vector<int> at_start;
  for (const Trajectory& t : demos.trajectories()) {
    if ((t.position.col(0) - attractor).norm() <= m.tolerance) at_start.push_back(t.id);
  }
  if (!at_start.empty()) {
    out->push_back({"starts_at_attractor",
                    "demo(s) " + JoinIds(at_start) + " start within the tolerance " +
                        FormatNumber(m.tolerance) +
                        " of x*: their reproductions take no step, so their DTWD says nothing",
                    false});
  }
  for (FitWarning& w : MetricsWarnings(m)) out->push_back(std::move(w));
}

}  // namespace

std::vector<FitWarning> SolveWarnings(const OptimizeSummary& optimize,
                                      const ClusterSummary& cluster,
                                      const ClusteringOptions& clustering) {
  std::vector<FitWarning> out;
  if (cluster.method == ClusterMethod::kEm && !cluster.bic.empty() &&
      clustering.em.k_max > clustering.em.k_min) {
    const auto best =
        std::min_element(cluster.bic.begin(), cluster.bic.end()) - cluster.bic.begin();
    if (best + 1 == static_cast<std::ptrdiff_t>(cluster.bic.size())) {
      out.push_back({"em_k_max",
                     "EM's BIC chose K = " + std::to_string(clustering.em.k_max) +
                         ", the largest K it tries (k_max): the data may need more components; "
                         "raise k_max, or use the default PC-GMM, which has no K to choose",
                     true});
    }
  }
  if (cluster.termination == ClusterTermination::kMaxIterations) {
    out.push_back({"em_max_iterations",
                   "EM stopped at its iteration limit (max_iterations) without converging", true});
  }
  if (cluster.budget_capped) {
    out.push_back({"data_budget_capped",
                   "the data budget clustered " + std::to_string(cluster.n_points) + " of " +
                       std::to_string(cluster.n_input_points) +
                       " points: max_points widened the spacing to " +
                       FormatNumber(cluster.budget_spacing) +
                       " (the optimizer still fits every point)",
                   false});
  }
  if (optimize.solver_status == "Time_Limit_Exceeded") {
    out.push_back({"optimizer_time_limit",
                   "the optimizer reached its time limit and returned its best stable iterate so "
                   "far (Ipopt " +
                       optimize.solver_status + " after " + std::to_string(optimize.iterations) +
                       " iterations): raise the time limit for the optimum",
                   true});
  } else if (optimize.solver_status == "Maximum_Iterations_Exceeded") {
    out.push_back({"optimizer_iteration_limit",
                   "the optimizer reached its iteration limit (" +
                       std::to_string(optimize.iterations) +
                       " iterations) and returned its best stable iterate so far",
                   true});
  } else if (optimize.termination == OptimizeTermination::kAcceptable) {
    out.push_back({"optimizer_acceptable",
                   "the optimizer stopped at an acceptable, not an optimal, point (Ipopt " +
                       optimize.solver_status + "): " + optimize.message,
                   false});
  }
  if (optimize.termination == OptimizeTermination::kFallback) {
    out.push_back({"optimizer_fallback", optimize.message, false});
  }
  return out;
}

std::string OtherUnitsText(const BatchResemblance& r, std::string_view what) {
  const auto g3 = [](double v) {  // three significant digits: the scale is what matters
    char buf[32];
    std::snprintf(buf, sizeof buf, "%.3g", v);
    return std::string(buf);
  };
  std::string text = "the " + std::string(what) + "'s extent is " + g3(r.batch_extent) +
                     ", the model's " + g3(r.model_extent) + " (" + g3(r.extent_ratio) + " times";
  text += r.far_outside_fraction > kOtherUnitsFarFraction
              ? "; " + g3(100.0 * r.far_outside_fraction) +
                    " % of its points lie farther than the model's extent from its region)"
              : ")";
  text += ": is it in other units (millimetres against metres)? More than " +
          FormatNumber(kOtherUnitsRatio) + " times either way, or more than " +
          FormatNumber(100.0 * kOtherUnitsFarFraction) +
          " % of the points far outside, is "
          "another unit's";
  return text;
}

std::vector<FitWarning> ResemblanceWarnings(const BatchResemblance& r) {
  std::vector<FitWarning> out;
  if (r.other_units) out.push_back({"batch_other_units", OtherUnitsText(r, "batch"), false});
  if (!r.unlike) return out;
  out.push_back(
      {"batch_unlike_model",
       "the batch does not look like the motion the model learned: the model's direction "
       "error on it is e_dot = " +
           FormatNumber(r.e_dot) + " (above " +
           FormatNumber(r.outside_fraction > kUnlikeOutsideFraction ? kUnlikeEDotWhenOutside
                                                                    : kUnlikeEDot) +
           ") and " + FormatNumber(100.0 * r.outside_fraction) +
           " % of its points lie outside every component's " +
           FormatNumber(100.0 * kResemblanceCoverage) + " % ellipsoid: is it another skill's?",
       false});
  return out;
}

std::vector<FitWarning> MetricsWarnings(const Metrics& m) {
  std::vector<FitWarning> out;
  if (!m.left_region.empty()) {
    out.push_back(
        {"reproduction_left_data",
         "the reproduction of demo(s) " + JoinIds(m.left_region) +
             " left the data's region (its bounding box grown by " +
             FormatNumber(100.0 * kDataRegionMargin) +
             " % of the extent): the model is extrapolating there; more demonstrations that "
             "cover that region help",
         false});
  }
  if (m.converged_fraction < 1.0) {
    const int n = static_cast<int>(std::lround((1.0 - m.converged_fraction) * m.n_trajectories));
    out.push_back({"not_converged",
                   std::to_string(n) + " of " + std::to_string(m.n_trajectories) +
                       " reproductions did not come within the tolerance " +
                       FormatNumber(m.tolerance) + " of x* (largest final distance " +
                       FormatNumber(m.max_final_distance) + ")",
                   false});
  }
  return out;
}

bool AnyCap(const std::vector<FitWarning>& warnings) {
  return std::any_of(warnings.begin(), warnings.end(), [](const FitWarning& w) { return w.cap; });
}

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
  m.n_points_fitted = static_cast<std::uint64_t>(fit.summary.n_points);
  if (fit.summary.cluster.budget_spacing > 0.0) {
    m.clustering_spacing = fit.summary.cluster.budget_spacing;
  }
  m.metrics.fit_time_s = fit.summary.seconds_cluster + fit.summary.seconds_optimize;
  if (fit.summary.train) {
    m.metrics.rmse = fit.summary.train->rmse;
    m.metrics.e_dot = fit.summary.train->e_dot;
    m.metrics.dtwd = fit.summary.train->dtwd;
    m.metrics.dtwd_per_sample = fit.summary.train->dtwd_per_sample;
    m.metrics.converged_fraction = fit.summary.train->converged_fraction;
    m.metrics.max_final_distance = fit.summary.train->max_final_distance;
    m.metrics.extent = fit.summary.train->extent;
    m.metrics.tolerance = fit.summary.train->tolerance;
  }
  return file;
}

namespace {

// The fit into `result`; throws internal::StopRequested at a check point when asked to stop.
// Demonstrations with still axes (or moving along fewer directions than M) are fitted on the
// directions that move and lifted back (FitOnMovingSubspace).
void FitUntilStopped(const Demonstrations& demos, const FitOptions& options,
                     std::chrono::steady_clock::time_point t0, FitResult& result);
// The fit of demonstrations that move along every direction.
void FitEveryAxis(const Demonstrations& demos, const FitOptions& options,
                  std::chrono::steady_clock::time_point t0, FitResult& result);

}  // namespace

FitResult FitModel(const Demonstrations& demos, const FitOptions& options) {
  const auto t0 = std::chrono::steady_clock::now();
  options.Validate();
  const internal::StopScope scope(options.stop);
  const internal::ProgressScope progress(&options.progress);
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
  const internal::MovingSubspace sub = internal::FindMovingSubspace(demos);
  if (!sub.reduced()) {
    FitEveryAxis(demos, options, t0, result);
    return;
  }
  // Learned where the motion moves, then lifted: still directions are held at x*.
  FitOptions reduced_options = options;
  if (options.attractor) reduced_options.attractor = sub.Reduce(*options.attractor);
  FitResult reduced;
  FitEveryAxis(sub.Reduce(demos), reduced_options, t0, reduced);
  result.summary = reduced.summary;
  result.labels = reduced.labels;
  result.clustered = reduced.clustered;
  const Eigen::VectorXd attractor =
      options.attractor ? *options.attractor : demos.EstimateAttractor();
  result.aligned = options.align_endpoints ? demos.AlignEndpoints(attractor) : demos;
  result.points =
      Flatten(options.subsample > 1 ? result.aligned.Subsample(options.subsample) : result.aligned);
  FitSummary& s = result.summary;
  s.warnings.insert(s.warnings.begin(), FitWarning{"still_axes", sub.Describe(), false});
  if (s.termination == FitTermination::kFailed) return;
  result.parameters = sub.Lift(reduced.parameters, attractor);
  s.stability = CheckStability(result.parameters);
  if (!s.stability.stable) {
    s.termination = FitTermination::kUnstable;
    s.message = "stability check failed: " + s.stability.message;
  }
}

void FitEveryAxis(const Demonstrations& demos, const FitOptions& options,
                  std::chrono::steady_clock::time_point t0, FitResult& result) {
  const int m = demos.dim();
  Eigen::VectorXd attractor = options.attractor ? *options.attractor : demos.EstimateAttractor();
  ATTRACTOR_THROW_UNLESS(attractor.size() == m, "FitOptions.attractor has size " +
                                                    std::to_string(attractor.size()) +
                                                    ", expected M = " + std::to_string(m));
  result.aligned = options.align_endpoints ? demos.AlignEndpoints(attractor) : demos;
  internal::CheckStop();  // each O(N) copy of a large batch is a unit of work
  FitSummary& s = result.summary;
  s.n_demos = demos.size();
  const PointSet points =
      Flatten(options.subsample > 1 ? result.aligned.Subsample(options.subsample) : result.aligned);
  internal::CheckStop();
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
  if (s.termination != FitTermination::kFailed) {
    s.warnings = SolveWarnings(s.optimize, s.cluster, options.clustering);
    AddDataWarnings(demos, attractor, s, &s.warnings);
  }
  const auto t3 = std::chrono::steady_clock::now();
  s.seconds_metrics = SecondsBetween(t2, t3);
  s.seconds_total = SecondsBetween(t0, t3);
}

}  // namespace

}  // namespace attractor::core
