#include "ingest.hpp"

#include <spdlog/spdlog.h>

#include "attractor/core/format.hpp"
#include "attractor/core/model_io.hpp"
#include "attractor/dds/convert.hpp"
#include "batch_check.hpp"

namespace attractor::server {

using Batch = attractor_msg_DemonstrationBatch;

void Ingest::Ack(const Batch& msg, attractor_msg_BatchStatus status, const std::string& reason,
                 std::uint64_t model_version) {
  dds::Message<attractor_msg_BatchAck> ack;
  ack->header.stamp = dds::WireNow();
  ack->header.frame_id = dds::DupString(dds::View(msg.header.frame_id));
  ack->skill = dds::DupString(dds::EchoName(dds::View(msg.skill)));
  ack->robot = dds::DupString(dds::EchoName(dds::View(msg.robot)));
  ack->epoch = msg.epoch;
  ack->sequence_number = msg.sequence_number;
  ack->status = status;
  ack->reason = dds::DupString(reason);
  ack->model_version = model_version;
  acks_.Write(ack.get());
}

void Ingest::Handle(const Batch& msg) {
  const auto t0 = SteadyClock::now();
  const std::string skill(dds::View(msg.skill));
  const std::string label =
      dds::BatchLabel(skill, dds::View(msg.robot), msg.epoch, msg.sequence_number);
  if (const std::string quarantine = registry_.QuarantineOf(skill); !quarantine.empty()) {
    registry_.CountUnavailable();
    Ack(msg, attractor_msg_BATCH_STATUS_UNAVAILABLE,
        "not stored, re-send later: skill \"" + skill + "\" is quarantined: " + quarantine, 0);
    return;
  }
  const SkillFacts facts = registry_.Facts(skill);
  BatchVerdict verdict =
      CheckBatch(msg, config_.limits, skill, facts, config_.learning.attractor_tolerance);
  if (verdict.rejection) {
    spdlog::warn("batch {} rejected: {}", label, *verdict.rejection);
    registry_.CountRejected(skill);
    Ack(msg, attractor_msg_BATCH_STATUS_REJECTED, *verdict.rejection, 0);
    return;
  }
  const core::DemonstrationBatch& batch = verdict.batch;
  const double validate_s = core::SecondsSince(t0);

  // Recorded before the insert: a worker may pick the batch up as soon as it is committed.
  registry_.RecordIngest(skill, label, validate_s);
  const auto t1 = SteadyClock::now();
  const BatchKey key{batch.id.robot, static_cast<std::int64_t>(batch.id.epoch),
                     static_cast<std::int64_t>(batch.id.sequence)};
  InsertBatchResult result;
  try {
    result = store_.InsertBatch(skill, key, core::SerializeDemonstrations(batch));
  } catch (const StoreError& e) {
    // Valid, but not stored: the robot hears why and keeps the batch to re-send it.
    registry_.TakeIngest(skill, label);
    registry_.CountUnavailable();
    registry_.SetCondition(std::string("storage: cannot store batches: ") + e.what());
    Ack(msg, attractor_msg_BATCH_STATUS_UNAVAILABLE,
        std::string("not stored, re-send later: ") + e.what(), 0);
    return;
  }
  registry_.ClearCondition();
  const double persist_s = core::SecondsSince(t1);

  if (result.outcome == InsertOutcome::kConflict) {
    registry_.TakeIngest(skill, label);
    registry_.CountRejected(skill);
    const std::string reason =
        "batch " + batch.id.robot + "/" + std::to_string(batch.id.epoch) + "/" +
        std::to_string(batch.id.sequence) + " already stored with other content (stored batch " +
        std::to_string(result.batch_id) + ", " + std::string(ToString(result.status)) +
        "): the first is kept; send new content under a new id";
    spdlog::warn("batch {} rejected: {}", label, reason);
    Ack(msg, attractor_msg_BATCH_STATUS_REJECTED, reason,
        result.model_version ? static_cast<std::uint64_t>(*result.model_version) : 0);
    return;
  }
  if (result.outcome == InsertOutcome::kDuplicate) {
    registry_.CountDuplicate(skill, label);
    spdlog::info("batch {} duplicate of stored batch {} ({})", label, result.batch_id,
                 ToString(result.status));
    Ack(msg, attractor_msg_BATCH_STATUS_DUPLICATE,
        "batch id already accepted (stored batch " + std::to_string(result.batch_id) + ", " +
            std::string(ToString(result.status)) + ")",
        result.model_version ? static_cast<std::uint64_t>(*result.model_version) : 0);
    return;
  }
  registry_.LearnFacts(skill, batch.demonstrations.dim(), batch.demonstrations.EstimateAttractor());
  registry_.CountAccepted(skill, label, persist_s);
  // Acknowledge only now: the batch is committed.
  Ack(msg, attractor_msg_BATCH_STATUS_ACCEPTED, "", 0);
  spdlog::info(
      "batch {} accepted as stored batch {} ({} trajectories, {} samples; validate "
      "{:.1f} ms, persist {:.1f} ms)",
      label, result.batch_id, batch.demonstrations.size(), batch.demonstrations.total_samples(),
      validate_s * 1e3, persist_s * 1e3);
  scheduler_.Wake(skill);
}

}  // namespace attractor::server
