#pragma once
/// @file metrics.hpp
/// Reproduction of motions by an LPV-DS and the accuracy metrics of the paper's section 4:
/// prediction RMSE, prediction cosine error e_dot and the dynamic time warping distance (DTWD)
/// between each demonstration and the model's reproduction from its first point.
///
/// The evaluation protocol (fixed here so that DTWD figures are comparable; quoted by the README):
///  - Reproduction: fixed-step classical Runge-Kutta 4 (RK4) integration of x_dot = f(x) from the
///    demonstration's first position, dt = 0.005 s (LASA demos are sampled every 0.002-0.009 s),
///    until ||x - x*|| <= the tolerance or 20,000 steps (100 s of simulated time; LASA demos last
///    2-9 s). The path holds x0 and every step's state: steps + 1 columns; a converged path ends at
///    its first state within tolerance. The tolerance is relative to the data: 1 % of the evaluated
///    demonstrations' extent (the diagonal of their positions' bounding box: 0.55-0.71 mm on all
///    demos of a LASA motion, whose extents are 55-71 mm; the protocol used a fixed 0.5 mm before),
///    or an absolute value the caller gives. Metrics
///    records it, so the same motion in millimetres and in metres gives the same verdicts and DTWD
///    scaled by 1000.
///  - DTW: Euclidean point cost, no window, steps (i-1,j), (i,j-1), (i-1,j-1) each of weight 1,
///    distance = accumulated cost of the optimal alignment (not normalized by the path length).
///    Neither path is resampled: the demonstration is used at the sampling it is given (pass the
///    full-resolution demonstrations, not the sub-sampled training set) and the reproduction at dt.
///  - RMSE = (1/N) sum_n ||v_n - f(x_n)|| over all N points (the paper's definition: a mean of
///    norms, not the root of a mean of squares), in position units per second.
///  - e_dot = mean over points of |1 - cos(f(x_n), v_n)|, in [0, 2]. A point with ||v_n|| or
///    ||f(x_n)|| <= min_speed (1e-8 x the extent per second, 6e-7 mm/s on a 60 mm motion) has no
///    direction: it is skipped
///    (left out of the mean, not counted as 0 or 1) and the number skipped is reported. The final
///    sample of every LASA demo has zero velocity and f(x*) = 0.
///  - DTWD = mean over demonstrations of DTW(demo positions, reproduction path).
///  - LASA splits (ALGORITHM.md section 6): demos 0-3 train, 4-6 test, metrics per split.
/// Every function here is a pure function of its arguments and thread-compatible.

#include <Eigen/Core>
#include <optional>
#include <span>
#include <string>
#include <string_view>
#include <vector>

#include "attractor/model/demonstrations.hpp"
#include "attractor/model/lpvds.hpp"
#include "attractor/model/model_io.hpp"

namespace attractor::core {

/// Fixed-step integration scheme of Simulate.
enum class Integrator {
  kEuler,  ///< Explicit Euler: one evaluation per step, first order.
  kRk4,    ///< Classical Runge-Kutta: four evaluations per step, fourth order (the default).
};
std::string_view ToString(Integrator integrator);  ///< "euler", "rk4"

/// How Simulate integrates a reproduction. Defaults are the evaluation protocol (file comment).
struct SimulationOptions {
  /// Fixed time step [s]; > 0 and finite.
  double dt = 0.005;
  /// Stop when ||x - x*|| <= tolerance [position units]; > 0 and finite. Absolute: ComputeMetrics
  /// replaces it by MetricsOptions' tolerance, resolved on the data.
  double tolerance = 0.5;
  /// Largest number of integration steps; >= 1.
  int max_steps = 20000;
  Integrator integrator = Integrator::kRk4;

  /// @throws InvalidArgument naming the field, the value and the rule.
  void Validate() const;
};

/// Why Simulate stopped.
enum class SimulationTermination {
  kConverged,  ///< Reached ||x - x*|| <= tolerance.
  kMaxSteps,   ///< Took max_steps steps without reaching the tolerance.
  kNonFinite,  ///< The state became NaN or infinite (dt too large for the model's stiffness).
};
std::string_view ToString(SimulationTermination termination);  ///< "converged", ...

/// One simulated trajectory.
struct Reproduction {
  /// M x (steps + 1) states at t = 0, dt, 2 dt, ...; column 0 is x0. On kNonFinite the
  /// non-finite state is not stored (the path ends at the last finite state).
  Eigen::MatrixXd path;
  SimulationTermination termination = SimulationTermination::kMaxSteps;
  bool converged = false;       ///< termination == kConverged.
  double final_distance = 0.0;  ///< ||path.rightCols(1) - x*|| [position units].
  int steps = 0;                ///< Integration steps taken (path.cols() - 1).
  double dt = 0.0;              ///< The step used [s].

