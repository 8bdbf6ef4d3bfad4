// The row helpers of the store's queries (store_internal.hpp), one SQL for both engines.
#include <chrono>
#include <span>
#include <string>

#include "attractor/model/error.hpp"
#include "store_internal.hpp"

namespace attractor::server::internal {

std::int64_t NowMs() {
  return std::chrono::duration_cast<std::chrono::milliseconds>(
             std::chrono::system_clock::now().time_since_epoch())
      .count();
}

std::string Quote(std::string_view s) {
  std::string out(1, '\'');  // appended, not "'" + ...: GCC 12's -Wrestrict misfires on that
  out.append(s).push_back('\'');
  return out;
}

std::string_view StatusText(BatchStatus status) { return ToString(status); }

BatchStatus ParseBatchStatus(const Connection& db, const std::string& text) {
  if (text == "queued") return BatchStatus::kQueued;
  if (text == "learned") return BatchStatus::kLearned;
  if (text == "failed") return BatchStatus::kFailed;
  throw StoreError("store '" + db.label() + "': unknown batch status " + Quote(text));
}

BatchReview ParseBatchReview(const Connection& db, const std::string& text) {
  if (text.empty()) return BatchReview::kNone;
  if (text == "held") return BatchReview::kHeld;
  if (text == "excluded") return BatchReview::kExcluded;
  throw StoreError("store '" + db.label() + "': unknown batch review " + Quote(text));
}

VersionReview ParseVersionReview(const Connection& db, const std::string& text) {
  if (text.empty()) return VersionReview::kNone;
  if (text == "pending") return VersionReview::kPending;
  if (text == "approved") return VersionReview::kApproved;
  if (text == "rejected") return VersionReview::kRejected;
  throw StoreError("store '" + db.label() + "': unknown version review " + Quote(text));
}

VersionStatus ParseVersionStatus(const Connection& db, const std::string& text) {
  if (text == "ok") return VersionStatus::kOk;
  if (text == "failed") return VersionStatus::kFailed;
  throw StoreError("store '" + db.label() + "': unknown version status " + Quote(text));
}

// Reads a row selected with kBatchColumns.
BatchRecord ReadBatch(const Connection& db, const Statement& s) {
  BatchRecord b;
  b.id = s.ColumnInt64(0);
  b.skill = s.ColumnText(1);
  b.key.robot = s.ColumnText(2);
  b.key.epoch = s.ColumnInt64(3);
  b.key.sequence = s.ColumnInt64(4);
  b.received_at_ms = s.ColumnInt64(5);
  b.payload = s.ColumnBlob(6);
  b.status = ParseBatchStatus(db, s.ColumnText(7));
  b.error = s.ColumnText(8);
  b.model_version = s.ColumnOptionalInt64(9);
  b.review = ParseBatchReview(db, s.ColumnText(10));
  b.review_reason = s.ColumnText(11);
  b.resemblance = s.ColumnText(12);
  b.demos = s.ColumnOptionalInt64(13);
  b.samples = s.ColumnOptionalInt64(14);
  return b;
}

// Reads a row selected with kVersionColumns.
ModelVersionInfo ReadVersionInfo(const Connection& db, const Statement& s) {
  ModelVersionInfo v;
  v.skill = s.ColumnText(0);
  v.version = s.ColumnInt64(1);
  v.parent_version = s.ColumnOptionalInt64(2);
  v.created_at_ms = s.ColumnInt64(3);
  v.status = ParseVersionStatus(db, s.ColumnText(4));
  v.failure_reason = s.ColumnText(5);
  v.k = static_cast<int>(s.ColumnInt64(6));
  v.stable = s.ColumnInt64(7) != 0;
  v.parameters = s.ColumnText(8);
  v.metrics = s.ColumnText(9);
  v.note = s.ColumnText(10);
  v.review = ParseVersionReview(db, s.ColumnText(11));
  v.review_reason = s.ColumnText(12);
  return v;
}

// The tags of one version (version > 0) or of every version of the skill (version = 0), by
// version then tag, into the versions' `tags`.
void LoadTags(const Connection& db, std::string_view skill, std::int64_t version,
              std::span<ModelVersionInfo> versions) {
  Statement s(db,
              "SELECT version, tag FROM version_tags WHERE skill = ?1 AND (?2 = 0 OR version = ?2)"
              " ORDER BY version, tag");
  s.BindText(1, skill).BindInt64(2, version);
  while (s.Step() == StepResult::kRow) {
    const std::int64_t v = s.ColumnInt64(0);
    for (ModelVersionInfo& info : versions) {
      if (info.version == v) info.tags.push_back(s.ColumnText(1));
    }
  }
}

void RequireSkillName(std::string_view skill, std::string_view function) {
  ATTRACTOR_THROW_UNLESS(!skill.empty(), std::string(function) + " skill = '': must not be empty");
}

SkillInfo ReadSkill(const Statement& s) {
  SkillInfo info;
  info.name = s.ColumnText(0);
  info.created_at_ms = s.ColumnInt64(1);
  info.active_version = s.ColumnOptionalInt64(2);
  info.pinned = s.ColumnInt64(3) != 0;
  info.latest_version = s.ColumnOptionalInt64(4);
  return info;
}

std::optional<SkillInfo> LoadSkill(const Connection& db, std::string_view skill) {
  Statement s(db,
              "SELECT name, created_at, active_version, pinned,"
              " (SELECT MAX(version) FROM model_versions WHERE skill = skills.name)"
              " FROM skills WHERE name = ?1");
  s.BindText(1, skill);
  if (s.Step() != StepResult::kRow) return std::nullopt;
  return ReadSkill(s);
}

SkillInfo RequireSkill(const Connection& db, std::string_view skill) {
  std::optional<SkillInfo> info = LoadSkill(db, skill);
  ATTRACTOR_THROW_UNLESS(info.has_value(), "unknown skill " + Quote(skill));
  return *info;
}

void EnsureSkill(const Connection& db, std::string_view skill) {
  Statement s(db,
              "INSERT INTO skills (name, created_at) VALUES (?1, ?2)"
              " ON CONFLICT (name) DO NOTHING");
  s.BindText(1, skill).BindInt64(2, NowMs()).Run();
}

std::optional<ModelVersionInfo> LoadVersionInfo(const Connection& db, std::string_view skill,
                                                std::int64_t version) {
  Statement s(db, std::string("SELECT ") + kVersionColumns +
                      " FROM model_versions WHERE skill = ?1 AND version = ?2");
  s.BindText(1, skill).BindInt64(2, version);
  if (s.Step() != StepResult::kRow) return std::nullopt;
  return ReadVersionInfo(db, s);
}

std::optional<BatchRecord> LoadBatch(const Connection& db, std::int64_t batch_id) {
  Statement s(db, std::string("SELECT ") + kBatchColumns + " FROM batches WHERE id = ?1");
  s.BindInt64(1, batch_id);
  if (s.Step() != StepResult::kRow) return std::nullopt;
  return ReadBatch(db, s);
}

// The queued batch `batch_id`, or InvalidArgument.
BatchRecord RequireQueuedBatch(const Connection& db, std::int64_t batch_id) {
  std::optional<BatchRecord> batch;
  {
    Statement s(db, std::string("SELECT ") + kBatchSummaryColumns + " FROM batches WHERE id = ?1");
    s.BindInt64(1, batch_id);
    if (s.Step() == StepResult::kRow) batch = ReadBatch(db, s);
  }
  ATTRACTOR_THROW_UNLESS(batch.has_value(), "unknown batch " + std::to_string(batch_id));
  ATTRACTOR_THROW_UNLESS(batch->status == BatchStatus::kQueued,
                         "batch " + std::to_string(batch_id) + " of skill " + Quote(batch->skill) +
                             " is " + std::string(StatusText(batch->status)) + ", not queued");
  return *batch;
}

void SetBatchOutcome(const Connection& db, std::int64_t batch_id, BatchStatus status,
                     std::optional<std::int64_t> model_version, std::string_view error,
                     std::optional<std::string_view> resemblance) {
  Statement s(db, resemblance ? "UPDATE batches SET status = ?1, model_version = ?2, error = ?3, "
                                "resemblance = ?5 WHERE id = ?4"
                              : "UPDATE batches SET status = ?1, model_version = ?2, error = ?3 "
                                "WHERE id = ?4");
  s.BindText(1, ToString(status)).BindOptionalInt64(2, model_version);
  if (status == BatchStatus::kFailed) {
    s.BindText(3, error);
  } else {
    s.BindNull(3);
  }
  s.BindInt64(4, batch_id);
  if (resemblance) s.BindText(5, *resemblance);
  s.Run();
}

std::optional<std::int64_t> LatestOkVersion(const Connection& db, std::string_view skill) {
  Statement s(db, std::string("SELECT MAX(version) FROM model_versions WHERE skill = ?1 AND ") +
                      kActivatable);
  s.BindText(1, skill);
  s.Step();
  return s.ColumnOptionalInt64(0);
}

void SetAlias(const Connection& db, std::string_view skill, std::optional<std::int64_t> active,
              bool pinned) {
  Statement s(db, "UPDATE skills SET active_version = ?1, pinned = ?2 WHERE name = ?3");
  s.BindOptionalInt64(1, active).BindInt64(2, pinned ? 1 : 0).BindText(3, skill).Run();
}

std::vector<BatchRecord> LoadBatches(const Connection& db, std::string_view skill,
                                     bool queued_only) {
  Statement s(db, std::string("SELECT ") + kBatchColumns + " FROM batches WHERE skill = ?1" +
                      (queued_only ? " AND status = 'queued' AND review = ''" : "") +
                      " ORDER BY id");
  s.BindText(1, skill);
  std::vector<BatchRecord> batches;
  while (s.Step() == StepResult::kRow) batches.push_back(ReadBatch(db, s));
  return batches;
}

std::vector<std::int64_t> SetBatchReview(const Connection& db, std::string_view skill,
                                         std::span<const std::int64_t> ids, BatchReview from,
                                         BatchReview to, std::string_view reason) {
  std::vector<std::int64_t> changed;
  for (const std::int64_t id : ids) {
    const std::optional<BatchRecord> b = LoadBatch(db, id);
    ATTRACTOR_THROW_UNLESS(b.has_value() && b->skill == skill,
                           "batch " + std::to_string(id) + ": skill " + Quote(skill) +
                               " has no such batch (attractorctl batches lists them)");
    if (b->review != from || from == to) continue;
    Statement s(db, "UPDATE batches SET review = ?1, review_reason = ?2 WHERE id = ?3");
    s.BindText(1, ToString(to)).BindText(2, to == BatchReview::kNone ? "" : reason);
    s.BindInt64(3, id).Run();
    changed.push_back(id);
  }
  return changed;
}

// Counts, over all skills when `skill` is null.
void RequireVersion(const Connection& db, std::string_view skill, std::int64_t version) {
  RequireSkill(db, skill);
  ATTRACTOR_THROW_UNLESS(
      LoadVersionInfo(db, skill, version).has_value(),
      "version = " + std::to_string(version) + ": skill " + Quote(skill) + " has no such version");
}

StoreCounts LoadCounts(const Connection& db, const std::string_view* skill) {
  const std::string where = skill != nullptr ? " WHERE skill = ?1" : "";
  StoreCounts counts;
  {
    Statement s(
        db, "SELECT status, review, COUNT(*) FROM batches" + where + " GROUP BY status, review");
    if (skill != nullptr) s.BindText(1, *skill);
    while (s.Step() == StepResult::kRow) {
      const std::int64_t n = s.ColumnInt64(2);
      const BatchReview review = ParseBatchReview(db, s.ColumnText(1));
      if (review == BatchReview::kExcluded) {
        counts.batches_excluded += n;
        continue;
      }
      if (review == BatchReview::kHeld) {
        counts.batches_held += n;
        continue;
      }
      switch (ParseBatchStatus(db, s.ColumnText(0))) {
        case BatchStatus::kQueued:
          counts.batches_queued += n;
          break;
        case BatchStatus::kLearned:
          counts.batches_learned += n;
          break;
        case BatchStatus::kFailed:
          counts.batches_failed += n;
          break;
      }
    }
  }
  {
    Statement s(db, "SELECT status, COUNT(*) FROM model_versions" + where + " GROUP BY status");
    if (skill != nullptr) s.BindText(1, *skill);
    while (s.Step() == StepResult::kRow) {
      const std::int64_t n = s.ColumnInt64(1);
      switch (ParseVersionStatus(db, s.ColumnText(0))) {
        case VersionStatus::kOk:
          counts.versions_ok = n;
          break;
        case VersionStatus::kFailed:
          counts.versions_failed = n;
          break;
      }
    }
  }
  {
    Statement s(db,
                "SELECT COUNT(*), CAST(COALESCE(SUM(thinned_versions), 0) AS BIGINT),"
                " CAST(COALESCE(SUM(thinned_batches), 0) AS BIGINT) FROM skills" +
                    (skill != nullptr ? std::string(" WHERE name = ?1") : std::string()));
    if (skill != nullptr) s.BindText(1, *skill);
    s.Step();
    counts.skills = s.ColumnInt64(0);
    counts.versions_thinned = s.ColumnInt64(1);
    counts.batches_thinned = s.ColumnInt64(2);
  }
  return counts;
}

}  // namespace attractor::server::internal
