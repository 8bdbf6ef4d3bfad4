#pragma once
/// @file metrics.hpp
/// Reproduction of motions by an LPV-DS and the accuracy metrics of the paper's section 4:
/// prediction RMSE, prediction cosine error e_dot and the dynamic time warping distance (DTWD)
/// between each demonstration and the model's reproduction from its first point.
///
/// The evaluation protocol (fixed here so that DTWD figures are comparable; quoted by the README):
///  - Reproduction: fixed-step classical Runge-Kutta 4 (RK4) integration of x_dot = f(x) from the
///    demonstration's first position, dt = 0.005 s (LASA demos are sampled every 0.002-0.009 s),
///    until ||x - x*|| <= 0.5 position units (mm on LASA, about 1 % of its +-40 mm workspace) or
///    20,000 steps (100 s of simulated time; LASA demos last 2-9 s). The path holds x0 and every
///    step's state: steps + 1 columns; a converged path ends at its first state within tolerance.
///  - DTW: Euclidean point cost, no window, steps (i-1,j), (i,j-1), (i-1,j-1) each of weight 1,
///    distance = accumulated cost of the optimal alignment (not normalized by the path length).
///    Neither path is resampled: the demonstration is used at the sampling it is given (pass the
///    full-resolution demonstrations, not the sub-sampled training set) and the reproduction at dt.
///  - RMSE = (1/N) sum_n ||v_n - f(x_n)|| over all N points (the paper's definition: a mean of
///    norms, not the root of a mean of squares), in position units per second.
///  - e_dot = mean over points of |1 - cos(f(x_n), v_n)|, in [0, 2]. A point with ||v_n|| or
///    ||f(x_n)|| <= min_speed (1e-6 position units per second) has no direction: it is skipped
///    (left out of the mean, not counted as 0 or 1) and the number skipped is reported. The final
///    sample of every LASA demo has zero velocity and f(x*) = 0.
///  - DTWD = mean over demonstrations of DTW(demo positions, reproduction path).
///  - LASA splits (ALGORITHM.md section 6): demos 0-3 train, 4-6 test, metrics per split.
/// Every function here is a pure function of its arguments and thread-compatible.

#include <Eigen/Core>
#include <span>
#include <string>
#include <string_view>
#include <vector>

#include "attractor/core/demonstrations.hpp"
#include "attractor/core/lpvds.hpp"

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
  /// Stop when ||x - x*|| <= tolerance [position units]; > 0 and finite. Data-scale dependent:
  /// the default suits LASA millimetres, scale it for data in metres.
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

/// Options of ComputeMetrics. Defaults are the evaluation protocol.
struct MetricsOptions {
  SimulationOptions simulation;
  /// Speed [position units / s] at or below which a point has no direction for e_dot; >= 0.
  double min_speed = 1e-6;
  /// Keep every reproduction in Metrics::reproductions (for plots); off saves memory.
  bool keep_reproductions = true;

  /// @throws InvalidArgument naming the field, the value and the rule.
  void Validate() const;
};

/// All metrics of a model on a set of demonstrations.
struct Metrics {
  double rmse = 0.0;                ///< Over all points of all trajectories.
  double e_dot = 0.0;               ///< Over all points not skipped.
  double dtwd = 0.0;                ///< Mean DTW distance over trajectories.
  double converged_fraction = 0.0;  ///< Fraction of reproductions that reached the tolerance.
  double max_final_distance = 0.0;  ///< Largest final ||x - x*|| of the reproductions.
  int n_points = 0;                 ///< Points behind rmse.
  int n_skipped = 0;                ///< Points left out of e_dot (zero velocity).
  int n_trajectories = 0;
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

}  // namespace attractor::core
