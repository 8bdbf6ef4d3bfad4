#pragma once
// Learning a skill again from scratch from its stored batches: the operator's refit (every batch
// not excluded) and the consolidation of a drifting chain of updates (the batches the chain
// learned, at most learning.consolidation_max_samples of them, taken evenly over the history
// with the newest kept). Both become the skill's next version through VersionWriter::Add, which
// never publishes one that fails its stability check.
#include <cstddef>
#include <optional>
#include <string>

#include "attractor/learning/stop.hpp"
#include "attractor/server/config.hpp"
#include "attractor/server/store.hpp"
#include "versions.hpp"

namespace attractor::server {

struct RelearnRequest {
  std::string skill;
  /// The variant; unset = learning.variant.
  std::optional<core::StabilityVariant> variant;
  /// false: a refit, from every batch not excluded (queued ones too: the version marks them
  /// learned). true: a consolidation, from the learned batches only (queued ones stay for the
  /// updates that follow), bounded by learning.consolidation_max_samples.
  bool consolidation = false;
  /// The registry's record of the version (parameters.source): "refit" or "consolidation".
  std::string source = "refit";
  /// Its notes; " from N batch(es)" is appended.
  std::string notes = "refit";
};

struct RelearnResult {
  std::size_t batches = 0;  ///< The batches learned from.
  /// The stored version (ok, or failed its checks and never published); unset when nothing
  /// could be learned (`failure` says why) or there were no batches.
  std::optional<AddVersionResult> added;
  std::string failure;
  double seconds = 0.0;
};

/// A sample of the skill's learned batches for an update's UpdateOptions::history: up to
/// `batches` of them spread evenly over its history (the newest included), without any batch
/// that would take the sample past `max_samples` samples. Empty when there are none.
core::Demonstrations StoredHistory(const Store& store, const std::string& skill, int batches,
                                   std::int64_t max_samples);

/// Learns and stores the version (file comment). Never throws for expected outcomes (no
/// batches, a failed fit): they are in the result; store errors propagate.
RelearnResult Relearn(Store& store, VersionWriter& versions, const DaemonConfig& config,
                      const core::StopToken& cancel, const RelearnRequest& request);

}  // namespace attractor::server
