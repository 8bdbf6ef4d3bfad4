#pragma once
/// @file model_io.hpp
/// Model files and demonstration batches in Attractor's Protobuf format
/// (core/model/proto/attractor.proto, package attractor.v1): binary, and JSON in Protobuf's own
/// JSON mapping (field names as in the .proto, e.g. "stability_margin"). Matrices are stored
/// row-major; see the .proto for the layout of every field.
///
/// Everything read is validated before it is returned: the format version, every matrix's shape
/// (rows * cols = number of values, and the M x M / size M / K expected), finite values,
/// priors > 0 summing to 1, covariances and P symmetric positive definite (LpvDs's checks),
/// and, unless LoadOptions::require_stable is false, the stability condition (CheckStability).
/// Everything written is validated the same way except stability, so that a file this code
/// writes can always be read back (with require_stable = false if the model is unstable).
///
/// Errors: reading throws DataError(source, 0, 0, what), whose message is "source: what"
/// (line and column 0: the file or buffer as a whole); `what` names the field (.proto names,
/// 0-based indices, e.g. "mixture.components[2].covariance"), the value and the rule. Writing a
/// model or batch that breaks a rule (including strings that are not UTF-8), or a path with an
/// unknown extension, throws InvalidArgument; a file that cannot be written throws Error.
///
/// Doubles round-trip bit for bit through both encodings, except that JSON reads -0 as +0.
///
/// Thread safety: all functions are reentrant; they share no state.

#include <cstdint>
#include <optional>
#include <string>
#include <string_view>

#include "attractor/model/demonstrations.hpp"
#include "attractor/model/kinds.hpp"
#include "attractor/model/lpvds.hpp"

namespace attractor::core {

/// The protocol's stop tolerance, as a fraction of the demonstrations' extent (metrics.hpp's
/// reproductions and DefaultTolerance below).
inline constexpr double kDefaultRelativeTolerance = 0.01;

/// The LpvDsModel.format_version this code writes and the newest it reads.
inline constexpr std::uint32_t kModelFormatVersion = 1;
/// The DemonstrationBatch.format_version this code writes and the newest it reads.
inline constexpr std::uint32_t kDemonstrationFormatVersion = 1;

/// Quality figures of a fit (see metrics.hpp), each present only when computed. Finite when
/// present.
struct TrainingMetrics {
  std::optional<double> rmse;                ///< Velocity RMSE at the demonstrated points.
  std::optional<double> e_dot;               ///< Mean cosine error e_dot, in [0, 2].
  std::optional<double> dtwd;                ///< Mean DTW distance demonstration vs reproduction.
  std::optional<double> fit_time_s;          ///< Wall time of the fit [s].
  std::optional<double> converged_fraction;  ///< Share of reproductions reaching x*, in [0, 1].
  std::optional<double> max_final_distance;  ///< Largest final ||x - x*|| of the reproductions.
  std::optional<double> extent;              ///< Bounding-box diagonal of the training positions.
  /// Stop tolerance of the reproductions (default 1 % of extent); controllers default to it.
  std::optional<double> tolerance;
  /// Mean DTW distance per matched sample (see metrics.hpp): does not grow with the sampling
  /// rate as dtwd does.
  std::optional<double> dtwd_per_sample;

  bool operator==(const TrainingMetrics&) const = default;
};

/// Everything about a model that is not a parameter of the DS.
struct ModelMetadata {
  std::string skill;                 ///< May be empty (offline fits).
  std::uint64_t version = 0;         ///< 0 when unversioned.
  std::uint64_t parent_version = 0;  ///< 0 for none.
  /// Creation time in milliseconds since 1970-01-01T00:00:00Z; must lie in years 0001..9999
  /// (the range of google.protobuf.Timestamp). Sub-millisecond parts of a file are dropped.
  std::int64_t created_at_unix_ms = 0;
  std::optional<ClusterMethod> method;      ///< Unset when unknown.
  std::optional<StabilityVariant> variant;  ///< Unset when unknown.
  std::uint64_t seed = 0;
  std::uint64_t n_points = 0;  ///< Points behind the mixture (the clustering's, after the budget).
  /// Points the optimizer fitted (every sub-sampled point; summed over an update's lineage).
  /// Unset for older files.
  std::optional<std::uint64_t> n_points_fitted;
  /// The data budget's spacing of the clustering [position units], when one was used; an
  /// incremental update clusters its batch at the same spacing. Unset for older files.
  std::optional<double> clustering_spacing;
  TrainingMetrics metrics;
  std::string notes;  ///< Free text.

