#pragma once
// The daemon's learning step, one function for batch learning and for refit: from the skill's
// head (its newest learned version and learner state, or none) and demonstrations to the version
// to store, or the reason the batch cannot be learned. Pure: no store, no DDS; the caller stores.
#include <cstdint>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>

#include "attractor/learning/incremental.hpp"
#include "attractor/learning/pipeline.hpp"
#include "attractor/server/store.hpp"

namespace attractor::server {

/// The newest learned version of a skill and its learner state.
struct Head {
  std::int64_t version = 0;
  core::LearnerState state;
};

/// What a version will be called.
struct VersionName {
  std::string skill;
  std::int64_t version = 0;            ///< the version this becomes
  std::optional<std::int64_t> parent;  ///< its parent, if any
  std::string notes;                   ///< ModelMetadata::notes
  /// How it is learned, for the registry: "fit", "update", "refit" or "import"; "" = "fit"
  /// without a head, "update" with one.
  std::string source;
};

struct LearnOutcome {
  /// The version to store (status ok or failed, with its learner state when ok); unset when
  /// the data could not be learned from at all (failure says why).
  std::optional<NewModelVersion> version;
  std::string failure;
  /// Why learning stopped early (core::StopToken::reason(): "cancelled" or the time budget),
  /// "" when it ran to its end; a stopped learn has no version.
  std::string stopped;
  double learn_s = 0.0;
  /// An update's training metrics on its batch (after learn_s; a fit's are inside learn_s).
  double metrics_s = 0.0;
  /// An update's comparison of the batch with the model it met (unset for a fit).
  std::optional<core::BatchResemblance> resemblance;
  /// The warnings that comparison raised (batch_other_units, batch_unlike_model).
  std::vector<core::FitWarning> resemblance_warnings;
  /// An update under a consolidation policy: why the new state is due for a consolidation
  /// (core::ConsolidationReason), "" when it is not.
  std::string consolidation_due;
};

/// The registry's record of a batch's resemblance to the model it met (BatchRecord::
/// resemblance): e_dot, outside_fraction, n_points, unlike, batch_extent, model_extent,
/// extent_ratio, far_outside_fraction, other_units and the warnings' codes and messages.
nlohmann::json ResemblanceJson(const core::BatchResemblance& resemblance,
                               const std::vector<core::FitWarning>& warnings);

/// The registry's record of a model's training metrics (NewModelVersion::metrics): rmse, e_dot,
/// dtwd, fit_time_s, converged_fraction, max_final_distance, extent, tolerance (null when not
/// computed) and n_points.
nlohmann::json MetricsJson(const core::ModelFile& model);

/// What the model file itself says about how it was learned: variant, clustering, seed,
/// stability_margin (the one resolved), lyapunov, clustering_spacing (null when unknown). The
/// start of every version's parameters (NewModelVersion::parameters).
nlohmann::json ModelParametersJson(const core::ModelFile& model);

/// Stamps a model's metadata with its name: skill, version, parent, notes, created now.
void Stamp(core::ModelMetadata& metadata, const VersionName& name);

/// The version to store for a model from outside (IMPORT): stamped with `name` (its notes
/// "imported"), its learner state started from the model, its registry record "import".
NewModelVersion ImportedVersion(core::ModelFile model, const VersionName& name);

/// The trajectories of `batches` (stored payloads), in order, renumbered 0, 1, 2, ... (ids are
/// only distinct within a batch). @throws core::DataError for a payload that does not parse.
core::Demonstrations CombineBatches(const std::vector<BatchRecord>& batches);

/// Without a head: a fit (PC-GMM + O1/O3, `fit`); with one: an incremental update (`update`)
/// of the head with the demonstrations. An unstable result is a failed version (stored, never
/// published); a failed fit, a failed update or a batch the update rejects (another attractor)
/// is a failure. Never throws for expected outcomes; core::Error only for corrupt inputs.
/// With `consolidation`, an update's version records its drift from the last full fit (metrics
/// "drift": updates since it, its K and training e_dot, and consolidation_due) and the outcome
/// says whether it is due (LearnOutcome::consolidation_due).
LearnOutcome Learn(const std::optional<Head>& head, const core::Demonstrations& demos,
                   const VersionName& name, const core::FitOptions& fit,
                   const core::UpdateOptions& update,
                   const core::ConsolidationPolicy* consolidation = nullptr);

}  // namespace attractor::server
