#pragma once
/// @file demonstrations.hpp
/// Demonstrated trajectories: the input of every learner.
///
/// Layout: a trajectory of T samples in an M-dimensional state space stores positions and
/// velocities as M x T matrices (one column per sample, Eigen's column-major storage, so one
/// sample is contiguous) and time stamps as a T vector in seconds. Units are the data's own
/// (LASA: tablet millimetres and seconds).

#include <Eigen/Core>
#include <cstdint>
#include <iosfwd>
#include <span>
#include <string>
#include <vector>

namespace attractor::core {

/// One demonstration. Invariants (checked by Demonstrations): T >= 2, M >= 1, all values finite,
/// time strictly increasing, position and velocity both M x T.
struct Trajectory {
  int id = 0;                ///< Demonstration index as in the source (CSV column `demo`).
  Eigen::VectorXd time;      ///< T time stamps [s], strictly increasing.
  Eigen::MatrixXd position;  ///< M x T positions.
  Eigen::MatrixXd velocity;  ///< M x T velocities [position units / s].

  int dim() const { return static_cast<int>(position.rows()); }
  int size() const { return static_cast<int>(position.cols()); }
};

/// The bounding box of a set of positions.
struct PositionBox {
  Eigen::VectorXd lo;  ///< Smallest coordinate of every dimension.
  Eigen::VectorXd hi;  ///< Largest coordinate of every dimension.
  /// The box's diagonal: the extent of the data (0 for a single point).
  double Diagonal() const { return (hi - lo).norm(); }
};

/// The bounding box of every position of the trajectories.
/// @throws InvalidArgument when empty or a trajectory has no sample.
PositionBox BoundingBox(std::span<const Trajectory> trajectories);

/// A set of demonstrations of one skill, all of the same dimension M. Immutable once built.
class Demonstrations {
 public:
  Demonstrations() = default;
  /// Validates every trajectory (see Trajectory) and that all share M and have distinct ids.
  /// @throws InvalidArgument naming the trajectory, the field, the value and the rule.
  explicit Demonstrations(std::vector<Trajectory> trajectories);

  int dim() const { return dim_; }
  int size() const { return static_cast<int>(trajectories_.size()); }
  bool empty() const { return trajectories_.empty(); }
  /// Total number of samples over all trajectories.
  int total_samples() const;
  const Trajectory& operator[](int i) const { return trajectories_.at(static_cast<size_t>(i)); }
  const std::vector<Trajectory>& trajectories() const { return trajectories_; }
  /// Ids of the trajectories, in order.
  std::vector<int> ids() const;

  /// The trajectories whose ids are listed, in the order listed.
  /// @throws InvalidArgument for an unknown or repeated id, or an empty list.
  Demonstrations Select(std::span<const int> ids) const;

  /// Keeps samples 0, step, 2 step, ... of every trajectory, plus its final sample, so that the
  /// end point (the attractor) survives. step = 1 returns a copy.
  /// @throws InvalidArgument unless step >= 1.
  Demonstrations Subsample(int step) const;

  /// The mean of the trajectories' final positions (ALGORITHM.md section 1).
  /// @throws InvalidArgument when empty.
  Eigen::VectorXd EstimateAttractor() const;

  /// The diagonal of the bounding box of every position (0 for a single point).
  /// @throws InvalidArgument when empty.
  double Extent() const;

  /// Translates every trajectory so that its final position is exactly `attractor`.
  /// @throws InvalidArgument when attractor's size is not dim() or it is not finite.
  Demonstrations AlignEndpoints(const Eigen::VectorXd& attractor) const;