  double duration() const { return steps * dt; }  ///< Simulated time [s].
};

/// Integrates x_dot = model(x) from x0 with a fixed step until it is within tolerance of the
/// model's attractor or the step cap. x0 inside the tolerance gives a zero-step reproduction.
/// @throws InvalidArgument when x0's size is not model.dim(), x0 is not finite or the options
/// are invalid.
Reproduction Simulate(const LpvDs& model, const Eigen::VectorXd& x0,
                      const SimulationOptions& options = {});

/// DTW distance between two paths a (M x Ta) and b (M x Tb) with the protocol's step pattern
/// (file comment): O(Ta Tb) time, O(min(Ta, Tb)) memory. Symmetric; 0 for identical paths.
/// @throws InvalidArgument when the row counts differ, either path has no column or a value
/// is not finite.
double DtwDistance(const Eigen::MatrixXd& a, const Eigen::MatrixXd& b);

/// Velocity-prediction errors at a set of points.
struct VelocityErrors {
  double rmse = 0.0;   ///< (1/N) sum ||v_n - f(x_n)|| [position units / s]; 0 for N = 0.
  double e_dot = 0.0;  ///< Mean |1 - cos(f(x_n), v_n)| over the points not skipped; 0 if none.
  int n_points = 0;    ///< N.
  int n_skipped = 0;   ///< Points left out of e_dot because ||v|| or ||f|| <= min_speed.
};

/// RMSE and e_dot of the model at positions x (M x N) with demonstrated velocities v (M x N).
/// @throws InvalidArgument on a size mismatch, non-finite values or a min_speed < 0.
VelocityErrors ComputeVelocityErrors(const LpvDs& model, const Eigen::MatrixXd& position,
                                     const Eigen::MatrixXd& velocity, double min_speed = 1e-6);

// kDefaultRelativeTolerance (the protocol's stop tolerance, a fraction of the extent) is in
// model_io.hpp: a controller reading a model needs it too (DefaultTolerance).
/// The protocol's min_speed of e_dot, as a fraction of the extent per second.
inline constexpr double kDefaultRelativeMinSpeed = 1e-8;

/// How far beyond the data's bounding box a reproduction may go before Metrics::left_region
/// lists it, as a fraction of the extent, on every side.
inline constexpr double kDataRegionMargin = 0.25;

/// The extent of a set of trajectories: the diagonal of the bounding box of every position
/// (0 for a single point). @throws InvalidArgument when empty or a trajectory has no sample.
double Extent(std::span<const Trajectory> trajectories);

/// MetricsOptions::max_dtw_samples's default.
inline constexpr int kDefaultMaxDtwSamples = 5000;

/// Options of ComputeMetrics. Defaults are the evaluation protocol: tolerances relative to the
/// extent of the trajectories evaluated.
struct MetricsOptions {
  /// dt, max_steps and the integrator of the reproductions. Its tolerance is not used: the
  /// reproductions stop at the tolerance resolved from the fields below.
  SimulationOptions simulation;
  /// Absolute stop tolerance [position units]; unset: relative_tolerance x the extent.
  std::optional<double> tolerance;
  /// Stop tolerance as a fraction of the extent when tolerance is unset; in (0, 1].
  double relative_tolerance = kDefaultRelativeTolerance;
  /// Absolute speed [position units / s] at or below which a point has no direction for e_dot;
  /// unset: relative_min_speed x the extent per second.
  std::optional<double> min_speed;
  /// min_speed as a fraction of the extent per second when min_speed is unset; in [0, 1].
  double relative_min_speed = kDefaultRelativeMinSpeed;
  /// Keep every reproduction in Metrics::reproductions (for plots); off saves memory.
  bool keep_reproductions = true;
  /// DTW cost bound: a demonstration longer than this many samples is matched with every k-th
  /// sample (k = ceil(T / max_dtw_samples), its last sample kept) and its DTW distance scaled
  /// by max(T, R) / max(T used, R) (R: reproduction samples), the sum it stands for, so that the
  /// metrics of a 1 kHz minute-long demonstration cost O(max_dtw_samples R), not O(T R). Demos
  /// at or under it (LASA's 1,000) are matched sample for sample. 0: never thinned. >= 0.
  int max_dtw_samples = kDefaultMaxDtwSamples;

