// The public entry points of model_io.hpp: Serialize/Parse, To/FromJson and Save/Load of models
// and demonstration batches, with the binary and JSON encodings they share.
#include "attractor/model/model_io.hpp"

#include <google/protobuf/stubs/logging.h>
#include <google/protobuf/util/json_util.h>

#include <algorithm>
#include <cctype>
#include <climits>
#include <cmath>
#include <cstdint>
#include <filesystem>
#include <limits>
#include <string>
#include <string_view>

#include "attractor.pb.h"
#include "attractor/model/error.hpp"
#include "attractor/model/format.hpp"
#include "file_io_internal.hpp"
#include "model_internal.hpp"
#include "model_proto_internal.hpp"

namespace attractor::core {
namespace {

namespace pb = ::attractor::v1;
using internal::Fail;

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
  // Another of the programs' JSON files: said as what it is.
  if (json.find("\"attractor-clustering\"") != std::string_view::npos) {
    Fail(source, std::string("a clustering file (from attractorctl cluster --out), not an "
                             "attractor.v1.") +
                     type +
                     ": `attractorctl plot --clustering FILE` draws it; fit, eval, update and "
                     "show --model take a model file (fit --out)");
  }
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

}  // namespace

using internal::Convert;
using internal::FromProto;
using internal::ReadFile;
using internal::ToProto;
using internal::WriteFileAtomic;

void LoadOptions::Validate() const {
  ATTRACTOR_THROW_UNLESS(max_bytes > 0 && max_bytes <= INT_MAX,
                         "LoadOptions.max_bytes = " + std::to_string(max_bytes) +
                             ": must be in [1, 2147483647] (Protobuf's 2 GiB limit)");
}

FileEncoding EncodingForPath(const std::string& path) {
  const std::string ext = AsciiLower(std::filesystem::path(path).extension().string());
  if (ext == ".pb" || ext == ".bin") return FileEncoding::kBinary;
  if (ext == ".json") return FileEncoding::kJson;
  throw InvalidArgument("path '" + path + "' has extension '" + ext +
                        "': use .pb or .bin for binary Protobuf, .json for Protobuf JSON");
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

double DefaultTolerance(const ModelFile& model) {
  const std::optional<double>& recorded = model.metadata.metrics.tolerance;
  if (recorded && std::isfinite(*recorded) && *recorded > 0.0) return *recorded;
  const LpvDsParameters& p = model.params;
  Eigen::VectorXd lo = p.attractor;
  Eigen::VectorXd hi = p.attractor;
  for (int k = 0; k < p.size(); ++k) {
    const auto sk = static_cast<size_t>(k);
    const Eigen::VectorXd sigma = p.mixture.covariances[sk].diagonal().cwiseMax(0.0).cwiseSqrt();
    lo = lo.cwiseMin(p.mixture.means[sk] - sigma);
    hi = hi.cwiseMax(p.mixture.means[sk] + sigma);
  }
  return std::max(kDefaultRelativeTolerance * (hi - lo).norm(), std::numeric_limits<double>::min());
}

}  // namespace attractor::core