 private:
  std::vector<Trajectory> trajectories_;
  int dim_ = 0;
};

/// The numeric range the learners handle, whatever the units: beyond it their squares,
/// covariances and length scales overflow or underflow and learning is certain to fail. Checked
/// before anything is learned or stored (the daemon's ingest, attractorctl's data).
struct ScaleLimits {
  double max_magnitude = 1e20;  ///< Largest |position| and |velocity| [position units (/ s)].
  double max_time = 1e12;       ///< Largest |time stamp| [s] (Unix times are about 1.8e9).
  double min_scale = 1e-20;     ///< Smallest extent and largest speed [position units (/ s)].
  /// Smallest extent relative to the largest |position|: below it the positions differ only in
  /// their last digits (e.g. 1e-13 m of motion at 1 m from the origin).
  double min_relative_extent = 1e-12;
};
/// Checks that `demos` lie within `limits`: every position, velocity and time stamp, the
/// extent (the bounding-box diagonal of the positions) and the largest speed.
/// @throws InvalidArgument naming the trajectory, the field, the value and the rule, with
/// what to do (rescale the data, give time in seconds).
void ValidateScale(const Demonstrations& demos, const ScaleLimits& limits = {});

/// Whether demonstrations lead to a given attractor: the mean of their final points lies within
/// tolerance x their extent (the bounding-box diagonal) of it. The one rule for batches of a
/// skill (the daemon's ingest) and for incremental updates.
struct AttractorCheck {
  Eigen::VectorXd estimate;  ///< The demonstrations' attractor: the mean of their final points.
  double offset = 0.0;       ///< ||estimate - attractor|| [position units].
  double extent = 0.0;       ///< Demonstrations::Extent().
  double limit = 0.0;        ///< tolerance x extent: the largest accepted offset.
  bool ok() const { return offset <= limit; }
};
/// @throws InvalidArgument when demos is empty, the attractor's size is not demos.dim() or it is
/// not finite, or the tolerance is not in (0, 1].
AttractorCheck CheckAttractor(const Demonstrations& demos, const Eigen::VectorXd& attractor,
                              double tolerance);

/// All samples of a set of demonstrations as one point set, the input of the clustering and
/// optimization code. Columns are in trajectory order, then time order.
struct PointSet {
  Eigen::MatrixXd position;  ///< M x N.
  Eigen::MatrixXd velocity;  ///< M x N.
  std::vector<int> demo;     ///< N: trajectory id of each point.
  std::vector<int> sample;   ///< N: sample index of each point within its trajectory.

  int dim() const { return static_cast<int>(position.rows()); }
  int size() const { return static_cast<int>(position.cols()); }
};

/// Concatenates the trajectories' samples into a PointSet.
PointSet Flatten(const Demonstrations& demos);

/// How the CSV reader interprets a file.
struct CsvOptions {
  /// Largest accepted file size in bytes (a guard against reading a huge file by mistake).
  std::int64_t max_bytes = std::int64_t{1} << 30;
};

/// Reads demonstrations from CSV with one header line.
///
/// Format: `demo,t,` then position and velocity columns matched by name, in any order (the
/// ../shared/datasets layout is `demo,t,x,y,vx,vy`): the velocity of position column `<p>` is named
/// `v<p>`, `v_<p>`, `vel_<p>`, `velocity_<p>`, `d<p>`, `d_<p>`, `<p>dot`, `<p>_dot`, `<p>_vel` or
/// `<p>_velocity` (case aside; `d<p>` only for an axis-like `<p>`: a letter, then digits), and for
/// a position `p<s>` (`p_`, `pos`, `pos_`, `position_`) the same forms of `<s>` count
/// (`px,py,vx,vy`). M is the number of positions, in header order. Either every position has its
/// velocity column, or there is no velocity column and velocities are derived by finite
/// differences (central inside, one-sided at the ends); anything else (a position without its
/// velocity, a `vz`, `dz` or `z_dot` without its position, two velocities for one position, names
/// that differ only in case) is refused with the expected layout: columns are never assigned by
/// place. Rows must be grouped by demo and sorted by time within a demo; `demo` is a non-negative
/// integer.
/// @throws DataError with file, line and column for a missing file, malformed or ragged rows,
/// non-numeric or non-finite values, demos with a single sample, non-increasing time, a demo id
/// that reappears after another demo, and files over CsvOptions::max_bytes.
Demonstrations LoadCsv(const std::string& path, const CsvOptions& options = {});

/// As LoadCsv, from a stream; `source_name` is used in error messages.
Demonstrations ParseCsv(std::istream& in, const std::string& source_name,
                        const CsvOptions& options = {});

/// Derives velocities from positions and time stamps: central differences inside, one-sided at
/// the ends. position is M x T, time has T >= 2 strictly increasing entries.
Eigen::MatrixXd DeriveVelocities(const Eigen::MatrixXd& position, const Eigen::VectorXd& time);

/// Parses a demo list as given on a command line: "0,1,2" or ranges "0-3,5".
/// @throws InvalidArgument naming the token that is not a non-negative integer or range.
std::vector<int> ParseIndexList(const std::string& text);

}  // namespace attractor::core
