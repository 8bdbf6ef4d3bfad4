#include "attractor/learning/metrics.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <sstream>
#include <string>
#include <utility>

#include "attractor/learning/gaussian.hpp"
#include "attractor/model/error.hpp"
#include "attractor/model/format.hpp"
#include "stop_internal.hpp"

namespace attractor::core {
namespace {
// Running sums behind VelocityErrors, so that several trajectories pool their points.
struct VelocitySums {
  double norm_sum = 0.0;
  double cosine_sum = 0.0;
  int n_points = 0;
  int n_cosine = 0;

  void Add(const LpvDs& model, const Eigen::MatrixXd& position, const Eigen::MatrixXd& velocity,
           double min_speed) {
    LpvDsWorkspace ws(model);
    Eigen::VectorXd f(model.dim());
    for (Eigen::Index n = 0; n < position.cols(); ++n) {
      model.Evaluate(position.col(n), ws, f);
      const auto v = velocity.col(n);
      norm_sum += (v - f).norm();
      ++n_points;
      const double speed = v.norm();
      const double predicted = f.norm();
      if (speed <= min_speed || predicted <= min_speed) continue;
      const double cosine = std::clamp(f.dot(v) / (speed * predicted), -1.0, 1.0);
      cosine_sum += std::abs(1.0 - cosine);
      ++n_cosine;
    }
  }

