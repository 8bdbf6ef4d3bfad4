#include "ingest.hpp"

#include <spdlog/spdlog.h>

#include <map>
#include <set>
#include <span>
#include <string>
#include <vector>

#include "attractor/dds/convert.hpp"
#include "attractor/model/format.hpp"
#include "attractor/model/model_io.hpp"
#include "attractor/model/names.hpp"
#include "batch_check.hpp"

namespace attractor::server {

using Batch = attractor_msg_DemonstrationBatch;

void Ingest::Ack(const Batch& msg, attractor_msg_BatchStatus status, const std::string& reason,
                 std::uint64_t model_version, std::optional<std::string_view> robot) {
  acks_.Send(AckFields{dds::View(msg.skill), robot ? *robot : dds::View(msg.robot), msg.epoch,
                       msg.sequence_number, status, reason, model_version,
                       dds::View(msg.header.frame_id)});
}

bool Ingest::Permitted(const Received<Batch>& received) {
  const Batch& msg = *received.data;
  const std::string_view skill = dds::View(msg.skill);
  const std::string_view robot = dds::View(msg.robot);
  // Only refusals are logged here (the accepted path labels the batch in HandleGroup).
  const auto label = [&] { return core::BatchLabel(skill, robot, msg.epoch, msg.sequence_number); };
  if (!received.partition) {
    // Its writer left before the batch was read: who sent it cannot be told. Not final.
    registry_.CountUnavailable();
    spdlog::warn("batch {} not taken: its writer left before it was read (sender unknown)",
                 label());
    Ack(msg, attractor_msg_BATCH_STATUS_UNAVAILABLE,
        "not stored, re-send: its writer left before the daemon read it", 0);
    return false;
  }
  const std::string expected = dds::BatchPartition(robot, skill);
  if (*received.partition == expected) return true;
  // The robot that really sent it: the one its writer's partition names (with DDS Security,
  // the authenticated robot), never the one the batch claims.
  const std::string_view partition = *received.partition;
  std::optional<std::string> sender;
  if (partition.substr(0, dds::kBatchPartitionPrefix.size()) == dds::kBatchPartitionPrefix) {
    const std::string_view rest = partition.substr(dds::kBatchPartitionPrefix.size());
    if (const auto slash = rest.rfind('/'); slash != std::string_view::npos && slash > 0) {
      sender = std::string(rest.substr(0, slash));
    }
  }
  const std::string reason =
      "not permitted: its writer is in partition \"" + core::ShownName(partition) +
      "\", not in \"" + core::ShownName(expected) +
      "\" of the batch's robot and skill (with DDS Security: the sender's permissions do not "
      "grant this robot and skill)";
  const std::string shown = label();
  spdlog::warn("batch {} refused: {}", shown, reason);
  registry_.CountRefused(false, "batch " + shown + ": " + reason);
  if (sender) {
    Ack(msg, attractor_msg_BATCH_STATUS_REJECTED, reason, 0, *sender);
  }
  return false;
}

void Ingest::HandleGroup(std::span<const Received<Batch>> group) {
  // 1. Check each batch; rejections are answered at once (they store nothing).
  struct Candidate {
    const Batch* msg;
    std::string skill;
    std::string label;
    core::DemonstrationBatch batch;
    double validate_s = 0.0;
    double receive_s = 0.0;
  };
  std::vector<Candidate> candidates;
  // The facts of a skill that this group introduces: its later batches are checked against
  // its first one, as they would be one at a time.
  std::map<std::string, SkillFacts> introduced;
  for (const Received<Batch>& received : group) {
    // Another daemon's skill: it answers (every daemon of a shared store reads every batch).
    if (ownership_ != nullptr &&
        !ownership_->Serves(std::string(dds::View(received.data->skill)))) {
      continue;
    }
    if (!Permitted(received)) continue;
    const Batch* msg = received.data;
    const auto t0 = SteadyClock::now();
    // Written to taken (transport and Cyclone's deserialization), on the robot's clock: 0 when
    // that clock runs ahead of this one.
    const double receive_s =
        std::max(0.0, static_cast<double>(dds_time() - received.source_timestamp) * 1e-9);
    std::string skill(dds::View(msg->skill));
    std::string label =
        core::BatchLabel(skill, dds::View(msg->robot), msg->epoch, msg->sequence_number);
    if (const std::string quarantine = registry_.QuarantineOf(skill); !quarantine.empty()) {
      registry_.CountUnavailable();
      Ack(*msg, attractor_msg_BATCH_STATUS_UNAVAILABLE,
          "not stored, re-send later: skill \"" + skill + "\" is quarantined: " + quarantine, 0);
      continue;
    }
    SkillFacts facts = registry_.Facts(skill);
    if (!facts.dim) {
      if (auto it = introduced.find(skill); it != introduced.end()) facts = it->second;
    }
    BatchVerdict verdict =
        CheckBatch(*msg, config_.limits, skill, facts, config_.learning.attractor_tolerance);
    if (verdict.rejection) {
      spdlog::warn("batch {} rejected: {}{}", label, *verdict.rejection,
                   verdict.detail.empty() ? "" : " (" + verdict.detail + ")");
      registry_.CountRejected(skill);
      Ack(*msg, attractor_msg_BATCH_STATUS_REJECTED, *verdict.rejection, 0);
      continue;
    }
    if (!facts.dim) {
      introduced[skill] = SkillFacts{verdict.batch.demonstrations.dim(),
                                     verdict.batch.demonstrations.EstimateAttractor()};
    }
    candidates.push_back(Candidate{msg, std::move(skill), std::move(label),
                                   std::move(verdict.batch), core::SecondsSince(t0), receive_s});
  }
  if (candidates.empty()) return;

  // 2. One transaction, one fsync, for every valid batch of the group. Timings are recorded
  // before the commit: a worker may pick a batch up as soon as it is committed.
  const auto t1 = SteadyClock::now();  // persist: serialization and the transaction
  std::vector<NewBatch> rows;
  rows.reserve(candidates.size());
  for (const Candidate& c : candidates) {
    registry_.RecordIngest(c.skill, c.label, c.receive_s, c.validate_s);
    rows.push_back(NewBatch{c.skill,
                            BatchKey{c.batch.id.robot, static_cast<std::int64_t>(c.batch.id.epoch),
                                     static_cast<std::int64_t>(c.batch.id.sequence)},
                            core::SerializeDemonstrations(c.batch), c.batch.demonstrations.size(),
                            c.batch.demonstrations.total_samples(), std::nullopt});
  }
  std::vector<InsertBatchResult> results;
  try {
    for (;;) {
      try {
        results = store_.InsertBatches(rows);
        break;
      } catch (const LeaseLost& e) {
        // The skill went to another daemon since this one took the batch: that one stores and
        // answers it (its robot re-sends until answered). The rest of the group is stored.
        spdlog::warn("{}", e.what());
        if (ownership_ != nullptr) ownership_->NoteLost(e.skill());
        std::vector<NewBatch> kept_rows;
        std::vector<Candidate> kept;
        for (std::size_t i = 0; i < rows.size(); ++i) {
          if (rows[i].skill == e.skill()) {
            registry_.TakeIngest(candidates[i].skill, candidates[i].label);
            continue;
          }
          kept_rows.push_back(std::move(rows[i]));
          kept.push_back(std::move(candidates[i]));
        }
        if (kept.size() == candidates.size()) throw;  // not one of this group's skills
        rows = std::move(kept_rows);
        candidates = std::move(kept);
        if (candidates.empty()) return;
      }
    }
  } catch (const StoreError& e) {
    // Valid, but not stored: the robots hear why and keep the batches to re-send them.
    registry_.SetCondition(std::string("storage: cannot store batches: ") + e.what());
    for (const Candidate& c : candidates) {
      registry_.TakeIngest(c.skill, c.label);
      registry_.CountUnavailable();
      Ack(*c.msg, attractor_msg_BATCH_STATUS_UNAVAILABLE,
          std::string("not stored, re-send later: ") + e.what(), 0);
    }
    return;
  }
  registry_.ClearCondition();
  const double persist_s = core::SecondsSince(t1);

  // 3. Acknowledge only now: every batch of the group is committed.
  std::set<std::string> woken;
  for (std::size_t i = 0; i < candidates.size(); ++i) {
    const Candidate& c = candidates[i];
    const InsertBatchResult& result = results[i];
    const std::uint64_t stored_version =
        result.model_version ? static_cast<std::uint64_t>(*result.model_version) : 0;
    if (result.outcome == InsertOutcome::kConflict) {
      registry_.TakeIngest(c.skill, c.label);
      registry_.CountRejected(c.skill);
      const std::string reason =
          "batch " + c.batch.id.robot + "/" + std::to_string(c.batch.id.epoch) + "/" +
          std::to_string(c.batch.id.sequence) +
          " already stored with other content (stored batch " + std::to_string(result.batch_id) +
          ", " + std::string(ToString(result.status)) +
          "): the first is kept; send new content under a new id";
      spdlog::warn("batch {} rejected: {}", c.label, reason);
      Ack(*c.msg, attractor_msg_BATCH_STATUS_REJECTED, reason, stored_version);
      continue;
    }
    if (result.outcome == InsertOutcome::kDuplicate) {
      registry_.CountDuplicate(c.skill, c.label);
      spdlog::info("batch {} duplicate of stored batch {} ({})", c.label, result.batch_id,
                   ToString(result.status));
      Ack(*c.msg, attractor_msg_BATCH_STATUS_DUPLICATE,
          "batch id already accepted (stored batch " + std::to_string(result.batch_id) + ", " +
              std::string(ToString(result.status)) + ")",
          stored_version);
      continue;
    }
    const core::Demonstrations& demos = c.batch.demonstrations;
    registry_.LearnFacts(c.skill, demos.dim(), demos.EstimateAttractor());
    registry_.CountAccepted(c.skill, c.label, persist_s);
    Ack(*c.msg, attractor_msg_BATCH_STATUS_ACCEPTED, "", 0);
    spdlog::info(
        "batch {} accepted as stored batch {} ({} trajectories, {} samples; receive {:.1f} ms, "
        "validate {:.1f} ms, persist {:.1f} ms, {} in the commit)",
        c.label, result.batch_id, demos.size(), demos.total_samples(), c.receive_s * 1e3,
        c.validate_s * 1e3, persist_s * 1e3, candidates.size());
    woken.insert(c.skill);
  }
  for (const std::string& skill : woken) {
    publisher_.Prepare(skill);
    scheduler_.Wake(skill);
  }
}

}  // namespace attractor::server
