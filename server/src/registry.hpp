#pragma once
// What the daemon keeps in memory besides the store (which is the truth): per skill its facts
// (dimension, attractor), counts and queue depth, the ingest timings of accepted batches until
// they are learned; the daemon's counters, recent version timings and last error. One part with
// one lock; every change raises the status signal.
#include <Eigen/Core>
#include <chrono>
#include <condition_variable>
#include <cstdint>
#include <deque>
#include <map>
#include <mutex>
#include <optional>
#include <string>
#include <vector>

#include "attractor/model/names.hpp"
#include "attractor/server/daemon.hpp"

namespace attractor::server {

using SteadyClock = std::chrono::steady_clock;

/// "Something the status reports changed": the status writer waits on it.
class StatusSignal {
 public:
  void Raise();
  /// Waits until raised, `stop()` holds or `deadline`; clears and returns whether raised.
  template <typename Stop>
  bool WaitUntil(SteadyClock::time_point deadline, Stop stop) {
    std::unique_lock lock(mu_);
    cv_.wait_until(lock, deadline, [&] { return raised_ || stop(); });
    const bool raised = raised_;
    raised_ = false;
    return raised;
  }
  /// Waits until `deadline` or `stop()`, leaving a raise for the next WaitUntil.
  template <typename Stop>
  void Pause(SteadyClock::time_point deadline, Stop stop) {
    std::unique_lock lock(mu_);
    cv_.wait_until(lock, deadline, [&] { return stop(); });
  }
  /// Wakes waiters (e.g. to notice a stop).
  void Notify();

 private:
  std::mutex mu_;
  std::condition_variable cv_;
  bool raised_ = true;
};

/// A skill's dimension and attractor, once known (from its first batch or model).
struct SkillFacts {
  std::optional<int> dim;
  std::optional<Eigen::VectorXd> attractor;
};

/// Ingest timings of an accepted batch, until it is learned.
struct IngestTiming {
  double receive_s = 0.0;  ///< Written (the robot's source timestamp) to taken by the daemon.
  double validate_s = 0.0;
  double persist_s = 0.0;               ///< Serialization and the InsertBatch transaction.
  SteadyClock::time_point received_at;  ///< When the robot wrote it, on this clock.
  SteadyClock::time_point acked_at;
  bool accepted = false;  ///< Stored and acknowledged: a re-sent duplicate leaves it alone.
};

/// Per-skill counts of the status.
struct SkillCounts {
  std::uint32_t queue_depth = 0;
  std::uint64_t accepted = 0;
  std::uint64_t duplicate = 0;
  std::uint64_t rejected = 0;
  std::uint64_t failed = 0;
  /// Why the skill is quarantined ("" = it is not): its stored state could not be read at start,
  /// so it is neither learned nor published until an operator deletes or imports it.
  std::string quarantine;
  bool learning = false;  ///< A learning job of the skill runs now.
  /// Consolidations (core::ConsolidationPolicy) since the daemon started: learned, and failed.
  std::uint64_t consolidations = 0;
  std::uint64_t consolidations_failed = 0;
  /// The last one, in words ("v12 from 40 batch(es): K 9 -> 6; 25 updates since ..."), "" = none.
  std::string last_consolidation;
  /// The version after which the last consolidation failed (0 = none): the next is tried once
  /// as many updates have followed as the policy's every_updates (or 25), not at every batch.
  std::int64_t consolidation_failed_after = 0;
  /// The last retention run that removed something (config `retention`), in words; "" = none.
  std::string last_retention;
};

/// Everything the registry holds, as one consistent view (RegistryView).
struct RegistryData {
  std::map<std::string, SkillCounts> skills;
  DaemonCounters counters;
  std::deque<VersionTiming> timings;
  std::string last_error;
  std::int64_t last_error_ms = 0;
  std::string last_refusal;  ///< The most recent permission refusal (CountRefused).
  /// What keeps the daemon from its work now ("" = nothing), e.g. a full disk, and since when.
  std::string condition;
  std::int64_t condition_since_ms = 0;
};

class SkillRegistry {
 public:
  explicit SkillRegistry(StatusSignal& status) : status_(status) {}

