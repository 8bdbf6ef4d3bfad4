#include "attractor/dds/convert.hpp"

#include <Eigen/Core>
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstring>
#include <limits>
#include <set>
#include <sstream>
#include <vector>

#include "attractor/dds/sequence.hpp"
#include "attractor/model/error.hpp"
#include "attractor/model/format.hpp"
#include "attractor/model/names.hpp"

namespace attractor::dds {
namespace {

using core::InvalidArgument;

constexpr std::string_view kRowMajor = "row-major";
std::string Idx(std::string_view field, std::size_t i) {
  return std::string(field) + "[" + std::to_string(i) + "]";
}

// Row-major copy of an Eigen matrix into out[offset, offset + rows * cols).
void PutRowMajor(const Eigen::MatrixXd& m, double* out) {
  for (Eigen::Index r = 0; r < m.rows(); ++r) {
    for (Eigen::Index c = 0; c < m.cols(); ++c) out[r * m.cols() + c] = m(r, c);
  }
}

Eigen::MatrixXd GetRowMajor(const double* in, int rows, int cols) {
  Eigen::MatrixXd m(rows, cols);
  for (int r = 0; r < rows; ++r) {
    for (int c = 0; c < cols; ++c) m(r, c) = in[r * cols + c];
  }
  return m;
}

double* OptionalDouble(const std::optional<double>& value) {
  if (!value) return nullptr;
  auto* p = static_cast<double*>(dds_alloc(sizeof(double)));
  if (p == nullptr) throw std::bad_alloc();
  *p = *value;
  return p;
}

std::optional<double> ReadOptional(const double* p) {
  if (p == nullptr) return std::nullopt;
  return *p;
}

void CheckLength(std::size_t actual, std::size_t expected, std::string_view field,
                 std::string_view why) {
  ATTRACTOR_THROW_UNLESS(actual == expected, std::string(field) + " has " + std::to_string(actual) +
                                                 " values, expected " + std::to_string(expected) +
                                                 " (" + std::string(why) + ")");
}

void CheckFiniteValues(const double* data, std::size_t n, std::string_view field) {
  for (std::size_t i = 0; i < n; ++i) {
    ATTRACTOR_THROW_UNLESS(
        std::isfinite(data[i]),
        Idx(field, i) + " = " + core::FormatNumber(data[i]) + ": must be finite");
  }
}

std::string VariantName(const std::optional<core::StabilityVariant>& variant) {
  if (!variant) return "";
  std::string s(core::ToString(*variant));
  std::transform(s.begin(), s.end(), s.begin(), [](unsigned char ch) { return std::toupper(ch); });
  return s;
}

}  // namespace

char* DupString(std::string_view s) {
  auto* p = static_cast<char*>(dds_alloc(s.size() + 1));
  if (p == nullptr) throw std::bad_alloc();
  std::memcpy(p, s.data(), s.size());
  p[s.size()] = '\0';
  return p;
}

std::string_view View(const char* s) { return s == nullptr ? std::string_view() : s; }

attractor_msg_Time ToWireTime(std::int64_t unix_ms) {
  attractor_msg_Time t{};
  std::int64_t sec = unix_ms / 1000;
  std::int64_t ms = unix_ms % 1000;
  if (ms < 0) {
    ms += 1000;
    sec -= 1;
  }
  t.sec = static_cast<std::int32_t>(sec);
  t.nanosec = static_cast<std::uint32_t>(ms * 1'000'000);
  return t;
}

std::int64_t FromWireTime(const attractor_msg_Time& time) {
  return static_cast<std::int64_t>(time.sec) * 1000 + time.nanosec / 1'000'000;
}

attractor_msg_Time WireNow() {
  const auto ns = std::chrono::duration_cast<std::chrono::nanoseconds>(
                      std::chrono::system_clock::now().time_since_epoch())
                      .count();
  attractor_msg_Time t{};
  t.sec = static_cast<std::int32_t>(ns / 1'000'000'000);
  t.nanosec = static_cast<std::uint32_t>(ns % 1'000'000'000);
  return t;
}

// ---- Models --------------------------------------------------------------------------------

Message<attractor_msg_Model> ToWire(const core::ModelFile& model, std::string_view frame_id) {
  core::LoadOptions check;
  check.require_stable = false;
  try {
    core::ValidateModel(model, check, "model");
  } catch (const core::DataError& e) {
    throw InvalidArgument(std::string("ToWire: ") + e.what());
  }
  const core::LpvDsParameters& p = model.params;
  const core::ModelMetadata& meta = model.metadata;
  const auto m = static_cast<std::size_t>(p.dim());
  const auto k = static_cast<std::size_t>(p.size());

  Message<attractor_msg_Model> out;
  attractor_msg_Model& msg = out.get();
  msg.header.stamp = WireNow();
  msg.header.frame_id = DupString(frame_id);
  msg.skill = DupString(meta.skill);
  msg.version = meta.version;
  msg.parent_version = meta.parent_version;
  msg.created_at = ToWireTime(meta.created_at_unix_ms);
  msg.layout = DupString(kRowMajor);
  msg.dim = static_cast<std::uint32_t>(m);
  msg.num_components = static_cast<std::uint32_t>(k);

  msg.attractor = OwnedSequence<dds_sequence_double>(m);
  for (std::size_t i = 0; i < m; ++i) msg.attractor._buffer[i] = p.attractor(static_cast<int>(i));
  msg.priors = OwnedSequence<dds_sequence_double>(k);
  msg.means = OwnedSequence<dds_sequence_double>(k * m);
  msg.covariances = OwnedSequence<dds_sequence_double>(k * m * m);
  msg.A = OwnedSequence<dds_sequence_double>(k * m * m);
  msg.b = OwnedSequence<dds_sequence_double>(k * m);
  for (std::size_t c = 0; c < k; ++c) {
    const int ci = static_cast<int>(c);
    msg.priors._buffer[c] = p.mixture.priors(ci);
    for (std::size_t i = 0; i < m; ++i) {
      msg.means._buffer[c * m + i] = p.mixture.means[c](static_cast<int>(i));
      msg.b._buffer[c * m + i] = p.b[c](static_cast<int>(i));
    }
    PutRowMajor(p.mixture.covariances[c], msg.covariances._buffer + c * m * m);
    PutRowMajor(p.a[c], msg.A._buffer + c * m * m);
  }
  msg.lyapunov_type = p.lyapunov == core::LyapunovType::kQlf ? attractor_msg_LYAPUNOV_TYPE_QLF
                                                             : attractor_msg_LYAPUNOV_TYPE_PQLF;
  msg.P = OwnedSequence<dds_sequence_double>(m * m);
  const Eigen::MatrixXd pm =
      p.p.size() == 0 ? Eigen::MatrixXd::Identity(static_cast<int>(m), static_cast<int>(m)) : p.p;
  PutRowMajor(pm, msg.P._buffer);
  msg.stability_margin = p.stability_margin;
  msg.variant = DupString(VariantName(meta.variant));
  msg.clustering = DupString(meta.method ? core::ToString(*meta.method) : std::string_view());
  msg.seed = meta.seed;
  msg.metrics.rmse = OptionalDouble(meta.metrics.rmse);
  msg.metrics.e_dot = OptionalDouble(meta.metrics.e_dot);
  msg.metrics.dtwd = OptionalDouble(meta.metrics.dtwd);
  msg.metrics.fit_time_s = OptionalDouble(meta.metrics.fit_time_s);
  msg.metrics.converged_fraction = OptionalDouble(meta.metrics.converged_fraction);
  msg.metrics.max_final_distance = OptionalDouble(meta.metrics.max_final_distance);
  msg.metrics.extent = OptionalDouble(meta.metrics.extent);
  msg.metrics.tolerance = OptionalDouble(meta.metrics.tolerance);
  msg.metrics.dtwd_per_sample = OptionalDouble(meta.metrics.dtwd_per_sample);
  msg.metrics.n_points_fitted = meta.n_points_fitted.value_or(0);
  msg.metrics.n_points = meta.n_points;
  msg.metrics.n_demos = 0;
  return out;
}

core::ModelFile FromWire(const attractor_msg_Model& msg, bool require_stable,
                         const std::string& source) {
  try {
    const std::string layout(View(msg.layout));
    ATTRACTOR_THROW_UNLESS(layout == kRowMajor,
                           "layout = \"" + layout + "\": must be \"row-major\"");
    ATTRACTOR_THROW_UNLESS(msg.dim >= 1 && msg.dim <= 1024,
                           "dim = " + std::to_string(msg.dim) + ": must be in [1, 1024]");
    ATTRACTOR_THROW_UNLESS(
        msg.num_components >= 1 && msg.num_components <= 100000,
        "num_components = " + std::to_string(msg.num_components) + ": must be in [1, 100000]");
    const std::size_t m = msg.dim;
    const std::size_t k = msg.num_components;
    CheckLength(msg.attractor._length, m, "attractor", "M = dim");
    CheckLength(msg.priors._length, k, "priors", "K = num_components");
    CheckLength(msg.means._length, k * m, "means", "K x M");
    CheckLength(msg.covariances._length, k * m * m, "covariances", "K stacked M x M");
    CheckLength(msg.A._length, k * m * m, "A", "K stacked M x M");
    CheckLength(msg.b._length, k * m, "b", "K x M");
    CheckLength(msg.P._length, m * m, "P", "M x M");
    ATTRACTOR_THROW_UNLESS(msg.lyapunov_type == attractor_msg_LYAPUNOV_TYPE_QLF ||
                               msg.lyapunov_type == attractor_msg_LYAPUNOV_TYPE_PQLF,
                           "lyapunov_type = " + std::to_string(msg.lyapunov_type) +
                               ": must be LYAPUNOV_TYPE_QLF or LYAPUNOV_TYPE_PQLF");
    ATTRACTOR_THROW_UNLESS(std::isfinite(msg.stability_margin) && msg.stability_margin >= 0.0,
                           "stability_margin = " + core::FormatNumber(msg.stability_margin) +
                               ": must be finite and >= 0");
    CheckFiniteValues(msg.attractor._buffer, m, "attractor");
    CheckFiniteValues(msg.priors._buffer, k, "priors");
    CheckFiniteValues(msg.means._buffer, k * m, "means");
    CheckFiniteValues(msg.covariances._buffer, k * m * m, "covariances");
    CheckFiniteValues(msg.A._buffer, k * m * m, "A");
    CheckFiniteValues(msg.b._buffer, k * m, "b");
    CheckFiniteValues(msg.P._buffer, m * m, "P");

    core::ModelFile model;
    core::LpvDsParameters& p = model.params;
    const int mi = static_cast<int>(m);
    p.attractor = Eigen::Map<const Eigen::VectorXd>(msg.attractor._buffer, mi);
    p.mixture.priors = Eigen::Map<const Eigen::VectorXd>(msg.priors._buffer, static_cast<int>(k));
    for (std::size_t c = 0; c < k; ++c) {
      p.mixture.means.emplace_back(
          Eigen::Map<const Eigen::VectorXd>(msg.means._buffer + c * m, mi));
      p.mixture.covariances.push_back(GetRowMajor(msg.covariances._buffer + c * m * m, mi, mi));
      p.a.push_back(GetRowMajor(msg.A._buffer + c * m * m, mi, mi));
      p.b.emplace_back(Eigen::Map<const Eigen::VectorXd>(msg.b._buffer + c * m, mi));
    }
    p.lyapunov = msg.lyapunov_type == attractor_msg_LYAPUNOV_TYPE_QLF ? core::LyapunovType::kQlf
                                                                      : core::LyapunovType::kPqlf;
    p.p = GetRowMajor(msg.P._buffer, mi, mi);
    p.stability_margin = msg.stability_margin;

    core::ModelMetadata& meta = model.metadata;
    meta.skill = View(msg.skill);
    meta.version = msg.version;
    meta.parent_version = msg.parent_version;
    meta.created_at_unix_ms = FromWireTime(msg.created_at);
    const std::string_view clustering = View(msg.clustering);
    if (!clustering.empty()) meta.method = core::ParseClusterMethod(clustering);
    const std::string_view variant = View(msg.variant);
    if (!variant.empty()) meta.variant = core::ParseStabilityVariant(variant);
    meta.seed = msg.seed;
    meta.n_points = msg.metrics.n_points;
    meta.metrics.rmse = ReadOptional(msg.metrics.rmse);
    meta.metrics.e_dot = ReadOptional(msg.metrics.e_dot);
    meta.metrics.dtwd = ReadOptional(msg.metrics.dtwd);
    meta.metrics.fit_time_s = ReadOptional(msg.metrics.fit_time_s);
    meta.metrics.converged_fraction = ReadOptional(msg.metrics.converged_fraction);
    meta.metrics.max_final_distance = ReadOptional(msg.metrics.max_final_distance);
    meta.metrics.extent = ReadOptional(msg.metrics.extent);
    meta.metrics.tolerance = ReadOptional(msg.metrics.tolerance);
    meta.metrics.dtwd_per_sample = ReadOptional(msg.metrics.dtwd_per_sample);
    if (msg.metrics.n_points_fitted > 0) meta.n_points_fitted = msg.metrics.n_points_fitted;

    core::LoadOptions check;
    check.require_stable = require_stable;
    core::ValidateModel(model, check, source);
    return model;
  } catch (const core::DataError&) {
    throw;
  } catch (const core::Error& e) {
    throw core::DataError(source, 0, 0, e.what());
  }
}

// ---- Demonstration batches -----------------------------------------------------------------

void BatchLimits::Validate() const {
  ATTRACTOR_THROW_UNLESS(max_dim >= 1,
                         "BatchLimits.max_dim = " + std::to_string(max_dim) + ": must be >= 1");
  ATTRACTOR_THROW_UNLESS(
      max_trajectories >= 1,
      "BatchLimits.max_trajectories = " + std::to_string(max_trajectories) + ": must be >= 1");
  ATTRACTOR_THROW_UNLESS(min_samples >= 2, "BatchLimits.min_samples = " +
                                               std::to_string(min_samples) + ": must be >= 2");
  ATTRACTOR_THROW_UNLESS(
      max_samples_per_trajectory >= min_samples,
      "BatchLimits.max_samples_per_trajectory = " + std::to_string(max_samples_per_trajectory) +
          ": must be >= min_samples = " + std::to_string(min_samples));
  ATTRACTOR_THROW_UNLESS(
      max_total_samples >= 1,
      "BatchLimits.max_total_samples = " + std::to_string(max_total_samples) + ": must be >= 1");
  ATTRACTOR_THROW_UNLESS(max_components >= 1 && max_components <= 100000,
                         "BatchLimits.max_components = " + std::to_string(max_components) +
                             ": must be in [1, 100000]");
  ATTRACTOR_THROW_UNLESS(std::isfinite(max_rate) && max_rate > 0.0,
                         "BatchLimits.max_rate = " + core::FormatNumber(max_rate) +
                             ": must be a finite number > 0 [1/s]");
}

Message<attractor_msg_DemonstrationBatch> ToWire(const core::DemonstrationBatch& batch,
                                                 bool with_velocities, std::string_view frame_id) {
  core::ValidateSkillName(batch.skill);
  core::ValidateId(batch.id.robot, "robot");
  ATTRACTOR_THROW_UNLESS(!batch.demonstrations.empty(),
                         "ToWire: batch " + batch.skill + " has no trajectories: must have >= 1");
  Message<attractor_msg_DemonstrationBatch> out;
  attractor_msg_DemonstrationBatch& msg = out.get();
  msg.header.stamp = WireNow();
  msg.header.frame_id = DupString(frame_id);
  msg.skill = DupString(batch.skill);
  msg.robot = DupString(batch.id.robot);
  msg.epoch = batch.id.epoch;
  msg.sequence_number = batch.id.sequence;
  const int m = batch.demonstrations.dim();
  msg.dim = static_cast<std::uint32_t>(m);
  const auto& trajectories = batch.demonstrations.trajectories();
  msg.trajectories = OwnedSequence<dds_sequence_attractor_msg_Trajectory>(trajectories.size());
  std::memset(msg.trajectories._buffer, 0, trajectories.size() * sizeof(attractor_msg_Trajectory));
  for (std::size_t i = 0; i < trajectories.size(); ++i) {
    const core::Trajectory& t = trajectories[i];
    attractor_msg_Trajectory& w = msg.trajectories._buffer[i];
    const auto n = static_cast<std::size_t>(t.size());
    w.id = t.id;
    w.time = OwnedSequence<dds_sequence_double>(n);
    std::copy(t.time.data(), t.time.data() + n, w.time._buffer);
    // Eigen's column-major M x T is the wire's row-major T x M: column t is sample t.
    w.positions = OwnedSequence<dds_sequence_double>(n * static_cast<std::size_t>(m));
    std::copy(t.position.data(), t.position.data() + t.position.size(), w.positions._buffer);
    if (with_velocities) {
      w.velocities = OwnedSequence<dds_sequence_double>(n * static_cast<std::size_t>(m));
      std::copy(t.velocity.data(), t.velocity.data() + t.velocity.size(), w.velocities._buffer);
    }
  }
  return out;
}

core::DemonstrationBatch FromWire(const attractor_msg_DemonstrationBatch& msg,
                                  const BatchLimits& limits) {
  limits.Validate();
  core::DemonstrationBatch batch;
  batch.skill = View(msg.skill);
  core::ValidateSkillName(batch.skill);
  batch.id.robot = View(msg.robot);
  core::ValidateId(batch.id.robot, "robot");
  // The store keys batches by signed 64-bit integers.
  constexpr std::uint64_t kMaxKey =
      static_cast<std::uint64_t>(std::numeric_limits<std::int64_t>::max());
  ATTRACTOR_THROW_UNLESS(msg.epoch <= kMaxKey, "epoch = " + std::to_string(msg.epoch) +
                                                   ": must be <= " + std::to_string(kMaxKey));
  ATTRACTOR_THROW_UNLESS(msg.sequence_number <= kMaxKey,
                         "sequence_number = " + std::to_string(msg.sequence_number) +
                             ": must be <= " + std::to_string(kMaxKey));
  batch.id.epoch = msg.epoch;
  batch.id.sequence = msg.sequence_number;

  ATTRACTOR_THROW_UNLESS(msg.dim >= 1 && msg.dim <= static_cast<std::uint32_t>(limits.max_dim),
                         "dim = " + std::to_string(msg.dim) + ": must be in [1, " +
                             std::to_string(limits.max_dim) + "] (limits.max_dim)");
  const std::size_t m = msg.dim;
  const std::size_t count = msg.trajectories._length;
  ATTRACTOR_THROW_UNLESS(count >= 1, "trajectories: the batch has none, must have >= 1");
  ATTRACTOR_THROW_UNLESS(count <= static_cast<std::size_t>(limits.max_trajectories),
                         "trajectories has " + std::to_string(count) +
                             " entries: must be <= " + std::to_string(limits.max_trajectories) +
                             " (limits.max_trajectories)");

  // Lengths and limits first, from the lengths alone.
  std::int64_t total = 0;
  std::set<int> ids;
  for (std::size_t i = 0; i < count; ++i) {
    const attractor_msg_Trajectory& w = msg.trajectories._buffer[i];
    const std::string field = Idx("trajectories", i);
    const auto n = static_cast<std::int64_t>(w.time._length);
    ATTRACTOR_THROW_UNLESS(n >= limits.min_samples,
                           field + ".time has " + std::to_string(n) + " samples: must have >= " +
                               std::to_string(limits.min_samples) + " (limits.min_samples)");
    ATTRACTOR_THROW_UNLESS(n <= limits.max_samples_per_trajectory,
                           field + ".time has " + std::to_string(n) + " samples: must have <= " +
                               std::to_string(limits.max_samples_per_trajectory) +
                               " (limits.max_samples_per_trajectory)");
    total += n;
    ATTRACTOR_THROW_UNLESS(total <= limits.max_total_samples,
                           "trajectories: more than " + std::to_string(limits.max_total_samples) +
                               " samples in the batch (limits.max_total_samples)");
    CheckLength(w.positions._length, static_cast<std::size_t>(n) * m, field + ".positions",
                "T x M = " + std::to_string(n) + " x " + std::to_string(m) + ", row-major");
    ATTRACTOR_THROW_UNLESS(
        w.velocities._length == 0 || w.velocities._length == static_cast<std::size_t>(n) * m,
        field + ".velocities has " + std::to_string(w.velocities._length) +
            " values, expected 0 (derive) or T x M = " +
            std::to_string(static_cast<std::size_t>(n) * m));
    ATTRACTOR_THROW_UNLESS(
        ids.insert(w.id).second,
        field + ".id = " + std::to_string(w.id) + ": must be distinct within the batch (repeated)");
  }

  std::vector<core::Trajectory> trajectories;
  trajectories.reserve(count);
  for (std::size_t i = 0; i < count; ++i) {
    const attractor_msg_Trajectory& w = msg.trajectories._buffer[i];
    const std::string field = Idx("trajectories", i);
    const auto n = w.time._length;
    CheckFiniteValues(w.time._buffer, n, field + ".time");
    for (std::size_t s = 1; s < n; ++s) {
      ATTRACTOR_THROW_UNLESS(
          w.time._buffer[s] > w.time._buffer[s - 1],
          Idx(field + ".time", s) + " = " + core::FormatNumber(w.time._buffer[s]) +
              ": must be > time[" + std::to_string(s - 1) +
              "] = " + core::FormatNumber(w.time._buffer[s - 1]) + " (strictly increasing)");
    }
    CheckFiniteValues(w.positions._buffer, n * m, field + ".positions");
    core::Trajectory t;
    t.id = w.id;
    const int mi = static_cast<int>(m);
    const int ni = static_cast<int>(n);
    t.time = Eigen::Map<const Eigen::VectorXd>(w.time._buffer, ni);
    t.position = Eigen::Map<const Eigen::MatrixXd>(w.positions._buffer, mi, ni);
    if (w.velocities._length == 0) {
      t.velocity = core::DeriveVelocities(t.position, t.time);
    } else {
      CheckFiniteValues(w.velocities._buffer, n * m, field + ".velocities");
      t.velocity = Eigen::Map<const Eigen::MatrixXd>(w.velocities._buffer, mi, ni);
    }
    trajectories.push_back(std::move(t));
  }
  batch.demonstrations = core::Demonstrations(std::move(trajectories));
  return batch;
}

}  // namespace attractor::dds
