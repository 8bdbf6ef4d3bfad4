#include "learning.hpp"

#include <spdlog/spdlog.h>

#include "attractor/core/model_io.hpp"
#include "attractor/dds/convert.hpp"
#include "learner.hpp"

namespace attractor::server {

bool Learning::LearnQueued(const std::string& skill) {
  for (;;) {
    if (stopping_()) return true;
    std::vector<BatchRecord> pending;
    try {
      if (!store_.GetSkill(skill)) return true;  // deleted
      pending = store_.PendingBatches(skill);
    } catch (const std::exception& e) {
      registry_.NoteError("learning " + skill + ": cannot read queued batches: " + e.what());
      return false;
    }
    if (pending.empty()) return true;
    try {
      LearnBatch(skill, pending.front());
    } catch (const std::exception& e) {
      const std::string reason = std::string("learning failed: ") + e.what();
      registry_.NoteError("batch " + std::to_string(pending.front().id) + " of " + skill + ": " +
                          reason);
      try {
        store_.MarkBatchFailed(pending.front().id, reason);
        registry_.Dequeue(skill, 1);
      } catch (const std::exception& e2) {
        registry_.NoteError("batch " + std::to_string(pending.front().id) + " of " + skill +
                            ": cannot mark it failed: " + e2.what());
        return false;  // do not spin on a store that fails
      }
    }
  }
}

void Learning::LearnBatch(const std::string& skill, const BatchRecord& record) {
  VersionTiming timing;
  timing.skill = skill;
  timing.batch =
      dds::BatchLabel(skill, record.key.robot, static_cast<std::uint64_t>(record.key.epoch),
                      static_cast<std::uint64_t>(record.key.sequence));
  if (const std::optional<IngestTiming> t = registry_.TakeIngest(skill, timing.batch)) {
    timing.validate_s = t->validate_s;
    timing.persist_s = t->persist_s;
    timing.queued_s = std::chrono::duration<double>(SteadyClock::now() - t->acked_at).count();
  }
  const core::DemonstrationBatch batch =
      core::ParseDemonstrations(record.payload, {}, "stored batch " + std::to_string(record.id));
  const std::optional<Head> head = versions_.HeadOf(skill);
  VersionName name;
  name.skill = skill;
  name.version = versions_.NextVersion(skill);
  if (head) name.parent = head->version;
  const LearnOutcome outcome = Learn(head, batch.demonstrations, name, config_.MakeFitOptions(),
                                     config_.MakeUpdateOptions());
  timing.learn_s = outcome.learn_s;
  if (!outcome.version) {
    store_.MarkBatchFailed(record.id, outcome.failure);
    registry_.NoteError("batch " + timing.batch + ": " + outcome.failure);
    registry_.Dequeue(skill, 1);
    registry_.AddTiming(timing);
    return;
  }
  NewModelVersion nv = *outcome.version;
  nv.learned_batches = {record.id};
  const AddVersionResult added = versions_.Add(skill, std::move(nv), &timing);
  if (added.info.version != name.version) {
    registry_.NoteError(skill + ": version numbering: stored v" +
                        std::to_string(added.info.version) + " but its payload says v" +
                        std::to_string(name.version));
  }
  spdlog::info(
      "{} v{} learned from batch {}: K = {}, learn {:.3f} s, store {:.1f} ms, publish "
      "{:.1f} ms",
      skill, added.info.version, timing.batch, added.info.k, timing.learn_s, timing.store_s * 1e3,
      timing.publish_s * 1e3);
}

}  // namespace attractor::server