  bool operator==(const ModelMetadata&) const = default;
};

/// A model as stored in a file: the DS parameters and their metadata.
struct ModelFile {
  LpvDsParameters params;
  ModelMetadata metadata;
};

/// The distance to x* at which a controller or a reproduction counts the model's motion as
/// arrived, in the model's position units: the tolerance recorded at training
/// (metadata.metrics.tolerance), else kDefaultRelativeTolerance x the diagonal of the bounding
/// box of x* and of every mu_k +- one standard deviation (the region the mixture covers).
double DefaultTolerance(const ModelFile& model);

/// How models and batches are read.
struct LoadOptions {
  /// Reject a model that fails CheckStability. Set false only to inspect a failed model;
  /// such a model must never be published.
  bool require_stable = true;
  /// Largest accepted file or buffer size in bytes. > 0.
  std::int64_t max_bytes = std::int64_t{1} << 30;

  /// @throws InvalidArgument naming the field, value and rule.
  void Validate() const;
};

/// The two encodings of a file.
enum class FileEncoding {
  kBinary,  ///< Protobuf wire format: paths ending in .pb or .bin.
  kJson,    ///< Protobuf JSON mapping: paths ending in .json.
};

/// The encoding implied by a path's extension (case-insensitive).
/// @throws InvalidArgument for any other extension, naming the path and the rule.
FileEncoding EncodingForPath(const std::string& path);

/// Checks a model as LoadModel does (sizes, finiteness, priors, SPD, the LpvDs constructor and,
/// if options.require_stable, stability); `source` prefixes the messages.
/// @throws DataError(source, 0, 0, ...) naming the field, value and rule.
void ValidateModel(const ModelFile& model, const LoadOptions& options = {},
                   const std::string& source = "model");

/// Binary Protobuf encoding of a model (deterministic: the same model gives the same bytes).
/// An empty P of a QLF model is written as the identity.
/// @throws InvalidArgument when the model breaks a rule other than stability.
std::string SerializeModel(const ModelFile& model);
/// Reads a binary model. `source` names the buffer in messages. @throws DataError.
ModelFile ParseModel(std::string_view bytes, const LoadOptions& options = {},
                     const std::string& source = "<binary model>");

/// Protobuf JSON encoding of a model (indented, .proto field names, zero values included).
/// @throws InvalidArgument as SerializeModel.
std::string ModelToJson(const ModelFile& model);
/// Reads a JSON model; unknown fields are errors. @throws DataError.
ModelFile ModelFromJson(std::string_view json, const LoadOptions& options = {},
                        const std::string& source = "<json model>");

/// Writes a model, binary for .pb/.bin and JSON for .json, via a temporary file renamed into
/// place (readers never see a partial file).
/// @throws InvalidArgument for another extension or an invalid model; Error when writing fails.
void SaveModel(const ModelFile& model, const std::string& path);
/// Reads a model written by SaveModel (encoding chosen by extension as for SaveModel).
/// @throws InvalidArgument for an unknown extension; DataError(path, 0, 0, ...) for a missing or
/// unreadable file, malformed content or a model that breaks a rule.
ModelFile LoadModel(const std::string& path, const LoadOptions& options = {});

/// Producer-chosen id of a batch of demonstrations (re-sending is idempotent).
struct BatchId {
  std::string robot;           ///< The producing robot or recorder.
  std::uint64_t epoch = 0;     ///< Changes when the producer loses its sequence state.
  std::uint64_t sequence = 0;  ///< Increases with every batch within an epoch.

  bool operator==(const BatchId&) const = default;
};

/// A batch of demonstrations of one skill, as the daemon receives and stores it.
struct DemonstrationBatch {
  std::string skill;
  BatchId id;
  Demonstrations demonstrations;  ///< Non-empty.
};

/// Binary Protobuf encoding of a batch. @throws InvalidArgument for an empty batch.
std::string SerializeDemonstrations(const DemonstrationBatch& batch);
/// Reads a binary batch; trajectories are validated by Demonstrations' constructor.
/// Only options.max_bytes applies. @throws DataError naming the field.
DemonstrationBatch ParseDemonstrations(std::string_view bytes, const LoadOptions& options = {},
                                       const std::string& source = "<binary batch>");
/// Protobuf JSON encoding of a batch. @throws InvalidArgument for an empty batch.
std::string DemonstrationsToJson(const DemonstrationBatch& batch);
/// Reads a JSON batch; unknown fields are errors. @throws DataError naming the field.
DemonstrationBatch DemonstrationsFromJson(std::string_view json, const LoadOptions& options = {},
                                          const std::string& source = "<json batch>");
/// File forms, encoding by extension as for SaveModel / LoadModel.
void SaveDemonstrations(const DemonstrationBatch& batch, const std::string& path);
DemonstrationBatch LoadDemonstrations(const std::string& path, const LoadOptions& options = {});

}  // namespace attractor::core
