#include "attractor/model/demonstrations.hpp"

#include <algorithm>
#include <array>
#include <cctype>
#include <cerrno>
#include <charconv>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <istream>
#include <limits>
#include <optional>
#include <string_view>
#include <system_error>
#include <unordered_map>
#include <unordered_set>
#include <utility>

#include "attractor/model/error.hpp"
#include "attractor/model/format.hpp"

namespace attractor::core {
namespace {

std::string TrajectoryName(size_t index, int id) {
  return "trajectory " + std::to_string(index) + " (id " + std::to_string(id) + ")";
}

// Checks one trajectory's own invariants (not the ones that relate trajectories).
void ValidateTrajectory(const Trajectory& trajectory, size_t index) {
  const std::string name = TrajectoryName(index, trajectory.id);
  const Eigen::Index m = trajectory.position.rows();
  const Eigen::Index t = trajectory.position.cols();
  ATTRACTOR_THROW_UNLESS(m >= 1, name + ": dimension " + std::to_string(m) + ": must be >= 1");
  ATTRACTOR_THROW_UNLESS(t >= 2, name + ": " + std::to_string(t) +
                                     " samples: must be >= 2 (position has " + std::to_string(t) +
                                     " columns)");
  ATTRACTOR_THROW_UNLESS(trajectory.time.size() == t,
                         name + ": time has " + std::to_string(trajectory.time.size()) +
                             " entries, position has " + std::to_string(t) + " columns");
  ATTRACTOR_THROW_UNLESS(trajectory.velocity.rows() == m && trajectory.velocity.cols() == t,
                         name + ": velocity is " + std::to_string(trajectory.velocity.rows()) +
                             " x " + std::to_string(trajectory.velocity.cols()) + ", position is " +
                             std::to_string(m) + " x " + std::to_string(t) + ": must match");
  for (Eigen::Index j = 0; j < t; ++j) {
    ATTRACTOR_THROW_UNLESS(std::isfinite(trajectory.time[j]),
                           name + ": time(" + std::to_string(j) +
                               ") = " + FormatNumber(trajectory.time[j]) + ": must be finite");
    for (Eigen::Index i = 0; i < m; ++i) {
      ATTRACTOR_THROW_UNLESS(std::isfinite(trajectory.position(i, j)),
                             name + ": position(" + std::to_string(i) + ", " + std::to_string(j) +
                                 ") = " + FormatNumber(trajectory.position(i, j)) +
                                 ": must be finite");
      ATTRACTOR_THROW_UNLESS(std::isfinite(trajectory.velocity(i, j)),
                             name + ": velocity(" + std::to_string(i) + ", " + std::to_string(j) +
                                 ") = " + FormatNumber(trajectory.velocity(i, j)) +
                                 ": must be finite");
    }
    if (j > 0) {
      ATTRACTOR_THROW_UNLESS(trajectory.time[j] > trajectory.time[j - 1],
                             name + ": time(" + std::to_string(j) +
                                 ") = " + FormatNumber(trajectory.time[j]) +
                                 " does not increase (time(" + std::to_string(j - 1) +
                                 ") = " + FormatNumber(trajectory.time[j - 1]) + ")");
    }
  }
}

}  // namespace

// ---------------------------------------------------------------------------------------------
// Demonstrations.

Demonstrations::Demonstrations(std::vector<Trajectory> trajectories)
    : trajectories_(std::move(trajectories)) {
  std::unordered_map<int, size_t> index_of_id;
  for (size_t k = 0; k < trajectories_.size(); ++k) {
    const Trajectory& trajectory = trajectories_[k];
    ValidateTrajectory(trajectory, k);
    if (k == 0) {
      dim_ = trajectory.dim();
    } else {
      ATTRACTOR_THROW_UNLESS(trajectory.dim() == dim_,
                             TrajectoryName(k, trajectory.id) + ": dimension " +
                                 std::to_string(trajectory.dim()) + ", expected " +
                                 std::to_string(dim_) + " (the dimension of trajectory 0)");
    }
    const auto [it, inserted] = index_of_id.emplace(trajectory.id, k);
    ATTRACTOR_THROW_UNLESS(inserted, TrajectoryName(k, trajectory.id) + ": id " +
                                         std::to_string(trajectory.id) + " repeats trajectory " +
                                         std::to_string(it->second) + ": ids must be distinct");
  }
}

int Demonstrations::total_samples() const {
  int total = 0;
  for (const Trajectory& trajectory : trajectories_) total += trajectory.size();
  return total;
}

std::vector<int> Demonstrations::ids() const {
  std::vector<int> out;
  out.reserve(trajectories_.size());
  for (const Trajectory& trajectory : trajectories_) out.push_back(trajectory.id);
  return out;
}

Demonstrations Demonstrations::Select(std::span<const int> ids) const {
  ATTRACTOR_THROW_UNLESS(!ids.empty(), "Select: ids is empty: must list at least one demo id");
  std::unordered_map<int, size_t> index_of_id;
  for (size_t k = 0; k < trajectories_.size(); ++k) index_of_id.emplace(trajectories_[k].id, k);
  std::unordered_set<int> used;
  std::vector<Trajectory> selected;
  selected.reserve(ids.size());
  for (const int id : ids) {
    const auto it = index_of_id.find(id);
    if (it == index_of_id.end()) {
      std::string known;
      for (const Trajectory& trajectory : trajectories_) {
        if (!known.empty()) known += ", ";
        known += std::to_string(trajectory.id);
      }
      throw InvalidArgument("Select: unknown demo id " + std::to_string(id) + " (ids are " +
                            (known.empty() ? std::string("none") : known) + ")");
    }
    ATTRACTOR_THROW_UNLESS(used.insert(id).second,
                           "Select: demo id " + std::to_string(id) + " is listed twice");
    selected.push_back(trajectories_[it->second]);
  }
  return Demonstrations(std::move(selected));
}

Demonstrations Demonstrations::Subsample(int step) const {
  ATTRACTOR_THROW_UNLESS(step >= 1, "Subsample: step = " + std::to_string(step) + ": must be >= 1");
  if (step == 1) return *this;
  std::vector<Trajectory> out;
  out.reserve(trajectories_.size());
  for (const Trajectory& trajectory : trajectories_) {
    const int t = trajectory.size();
    std::vector<int> keep;
    keep.reserve(static_cast<size_t>(t) / static_cast<size_t>(step) + 2);
    for (int j = 0; j < t; j += step) keep.push_back(j);
    if (keep.back() != t - 1) keep.push_back(t - 1);
    const Eigen::Index n = static_cast<Eigen::Index>(keep.size());
    Trajectory sub;
    sub.id = trajectory.id;
    sub.time.resize(n);
    sub.position.resize(trajectory.dim(), n);
    sub.velocity.resize(trajectory.dim(), n);
    for (Eigen::Index k = 0; k < n; ++k) {
      const Eigen::Index j = keep[static_cast<size_t>(k)];
      sub.time[k] = trajectory.time[j];
      sub.position.col(k) = trajectory.position.col(j);
      sub.velocity.col(k) = trajectory.velocity.col(j);
    }
    out.push_back(std::move(sub));
  }
  return Demonstrations(std::move(out));
}

Eigen::VectorXd Demonstrations::EstimateAttractor() const {
  ATTRACTOR_THROW_UNLESS(!trajectories_.empty(), "EstimateAttractor: no trajectories");
  Eigen::VectorXd sum = Eigen::VectorXd::Zero(dim_);
  for (const Trajectory& trajectory : trajectories_) {
    sum += trajectory.position.col(trajectory.size() - 1);
  }
  return sum / static_cast<double>(trajectories_.size());
}

PositionBox BoundingBox(std::span<const Trajectory> trajectories) {
  ATTRACTOR_THROW_UNLESS(!trajectories.empty(), "Extent: no trajectories");
  PositionBox box;
  for (const Trajectory& t : trajectories) {
    ATTRACTOR_THROW_UNLESS(t.position.cols() >= 1, "Extent: a trajectory has no samples");
    if (box.lo.size() == 0) {
      box.lo = t.position.rowwise().minCoeff();
      box.hi = t.position.rowwise().maxCoeff();
    } else {
      box.lo = box.lo.cwiseMin(t.position.rowwise().minCoeff());
      box.hi = box.hi.cwiseMax(t.position.rowwise().maxCoeff());
    }
  }
  return box;
}

double Demonstrations::Extent() const {
  return BoundingBox(std::span<const Trajectory>(trajectories_)).Diagonal();
}

void ValidateScale(const Demonstrations& demos, const ScaleLimits& limits) {
  ATTRACTOR_THROW_UNLESS(!demos.empty(), "demonstrations: none given");
  double largest_position = 0.0;
  double largest_speed = 0.0;
  for (int k = 0; k < demos.size(); ++k) {
    const Trajectory& t = demos[k];
    const std::string name = TrajectoryName(static_cast<size_t>(k), t.id);
    for (Eigen::Index j = 0; j < t.position.cols(); ++j) {
      ATTRACTOR_THROW_UNLESS(std::abs(t.time[j]) <= limits.max_time,
                             name + ": time(" + std::to_string(j) +
                                 ") = " + FormatNumber(t.time[j]) + ": must be at most " +
                                 FormatNumber(limits.max_time) +
                                 " s in magnitude (time stamps are in seconds)");
      for (Eigen::Index i = 0; i < t.position.rows(); ++i) {
        const double p = t.position(i, j);
        const double v = t.velocity(i, j);
        ATTRACTOR_THROW_UNLESS(std::abs(p) <= limits.max_magnitude,
                               name + ": position(" + std::to_string(i) + ", " + std::to_string(j) +
                                   ") = " + FormatNumber(p) + ": must be at most " +
                                   FormatNumber(limits.max_magnitude) +
                                   " in magnitude (beyond, the learner's squares overflow; "
                                   "rescale the data, e.g. to metres)");
        ATTRACTOR_THROW_UNLESS(std::abs(v) <= limits.max_magnitude,
                               name + ": velocity(" + std::to_string(i) + ", " + std::to_string(j) +
                                   ") = " + FormatNumber(v) + ": must be at most " +
                                   FormatNumber(limits.max_magnitude) +
                                   " in magnitude (beyond, the learner's squares overflow; "
                                   "rescale the data, or check the time stamps: seconds)");
        largest_position = std::max(largest_position, std::abs(p));
        largest_speed = std::max(largest_speed, std::abs(v));
      }
    }
  }
  const double extent = demos.Extent();  // finite: every coordinate is bounded above
  const double needed = std::max(limits.min_scale, limits.min_relative_extent * largest_position);
  ATTRACTOR_THROW_UNLESS(
      extent >= needed,
      "positions: extent " + FormatNumber(extent) + " (the bounding-box diagonal" +
          (extent == 0.0 ? std::string(": every position is the same") : std::string()) +
          "): must be at least " + FormatNumber(needed) +
          (needed > limits.min_scale
               ? " (" + FormatNumber(limits.min_relative_extent) + " of the largest |position| " +
                     FormatNumber(largest_position) + "; positions that differ only in their " +
                     "last digits cannot be learned: move the origin near the motion)"
               : std::string(" (smaller scales underflow in the learner; rescale the data)")));
  ATTRACTOR_THROW_UNLESS(largest_speed >= limits.min_scale,
                         "velocities: the largest is " + FormatNumber(largest_speed) +
                             ": must be at least " + FormatNumber(limits.min_scale) +
                             " (smaller speeds underflow in the learner; derived from time "
                             "stamps far apart? time is in seconds)");
}

AttractorCheck CheckAttractor(const Demonstrations& demos, const Eigen::VectorXd& attractor,
                              double tolerance) {
  ATTRACTOR_THROW_UNLESS(!demos.empty(), "CheckAttractor: no demonstrations");
  ATTRACTOR_THROW_UNLESS(attractor.size() == demos.dim() && attractor.allFinite(),
                         "CheckAttractor: the attractor must be a finite vector of size M = " +
                             std::to_string(demos.dim()));
  ATTRACTOR_THROW_UNLESS(
      std::isfinite(tolerance) && tolerance > 0.0 && tolerance <= 1.0,
      "CheckAttractor: tolerance = " + std::to_string(tolerance) + ": must be in (0, 1]");
  AttractorCheck c;
  c.estimate = demos.EstimateAttractor();
  c.offset = (c.estimate - attractor).norm();
  c.extent = demos.Extent();
  c.limit = tolerance * c.extent;
  return c;
}

Demonstrations Demonstrations::AlignEndpoints(const Eigen::VectorXd& attractor) const {
  ATTRACTOR_THROW_UNLESS(attractor.size() == dim_,
                         "AlignEndpoints: attractor has size " + std::to_string(attractor.size()) +
                             ", expected dim() = " + std::to_string(dim_));
  for (Eigen::Index i = 0; i < attractor.size(); ++i) {
    ATTRACTOR_THROW_UNLESS(std::isfinite(attractor[i]),
                           "AlignEndpoints: attractor(" + std::to_string(i) +
                               ") = " + FormatNumber(attractor[i]) + ": must be finite");
  }
  std::vector<Trajectory> out = trajectories_;
  for (Trajectory& trajectory : out) {
    const Eigen::Index last = trajectory.size() - 1;
    const Eigen::VectorXd shift = attractor - trajectory.position.col(last);
    trajectory.position.colwise() += shift;
    trajectory.position.col(last) = attractor;  // Exactly, whatever the rounding above.
  }
  return Demonstrations(std::move(out));
}

PointSet Flatten(const Demonstrations& demos) {
  PointSet points;
  const Eigen::Index n = demos.total_samples();
  points.position.resize(demos.dim(), n);
  points.velocity.resize(demos.dim(), n);
  points.demo.reserve(static_cast<size_t>(n));
  points.sample.reserve(static_cast<size_t>(n));
  Eigen::Index offset = 0;
  for (const Trajectory& trajectory : demos.trajectories()) {
    const int t = trajectory.size();
    points.position.middleCols(offset, t) = trajectory.position;
    points.velocity.middleCols(offset, t) = trajectory.velocity;
    for (int j = 0; j < t; ++j) {
      points.demo.push_back(trajectory.id);
      points.sample.push_back(j);
    }
    offset += t;
  }
  return points;
}

Eigen::MatrixXd DeriveVelocities(const Eigen::MatrixXd& position, const Eigen::VectorXd& time) {
  const Eigen::Index t = position.cols();
  ATTRACTOR_THROW_UNLESS(
      time.size() == t, "DeriveVelocities: time has " + std::to_string(time.size()) +
                            " entries, position has " + std::to_string(t) + " columns: must match");
  ATTRACTOR_THROW_UNLESS(t >= 2,
                         "DeriveVelocities: " + std::to_string(t) + " samples: must be >= 2");
  for (Eigen::Index j = 1; j < t; ++j) {
    ATTRACTOR_THROW_UNLESS(time[j] > time[j - 1],
                           "DeriveVelocities: time(" + std::to_string(j) +
                               ") = " + FormatNumber(time[j]) + " does not increase (time(" +
                               std::to_string(j - 1) + ") = " + FormatNumber(time[j - 1]) + ")");
  }
  Eigen::MatrixXd velocity(position.rows(), t);
  velocity.col(0) = (position.col(1) - position.col(0)) / (time[1] - time[0]);
  velocity.col(t - 1) = (position.col(t - 1) - position.col(t - 2)) / (time[t - 1] - time[t - 2]);
  // Inside: the three-point derivative for uneven steps, a weighted mean of the two one-sided
  // slopes, exact for quadratics; with even steps it is the usual central difference.
  for (Eigen::Index j = 1; j + 1 < t; ++j) {
    const double h1 = time[j] - time[j - 1];
    const double h2 = time[j + 1] - time[j];
    const double w1 = h2 / (h1 + h2);
    const double w2 = h1 / (h1 + h2);
    velocity.col(j) = w1 * (position.col(j) - position.col(j - 1)) / h1 +
                      w2 * (position.col(j + 1) - position.col(j)) / h2;
  }
  return velocity;
}

}  // namespace attractor::core
