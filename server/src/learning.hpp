#pragma once
// Learning a skill's queued batches on a worker, oldest first. A backlog is learned as one
// update (up to learning.max_batches_per_version batches and max_bytes_per_version of payload
// become one version); when a group cannot be learned, its oldest batch is learned alone, so
// that one bad batch fails alone (marked failed with the reason). A transient store failure
// (disk full, I/O, busy) never fails a batch: the batches stay queued, the condition is shown
// by status and the scheduler looks at the skill again after a backoff. Once a batch's outcome
// is stored, its robot hears it (a LEARNED or FAILED follow-up to the ACCEPTED answer).
#include <exception>
#include <functional>
#include <string>
#include <vector>

#include "acks.hpp"
#include "attractor/learning/stop.hpp"
#include "attractor/server/config.hpp"
#include "attractor/server/store.hpp"
#include "ownership.hpp"
#include "registry.hpp"
#include "scheduler.hpp"
#include "versions.hpp"

namespace attractor::server {

class Learning {
 public:
  /// `cancel` is raised when the daemon stops: learning in progress stops within a unit of work
  /// and its batches stay queued.
  Learning(const DaemonConfig& config, Store& store, SkillRegistry& registry,
           VersionWriter& versions, Acknowledger& acks, core::StopToken cancel,
           Ownership* ownership = nullptr)
      : config_(config),
        store_(store),
        registry_(registry),
        versions_(versions),
        acks_(acks),
        cancel_(std::move(cancel)),
        ownership_(ownership) {}

  /// Learns the queued batches of `skill` until none is left or the daemon stops
  /// (LearnProgress::kDone), or until the store fails (kRetryLater: nothing was marked failed).
  /// With a shared store, a skill this daemon does not hold is not learned, and a write fenced
  /// off (LeaseLost) hands the skill over (Ownership::NoteLost; `ownership` of the constructor,
  /// null when every skill is this daemon's).
  LearnProgress LearnQueued(const std::string& skill);

 private:
  /// Learns `group` (oldest first) into one version; false when it could not be learned (no
  /// version, or a version that failed its checks) and nothing was stored.
  // `read_start`: when reading the group back from the store began (its timing's read_s).
  bool LearnGroup(const std::string& skill, const std::vector<BatchRecord>& group,
                  bool record_failure, SteadyClock::time_point read_start);
  /// After version `after` (an update whose drift the policy found due: `reason`), learns the
  /// skill again from its learned batches (relearn.hpp) into the next version. Never throws: a
  /// failure is logged and reported, the update stays, and the next attempt waits
  /// (SkillRegistry::ConsolidationFailedAfter).
  void Consolidate(const std::string& skill, std::int64_t after, const std::string& reason,
                   core::StabilityVariant variant, int k_before);
  /// The background retention run, when the skill's versions passed a multiple of
  /// retention.every_versions since `before` (its latest version before this group).
  void Retain(const std::string& skill, std::int64_t before);
  LearnProgress StoreTrouble(const std::string& skill, const std::string& what,
                             const std::exception& e);
  /// Tells each batch's robot its stored outcome (LEARNED into `version`, or FAILED).
  void FollowUp(const std::string& skill, const std::vector<BatchRecord>& batches,
                attractor_msg_BatchStatus status, const std::string& reason, std::uint64_t version);

  const DaemonConfig& config_;
  Store& store_;
  SkillRegistry& registry_;
  VersionWriter& versions_;
  Acknowledger& acks_;
  core::StopToken cancel_;
  Ownership* ownership_;
};

}  // namespace attractor::server
