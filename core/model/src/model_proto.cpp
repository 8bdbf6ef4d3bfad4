// The mapping between the core types (ModelFile, DemonstrationBatch) and the attractor.v1 Protobuf
// messages, both ways.
#include <Eigen/Core>
#include <cstdint>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "attractor.pb.h"
#include "attractor/model/error.hpp"
#include "attractor/model/model_io.hpp"
#include "model_internal.hpp"
#include "model_proto_internal.hpp"

namespace attractor::core::internal {
namespace {

using RowMajorMatrix = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;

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

}  // namespace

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
  if (md.n_points_fitted) prov->set_n_points_fitted(*md.n_points_fitted);

  pb::TrainingMetrics* metrics = out.mutable_metrics();
  SetOptional(md.metrics.rmse, metrics, &pb::TrainingMetrics::set_rmse);
  SetOptional(md.metrics.e_dot, metrics, &pb::TrainingMetrics::set_e_dot);
  SetOptional(md.metrics.dtwd, metrics, &pb::TrainingMetrics::set_dtwd);
  SetOptional(md.metrics.fit_time_s, metrics, &pb::TrainingMetrics::set_fit_time_s);
  SetOptional(md.metrics.converged_fraction, metrics, &pb::TrainingMetrics::set_converged_fraction);
  SetOptional(md.metrics.max_final_distance, metrics, &pb::TrainingMetrics::set_max_final_distance);
  SetOptional(md.metrics.extent, metrics, &pb::TrainingMetrics::set_extent);
  SetOptional(md.metrics.tolerance, metrics, &pb::TrainingMetrics::set_tolerance);
  SetOptional(md.metrics.dtwd_per_sample, metrics, &pb::TrainingMetrics::set_dtwd_per_sample);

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
  if (prov.has_n_points_fitted()) md.n_points_fitted = prov.n_points_fitted();

  const pb::TrainingMetrics& mt = in.metrics();
  md.metrics.rmse = ReadOptional(mt.has_rmse(), mt.rmse());
  md.metrics.e_dot = ReadOptional(mt.has_e_dot(), mt.e_dot());
  md.metrics.dtwd = ReadOptional(mt.has_dtwd(), mt.dtwd());
  md.metrics.fit_time_s = ReadOptional(mt.has_fit_time_s(), mt.fit_time_s());
  md.metrics.converged_fraction =
      ReadOptional(mt.has_converged_fraction(), mt.converged_fraction());
  md.metrics.max_final_distance =
      ReadOptional(mt.has_max_final_distance(), mt.max_final_distance());
  md.metrics.extent = ReadOptional(mt.has_extent(), mt.extent());
  md.metrics.tolerance = ReadOptional(mt.has_tolerance(), mt.tolerance());
  md.metrics.dtwd_per_sample = ReadOptional(mt.has_dtwd_per_sample(), mt.dtwd_per_sample());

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

}  // namespace attractor::core::internal
