#include "learning.hpp"

#include <spdlog/spdlog.h>

#include "attractor/model/format.hpp"
#include "attractor/model/model_io.hpp"
#include "attractor/model/names.hpp"
#include "learner.hpp"
#include "relearn.hpp"
#include "retention.hpp"

namespace attractor::server {
namespace {

std::string Label(const std::string& skill, const BatchRecord& record) {
  return core::BatchLabel(skill, record.key.robot, static_cast<std::uint64_t>(record.key.epoch),
                          static_cast<std::uint64_t>(record.key.sequence));
}

std::string GroupLabel(const std::string& skill, const std::vector<BatchRecord>& group) {
  std::string label = Label(skill, group.front());
  if (group.size() > 1) label += " (+" + std::to_string(group.size() - 1) + " more)";
  return label;
}

// Status shows the skill as learning while this lives.
class LearningFlag {
 public:
  LearningFlag(SkillRegistry& registry, const std::string& skill)
      : registry_(registry), skill_(skill) {
    registry_.SetLearning(skill_, true);
  }
  ~LearningFlag() { registry_.SetLearning(skill_, false); }
  LearningFlag(const LearningFlag&) = delete;
  LearningFlag& operator=(const LearningFlag&) = delete;

 private:
  SkillRegistry& registry_;
  const std::string& skill_;
};

}  // namespace

void Learning::FollowUp(const std::string& skill, const std::vector<BatchRecord>& batches,
                        attractor_msg_BatchStatus status, const std::string& reason,
                        std::uint64_t version) {
  for (const BatchRecord& b : batches) {
    acks_.FollowUp(AckFields{skill, b.key.robot, static_cast<std::uint64_t>(b.key.epoch),
                             static_cast<std::uint64_t>(b.key.sequence), status, reason, version,
                             ""});
  }
}

LearnProgress Learning::StoreTrouble(const std::string& skill, const std::string& what,
                                     const std::exception& e) {
  if (dynamic_cast<const LeaseLost*>(&e) != nullptr) {
    // Another daemon holds the skill now: it learns these batches.
    if (ownership_ != nullptr) ownership_->NoteLost(skill);
    return LearnProgress::kDone;
  }
  registry_.SetCondition("storage: learning " + skill + ": " + what + ": " + e.what() +
                         " (its batches stay queued; retried with backoff)");
  return LearnProgress::kRetryLater;
}

LearnProgress Learning::LearnQueued(const std::string& skill) {
  const auto max_group = static_cast<std::size_t>(config_.learning.max_batches_per_version);
  std::size_t group_size = max_group;
  for (;;) {
    if (cancel_.cancelled()) return LearnProgress::kDone;
    if (!registry_.QuarantineOf(skill).empty()) return LearnProgress::kDone;
    if (ownership_ != nullptr && !ownership_->Owns(skill)) return LearnProgress::kDone;
    std::vector<BatchRecord> group;
    SteadyClock::time_point read_start;
    try {
      if (!store_.GetSkill(skill)) return LearnProgress::kDone;  // deleted
      // A candidate held for review: the skill's later batches wait for the operator (approve
      // or reject wakes the skill), so that no version is learned on top of an undecided one.
      if (store_.PendingCandidate(skill)) return LearnProgress::kDone;
      read_start = SteadyClock::now();
      group = store_.PendingBatches(skill, group_size, config_.learning.max_bytes_per_version);
    } catch (const std::exception& e) {
      return StoreTrouble(skill, "cannot read queued batches", e);
    }
    if (group.empty()) return LearnProgress::kDone;
    const bool alone = group.size() == 1;
    try {
      const bool learned = LearnGroup(skill, group, /*record_failure=*/alone, read_start);
      registry_.ClearCondition();
      // A group that cannot be learned: its oldest batch alone next, to fail only that one.
      group_size = learned || alone ? max_group : 1;
    } catch (const std::exception& e) {
      if (IsTransient(e)) return StoreTrouble(skill, "cannot store the outcome", e);
      if (!alone) {
        group_size = 1;
        continue;
      }
      const std::string reason = std::string("learning failed: ") + e.what();
      registry_.NoteError("batch " + Label(skill, group.front()) + ": " + reason);
      try {
        store_.MarkBatchFailed(group.front().id, reason);
        registry_.Dequeue(skill, 1);
      } catch (const std::exception& e2) {
        return StoreTrouble(skill, "cannot mark batch " + Label(skill, group.front()) + " failed",
                            e2);
      }
      FollowUp(skill, {group.front()}, attractor_msg_BATCH_STATUS_FAILED, reason, 0);
      group_size = max_group;
    }
  }
}

bool Learning::LearnGroup(const std::string& skill, const std::vector<BatchRecord>& group,
                          bool record_failure, SteadyClock::time_point read_start) {
  VersionTiming timing;
  timing.skill = skill;
  timing.batch = GroupLabel(skill, group);
  timing.batches = static_cast<int>(group.size());
  const core::Demonstrations demos = CombineBatches(group);
  const std::optional<Head> head = versions_.HeadOf(skill);
  core::UpdateOptions update = config_.MakeUpdateOptions();
  if (head && config_.learning.history_batches > 0) {
    update.history = StoredHistory(store_, skill, config_.learning.history_batches,
                                   config_.learning.history_max_samples);
  }
  timing.read_s = std::chrono::duration<double>(SteadyClock::now() - read_start).count();
  const VersionName name = versions_.NextName(
      skill, VersionWriter::Parent::kNewestGood, "",
      group.size() > 1 ? "learned from " + std::to_string(group.size()) + " batches" : "");
  const core::StopToken stop = cancel_.WithBudget(config_.learning.max_learn_s);
  core::FitOptions fit = config_.MakeFitOptions();
  fit.stop = stop;
  update.stop = stop;
  LearnOutcome outcome;
  {
    const LearningFlag flag(registry_, skill);
    outcome = Learn(head, demos, name, fit, update, &config_.learning.consolidation);
  }
  timing.learn_s = outcome.learn_s;
  timing.metrics_s = outcome.metrics_s;
  if (cancel_.cancelled()) {
    // The daemon stops: nothing is recorded, the batches stay queued for the next start.
    spdlog::info("{}: learning {} stopped, its batch(es) stay queued", skill, timing.batch);
    return true;
  }
  const bool ok = outcome.version && outcome.version->status == VersionStatus::kOk;
  if (!ok && !record_failure) {
    spdlog::warn("{}: {} batches could not be learned together ({}); learning the oldest alone",
                 skill, group.size(),
                 outcome.version ? outcome.version->failure_reason : outcome.failure);
    return false;
  }
  // Unlike the model (another motion, other units): held or refused, per the policy, batch by
  // batch (a group that looks unlike is learned one batch at a time, to find which).
  const UnlikeBatchPolicy policy = config_.learning.on_unlike_batch;
  const bool unlike = ok && outcome.resemblance &&
                      (outcome.resemblance->unlike || outcome.resemblance->other_units);
  if (unlike && policy != UnlikeBatchPolicy::kLearn && group.size() > 1) {
    spdlog::warn("{}: {} batches look unlike the model together; learning them one at a time",
                 skill, group.size());
    return false;
  }
  std::string unlike_reason;
  for (const core::FitWarning& w : outcome.resemblance_warnings) {
    unlike_reason += (unlike_reason.empty() ? "" : "; ") + w.message + " [" + w.code + "]";
  }
  // The outcome is recorded: the ingest timings of these batches are consumed.
  std::optional<SteadyClock::time_point> received_at;
  for (std::size_t i = 0; i < group.size(); ++i) {
    const std::optional<IngestTiming> t = registry_.TakeIngest(skill, Label(skill, group[i]));
    if (i == 0 && t) {
      timing.receive_s = t->receive_s;
      timing.validate_s = t->validate_s;
      timing.persist_s = t->persist_s;
      timing.queued_s =
          std::max(0.0, std::chrono::duration<double>(read_start - t->acked_at).count());
      received_at = t->received_at;
    }
  }
  if (!outcome.version) {
    store_.MarkBatchFailed(group.front().id, outcome.failure);
    registry_.NoteError("batch " + timing.batch + ": " + outcome.failure);
    registry_.Dequeue(skill, 1);
    registry_.AddTiming(timing);
    FollowUp(skill, {group.front()}, attractor_msg_BATCH_STATUS_FAILED,
             "learning failed: " + outcome.failure, 0);
    return false;
  }
  if (unlike && policy == UnlikeBatchPolicy::kReject) {
    const std::string reason = "not learned (learning.on_unlike_batch = reject): " + unlike_reason +
                               " (attractorctl include takes it back)";
    store_.MarkBatchRejected(group.front().id, reason);
    registry_.Dequeue(skill, 1);
    registry_.AddTiming(timing);
    spdlog::warn("batch {} refused: {}", timing.batch, reason);
    FollowUp(skill, {group.front()}, attractor_msg_BATCH_STATUS_FAILED, reason, 0);
    return true;
  }
  NewModelVersion nv = *outcome.version;
  for (const BatchRecord& b : group) nv.learned_batches.push_back(b.id);
  if (outcome.resemblance) {
    nv.resemblance = ResemblanceJson(*outcome.resemblance, outcome.resemblance_warnings).dump();
  }
  if (unlike && policy == UnlikeBatchPolicy::kHold) {
    nv.candidate = true;
    nv.review_reason = unlike_reason;
  }
  const AddVersionResult added = versions_.Add(skill, nv, &timing);
  // The whole way, written to published (known for a batch this daemon took in; not for one
  // read back after a restart), and what lies between the parts.
  if (received_at) {
    timing.total_s = std::chrono::duration<double>(SteadyClock::now() - *received_at).count();
    timing.other_s =
        std::max(0.0, timing.total_s - (timing.receive_s + timing.validate_s + timing.persist_s +
                                        timing.queued_s + timing.read_s + timing.learn_s +
                                        timing.metrics_s + timing.store_s + timing.publish_s));
    registry_.UpdateTiming(timing);
  }
  if (added.info.version != name.version) {
    registry_.NoteError(skill + ": version numbering: stored v" +
                        std::to_string(added.info.version) + " but its payload says v" +
                        std::to_string(name.version));
  }
  const auto stored = static_cast<std::uint64_t>(added.info.version);
  if (nv.candidate) {
    spdlog::warn("{} v{} held for review, not activated (attractorctl approve or reject): {}",
                 skill, stored, unlike_reason);
    FollowUp(skill, group, attractor_msg_BATCH_STATUS_HELD, unlike_reason, stored);
  } else if (ok) {
    // An empty reason: learned and active (a pinned skill does not follow its new versions).
    FollowUp(skill, group, attractor_msg_BATCH_STATUS_LEARNED,
             added.activation == Activation::kPinned
                 ? "not active: the skill is pinned (attractorctl unpin " + skill + ")"
                 : "",
             stored);
  } else {
    FollowUp(skill, group, attractor_msg_BATCH_STATUS_FAILED,
             "learning failed: the model of v" + std::to_string(stored) +
                 " failed its checks: " + added.info.failure_reason,
             stored);
  }
  spdlog::info(
      "{} v{} learned from {}: K = {}; receive {:.1f} ms, validate {:.1f} ms, persist {:.1f} ms, "
      "queued {:.1f} ms, read {:.1f} ms, learn {:.3f} s, metrics {:.3f} s, store {:.1f} ms, "
      "publish {:.1f} ms, other {:.1f} ms: total {:.3f} s (written by the robot to published)",
      skill, added.info.version,
      group.size() > 1 ? std::to_string(group.size()) + " batches " + timing.batch
                       : "batch " + timing.batch,
      added.info.k, timing.receive_s * 1e3, timing.validate_s * 1e3, timing.persist_s * 1e3,
      timing.queued_s * 1e3, timing.read_s * 1e3, timing.learn_s, timing.metrics_s,
      timing.store_s * 1e3, timing.publish_s * 1e3, timing.other_s * 1e3, timing.total_s);
  if (ok && !nv.candidate && head && !outcome.consolidation_due.empty()) {
    const std::int64_t failed_after = registry_.ConsolidationFailedAfter(skill);
    const int wait = config_.learning.consolidation.every_updates > 0
                         ? config_.learning.consolidation.every_updates
                         : core::ConsolidationPolicy{}.every_updates;
    if (failed_after == 0 || added.info.version - failed_after >= wait) {
      const core::StabilityVariant variant =
          head->state.model.params.lyapunov == core::LyapunovType::kPqlf
              ? core::StabilityVariant::kO3
              : config_.learning.variant;
      Consolidate(skill, added.info.version, outcome.consolidation_due, variant, added.info.k);
    }
  }
  Retain(skill, added.info.version - 1);
  return ok;
}

void Learning::Retain(const std::string& skill, std::int64_t before) {
  if (cancel_.cancelled()) return;
  try {
    const std::optional<SkillInfo> info = store_.GetSkill(skill);
    if (!info || !RetentionDue(config_.retention, before, info->latest_version.value_or(0))) {
      return;
    }
    const RetentionReport report = server::Retain(store_, config_.retention, skill, false);
    if (report.removed()) {
      registry_.RecordRetention(
          skill, "after v" + std::to_string(*info->latest_version) + ": " + RetentionWords(report));
    }
  } catch (const std::exception& e) {
    // Nothing was removed (one transaction; a lost lease too); the next run tries again.
    registry_.NoteError(skill + ": retention failed: " + e.what());
  }
}

void Learning::Consolidate(const std::string& skill, std::int64_t after, const std::string& reason,
                           core::StabilityVariant variant, int k_before) {
  if (cancel_.cancelled()) return;
  spdlog::info("{}: consolidating after v{}: {}", skill, after, reason);
  RelearnRequest request;
  request.skill = skill;
  request.variant = variant;
  request.consolidation = true;
  request.source = "consolidation";
  request.notes = "consolidation (" + reason + ")";
  try {
    RelearnResult r;
    {
      const LearningFlag flag(registry_, skill);
      r = Relearn(store_, versions_, config_, cancel_, request);
    }
    if (cancel_.cancelled()) return;
    if (r.added && r.added->info.status == VersionStatus::kOk) {
      const ModelVersionInfo& info = r.added->info;
      const std::string what = "v" + std::to_string(info.version) + " from " +
                               std::to_string(r.batches) + " batch(es) in " +
                               core::FormatNumber(r.seconds) + " s: K " + std::to_string(k_before) +
                               " -> " + std::to_string(info.k) + " (" + reason + ")";
      registry_.RecordConsolidation(skill, after, true, what);
      spdlog::info("{} v{} consolidated from {} batch(es) in {:.3f} s ({}): K {} -> {} ({})", skill,
                   info.version, r.batches, r.seconds, ToString(r.added->activation), k_before,
                   info.k, reason);
      return;
    }
    const std::string why = r.added ? "v" + std::to_string(r.added->info.version) +
                                          " failed its checks: " + r.added->info.failure_reason
                            : r.batches == 0 ? std::string("no learned batches to learn from")
                                             : r.failure;
    registry_.RecordConsolidation(
        skill, after, false,
        "failed after v" + std::to_string(after) + ": " + why + " (" + reason + ")");
    spdlog::warn("{}: consolidation after v{} failed, v{} stays: {}", skill, after, after, why);
  } catch (const std::exception& e) {
    registry_.RecordConsolidation(skill, after, false,
                                  "failed after v" + std::to_string(after) + ": " + e.what());
    registry_.NoteError(skill + ": consolidation after v" + std::to_string(after) +
                        " failed: " + e.what());
  }
}

}  // namespace attractor::server