  SkillFacts Facts(const std::string& skill) const;
  /// Sets the facts when the skill has none yet.
  void LearnFacts(const std::string& skill, int dim, const Eigen::VectorXd& attractor);
  /// Sets them, whatever they were (an import, a restart).
  void SetFacts(const std::string& skill, SkillFacts facts);

  void CountRejected(const std::string& skill);
  /// A valid batch that the store could not take: answered UNAVAILABLE.
  void CountUnavailable();
  /// A duplicate: its ingest timing is dropped.
  void CountDuplicate(const std::string& skill, const std::string& label);
  /// An accepted batch: counted, queued, its persist time recorded.
  void CountAccepted(const std::string& skill, const std::string& label, double persist_s);
  /// Recorded before the batch is inserted (a worker may learn it as soon as it commits).
  void RecordIngest(const std::string& skill, const std::string& label, double receive_s,
                    double validate_s);
  std::optional<IngestTiming> TakeIngest(const std::string& skill, const std::string& label);

  void SetQueued(const std::string& skill, std::uint32_t depth);
  void Dequeue(const std::string& skill, std::size_t batches);
  std::uint32_t QueueDepth(const std::string& skill) const;
  /// A deleted skill: facts, queue and ingest timings forgotten (its counts stay), and its
  /// quarantine lifted.
  void Forget(const std::string& skill);
  /// A learning job of the skill starts (true) or ends (false).
  void SetLearning(const std::string& skill, bool learning);
  /// A consolidation of the skill, attempted after version `after`: learned (`ok`) or not, and
  /// what it did in words (SkillCounts::last_consolidation).
  void RecordConsolidation(const std::string& skill, std::int64_t after, bool ok,
                           const std::string& what);
  /// A retention run of the skill that removed something, in words (SkillCounts::last_retention).
  void RecordRetention(const std::string& skill, const std::string& what);
  /// The version after which the skill's last consolidation failed, 0 when none did.
  std::int64_t ConsolidationFailedAfter(const std::string& skill) const;
  /// Quarantines the skill (reported as an error): see SkillCounts::quarantine.
  void Quarantine(const std::string& skill, const std::string& reason);
  /// Lifts the quarantine (an import gave the skill a readable version).
  void Release(const std::string& skill);
  /// The reason the skill is quarantined, or "".
  std::string QuarantineOf(const std::string& skill) const;

  void CountPublished();
  void CountFailedModel(const std::string& skill);
  void CountAdminRequest();
  /// A batch (`admin` false) or admin request refused for its sender's lack of permission;
  /// `refusal` (who, what, why) becomes the status's last_refusal.
  void CountRefused(bool admin, const std::string& refusal);
  void AddTiming(VersionTiming timing);
  /// Replaces the recorded timing of timing.skill's timing.version with `timing` (its parts
  /// measured after it was recorded: publish_s, total_s, other_s); nothing when it is gone.
  void UpdateTiming(const VersionTiming& timing);
  /// Logs the error and keeps it as the last one.
  void NoteError(const std::string& error);
  /// Reports a condition that keeps the daemon from its work (a transient store failure):
  /// logged when it starts or changes, shown by status until ClearCondition().
  void SetCondition(const std::string& condition);
  /// The condition is over (e.g. the store took a write again); logged when there was one.
  void ClearCondition();
  std::string condition() const;

  DaemonCounters counters() const;
  std::size_t queue_depth() const;
  std::vector<VersionTiming> timings() const;
  std::vector<std::string> skills() const;

  /// Calls f(const RegistryData&) under the registry's lock, so that what f reads from the store
  /// and the counts agree (every path changes the store first, then the counts).
  template <typename F>
  auto View(F f) const {
    std::lock_guard lock(mu_);
    return f(data_);
  }

 private:
  struct Runtime {
    SkillFacts facts;
    std::map<std::string, IngestTiming> ingest;  ///< By core::BatchLabel.
  };

  StatusSignal& status_;
  mutable std::mutex mu_;
  RegistryData data_;
  std::map<std::string, Runtime> runtime_;
};

}  // namespace attractor::server
