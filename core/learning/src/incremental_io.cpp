// Storage of LearnerState as attractor.v1.LearnerState (core/model/proto/attractor.proto). The
// nested model goes through model_io's public functions (SerializeModel / ParseModel), so it is
// encoded and validated exactly as a model file is.
#include <google/protobuf/stubs/logging.h>
#include <google/protobuf/util/json_util.h>

#include <Eigen/Core>
#include <algorithm>
#include <climits>
#include <filesystem>
#include <fstream>
#include <limits>
#include <string>
#include <system_error>

#include "attractor.pb.h"
#include "attractor/learning/incremental.hpp"
#include "attractor/model/error.hpp"
#include "attractor/model/model_io.hpp"
#include "file_io_internal.hpp"
#include "incremental_internal.hpp"

namespace attractor::core {
namespace {

namespace pb = ::attractor::v1;
using RowMajorMatrix = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;

[[noreturn]] void Fail(const std::string& source, const std::string& what) {
  throw DataError(source, 0, 0, what);
}

void WriteMatrix(const Eigen::MatrixXd& m, pb::Matrix* out) {
  out->set_rows(static_cast<std::uint32_t>(m.rows()));
  out->set_cols(static_cast<std::uint32_t>(m.cols()));
  const RowMajorMatrix r = m;
  out->mutable_data()->Add(r.data(), r.data() + r.size());
}

pb::LearnerState ToProto(const LearnerState& state) {
  state.Validate();
  pb::LearnerState out;
  const std::string model = SerializeModel(state.model);
  ATTRACTOR_DEMAND(out.mutable_model()->ParseFromString(model));
  for (const ComponentRecord& r : state.components) {
    pb::ComponentStatistics* c = out.add_components();
    c->set_n(r.n);
    c->mutable_mean()->mutable_data()->Add(r.mean.data(), r.mean.data() + r.mean.size());
    WriteMatrix(r.scatter, c->mutable_scatter());
    c->mutable_direction()->mutable_data()->Add(r.direction.data(),
                                                r.direction.data() + r.direction.size());
    c->set_created_batch(r.created_batch);
    c->set_last_merged_batch(r.last_merged_batch);
  }
  out.set_batches_seen(state.batches_seen);
  out.set_format_version(kLearnerStateFormatVersion);
  if (state.fit_e_dot) out.set_fit_e_dot(*state.fit_e_dot);
  out.set_fit_k(static_cast<std::uint32_t>(state.fit_k));
  return out;
}

LearnerState FromProto(const pb::LearnerState& in, const LoadOptions& options,
                       const std::string& source) {
  if (in.format_version() == 0) {
    Fail(source, "format_version is missing (0): not a learner state, or a truncated one");
  }
  if (in.format_version() > kLearnerStateFormatVersion) {
    Fail(source, "format_version " + std::to_string(in.format_version()) +
                     " is newer than supported " + std::to_string(kLearnerStateFormatVersion));
  }
  if (!in.has_model()) Fail(source, "model is missing");
  LearnerState out;
  LoadOptions model_options = options;
  model_options.require_stable = true;
  out.model = ParseModel(in.model().SerializeAsString(), model_options, source + ": model");
  const int m = out.model.params.dim();
  for (int k = 0; k < in.components_size(); ++k) {
    const pb::ComponentStatistics& c = in.components(k);
    const std::string field = "components[" + std::to_string(k) + "]";
    ComponentRecord r;
    r.n = c.n();
    if (c.mean().data_size() != m) {
      Fail(source, field + ".mean has " + std::to_string(c.mean().data_size()) +
                       " values, expected M = " + std::to_string(m));
    }
    r.mean = Eigen::Map<const Eigen::VectorXd>(c.mean().data().data(), m);
    const pb::Matrix& s = c.scatter();
    if (s.rows() != static_cast<std::uint32_t>(m) || s.cols() != static_cast<std::uint32_t>(m) ||
        s.data_size() != m * m) {
      Fail(source, field + ".scatter is " + std::to_string(s.rows()) + "x" +
                       std::to_string(s.cols()) + " with " + std::to_string(s.data_size()) +
                       " values, expected " + std::to_string(m) + "x" + std::to_string(m) +
                       " with " + std::to_string(m * m));
    }
    r.scatter = Eigen::Map<const RowMajorMatrix>(s.data().data(), m, m);
    if (c.has_direction()) {
      if (c.direction().data_size() != m) {
        Fail(source, field + ".direction has " + std::to_string(c.direction().data_size()) +
                         " values, expected M = " + std::to_string(m));
      }
      r.direction = Eigen::Map<const Eigen::VectorXd>(c.direction().data().data(), m);
    } else if (k < out.model.params.size()) {
      r.direction = internal::DirectionFromModel(out.model.params, k, r.n);
    }
    r.created_batch = c.created_batch();
    r.last_merged_batch = c.last_merged_batch();
    out.components.push_back(std::move(r));
  }
  out.batches_seen = in.batches_seen();
  if (in.format_version() >= 2) {
    // Written last: absent means the file was cut short.
    if (in.fit_k() == 0) Fail(source, "fit_k is missing (0): must be >= 1 in format 2");
    if (in.fit_k() > static_cast<std::uint32_t>(std::numeric_limits<int>::max())) {
      Fail(source, "fit_k = " + std::to_string(in.fit_k()) + ": too large");
    }
    out.fit_k = static_cast<int>(in.fit_k());
    if (in.has_fit_e_dot()) out.fit_e_dot = in.fit_e_dot();
  } else {
    // Format 1 kept no baseline: drift is measured from here.
    out.fit_k = std::max(1, out.model.params.size());
  }
  try {
    out.Validate();
  } catch (const InvalidArgument& e) {
    Fail(source, e.what());
  }
  return out;
}

void CheckSize(std::string_view bytes, const LoadOptions& options, const std::string& source) {
  options.Validate();
  if (static_cast<std::int64_t>(bytes.size()) > options.max_bytes) {
    Fail(source, "size " + std::to_string(bytes.size()) +
                     " bytes exceeds LoadOptions.max_bytes = " + std::to_string(options.max_bytes));
  }
}

// Binary parse without validation; false when the bytes are not a LearnerState message.
bool ParseBinaryMessage(std::string_view bytes, pb::LearnerState* out) {
  const google::protobuf::LogSilencer silence;
  return out->ParseFromArray(bytes.data(), static_cast<int>(bytes.size()));
}

bool ParseJsonMessage(std::string_view json, pb::LearnerState* out, std::string* error) {
  const google::protobuf::LogSilencer silence;
  google::protobuf::util::JsonParseOptions strict;
  strict.ignore_unknown_fields = false;
  const auto status = google::protobuf::util::JsonStringToMessage(
      google::protobuf::StringPiece(json.data(), json.size()), out, strict);
  if (!status.ok() && error != nullptr) *error = std::string(status.message());
  return status.ok();
}

std::string PrintJson(const pb::LearnerState& message) {
  google::protobuf::util::JsonPrintOptions options;
  options.add_whitespace = true;
  options.preserve_proto_field_names = true;
  options.always_print_primitive_fields = true;
  std::string out;
  // Validated input (finite values, the model's own checks): printing cannot fail but for a bug.
  ATTRACTOR_DEMAND(google::protobuf::util::MessageToJsonString(message, &out, options).ok());
  out += '\n';
  return out;
}

std::string SerializeBinary(const pb::LearnerState& message) {
  ATTRACTOR_THROW_UNLESS(message.ByteSizeLong() <= static_cast<size_t>(INT_MAX),
                         "SerializeLearnerState: message of " +
                             std::to_string(message.ByteSizeLong()) +
                             " bytes exceeds Protobuf's 2 GiB limit");
  std::string out;
  ATTRACTOR_DEMAND(message.SerializeToString(&out));
  return out;
}

}  // namespace

using internal::ReadFile;
using internal::WriteFileAtomic;

std::string SerializeLearnerState(const LearnerState& state) {
  return SerializeBinary(ToProto(state));
}

LearnerState ParseLearnerState(std::string_view bytes, const LoadOptions& options,
                               const std::string& source) {
  CheckSize(bytes, options, source);
  pb::LearnerState message;
  if (!ParseBinaryMessage(bytes, &message)) {
    Fail(source, "not a binary Protobuf attractor.v1.LearnerState (truncated or corrupt data)");
  }
  return FromProto(message, options, source);
}

std::string LearnerStateToJson(const LearnerState& state) { return PrintJson(ToProto(state)); }

LearnerState LearnerStateFromJson(std::string_view json, const LoadOptions& options,
                                  const std::string& source) {
  CheckSize(json, options, source);
  pb::LearnerState message;
  std::string error;
  if (!ParseJsonMessage(json, &message, &error)) {
    Fail(source, "not a Protobuf JSON attractor.v1.LearnerState: " + error);
  }
  return FromProto(message, options, source);
}

void SaveLearnerState(const LearnerState& state, const std::string& path) {
  const FileEncoding encoding = EncodingForPath(path);
  const pb::LearnerState message = ToProto(state);
  WriteFileAtomic(path,
                  encoding == FileEncoding::kJson ? PrintJson(message) : SerializeBinary(message));
}

LearnerState LoadLearnerState(const std::string& path, const LoadOptions& options) {
  const FileEncoding encoding = EncodingForPath(path);
  const std::string content = ReadFile(path, options);
  return encoding == FileEncoding::kJson ? LearnerStateFromJson(content, options, path)
                                         : ParseLearnerState(content, options, path);
}

LearnerState LoadLearner(const std::string& path, const LoadOptions& options) {
  const FileEncoding encoding = EncodingForPath(path);
  const std::string content = ReadFile(path, options);
  // A learner state has a model message in field 1 and a format version; a model file has a
  // varint in field 1 (or, in JSON, fields LearnerState does not know), so it never passes.
  pb::LearnerState probe;
  const bool parsed = encoding == FileEncoding::kJson ? ParseJsonMessage(content, &probe, nullptr)
                                                      : ParseBinaryMessage(content, &probe);
  if (parsed && probe.has_model() && probe.format_version() != 0) {
    return FromProto(probe, options, path);
  }
  LoadOptions model_options = options;
  model_options.require_stable = true;
  const ModelFile model = LoadModel(path, model_options);
  if (model.metadata.n_points == 0) {
    Fail(path,
         "the model has no n_points (metadata.provenance.n_points = 0): the counts behind "
         "its components are unknown, so it cannot be updated");
  }
  try {
    return StartLearner(model, static_cast<double>(model.metadata.n_points));
  } catch (const InvalidArgument& e) {
    Fail(path, e.what());
  }
}

}  // namespace attractor::core
