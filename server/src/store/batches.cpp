// The store's batches: inserted with their producer id (a duplicate or a conflict told apart),
// read back in arrival order, and marked learned or failed.
#include <optional>
#include <span>
#include <string>
#include <vector>

#include "attractor/model/error.hpp"
#include "attractor/server/store.hpp"
#include "store_internal.hpp"

namespace attractor::server {

using namespace internal;  // the connection, statements and row helpers (store_internal.hpp)

namespace {

// One batch into an open transaction.
InsertBatchResult InsertOne(const Connection& db, std::string_view skill, const BatchKey& key,
                            const Bytes& payload, std::optional<std::int64_t> demos,
                            std::optional<std::int64_t> samples,
                            std::optional<std::int64_t> received_at_ms) {
  EnsureSkill(db, skill);
  InsertBatchResult result;
  {
    Statement s(db,
                "INSERT INTO batches (skill, robot, epoch, sequence, received_at, payload, status,"
                " demos, samples)"
                " VALUES (?1, ?2, ?3, ?4, ?5, ?6, 'queued', ?7, ?8)"
                " ON CONFLICT (skill, robot, epoch, sequence) DO NOTHING RETURNING id");
    s.BindText(1, skill)
        .BindText(2, key.robot)
        .BindInt64(3, key.epoch)
        .BindInt64(4, key.sequence)
        .BindInt64(5, received_at_ms.value_or(NowMs()))
        .BindBlob(6, payload)
        .BindOptionalInt64(7, demos)
        .BindOptionalInt64(8, samples);
    if (s.Step() == StepResult::kRow) {
      result.outcome = InsertOutcome::kInserted;
      result.batch_id = s.ColumnInt64(0);
      result.status = BatchStatus::kQueued;
      return result;
    }
  }
  Statement s(db,
              "SELECT id, status, model_version, payload = ?5 FROM batches"
              " WHERE skill = ?1 AND robot = ?2 AND epoch = ?3 AND sequence = ?4");
  s.BindText(1, skill)
      .BindText(2, key.robot)
      .BindInt64(3, key.epoch)
      .BindInt64(4, key.sequence)
      .BindBlob(5, payload);
  if (s.Step() != StepResult::kRow) {
    throw StoreError("store '" + db.label() + "': batch insert neither inserted nor found");
  }
  result.outcome = s.ColumnInt64(3) != 0 ? InsertOutcome::kDuplicate : InsertOutcome::kConflict;
  result.batch_id = s.ColumnInt64(0);
  result.status = ParseBatchStatus(db, s.ColumnText(1));
  result.model_version = s.ColumnOptionalInt64(2);
  return result;
}

}  // namespace

InsertBatchResult Store::InsertBatch(std::string_view skill, const BatchKey& key,
                                     const Bytes& payload) {
  const NewBatch batch{std::string(skill), key, payload, std::nullopt, std::nullopt, std::nullopt};
  return InsertBatches(std::span<const NewBatch>(&batch, 1)).front();
}

std::vector<InsertBatchResult> Store::InsertBatches(std::span<const NewBatch> batches) {
  for (const NewBatch& b : batches) {
    RequireSkillName(b.skill, "InsertBatch");
    ATTRACTOR_THROW_UNLESS(!b.key.robot.empty(), "BatchKey.robot = '': must not be empty");
  }
  Impl& d = impl();
  std::lock_guard lock(d.mutex);
  Transaction txn(*d.db);
  for (const NewBatch& b : batches) d.CheckFence(b.skill);
  std::vector<InsertBatchResult> results;
  results.reserve(batches.size());
  for (const NewBatch& b : batches)
    results.push_back(
        InsertOne(*d.db, b.skill, b.key, b.payload, b.demos, b.samples, b.received_at_ms));
  txn.Commit();
  return results;
}

std::optional<BatchRecord> Store::FindBatch(std::string_view skill, const BatchKey& key) const {
  Impl& d = impl();
  std::lock_guard lock(d.mutex);
  Statement s(*d.db, std::string("SELECT ") + kBatchColumns +
                         " FROM batches WHERE skill = ?1 AND robot = ?2 AND epoch = ?3"
                         " AND sequence = ?4");
  s.BindText(1, skill).BindText(2, key.robot).BindInt64(3, key.epoch).BindInt64(4, key.sequence);
  if (s.Step() != StepResult::kRow) return std::nullopt;
  return ReadBatch(*d.db, s);
}

std::vector<BatchRecord> Store::PendingBatches(std::string_view skill) const {
  Impl& d = impl();
  std::lock_guard lock(d.mutex);
  RequireSkill(*d.db, skill);
  return LoadBatches(*d.db, skill, /*queued_only=*/true);
}

std::vector<BatchRecord> Store::PendingBatches(std::string_view skill, std::size_t max_batches,
                                               std::int64_t max_bytes) const {
  ATTRACTOR_THROW_UNLESS(max_batches >= 1, "PendingBatches max_batches = 0: must be >= 1");
  Impl& d = impl();
  std::lock_guard lock(d.mutex);
  RequireSkill(*d.db, skill);
  Statement s(*d.db, std::string("SELECT ") + kBatchColumns +
                         " FROM batches WHERE skill = ?1 AND status = 'queued' AND review = ''"
                         " ORDER BY id LIMIT ?2");
  s.BindText(1, skill).BindInt64(2, static_cast<std::int64_t>(max_batches));
  std::vector<BatchRecord> batches;
  std::int64_t bytes = 0;
  while (s.Step() == StepResult::kRow) {
    BatchRecord b = ReadBatch(*d.db, s);
    bytes += static_cast<std::int64_t>(b.payload.size());
    if (!batches.empty() && bytes > max_bytes) break;  // rows after this one are never read
    batches.push_back(std::move(b));
  }
  return batches;
}

std::vector<BatchRecord> Store::ListBatches(std::string_view skill) const {
  Impl& d = impl();
  std::lock_guard lock(d.mutex);
  RequireSkill(*d.db, skill);
  return LoadBatches(*d.db, skill, /*queued_only=*/false);
}

std::vector<BatchRecord> Store::RefitBatches(std::string_view skill) const {
  Impl& d = impl();
  std::lock_guard lock(d.mutex);
  RequireSkill(*d.db, skill);
  Statement s(*d.db, std::string("SELECT ") + kBatchColumns +
                         " FROM batches WHERE skill = ?1 AND review = '' ORDER BY id");
  s.BindText(1, skill);
  std::vector<BatchRecord> batches;
  while (s.Step() == StepResult::kRow) batches.push_back(ReadBatch(*d.db, s));
  return batches;
}

std::optional<BatchRecord> Store::GetBatch(std::string_view skill, std::int64_t id) const {
  Impl& d = impl();
  std::lock_guard lock(d.mutex);
  RequireSkill(*d.db, skill);
  Statement s(
      *d.db, std::string("SELECT ") + kBatchColumns + " FROM batches WHERE skill = ?1 AND id = ?2");
  s.BindText(1, skill).BindInt64(2, id);
  if (s.Step() != StepResult::kRow) return std::nullopt;
  return ReadBatch(*d.db, s);
}

std::vector<BatchRecord> Store::BatchSummaries(std::string_view skill) const {
  Impl& d = impl();
  std::lock_guard lock(d.mutex);
  RequireSkill(*d.db, skill);
  Statement s(*d.db, std::string("SELECT ") + kBatchSummaryColumns +
                         " FROM batches WHERE skill = ?1 ORDER BY id");
  s.BindText(1, skill);
  std::vector<BatchRecord> batches;
  while (s.Step() == StepResult::kRow) batches.push_back(ReadBatch(*d.db, s));
  return batches;
}

std::vector<std::int64_t> Store::ExcludeBatches(std::string_view skill,
                                                std::span<const std::int64_t> batch_ids,
                                                std::string_view reason) {
  Impl& d = impl();
  std::lock_guard lock(d.mutex);
  Transaction txn(*d.db);
  d.CheckFence(skill);
  RequireSkill(*d.db, skill);
  std::vector<std::int64_t> changed =
      SetBatchReview(*d.db, skill, batch_ids, BatchReview::kNone, BatchReview::kExcluded, reason);
  const std::vector<std::int64_t> held =
      SetBatchReview(*d.db, skill, batch_ids, BatchReview::kHeld, BatchReview::kExcluded, reason);
  changed.insert(changed.end(), held.begin(), held.end());
  txn.Commit();
  return changed;
}

std::vector<std::int64_t> Store::IncludeBatches(std::string_view skill,
                                                std::span<const std::int64_t> batch_ids) {
  Impl& d = impl();
  std::lock_guard lock(d.mutex);
  Transaction txn(*d.db);
  d.CheckFence(skill);
  RequireSkill(*d.db, skill);
  std::vector<std::int64_t> changed =
      SetBatchReview(*d.db, skill, batch_ids, BatchReview::kExcluded, BatchReview::kNone, "");
  txn.Commit();
  return changed;
}

void Store::MarkBatchRejected(std::int64_t batch_id, std::string_view reason) {
  ATTRACTOR_THROW_UNLESS(!reason.empty(), "MarkBatchRejected reason = '': must not be empty");
  Impl& d = impl();
  std::lock_guard lock(d.mutex);
  Transaction txn(*d.db);
  const BatchRecord batch = RequireQueuedBatch(*d.db, batch_id);
  d.CheckFence(batch.skill);
  SetBatchOutcome(*d.db, batch_id, BatchStatus::kFailed, std::nullopt, reason);
  const std::int64_t ids[] = {batch_id};
  SetBatchReview(*d.db, batch.skill, ids, BatchReview::kNone, BatchReview::kExcluded, reason);
  txn.Commit();
}

void Store::MarkBatchLearned(std::int64_t batch_id, std::int64_t model_version) {
  Impl& d = impl();
  std::lock_guard lock(d.mutex);
  Transaction txn(*d.db);
  const BatchRecord batch = RequireQueuedBatch(*d.db, batch_id);
  d.CheckFence(batch.skill);
  ATTRACTOR_THROW_UNLESS(LoadVersionInfo(*d.db, batch.skill, model_version).has_value(),
                         "MarkBatchLearned model_version = " + std::to_string(model_version) +
                             ": skill " + Quote(batch.skill) + " has no such version");
  SetBatchOutcome(*d.db, batch_id, BatchStatus::kLearned, model_version, "");
  txn.Commit();
}

void Store::MarkBatchFailed(std::int64_t batch_id, std::string_view error) {
  ATTRACTOR_THROW_UNLESS(!error.empty(), "MarkBatchFailed error = '': must not be empty");
  Impl& d = impl();
  std::lock_guard lock(d.mutex);
  Transaction txn(*d.db);
  d.CheckFence(RequireQueuedBatch(*d.db, batch_id).skill);
  SetBatchOutcome(*d.db, batch_id, BatchStatus::kFailed, std::nullopt, error);
  txn.Commit();
}

}  // namespace attractor::server