  VelocityErrors Result() const {
    VelocityErrors out;
    out.n_points = n_points;
    out.n_skipped = n_points - n_cosine;
    out.rmse = n_points > 0 ? norm_sum / n_points : 0.0;
    out.e_dot = n_cosine > 0 ? cosine_sum / n_cosine : 0.0;
    return out;
  }
};

void CheckPointMatrices(const LpvDs& model, const Eigen::MatrixXd& position,
                        const Eigen::MatrixXd& velocity, const std::string& where) {
  ATTRACTOR_THROW_UNLESS(position.rows() == model.dim(),
                         where + "position has " + std::to_string(position.rows()) +
                             " rows, expected M = " + std::to_string(model.dim()));
  ATTRACTOR_THROW_UNLESS(velocity.rows() == position.rows() && velocity.cols() == position.cols(),
                         where + "velocity is " + std::to_string(velocity.rows()) + "x" +
                             std::to_string(velocity.cols()) + ", expected " +
                             std::to_string(position.rows()) + "x" +
                             std::to_string(position.cols()) + " (the shape of position)");
  ATTRACTOR_THROW_UNLESS(position.allFinite(), where + "position has a non-finite entry");
  ATTRACTOR_THROW_UNLESS(velocity.allFinite(), where + "velocity has a non-finite entry");
}

}  // namespace

std::string_view ToString(Integrator integrator) {
  switch (integrator) {
    case Integrator::kEuler:
      return "euler";
    case Integrator::kRk4:
      return "rk4";
  }
  return "unknown";
}

std::string_view ToString(SimulationTermination termination) {
  switch (termination) {
    case SimulationTermination::kConverged:
      return "converged";
    case SimulationTermination::kMaxSteps:
      return "max_steps";
    case SimulationTermination::kNonFinite:
      return "non_finite";
  }
  return "unknown";
}

void SimulationOptions::Validate() const {
  ATTRACTOR_THROW_UNLESS(std::isfinite(dt) && dt > 0.0,
                         "SimulationOptions.dt = " + FormatNumber(dt) + ": must be finite and > 0");
  ATTRACTOR_THROW_UNLESS(
      std::isfinite(tolerance) && tolerance > 0.0,
      "SimulationOptions.tolerance = " + FormatNumber(tolerance) + ": must be finite and > 0");
  ATTRACTOR_THROW_UNLESS(max_steps >= 1, "SimulationOptions.max_steps = " +
                                             std::to_string(max_steps) + ": must be >= 1");
  ATTRACTOR_THROW_UNLESS(
      integrator == Integrator::kEuler || integrator == Integrator::kRk4,
      "SimulationOptions.integrator = " + std::to_string(static_cast<int>(integrator)) +
          ": must be kEuler or kRk4");
}

double Extent(std::span<const Trajectory> trajectories) {
  return BoundingBox(trajectories).Diagonal();
}

double MetricsOptions::ResolveTolerance(double extent) const {
  if (tolerance) return *tolerance;
  return std::max(relative_tolerance * extent, std::numeric_limits<double>::min());
}

double MetricsOptions::ResolveMinSpeed(double extent) const {
  if (min_speed) return *min_speed;
  return relative_min_speed * extent;
}

void MetricsOptions::Validate() const {
  SimulationOptions sim = simulation;
  sim.tolerance = 1.0;  // not used (ResolveTolerance): its value is not the caller's error
  sim.Validate();
  if (tolerance) {
    ATTRACTOR_THROW_UNLESS(std::isfinite(*tolerance) && *tolerance > 0.0,
                           "MetricsOptions.tolerance = " + FormatNumber(*tolerance) +
                               ": must be finite and > 0 [position units]");
  }
  ATTRACTOR_THROW_UNLESS(
      std::isfinite(relative_tolerance) && relative_tolerance > 0.0 && relative_tolerance <= 1.0,
      "MetricsOptions.relative_tolerance = " + FormatNumber(relative_tolerance) +
          ": must be in (0, 1] (a fraction of the data's extent)");
  if (min_speed) {
    ATTRACTOR_THROW_UNLESS(
        std::isfinite(*min_speed) && *min_speed >= 0.0,
        "MetricsOptions.min_speed = " + FormatNumber(*min_speed) + ": must be finite and >= 0");
  }
  ATTRACTOR_THROW_UNLESS(
      std::isfinite(relative_min_speed) && relative_min_speed >= 0.0 && relative_min_speed <= 1.0,
      "MetricsOptions.relative_min_speed = " + FormatNumber(relative_min_speed) +
          ": must be in [0, 1]");
  ATTRACTOR_THROW_UNLESS(max_dtw_samples >= 0,
                         "MetricsOptions.max_dtw_samples = " + std::to_string(max_dtw_samples) +
                             ": must be >= 0 (0: never thinned)");
}

Reproduction Simulate(const LpvDs& model, const Eigen::VectorXd& x0,
                      const SimulationOptions& options) {
  options.Validate();
  const int m = model.dim();
  ATTRACTOR_THROW_UNLESS(x0.size() == m, "Simulate: x0 has size " + std::to_string(x0.size()) +
                                             ", expected M = " + std::to_string(m));
  ATTRACTOR_THROW_UNLESS(x0.allFinite(), "Simulate: x0 has a non-finite entry");

  const Eigen::VectorXd& target = model.parameters().attractor;
  const double dt = options.dt;
  LpvDsWorkspace ws(model);
  Eigen::VectorXd x = x0;
  Eigen::VectorXd next(m), k1(m), k2(m), k3(m), k4(m), stage(m);

  // Column-major M x T storage grown by appending one state at a time.
  std::vector<double> path;
  path.reserve(static_cast<size_t>(m) * static_cast<size_t>(std::min(options.max_steps + 1, 4096)));
  path.insert(path.end(), x.data(), x.data() + m);

  Reproduction out;
  out.dt = dt;
  double distance = (x - target).norm();
  out.termination = SimulationTermination::kMaxSteps;
  if (distance <= options.tolerance) out.termination = SimulationTermination::kConverged;

  int steps = 0;
  while (out.termination != SimulationTermination::kConverged && steps < options.max_steps) {
    if (options.integrator == Integrator::kEuler) {
      model.Evaluate(x, ws, k1);
      next = x + dt * k1;
    } else {
      model.Evaluate(x, ws, k1);
      stage = x + (0.5 * dt) * k1;
      model.Evaluate(stage, ws, k2);
      stage = x + (0.5 * dt) * k2;
      model.Evaluate(stage, ws, k3);
      stage = x + dt * k3;
      model.Evaluate(stage, ws, k4);
      next = x + (dt / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4);
    }
    if (!next.allFinite()) {
      out.termination = SimulationTermination::kNonFinite;
      break;
    }
    x.swap(next);
    ++steps;
    path.insert(path.end(), x.data(), x.data() + m);
    distance = (x - target).norm();
    if (distance <= options.tolerance) out.termination = SimulationTermination::kConverged;
  }

  out.steps = steps;
  out.converged = out.termination == SimulationTermination::kConverged;
  out.final_distance = distance;
  out.path = Eigen::Map<const Eigen::MatrixXd>(path.data(), m, steps + 1);
  return out;
}

double DtwDistance(const Eigen::MatrixXd& a, const Eigen::MatrixXd& b) {
  ATTRACTOR_THROW_UNLESS(a.rows() == b.rows(),
                         "DtwDistance: the paths have " + std::to_string(a.rows()) + " and " +
                             std::to_string(b.rows()) + " rows: both must have the same dimension");
  ATTRACTOR_THROW_UNLESS(a.rows() >= 1,
                         "DtwDistance: the paths have 0 rows: dimension must be >= 1");
  ATTRACTOR_THROW_UNLESS(a.cols() >= 1 && b.cols() >= 1,
                         "DtwDistance: the paths have " + std::to_string(a.cols()) + " and " +
                             std::to_string(b.cols()) + " points: both need at least 1");
  ATTRACTOR_THROW_UNLESS(a.allFinite() && b.allFinite(),
                         "DtwDistance: a path has a non-finite entry");

  // Rows run along the longer path, the two kept rows along the shorter one.
  const Eigen::MatrixXd& lng = a.cols() >= b.cols() ? a : b;
  const Eigen::MatrixXd& shrt = a.cols() >= b.cols() ? b : a;
  const Eigen::Index n = lng.cols();
  const Eigen::Index w = shrt.cols();
  std::vector<double> prev(static_cast<size_t>(w));
  std::vector<double> cur(static_cast<size_t>(w));

  prev[0] = (lng.col(0) - shrt.col(0)).norm();
  for (Eigen::Index j = 1; j < w; ++j) {
    prev[static_cast<size_t>(j)] =
        prev[static_cast<size_t>(j - 1)] + (lng.col(0) - shrt.col(j)).norm();
  }
  for (Eigen::Index i = 1; i < n; ++i) {
    if ((i & 1023) == 0) internal::CheckStop();  // long paths: a stop within ~1024 rows
    cur[0] = prev[0] + (lng.col(i) - shrt.col(0)).norm();
    for (Eigen::Index j = 1; j < w; ++j) {
      const size_t sj = static_cast<size_t>(j);
      const double best = std::min({prev[sj], cur[sj - 1], prev[sj - 1]});
      cur[sj] = best + (lng.col(i) - shrt.col(j)).norm();
    }
    std::swap(prev, cur);
  }
  return prev[static_cast<size_t>(w - 1)];
}

VelocityErrors ComputeVelocityErrors(const LpvDs& model, const Eigen::MatrixXd& position,
                                     const Eigen::MatrixXd& velocity, double min_speed) {
  ATTRACTOR_THROW_UNLESS(std::isfinite(min_speed) && min_speed >= 0.0,
                         "ComputeVelocityErrors: min_speed = " + FormatNumber(min_speed) +
                             ": must be finite and >= 0");
  CheckPointMatrices(model, position, velocity, "ComputeVelocityErrors: ");
  VelocitySums sums;
  sums.Add(model, position, velocity, min_speed);
  return sums.Result();
}

Metrics ComputeMetrics(const LpvDs& model, std::span<const Trajectory> trajectories,
                       const MetricsOptions& options) {
  options.Validate();
  ATTRACTOR_THROW_UNLESS(!trajectories.empty(), "ComputeMetrics: no trajectories to evaluate");
  for (size_t i = 0; i < trajectories.size(); ++i) {
    const Trajectory& t = trajectories[i];
    const std::string where =
        "ComputeMetrics: trajectory " + std::to_string(i) + " (id " + std::to_string(t.id) + ") ";
    ATTRACTOR_THROW_UNLESS(t.position.cols() >= 1, where + "position has no samples");
    CheckPointMatrices(model, t.position, t.velocity, where);
  }

  Metrics out;
  out.n_trajectories = static_cast<int>(trajectories.size());
  const PositionBox box = BoundingBox(trajectories);
  out.extent = box.Diagonal();
  out.tolerance = options.ResolveTolerance(out.extent);
  out.min_speed = options.ResolveMinSpeed(out.extent);
  SimulationOptions simulation = options.simulation;
  simulation.tolerance = out.tolerance;
  // The data's region: the bounding box grown by a margin on every side.
  const Eigen::VectorXd lo = box.lo.array() - kDataRegionMargin * out.extent;
  const Eigen::VectorXd hi = box.hi.array() + kDataRegionMargin * out.extent;
  VelocitySums sums;
  double dtw_sum = 0.0;
  double dtw_per_sample_sum = 0.0;
  int converged = 0;
  for (const Trajectory& t : trajectories) {
    internal::CheckStop();
    internal::ReportProgress("metrics", static_cast<std::int64_t>(out.dtw.size()),
                             out.n_trajectories);
    sums.Add(model, t.position, t.velocity, out.min_speed);
    Reproduction r = Simulate(model, t.position.col(0), simulation);
    const Eigen::Index samples = t.position.cols();
    double d = 0.0;
    if (options.max_dtw_samples > 0 && samples > options.max_dtw_samples) {
      // Every k-th sample and the last; the distance scaled to the sum it stands for.
      const Eigen::Index k = (samples + options.max_dtw_samples - 1) / options.max_dtw_samples;
      const Eigen::Index used = (samples - 1) / k + 1 + ((samples - 1) % k != 0 ? 1 : 0);
      Eigen::MatrixXd thinned(t.position.rows(), used);
      for (Eigen::Index i = 0; i * k < samples; ++i) thinned.col(i) = t.position.col(i * k);
      thinned.col(used - 1) = t.position.col(samples - 1);
      const double reps = static_cast<double>(r.path.cols());
      d = DtwDistance(thinned, r.path) * std::max(static_cast<double>(samples), reps) /
          std::max(static_cast<double>(used), reps);
    } else {
      d = DtwDistance(t.position, r.path);
    }
    out.dtw.push_back(d);
    dtw_sum += d;
    dtw_per_sample_sum += d / static_cast<double>(std::max(samples, r.path.cols()));
    if (r.converged) ++converged;
    if ((r.path.rowwise().minCoeff() - lo).minCoeff() < 0.0 ||
        (hi - r.path.rowwise().maxCoeff()).minCoeff() < 0.0) {
      out.left_region.push_back(t.id);
    }
    out.max_final_distance = std::max(out.max_final_distance, r.final_distance);
    if (options.keep_reproductions) out.reproductions.push_back(std::move(r));
  }
  const VelocityErrors errors = sums.Result();
  out.rmse = errors.rmse;
  out.e_dot = errors.e_dot;
  out.n_points = errors.n_points;
  out.n_skipped = errors.n_skipped;
  out.dtwd = dtw_sum / out.n_trajectories;
  out.dtwd_per_sample = dtw_per_sample_sum / out.n_trajectories;
  out.converged_fraction = static_cast<double>(converged) / out.n_trajectories;
  return out;
}

Metrics ComputeMetrics(const LpvDs& model, const Demonstrations& demos,
                       const MetricsOptions& options) {
  return ComputeMetrics(model, std::span<const Trajectory>(demos.trajectories()), options);
}

double ChiSquareQuantile(int k, double p) {
  ATTRACTOR_THROW_UNLESS(k >= 1, "ChiSquareQuantile: k = " + std::to_string(k) + ": must be >= 1");
  ATTRACTOR_THROW_UNLESS(p > 0.0 && p < 1.0,
                         "ChiSquareQuantile: p = " + FormatNumber(p) + ": must be in (0, 1)");
  // The standard normal quantile z_p by bisection on Phi(z) = erfc(-z / sqrt 2) / 2.
  double lo = -40.0;
  double hi = 40.0;
  for (int i = 0; i < 200 && hi - lo > 1e-12; ++i) {
    const double mid = 0.5 * (lo + hi);
    (0.5 * std::erfc(-mid / std::sqrt(2.0)) < p ? lo : hi) = mid;
  }
  const double z = 0.5 * (lo + hi);
  // Wilson-Hilferty: (X / k)^(1/3) is nearly normal with mean 1 - 2 / (9k), variance 2 / (9k).
  const double v = 2.0 / (9.0 * k);
  const double c = 1.0 - v + z * std::sqrt(v);
  return k * std::max(0.0, c * c * c);
}

BatchResemblance CompareWithModel(const LpvDs& model, const Demonstrations& batch,
                                  std::optional<double> model_extent) {
  ATTRACTOR_THROW_UNLESS(!batch.empty(), "CompareWithModel: the batch has no demonstration");
  ATTRACTOR_THROW_UNLESS(batch.dim() == model.dim(), "CompareWithModel: the batch has dimension " +
                                                         std::to_string(batch.dim()) +
                                                         ", the model " +
                                                         std::to_string(model.dim()));
  const MetricsOptions defaults;
  const double min_speed = defaults.ResolveMinSpeed(batch.Extent());
  VelocitySums sums;
  const Mixture& mixture = model.parameters().mixture;
  std::vector<GaussianDensity> components;
  components.reserve(static_cast<size_t>(mixture.size()));
  for (int k = 0; k < mixture.size(); ++k) {
    components.emplace_back(mixture.means[static_cast<size_t>(k)],
                            mixture.covariances[static_cast<size_t>(k)]);
  }
  const double limit = ChiSquareQuantile(model.dim(), kResemblanceCoverage);
  int outside = 0;
  for (const Trajectory& t : batch.trajectories()) {
    sums.Add(model, t.position, t.velocity, min_speed);
    for (Eigen::Index n = 0; n < t.position.cols(); ++n) {
      const auto x = t.position.col(n);
      const bool covered =
          std::any_of(components.begin(), components.end(),
                      [&](const GaussianDensity& g) { return g.Mahalanobis2(x) <= limit; });
      if (!covered) ++outside;
    }
  }
  const VelocityErrors errors = sums.Result();
  BatchResemblance out;
  out.e_dot = errors.e_dot;
  out.n_points = errors.n_points;
  out.outside_fraction =
      out.n_points > 0 ? static_cast<double>(outside) / static_cast<double>(out.n_points) : 0.0;
  out.unlike = out.e_dot > kUnlikeEDot || (out.e_dot > kUnlikeEDotWhenOutside &&
                                           out.outside_fraction > kUnlikeOutsideFraction);
  // The units: the batch's extent against the model's, and how far outside its region it lies.
  const LpvDsParameters& p = model.parameters();
  Eigen::VectorXd lo = p.attractor;
  Eigen::VectorXd hi = p.attractor;
  for (int k = 0; k < mixture.size(); ++k) {
    const auto sk = static_cast<size_t>(k);
    const Eigen::VectorXd sd = mixture.covariances[sk].diagonal().cwiseSqrt();
    lo = lo.cwiseMin(mixture.means[sk] - 3.0 * sd);
    hi = hi.cwiseMax(mixture.means[sk] + 3.0 * sd);
  }
  out.batch_extent = batch.Extent();
  out.model_extent = model_extent && *model_extent > 0.0 && std::isfinite(*model_extent)
                         ? *model_extent
                         : (hi - lo).norm();
  out.extent_ratio = out.model_extent > 0.0 ? out.batch_extent / out.model_extent : 1.0;
  int far = 0;
  int points = 0;
  for (const Trajectory& t : batch.trajectories()) {
    for (Eigen::Index n = 0; n < t.position.cols(); ++n) {
      const Eigen::VectorXd x = t.position.col(n);
      const double distance = (x - x.cwiseMax(lo).cwiseMin(hi)).norm();  // to the region's box
      far += distance > out.model_extent ? 1 : 0;
      ++points;
    }
  }
  out.far_outside_fraction = points > 0 ? static_cast<double>(far) / points : 0.0;
  out.other_units = out.extent_ratio > kOtherUnitsRatio ||
                    out.extent_ratio < 1.0 / kOtherUnitsRatio ||
                    out.far_outside_fraction > kOtherUnitsFarFraction;
  return out;
}

}  // namespace attractor::core