  /// The stop tolerance for data of this extent: tolerance if set, else relative_tolerance x
  /// extent (at least the smallest positive double, so that a zero extent still converges).
  double ResolveTolerance(double extent) const;
  /// The min_speed for data of this extent.
  double ResolveMinSpeed(double extent) const;
  /// @throws InvalidArgument naming the field, the value and the rule.
  void Validate() const;
};

/// All metrics of a model on a set of demonstrations.
struct Metrics {
  double rmse = 0.0;   ///< Over all points of all trajectories.
  double e_dot = 0.0;  ///< Over all points not skipped.
  double dtwd = 0.0;   ///< Mean DTW distance over trajectories.
  /// Mean over trajectories of the DTW distance over max(demonstration samples, reproduction
  /// samples): the mean distance of a matched pair, in position units, which does not grow
  /// with the sampling rate as dtwd does.
  double dtwd_per_sample = 0.0;
  double converged_fraction = 0.0;  ///< Fraction of reproductions that reached the tolerance.
  double max_final_distance = 0.0;  ///< Largest final ||x - x*|| of the reproductions.
  int n_points = 0;                 ///< Points behind rmse.
  int n_skipped = 0;                ///< Points left out of e_dot (zero velocity).
  int n_trajectories = 0;
  double extent = 0.0;     ///< Extent of the trajectories evaluated [position units].
  double tolerance = 0.0;  ///< The stop tolerance the reproductions used [position units].
  double min_speed = 0.0;  ///< The min_speed of e_dot [position units / s].
  /// Ids of the trajectories whose reproduction left the data's region: the bounding box of
  /// every position, grown by kDataRegionMargin x the extent on every side.
  std::vector<int> left_region;
  std::vector<double> dtw;                  ///< Per trajectory, in order.
  std::vector<Reproduction> reproductions;  ///< Per trajectory if keep_reproductions.
};

/// Evaluates the model on trajectories (each needs dim() == model.dim(), matching position and
/// velocity sizes, at least one sample and finite values): velocity errors at every sample and
/// one reproduction from each first position, compared by DTW with the positions.
/// @throws InvalidArgument naming the trajectory and the field, or for invalid options or an
/// empty set.
Metrics ComputeMetrics(const LpvDs& model, std::span<const Trajectory> trajectories,
                       const MetricsOptions& options = {});
/// As above over a validated set of demonstrations.
Metrics ComputeMetrics(const LpvDs& model, const Demonstrations& demos,
                       const MetricsOptions& options = {});

/// How much a batch of demonstrations looks like the motion a model learned, from the model
/// alone (no old data is needed): its direction error on the batch and how much of the batch lies
/// where the mixture has no mass. Both are unit-free.
struct BatchResemblance {
  /// The model's e_dot at the batch's points with the batch's velocities (min_speed relative to
  /// the batch's extent, as ComputeMetrics resolves it).
  double e_dot = 0.0;
  /// The fraction of the batch's points outside every component's kResemblanceCoverage
  /// ellipsoid (squared Mahalanobis distance above the chi-square quantile for M degrees of
  /// freedom).
  double outside_fraction = 0.0;
  int n_points = 0;
  /// Looks like another motion: e_dot > kUnlikeEDot, or e_dot > kUnlikeEDotWhenOutside with
  /// outside_fraction > kUnlikeOutsideFraction.
  bool unlike = false;
  /// The batch's extent (the bounding-box diagonal of its positions) and the model's (its
  /// training data's, when the model records it, else the region its mixture covers:
  /// x* and every mu_k +- 3 standard deviations), in position units, and their ratio.
  double batch_extent = 0.0;
  double model_extent = 0.0;
  double extent_ratio = 1.0;
  /// The fraction of the batch's points farther than model_extent from the model's region.
  double far_outside_fraction = 0.0;
  /// In other units, or elsewhere: the extents differ by more than kOtherUnitsRatio either way,
  /// or more than kOtherUnitsFarFraction of the points lie far outside the model's region.
  bool other_units = false;
};

/// The probability mass of the ellipsoid that "covers" a point in BatchResemblance.
inline constexpr double kResemblanceCoverage = 0.999;
/// Thresholds of BatchResemblance::unlike, chosen on LASA (README, "A batch that looks like
/// another motion"): with them no held-out demonstration of a motion is flagged against a model of
/// that motion, from 1 or 4 training demonstrations; most batches of other motions are.
inline constexpr double kUnlikeEDot = 0.7;
inline constexpr double kUnlikeEDotWhenOutside = 0.3;
inline constexpr double kUnlikeOutsideFraction = 0.8;
/// Thresholds of BatchResemblance::other_units: a millimetre batch of a metre skill is 1000x
/// larger; demonstrations of one motion differ in size by far less than 10x.
inline constexpr double kOtherUnitsRatio = 10.0;
inline constexpr double kOtherUnitsFarFraction = 0.5;

/// The chi-square distribution's quantile p for k degrees of freedom, by the Wilson-Hilferty
/// approximation (within 3 % for k >= 1 and p in [0.9, 0.9999]). @throws InvalidArgument for
/// k < 1 or p outside (0, 1).
double ChiSquareQuantile(int k, double p);

/// BatchResemblance of `batch` to `model` (the batch as it is given: align it first to compare
/// shapes only). `model_extent`: the model's training extent when known (TrainingMetrics::
/// extent), else the region its mixture covers is used. @throws InvalidArgument when the
/// dimensions differ or the batch is empty.
BatchResemblance CompareWithModel(const LpvDs& model, const Demonstrations& batch,
                                  std::optional<double> model_extent = std::nullopt);

}  // namespace attractor::core
