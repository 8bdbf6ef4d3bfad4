#include "attractor/core/model_io.hpp"

#include <fcntl.h>
#include <google/protobuf/stubs/logging.h>
#include <google/protobuf/util/json_util.h>
#include <unistd.h>

#include <Eigen/Core>
#include <algorithm>
#include <cctype>
#include <cerrno>
#include <climits>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <sstream>
#include <system_error>
#include <utility>
#include <vector>

#include "attractor.pb.h"
#include "attractor/core/error.hpp"
#include "file_io_internal.hpp"

namespace attractor::core {
namespace {

namespace pb = ::attractor::v1;
using RowMajorMatrix = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;

// google.protobuf.Timestamp's range: 0001-01-01T00:00:00Z .. 9999-12-31T23:59:59.999999999Z.
constexpr std::int64_t kMinTimestampSeconds = -62135596800;
constexpr std::int64_t kMaxTimestampSeconds = 253402300799;
constexpr std::int64_t kMinUnixMs = kMinTimestampSeconds * 1000;
constexpr std::int64_t kMaxUnixMs = kMaxTimestampSeconds * 1000 + 999;

std::string Num(double value) {
  std::ostringstream out;
  out.precision(12);
  out << value;
  return out.str();
}

std::string Idx(const std::string& field, int i) { return field + "[" + std::to_string(i) + "]"; }

std::string Shape(Eigen::Index rows, Eigen::Index cols) {
  return std::to_string(rows) + " x " + std::to_string(cols);
}

// ---------------------------------------------------------------------------------------------
// Checks on core types. They throw InvalidArgument naming the field as the .proto does; the
// callers add the file or buffer name.

void CheckFinite(const Eigen::MatrixXd& m, const std::string& field) {
  for (Eigen::Index r = 0; r < m.rows(); ++r) {
    for (Eigen::Index c = 0; c < m.cols(); ++c) {
      ATTRACTOR_THROW_UNLESS(std::isfinite(m(r, c)),
                             field + " (row " + std::to_string(r) + ", col " + std::to_string(c) +
                                 ") = " + Num(m(r, c)) + ": must be finite");
    }
  }
}

void CheckFinite(const Eigen::VectorXd& v, const std::string& field) {
  for (Eigen::Index i = 0; i < v.size(); ++i) {
    ATTRACTOR_THROW_UNLESS(std::isfinite(v(i)), field + "[" + std::to_string(i) +
                                                    "] = " + Num(v(i)) + ": must be finite");
  }
}

void CheckMatrix(const Eigen::MatrixXd& m, int rows, int cols, const std::string& field,
                 const std::string& why) {
  ATTRACTOR_THROW_UNLESS(m.rows() == rows && m.cols() == cols,
                         field + " is " + Shape(m.rows(), m.cols()) + ", expected " +
                             Shape(rows, cols) + " (" + why + ")");
  CheckFinite(m, field);
}

void CheckVector(const Eigen::VectorXd& v, int size, const std::string& field,
                 const std::string& why) {
  ATTRACTOR_THROW_UNLESS(v.size() == size, field + " has " + std::to_string(v.size()) +
                                               " entries, expected " + std::to_string(size) + " (" +
                                               why + ")");
  CheckFinite(v, field);
}

// Protobuf string fields must hold UTF-8 (RFC 3629: no overlong forms, no surrogates, at most
// U+10FFFF); a writer that ignored this would produce files that readers refuse.
void CheckUtf8(const std::string& text, const std::string& field) {
  const auto* s = reinterpret_cast<const unsigned char*>(text.data());
  const size_t n = text.size();
  size_t i = 0;
  while (i < n) {
    const unsigned char c = s[i];
    size_t len = 0;
    unsigned char lo = 0x80, hi = 0xBF;  // Range of the second byte.
    if (c < 0x80) {
      len = 1;
    } else if (c >= 0xC2 && c <= 0xDF) {
      len = 2;
    } else if (c >= 0xE0 && c <= 0xEF) {
      len = 3;
      if (c == 0xE0) lo = 0xA0;
      if (c == 0xED) hi = 0x9F;
    } else if (c >= 0xF0 && c <= 0xF4) {
      len = 4;
      if (c == 0xF0) lo = 0x90;
      if (c == 0xF4) hi = 0x8F;
    }
    bool ok = len > 0 && i + len <= n;
    for (size_t j = 1; ok && j < len; ++j) {
      const unsigned char b = s[i + j];
      ok = j == 1 ? (b >= lo && b <= hi) : (b >= 0x80 && b <= 0xBF);
    }
    ATTRACTOR_THROW_UNLESS(
        ok, field + " is not valid UTF-8 (bad byte at offset " + std::to_string(i) + ")");
    i += len;
  }
}

void CheckOptionalFinite(const std::optional<double>& value, const std::string& field) {
  ATTRACTOR_THROW_UNLESS(!value || std::isfinite(*value),
                         field + " = " + Num(value.value_or(0.0)) + ": must be finite");
}

// "model is not stable: component 2 max eig 0.31 > -0.001 (qlf rule: ...)", plus
// CheckStability's own message when the equilibrium rule fails too.
std::string StabilityFailure(const LpvDsParameters& params, const StabilityReport& report) {
  std::string out;
  for (size_t k = 0; k < report.max_eigenvalue.size(); ++k) {
    const double lambda = report.max_eigenvalue[k];
    if (lambda <= -params.stability_margin) continue;
    if (!out.empty()) out += "; ";
    out += "component " + std::to_string(k) + " max eig " + Num(lambda) + " > " +
           Num(-params.stability_margin);
  }
  if (out.empty()) return "model is not stable: " + report.message;
  const char* rule = params.lyapunov == LyapunovType::kPqlf
                         ? "lambda_max(A_k^T P + P A_k) <= -stability_margin"
                         : "lambda_max(A_k + A_k^T) <= -stability_margin";
  out = "model is not stable: " + out + " (" + std::string(ToString(params.lyapunov)) +
        " rule: " + rule + ")";
  // The equilibrium rule of lpvds.hpp: ||b_k + A_k x*|| <= 1e-9 (1 + |A_k| |x*|).
  for (size_t k = 0; k < report.equilibrium_error.size(); ++k) {
    const double bound = 1e-9 * (1.0 + params.a[k].norm() * params.attractor.norm());
    if (!(report.equilibrium_error[k] <= bound)) return out + "; " + report.message;
  }
  return out;
}

// Everything LoadModel checks, as InvalidArgument without the source prefix.
void CheckModel(const ModelFile& model, bool require_stable) {
  const LpvDsParameters& p = model.params;
  const int m = p.dim();
  ATTRACTOR_THROW_UNLESS(m >= 1, "attractor is empty: the dimension M must be >= 1");
  CheckFinite(p.attractor, "attractor");
  const int k_count = p.size();
  ATTRACTOR_THROW_UNLESS(k_count >= 1,
                         "mixture.components is empty: a model needs K >= 1 components");
  const std::string why_m = "M = " + std::to_string(m);
  ATTRACTOR_THROW_UNLESS(static_cast<int>(p.mixture.means.size()) == k_count &&
                             static_cast<int>(p.mixture.covariances.size()) == k_count,
                         "mixture has " + std::to_string(k_count) + " priors, " +
                             std::to_string(p.mixture.means.size()) + " means and " +
                             std::to_string(p.mixture.covariances.size()) +
                             " covariances: expected K of each");
  ATTRACTOR_THROW_UNLESS(static_cast<int>(p.a.size()) == k_count,
                         "a has " + std::to_string(p.a.size()) + " matrices, expected K = " +
                             std::to_string(k_count) + " (one per mixture component)");
  ATTRACTOR_THROW_UNLESS(static_cast<int>(p.b.size()) == k_count,
                         "b has " + std::to_string(p.b.size()) + " vectors, expected K = " +
                             std::to_string(k_count) + " (one per mixture component)");
  for (int k = 0; k < k_count; ++k) {
    const std::string comp = Idx("mixture.components", k);
    const auto ks = static_cast<size_t>(k);
    ATTRACTOR_THROW_UNLESS(std::isfinite(p.mixture.priors(k)),
                           comp + ".prior = " + Num(p.mixture.priors(k)) + ": must be finite");
    CheckVector(p.mixture.means[ks], m, comp + ".mean", why_m);
    CheckMatrix(p.mixture.covariances[ks], m, m, comp + ".covariance", why_m);
    CheckMatrix(p.a[ks], m, m, Idx("a", k), why_m);
    CheckVector(p.b[ks], m, Idx("b", k), why_m);
  }
  if (p.lyapunov == LyapunovType::kPqlf || p.p.size() != 0) {
    CheckMatrix(p.p, m, m, "p", why_m);
  }
  ATTRACTOR_THROW_UNLESS(
      std::isfinite(p.stability_margin) && p.stability_margin >= 0.0,
      "stability_margin = " + Num(p.stability_margin) + ": must be finite and >= 0");

  const ModelMetadata& md = model.metadata;
  ATTRACTOR_THROW_UNLESS(
      md.created_at_unix_ms >= kMinUnixMs && md.created_at_unix_ms <= kMaxUnixMs,
      "created_at = " + std::to_string(md.created_at_unix_ms) +
          " ms since 1970: must lie in years 0001..9999 (google.protobuf.Timestamp's range)");
  CheckUtf8(md.skill, "skill");
  CheckUtf8(md.notes, "provenance.notes");
  CheckOptionalFinite(md.metrics.rmse, "metrics.rmse");
  CheckOptionalFinite(md.metrics.e_dot, "metrics.e_dot");
  CheckOptionalFinite(md.metrics.dtwd, "metrics.dtwd");
  CheckOptionalFinite(md.metrics.fit_time_s, "metrics.fit_time_s");
  CheckOptionalFinite(md.metrics.converged_fraction, "metrics.converged_fraction");
  CheckOptionalFinite(md.metrics.max_final_distance, "metrics.max_final_distance");
  if (md.clustering_spacing) {
    ATTRACTOR_THROW_UNLESS(std::isfinite(*md.clustering_spacing) && *md.clustering_spacing > 0.0,
                           "provenance.clustering_spacing = " + Num(*md.clustering_spacing) +
                               ": must be finite and > 0 (or absent)");
  }

  // Priors, symmetry and positive definiteness of covariances and P, P = I for a QLF:
  // LpvDs's constructor is the one definition of a valid model.
  const LpvDs ds(p);
  if (require_stable) {
    const StabilityReport report = ds.CheckStability();
    ATTRACTOR_THROW_UNLESS(report.stable, StabilityFailure(ds.parameters(), report));
  }
}

// ---------------------------------------------------------------------------------------------
// Core -> proto.

void WriteMatrix(const Eigen::MatrixXd& m, pb::Matrix* out) {
  out->set_rows(static_cast<std::uint32_t>(m.rows()));
  out->set_cols(static_cast<std::uint32_t>(m.cols()));
  auto* data = out->mutable_data();
  data->Reserve(static_cast<int>(m.size()));
  for (Eigen::Index r = 0; r < m.rows(); ++r) {
    for (Eigen::Index c = 0; c < m.cols(); ++c) data->Add(m(r, c));
  }
}

void WriteVector(const Eigen::VectorXd& v, pb::Vector* out) {
  out->mutable_data()->Assign(v.data(), v.data() + v.size());
}

pb::ClusteringMethod ToProto(const std::optional<ClusterMethod>& method) {
  if (!method) return pb::CLUSTERING_METHOD_UNSPECIFIED;
  switch (*method) {
    case ClusterMethod::kPcgmm:
      return pb::CLUSTERING_METHOD_PCGMM;
    case ClusterMethod::kEm:
      return pb::CLUSTERING_METHOD_EM;
    case ClusterMethod::kCrp:
      return pb::CLUSTERING_METHOD_CRP;
  }
  ATTRACTOR_DEMAND(false);
}

pb::StabilityVariant ToProto(const std::optional<StabilityVariant>& variant) {
  if (!variant) return pb::STABILITY_VARIANT_UNSPECIFIED;
  switch (*variant) {
    case StabilityVariant::kO1:
      return pb::STABILITY_VARIANT_O1;
    case StabilityVariant::kO2:
      return pb::STABILITY_VARIANT_O2;
    case StabilityVariant::kO3:
      return pb::STABILITY_VARIANT_O3;
  }
  ATTRACTOR_DEMAND(false);
}

pb::LyapunovType ToProto(LyapunovType type) {
  switch (type) {
    case LyapunovType::kQlf:
      return pb::LYAPUNOV_TYPE_QLF;
    case LyapunovType::kPqlf:
      return pb::LYAPUNOV_TYPE_PQLF;
  }
  ATTRACTOR_DEMAND(false);
}

void SetOptional(const std::optional<double>& value, pb::TrainingMetrics* out,
                 void (pb::TrainingMetrics::*setter)(double)) {
  if (value) (out->*setter)(*value);
}

// Validates (all but stability) and converts; InvalidArgument prefixed with `what`.
pb::LpvDsModel ToProto(const ModelFile& model, const char* what) {
  try {
    CheckModel(model, /*require_stable=*/false);
  } catch (const InvalidArgument& e) {
    throw InvalidArgument(std::string(what) + ": cannot write an invalid model: " + e.what());
  }
  const LpvDsParameters& p = model.params;
  const ModelMetadata& md = model.metadata;
  pb::LpvDsModel out;
  out.set_format_version(kModelFormatVersion);
  out.set_skill(md.skill);
  out.set_version(md.version);
  out.set_parent_version(md.parent_version);
  // Floor division, so that negative times map to nanos in [0, 1e9).
  std::int64_t seconds = md.created_at_unix_ms / 1000;
  std::int64_t ms = md.created_at_unix_ms % 1000;
  if (ms < 0) {
    ms += 1000;
    seconds -= 1;
  }
  out.mutable_created_at()->set_seconds(seconds);
  out.mutable_created_at()->set_nanos(static_cast<std::int32_t>(ms * 1000000));

  pb::Provenance* prov = out.mutable_provenance();
  prov->set_clustering_method(ToProto(md.method));
  prov->set_variant(ToProto(md.variant));
  prov->set_seed(md.seed);
  prov->set_n_points(md.n_points);
  prov->set_notes(md.notes);
  if (md.clustering_spacing) prov->set_clustering_spacing(*md.clustering_spacing);

  pb::TrainingMetrics* metrics = out.mutable_metrics();
  SetOptional(md.metrics.rmse, metrics, &pb::TrainingMetrics::set_rmse);
  SetOptional(md.metrics.e_dot, metrics, &pb::TrainingMetrics::set_e_dot);
  SetOptional(md.metrics.dtwd, metrics, &pb::TrainingMetrics::set_dtwd);
  SetOptional(md.metrics.fit_time_s, metrics, &pb::TrainingMetrics::set_fit_time_s);
  SetOptional(md.metrics.converged_fraction, metrics, &pb::TrainingMetrics::set_converged_fraction);
  SetOptional(md.metrics.max_final_distance, metrics, &pb::TrainingMetrics::set_max_final_distance);

  const int m = p.dim();
  out.set_dim(static_cast<std::uint32_t>(m));
  WriteVector(p.attractor, out.mutable_attractor());
  out.set_lyapunov(ToProto(p.lyapunov));
  out.set_stability_margin(p.stability_margin);
  for (int k = 0; k < p.size(); ++k) {
    const auto ks = static_cast<size_t>(k);
    pb::Component* c = out.mutable_mixture()->add_components();
    c->set_prior(p.mixture.priors(k));
    WriteVector(p.mixture.means[ks], c->mutable_mean());
    WriteMatrix(p.mixture.covariances[ks], c->mutable_covariance());
    WriteMatrix(p.a[ks], out.add_a());
    WriteVector(p.b[ks], out.add_b());
  }
  // Always explicit (an empty P of a QLF model means the identity).
  WriteMatrix(p.p.size() == 0 ? Eigen::MatrixXd(Eigen::MatrixXd::Identity(m, m)) : p.p,
              out.mutable_p());
  return out;
}

// ---------------------------------------------------------------------------------------------
// Proto -> core. Structural errors throw InvalidArgument naming the field.

Eigen::MatrixXd ReadMatrix(const pb::Matrix& in, const std::string& field) {
  const std::uint64_t expected = std::uint64_t{in.rows()} * std::uint64_t{in.cols()};
  ATTRACTOR_THROW_UNLESS(expected == static_cast<std::uint64_t>(in.data_size()),
                         field + ": rows * cols = " + std::to_string(in.rows()) + " * " +
                             std::to_string(in.cols()) + " = " + std::to_string(expected) +
                             " but data holds " + std::to_string(in.data_size()) +
                             " values (row-major rows x cols expected)");
  return Eigen::Map<const RowMajorMatrix>(in.data().data(), static_cast<Eigen::Index>(in.rows()),
                                          static_cast<Eigen::Index>(in.cols()));
}

Eigen::VectorXd ReadVector(const pb::Vector& in) {
  return Eigen::Map<const Eigen::VectorXd>(in.data().data(), in.data_size());
}

std::optional<double> ReadOptional(bool has, double value) {
  if (!has) return std::nullopt;
  return value;
}

void CheckFormatVersion(std::uint32_t version, std::uint32_t supported) {
  ATTRACTOR_THROW_UNLESS(version != 0,
                         "format_version 0 (missing): expected " + std::to_string(supported));
  ATTRACTOR_THROW_UNLESS(version <= supported, "format_version " + std::to_string(version) +
                                                   " is newer than supported " +
                                                   std::to_string(supported));
}

ModelFile FromProto(const pb::LpvDsModel& in) {
  CheckFormatVersion(in.format_version(), kModelFormatVersion);
  ModelFile out;
  ModelMetadata& md = out.metadata;
  md.skill = in.skill();
  md.version = in.version();
  md.parent_version = in.parent_version();
  const std::int64_t seconds = in.created_at().seconds();
  const std::int32_t nanos = in.created_at().nanos();
  ATTRACTOR_THROW_UNLESS(
      seconds >= kMinTimestampSeconds && seconds <= kMaxTimestampSeconds,
      "created_at.seconds = " + std::to_string(seconds) + ": must lie in years 0001..9999");
  ATTRACTOR_THROW_UNLESS(
      nanos >= 0 && nanos <= 999999999,
      "created_at.nanos = " + std::to_string(nanos) + ": must be in [0, 999999999]");
  md.created_at_unix_ms = seconds * 1000 + nanos / 1000000;

  const pb::Provenance& prov = in.provenance();
  switch (prov.clustering_method()) {
    case pb::CLUSTERING_METHOD_UNSPECIFIED:
      break;
    case pb::CLUSTERING_METHOD_PCGMM:
      md.method = ClusterMethod::kPcgmm;
      break;
    case pb::CLUSTERING_METHOD_EM:
      md.method = ClusterMethod::kEm;
      break;
    case pb::CLUSTERING_METHOD_CRP:
      md.method = ClusterMethod::kCrp;
      break;
    default:
      throw InvalidArgument("provenance.clustering_method = " +
                            std::to_string(prov.clustering_method()) + ": unknown value");
  }
  switch (prov.variant()) {
    case pb::STABILITY_VARIANT_UNSPECIFIED:
      break;
    case pb::STABILITY_VARIANT_O1:
      md.variant = StabilityVariant::kO1;
      break;
    case pb::STABILITY_VARIANT_O2:
      md.variant = StabilityVariant::kO2;
      break;
    case pb::STABILITY_VARIANT_O3:
      md.variant = StabilityVariant::kO3;
      break;
    default:
      throw InvalidArgument("provenance.variant = " + std::to_string(prov.variant()) +
                            ": unknown value");
  }
  md.seed = prov.seed();
  md.n_points = prov.n_points();
  md.notes = prov.notes();
  md.clustering_spacing = ReadOptional(prov.has_clustering_spacing(), prov.clustering_spacing());

  const pb::TrainingMetrics& mt = in.metrics();
  md.metrics.rmse = ReadOptional(mt.has_rmse(), mt.rmse());
  md.metrics.e_dot = ReadOptional(mt.has_e_dot(), mt.e_dot());
  md.metrics.dtwd = ReadOptional(mt.has_dtwd(), mt.dtwd());
  md.metrics.fit_time_s = ReadOptional(mt.has_fit_time_s(), mt.fit_time_s());
  md.metrics.converged_fraction =
      ReadOptional(mt.has_converged_fraction(), mt.converged_fraction());
  md.metrics.max_final_distance =
      ReadOptional(mt.has_max_final_distance(), mt.max_final_distance());

  LpvDsParameters& p = out.params;
  p.attractor = ReadVector(in.attractor());
  ATTRACTOR_THROW_UNLESS(in.dim() == p.attractor.size(),
                         "dim = " + std::to_string(in.dim()) + " but attractor has " +
                             std::to_string(p.attractor.size()) + " entries");
  switch (in.lyapunov()) {
    case pb::LYAPUNOV_TYPE_QLF:
      p.lyapunov = LyapunovType::kQlf;
      break;
    case pb::LYAPUNOV_TYPE_PQLF:
      p.lyapunov = LyapunovType::kPqlf;
      break;
    default:
      throw InvalidArgument("lyapunov = " + std::to_string(in.lyapunov()) +
                            ": must be LYAPUNOV_TYPE_QLF or LYAPUNOV_TYPE_PQLF");
  }
  p.stability_margin = in.stability_margin();

  const int k_count = in.mixture().components_size();
  p.mixture.priors.resize(k_count);
  for (int k = 0; k < k_count; ++k) {
    const pb::Component& c = in.mixture().components(k);
    p.mixture.priors(k) = c.prior();
    p.mixture.means.push_back(ReadVector(c.mean()));
    p.mixture.covariances.push_back(
        ReadMatrix(c.covariance(), Idx("mixture.components", k) + ".covariance"));
  }
  for (int k = 0; k < in.a_size(); ++k) p.a.push_back(ReadMatrix(in.a(k), Idx("a", k)));
  for (int k = 0; k < in.b_size(); ++k) p.b.push_back(ReadVector(in.b(k)));
  ATTRACTOR_THROW_UNLESS(in.has_p(), "p is missing: every model stores its M x M matrix P");
  p.p = ReadMatrix(in.p(), "p");
  return out;
}

// ---------------------------------------------------------------------------------------------
// Demonstration batches.

pb::DemonstrationBatch ToProto(const DemonstrationBatch& batch, const char* what) {
  ATTRACTOR_THROW_UNLESS(!batch.demonstrations.empty(),
                         std::string(what) +
                             ": demonstrations is empty: a batch needs at least "
                             "one trajectory");
  try {
    CheckUtf8(batch.skill, "skill");
    CheckUtf8(batch.id.robot, "batch_id.robot");
  } catch (const InvalidArgument& e) {
    throw InvalidArgument(std::string(what) + ": " + e.what());
  }
  pb::DemonstrationBatch out;
  out.set_format_version(kDemonstrationFormatVersion);
  out.set_skill(batch.skill);
  out.mutable_batch_id()->set_robot(batch.id.robot);
  out.mutable_batch_id()->set_epoch(batch.id.epoch);
  out.mutable_batch_id()->set_sequence(batch.id.sequence);
  out.set_dim(static_cast<std::uint32_t>(batch.demonstrations.dim()));
  for (const Trajectory& t : batch.demonstrations.trajectories()) {
    pb::Trajectory* pt = out.add_trajectories();
    pt->set_id(t.id);
    pt->mutable_time()->Assign(t.time.data(), t.time.data() + t.time.size());
    // An M x T column-major matrix has the memory layout of a T x M row-major one.
    for (auto [src, dst] : {std::pair{&t.position, pt->mutable_position()},
                            std::pair{&t.velocity, pt->mutable_velocity()}}) {
      dst->set_rows(static_cast<std::uint32_t>(src->cols()));
      dst->set_cols(static_cast<std::uint32_t>(src->rows()));
      dst->mutable_data()->Assign(src->data(), src->data() + src->size());
    }
  }
  return out;
}

Eigen::MatrixXd ReadSamples(const pb::Matrix& in, int samples, int dim, const std::string& field) {
  ATTRACTOR_THROW_UNLESS(in.rows() == static_cast<std::uint32_t>(samples) &&
                             in.cols() == static_cast<std::uint32_t>(dim),
                         field + " is " + Shape(in.rows(), in.cols()) + ", expected " +
                             Shape(samples, dim) + " (T = size of time x M = dim, row-major)");
  const std::int64_t expected = std::int64_t{samples} * dim;
  ATTRACTOR_THROW_UNLESS(in.data_size() == expected,
                         field + ": rows * cols = " + std::to_string(expected) +
                             " but data holds " + std::to_string(in.data_size()) + " values");
  return Eigen::Map<const Eigen::MatrixXd>(in.data().data(), dim, samples);
}

DemonstrationBatch FromProto(const pb::DemonstrationBatch& in) {
  CheckFormatVersion(in.format_version(), kDemonstrationFormatVersion);
  ATTRACTOR_THROW_UNLESS(in.dim() >= 1 && in.dim() <= 1000000,
                         "dim = " + std::to_string(in.dim()) + ": must be in [1, 1000000]");
  ATTRACTOR_THROW_UNLESS(in.trajectories_size() >= 1,
                         "trajectories is empty: a batch needs at least one trajectory");
  const int m = static_cast<int>(in.dim());
  std::vector<Trajectory> trajectories;
  trajectories.reserve(static_cast<size_t>(in.trajectories_size()));
  for (int i = 0; i < in.trajectories_size(); ++i) {
    const pb::Trajectory& pt = in.trajectories(i);
    const std::string field = Idx("trajectories", i);
    Trajectory t;
    t.id = pt.id();
    t.time = Eigen::Map<const Eigen::VectorXd>(pt.time().data(), pt.time_size());
    t.position = ReadSamples(pt.position(), pt.time_size(), m, field + ".position");
    t.velocity = ReadSamples(pt.velocity(), pt.time_size(), m, field + ".velocity");
    trajectories.push_back(std::move(t));
  }
  DemonstrationBatch out;
  out.skill = in.skill();
  out.id.robot = in.batch_id().robot();
  out.id.epoch = in.batch_id().epoch();
  out.id.sequence = in.batch_id().sequence();
  out.demonstrations = Demonstrations(std::move(trajectories));
  return out;
}

// ---------------------------------------------------------------------------------------------
// Encodings.

[[noreturn]] void Fail(const std::string& source, const std::string& what) {
  throw DataError(source, 0, 0, what);
}

void CheckSize(std::string_view bytes, const LoadOptions& options, const std::string& source) {
  if (static_cast<std::int64_t>(bytes.size()) > options.max_bytes) {
    Fail(source, "size " + std::to_string(bytes.size()) +
                     " bytes exceeds LoadOptions.max_bytes = " + std::to_string(options.max_bytes));
  }
}

template <typename Message>
Message ParseBinary(std::string_view bytes, const LoadOptions& options, const std::string& source,
                    const char* type) {
  options.Validate();
  CheckSize(bytes, options, source);
  Message message;
  // Protobuf would also log why (e.g. invalid UTF-8) to stderr; the exception says enough.
  const google::protobuf::LogSilencer silence;
  if (!message.ParseFromArray(bytes.data(), static_cast<int>(bytes.size()))) {
    Fail(source, std::string("not a binary Protobuf attractor.v1.") + type +
                     " (truncated or corrupt data)");
  }
  return message;
}

template <typename Message>
Message ParseJson(std::string_view json, const LoadOptions& options, const std::string& source,
                  const char* type, std::uint32_t supported) {
  options.Validate();
  CheckSize(json, options, source);
  const google::protobuf::StringPiece input(json.data(), json.size());
  Message message;
  const google::protobuf::LogSilencer silence;
  google::protobuf::util::JsonParseOptions strict;
  strict.ignore_unknown_fields = false;
  const auto status = google::protobuf::util::JsonStringToMessage(input, &message, strict);
  if (status.ok()) return message;
  // A newer writer may have added fields: say so rather than report the unknown field.
  Message lenient;
  google::protobuf::util::JsonParseOptions relaxed;
  relaxed.ignore_unknown_fields = true;
  if (google::protobuf::util::JsonStringToMessage(input, &lenient, relaxed).ok() &&
      lenient.format_version() > supported) {
    Fail(source, "format_version " + std::to_string(lenient.format_version()) +
                     " is newer than supported " + std::to_string(supported));
  }
  Fail(source, std::string("not a Protobuf JSON attractor.v1.") + type + ": " +
                   std::string(status.message()));
}

std::string PrintJson(const google::protobuf::Message& message) {
  google::protobuf::util::JsonPrintOptions options;
  options.add_whitespace = true;
  options.preserve_proto_field_names = true;
  options.always_print_primitive_fields = true;
  std::string out;
  const auto status = google::protobuf::util::MessageToJsonString(message, &out, options);
  // Inputs are validated before conversion (finite values, timestamp range), so printing
  // cannot fail short of a bug.
  ATTRACTOR_DEMAND(status.ok());
  out += '\n';
  return out;
}

std::string SerializeBinary(const google::protobuf::Message& message, const char* what) {
  std::string out;
  ATTRACTOR_THROW_UNLESS(message.ByteSizeLong() <= static_cast<size_t>(INT_MAX),
                         std::string(what) + ": message of " +
                             std::to_string(message.ByteSizeLong()) +
                             " bytes exceeds Protobuf's 2 GiB limit");
  ATTRACTOR_DEMAND(message.SerializeToString(&out));
  return out;
}

template <typename Result, typename Fn>
Result Convert(const std::string& source, Fn&& convert) {
  try {
    return convert();
  } catch (const InvalidArgument& e) {
    Fail(source, e.what());
  }
}

}  // namespace

namespace internal {

std::string ReadFile(const std::string& path, const LoadOptions& options) {
  options.Validate();
  std::error_code ec;
  const auto status = std::filesystem::status(path, ec);
  if (ec || !std::filesystem::exists(status)) {
    Fail(path, "cannot open file: " + (ec ? ec.message() : std::string("no such file")));
  }
  if (!std::filesystem::is_regular_file(status)) Fail(path, "cannot open file: not a regular file");
  const std::uintmax_t size = std::filesystem::file_size(path, ec);
  if (ec) Fail(path, "cannot read file size: " + ec.message());
  if (size > static_cast<std::uintmax_t>(options.max_bytes)) {
    Fail(path, "size " + std::to_string(size) +
                   " bytes exceeds LoadOptions.max_bytes = " + std::to_string(options.max_bytes));
  }
  std::ifstream in(path, std::ios::binary);
  if (!in) Fail(path, "cannot open file for reading");
  std::string content(static_cast<size_t>(size), '\0');
  in.read(content.data(), static_cast<std::streamsize>(size));
  if (in.gcount() != static_cast<std::streamsize>(size)) Fail(path, "read error");
  return content;
}

void WriteFileAtomic(const std::string& path, const std::string& content) {
  // Write a temporary file, fsync it, rename it into place and fsync the folder: after a crash
  // (or a power cut) the path holds either the old content or the whole new one.
  const std::string tmp = path + ".tmp";
  auto fail = [&](const std::string& what) {
    const std::string reason = std::strerror(errno);
    std::error_code ignored;
    std::filesystem::remove(tmp, ignored);
    throw Error("cannot write '" + path + "': " + what + ": " + reason);
  };
  const int fd = ::open(tmp.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
  if (fd < 0) fail("cannot create '" + tmp + "'");
  std::size_t done = 0;
  while (done < content.size()) {
    const ssize_t n = ::write(fd, content.data() + done, content.size() - done);
    if (n < 0 && errno == EINTR) continue;
    if (n <= 0) {
      ::close(fd);
      fail("write to '" + tmp + "' failed");
    }
    done += static_cast<std::size_t>(n);
  }
  if (::fsync(fd) != 0) {
    ::close(fd);
    fail("fsync of '" + tmp + "' failed");
  }
  if (::close(fd) != 0) fail("close of '" + tmp + "' failed");
  if (::rename(tmp.c_str(), path.c_str()) != 0) fail("rename from '" + tmp + "' failed");
  std::string folder = std::filesystem::path(path).parent_path().string();
  if (folder.empty()) folder = ".";
  const int dir = ::open(folder.c_str(), O_RDONLY | O_DIRECTORY | O_CLOEXEC);
  if (dir >= 0) {
    ::fsync(dir);  // best effort: some file systems cannot fsync a folder
    ::close(dir);
  }
}

}  // namespace internal

using internal::ReadFile;
using internal::WriteFileAtomic;

void LoadOptions::Validate() const {
  ATTRACTOR_THROW_UNLESS(max_bytes > 0 && max_bytes <= INT_MAX,
                         "LoadOptions.max_bytes = " + std::to_string(max_bytes) +
                             ": must be in [1, 2147483647] (Protobuf's 2 GiB limit)");
}

FileEncoding EncodingForPath(const std::string& path) {
  std::string ext = std::filesystem::path(path).extension().string();
  std::transform(ext.begin(), ext.end(), ext.begin(),
                 [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
  if (ext == ".pb" || ext == ".bin") return FileEncoding::kBinary;
  if (ext == ".json") return FileEncoding::kJson;
  throw InvalidArgument("path '" + path + "' has extension '" + ext +
                        "': use .pb or .bin for binary Protobuf, .json for Protobuf JSON");
}

void ValidateModel(const ModelFile& model, const LoadOptions& options, const std::string& source) {
  Convert<int>(source, [&] {
    CheckModel(model, options.require_stable);
    return 0;
  });
}

std::string SerializeModel(const ModelFile& model) {
  return SerializeBinary(ToProto(model, "SerializeModel"), "SerializeModel");
}

ModelFile ParseModel(std::string_view bytes, const LoadOptions& options,
                     const std::string& source) {
  const auto message = ParseBinary<pb::LpvDsModel>(bytes, options, source, "LpvDsModel");
  ModelFile model = Convert<ModelFile>(source, [&] { return FromProto(message); });
  ValidateModel(model, options, source);
  return model;
}

std::string ModelToJson(const ModelFile& model) { return PrintJson(ToProto(model, "ModelToJson")); }

ModelFile ModelFromJson(std::string_view json, const LoadOptions& options,
                        const std::string& source) {
  const auto message =
      ParseJson<pb::LpvDsModel>(json, options, source, "LpvDsModel", kModelFormatVersion);
  ModelFile model = Convert<ModelFile>(source, [&] { return FromProto(message); });
  ValidateModel(model, options, source);
  return model;
}

void SaveModel(const ModelFile& model, const std::string& path) {
  const FileEncoding encoding = EncodingForPath(path);
  const pb::LpvDsModel message = ToProto(model, ("SaveModel('" + path + "')").c_str());
  WriteFileAtomic(path, encoding == FileEncoding::kJson ? PrintJson(message)
                                                        : SerializeBinary(message, "SaveModel"));
}

ModelFile LoadModel(const std::string& path, const LoadOptions& options) {
  const FileEncoding encoding = EncodingForPath(path);
  const std::string content = ReadFile(path, options);
  return encoding == FileEncoding::kJson ? ModelFromJson(content, options, path)
                                         : ParseModel(content, options, path);
}

std::string SerializeDemonstrations(const DemonstrationBatch& batch) {
  return SerializeBinary(ToProto(batch, "SerializeDemonstrations"), "SerializeDemonstrations");
}

DemonstrationBatch ParseDemonstrations(std::string_view bytes, const LoadOptions& options,
                                       const std::string& source) {
  const auto message =
      ParseBinary<pb::DemonstrationBatch>(bytes, options, source, "DemonstrationBatch");
  return Convert<DemonstrationBatch>(source, [&] { return FromProto(message); });
}

std::string DemonstrationsToJson(const DemonstrationBatch& batch) {
  return PrintJson(ToProto(batch, "DemonstrationsToJson"));
}

DemonstrationBatch DemonstrationsFromJson(std::string_view json, const LoadOptions& options,
                                          const std::string& source) {
  const auto message = ParseJson<pb::DemonstrationBatch>(
      json, options, source, "DemonstrationBatch", kDemonstrationFormatVersion);
  return Convert<DemonstrationBatch>(source, [&] { return FromProto(message); });
}

void SaveDemonstrations(const DemonstrationBatch& batch, const std::string& path) {
  const FileEncoding encoding = EncodingForPath(path);
  const pb::DemonstrationBatch message =
      ToProto(batch, ("SaveDemonstrations('" + path + "')").c_str());
  WriteFileAtomic(path, encoding == FileEncoding::kJson
                            ? PrintJson(message)
                            : SerializeBinary(message, "SaveDemonstrations"));
}

DemonstrationBatch LoadDemonstrations(const std::string& path, const LoadOptions& options) {
  const FileEncoding encoding = EncodingForPath(path);
  const std::string content = ReadFile(path, options);
  return encoding == FileEncoding::kJson ? DemonstrationsFromJson(content, options, path)
                                         : ParseDemonstrations(content, options, path);
}

}  // namespace attractor::core
