// The store's model versions, their registry fields (tags, note) and the active alias of each
// skill (pin, unpin, rollback); the skills themselves and their deletion.
#include <map>
#include <set>
#include <span>
#include <string>
#include <vector>

#include "attractor/model/error.hpp"
#include "attractor/server/store.hpp"
#include "store_internal.hpp"

namespace attractor::server {

using namespace internal;  // the connection, statements and row helpers (store_internal.hpp)

AddVersionResult Store::AddModelVersion(std::string_view skill, const NewModelVersion& version) {
  RequireSkillName(skill, "AddModelVersion");
  version.Validate();
  Impl& d = impl();
  std::lock_guard lock(d.mutex);
  Transaction txn(*d.db);
  d.CheckFence(skill);
  EnsureSkill(*d.db, skill);
  if (version.parent_version.has_value()) {
    ATTRACTOR_THROW_UNLESS(
        LoadVersionInfo(*d.db, skill, *version.parent_version).has_value(),
        "NewModelVersion.parent_version = " + std::to_string(*version.parent_version) + ": skill " +
            Quote(skill) + " has no such version");
  }
  std::int64_t number = 1;
  {
    Statement s(*d.db, "SELECT COALESCE(MAX(version), 0) + 1 FROM model_versions WHERE skill = ?1");
    s.BindText(1, skill);
    s.Step();
    number = s.ColumnInt64(0);
  }
  const bool ok = version.status == VersionStatus::kOk;
  AddVersionResult result;
  result.info.skill = std::string(skill);
  result.info.version = number;
  result.info.parent_version = version.parent_version;
  result.info.created_at_ms = version.created_at_ms.value_or(NowMs());
  result.info.status = version.status;
  result.info.failure_reason = version.failure_reason;
  result.info.k = version.k;
  result.info.stable = version.stable;
  result.info.parameters = version.parameters;
  result.info.metrics = version.metrics;
  result.info.review = version.candidate ? VersionReview::kPending : VersionReview::kNone;
  result.info.review_reason = version.review_reason;
  {
    Statement s(*d.db,
                "INSERT INTO model_versions (skill, version, parent_version, created_at, status,"
                " failure_reason, k, stable, payload, parameters, metrics, review, review_reason,"
                " lineage_base)"
                " VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8, ?9, ?10, ?11, ?12, ?13, ?14)");
    s.BindText(1, skill)
        .BindInt64(2, number)
        .BindOptionalInt64(3, version.parent_version)
        .BindInt64(4, result.info.created_at_ms)
        .BindText(5, ToString(version.status));
    if (ok) {
      s.BindNull(6);
    } else {
      s.BindText(6, version.failure_reason);
    }
    s.BindInt64(7, version.k).BindInt64(8, version.stable ? 1 : 0).BindBlob(9, version.payload);
    s.BindText(10, version.parameters).BindText(11, version.metrics);
    s.BindText(12, ToString(result.info.review)).BindText(13, version.review_reason);
    s.BindInt64(14, version.lineage || !version.parent_version ? 1 : 0);
    s.Run();
  }
  if (version.learner_state.has_value()) {
    Statement s(*d.db, "INSERT INTO learner_states (skill, version, payload) VALUES (?1, ?2, ?3)");
    s.BindText(1, skill).BindInt64(2, number).BindBlob(3, *version.learner_state).Run();
  }
  for (const std::int64_t batch_id : version.learned_batches) {
    const BatchRecord batch = RequireQueuedBatch(*d.db, batch_id);
    ATTRACTOR_THROW_UNLESS(batch.skill == skill,
                           "NewModelVersion.learned_batches: batch " + std::to_string(batch_id) +
                               " belongs to skill " + Quote(batch.skill) + ", not " + Quote(skill));
    SetBatchOutcome(*d.db, batch_id, ok ? BatchStatus::kLearned : BatchStatus::kFailed, number,
                    version.failure_reason,
                    version.resemblance.empty()
                        ? std::nullopt
                        : std::optional<std::string_view>(version.resemblance));
  }
  if (version.candidate) {
    SetBatchReview(*d.db, skill, version.learned_batches, BatchReview::kNone, BatchReview::kHeld,
                   version.review_reason);
  }
  // The lineage: explicit for a version learned from scratch, else its own batches (its parent's
  // are found through the parent).
  for (const std::int64_t batch_id : version.lineage ? *version.lineage : version.learned_batches) {
    Statement s(*d.db,
                "INSERT INTO version_batches (skill, version, batch_id) VALUES (?1, ?2, ?3)");
    s.BindText(1, skill).BindInt64(2, number).BindInt64(3, batch_id).Run();
  }
  const SkillInfo info = RequireSkill(*d.db, skill);
  if (!ok) {
    result.activation = Activation::kNotOk;
  } else if (version.candidate) {
    result.activation = Activation::kHeld;
  } else if (info.pinned) {
    result.activation = Activation::kPinned;
  } else {
    SetAlias(*d.db, skill, number, /*pinned=*/false);
    result.activation = Activation::kActivated;
  }
  txn.Commit();
  return result;
}

std::optional<ModelVersion> Store::GetVersion(std::string_view skill, std::int64_t version) const {
  Impl& d = impl();
  std::lock_guard lock(d.mutex);
  Statement s(*d.db, std::string("SELECT ") + kVersionColumns +
                         ", payload FROM model_versions WHERE skill = ?1 AND version = ?2");
  s.BindText(1, skill).BindInt64(2, version);
  if (s.Step() != StepResult::kRow) return std::nullopt;
  ModelVersion v;
  v.info = ReadVersionInfo(*d.db, s);
  v.payload = s.ColumnBlob(kVersionColumnCount);
  LoadTags(*d.db, skill, version, std::span<ModelVersionInfo>(&v.info, 1));
  return v;
}

std::optional<Bytes> Store::GetLearnerState(std::string_view skill, std::int64_t version) const {
  Impl& d = impl();
  std::lock_guard lock(d.mutex);
  Statement s(*d.db, "SELECT payload FROM learner_states WHERE skill = ?1 AND version = ?2");
  s.BindText(1, skill).BindInt64(2, version);
  if (s.Step() != StepResult::kRow) return std::nullopt;
  return s.ColumnBlob(0);
}

std::vector<ModelVersionInfo> Store::ListVersions(std::string_view skill) const {
  Impl& d = impl();
  std::lock_guard lock(d.mutex);
  RequireSkill(*d.db, skill);
  Statement s(*d.db, std::string("SELECT ") + kVersionColumns +
                         " FROM model_versions WHERE skill = ?1 ORDER BY version");
  s.BindText(1, skill);
  std::vector<ModelVersionInfo> versions;
  while (s.Step() == StepResult::kRow) versions.push_back(ReadVersionInfo(*d.db, s));
  LoadTags(*d.db, skill, 0, versions);
  return versions;
}

namespace {

// Printable text: no control characters but, when `lines` is set, newlines and tabs.
bool Printable(std::string_view text, bool lines) {
  return std::none_of(text.begin(), text.end(), [lines](char c) {
    const auto u = static_cast<unsigned char>(c);
    if (lines && (c == '\n' || c == '\t')) return false;
    return u < 0x20 || u == 0x7f;
  });
}

// Messages of the registry's calls name the field as the operator typed it (tag, note, version):
// they reach attractorctl as they are.
void CheckTag(std::string_view tag) {
  ATTRACTOR_THROW_UNLESS(!tag.empty() && tag.size() <= kMaxTagBytes &&
                             Printable(tag, /*lines=*/false) && tag.front() != ' ' &&
                             tag.back() != ' ',
                         "tag = " + Quote(tag.substr(0, kMaxTagBytes)) + ": must be 1 to " +
                             std::to_string(kMaxTagBytes) +
                             " bytes of printable text, without leading or trailing spaces");
}

}  // namespace

// A write to a version's tags or note: one transaction, fenced, on a version that exists.
template <typename Fn>
auto Store::Impl::WriteVersion(std::string_view skill, std::int64_t version, Fn&& fn) {
  std::lock_guard lock(mutex);
  Transaction txn(*db);
  CheckFence(skill);
  RequireVersion(*db, skill, version);
  auto result = fn(*db);
  txn.Commit();
  return result;
}

bool Store::TagVersion(std::string_view skill, std::int64_t version, std::string_view tag) {
  CheckTag(tag);
  return impl().WriteVersion(skill, version, [&](const Connection& db) {
    std::int64_t count = 0;
    {
      Statement s(db, "SELECT COUNT(*) FROM version_tags WHERE skill = ?1 AND version = ?2");
      s.BindText(1, skill).BindInt64(2, version);
      s.Step();
      count = s.ColumnInt64(0);
    }
    bool added = false;
    {
      Statement s(
          db,
          "INSERT INTO version_tags (skill, version, tag, tagged_at) VALUES (?1, ?2, ?3, ?4)"
          " ON CONFLICT (skill, version, tag) DO NOTHING RETURNING tag");
      s.BindText(1, skill).BindInt64(2, version).BindText(3, tag).BindInt64(4, NowMs());
      added = s.Step() == StepResult::kRow;
    }
    ATTRACTOR_THROW_UNLESS(!added || count < kMaxTagsPerVersion,
                           "tag = " + Quote(tag) + ": version " + std::to_string(version) +
                               " of skill " + Quote(skill) + " already has " +
                               std::to_string(count) + " tags, the most allowed");
    return added;
  });
}

bool Store::UntagVersion(std::string_view skill, std::int64_t version, std::string_view tag) {
  CheckTag(tag);
  return impl().WriteVersion(skill, version, [&](const Connection& db) {
    bool removed = false;
    {
      Statement s(db,
                  "DELETE FROM version_tags WHERE skill = ?1 AND version = ?2 AND tag = ?3"
                  " RETURNING tag");
      s.BindText(1, skill).BindInt64(2, version).BindText(3, tag);
      removed = s.Step() == StepResult::kRow;
    }
    return removed;
  });
}

void Store::SetVersionNote(std::string_view skill, std::int64_t version, std::string_view note) {
  ATTRACTOR_THROW_UNLESS(note.size() <= kMaxNoteBytes && Printable(note, /*lines=*/true),
                         "note (" + std::to_string(note.size()) + " bytes): must be at most " +
                             std::to_string(kMaxNoteBytes) +
                             " bytes of printable text (newlines and tabs allowed)");
  impl().WriteVersion(skill, version, [&](const Connection& db) {
    Statement s(db, "UPDATE model_versions SET note = ?3 WHERE skill = ?1 AND version = ?2");
    s.BindText(1, skill).BindInt64(2, version).BindText(3, note).Run();
    return true;
  });
}

std::optional<std::int64_t> Store::ActiveVersion(std::string_view skill) const {
  Impl& d = impl();
  std::lock_guard lock(d.mutex);
  return RequireSkill(*d.db, skill).active_version;
}

void Store::SetActive(std::string_view skill, std::int64_t version) {
  Impl& d = impl();
  std::lock_guard lock(d.mutex);
  Transaction txn(*d.db);
  d.CheckFence(skill);
  RequireSkill(*d.db, skill);
  const std::optional<ModelVersionInfo> info = LoadVersionInfo(*d.db, skill, version);
  ATTRACTOR_THROW_UNLESS(info.has_value(), "SetActive version = " + std::to_string(version) +
                                               ": skill " + Quote(skill) + " has no such version");
  ATTRACTOR_THROW_UNLESS(info->status == VersionStatus::kOk,
                         "SetActive version = " + std::to_string(version) + ": version " +
                             std::to_string(version) + " of skill " + Quote(skill) + " failed (" +
                             info->failure_reason + "): only ok versions can be active");
  ATTRACTOR_THROW_UNLESS(info->review != VersionReview::kPending,
                         "SetActive version = " + std::to_string(version) + ": version " +
                             std::to_string(version) + " of skill " + Quote(skill) +
                             " is a candidate awaiting review: approve it to make it active");
  ATTRACTOR_THROW_UNLESS(info->review != VersionReview::kRejected,
                         "SetActive version = " + std::to_string(version) + ": version " +
                             std::to_string(version) + " of skill " + Quote(skill) +
                             " was rejected: it is never active");
  SetAlias(*d.db, skill, version, /*pinned=*/true);
  txn.Commit();
}

std::int64_t Store::Rollback(std::string_view skill) {
  Impl& d = impl();
  std::lock_guard lock(d.mutex);
  Transaction txn(*d.db);
  d.CheckFence(skill);
  const SkillInfo info = RequireSkill(*d.db, skill);
  ATTRACTOR_THROW_UNLESS(info.active_version.has_value(),
                         "Rollback: skill " + Quote(skill) + " has no active version");
  std::optional<std::int64_t> previous;
  {
    Statement s(*d.db, std::string("SELECT MAX(version) FROM model_versions"
                                   " WHERE skill = ?1 AND version < ?2 AND ") +
                           kActivatable);
    s.BindText(1, skill).BindInt64(2, *info.active_version);
    s.Step();
    previous = s.ColumnOptionalInt64(0);
  }
  ATTRACTOR_THROW_UNLESS(previous.has_value(),
                         "Rollback: skill " + Quote(skill) + " has no ok version before its " +
                             "active version " + std::to_string(*info.active_version));
  SetAlias(*d.db, skill, previous, /*pinned=*/true);
  txn.Commit();
  return *previous;
}

std::optional<std::int64_t> Store::Unpin(std::string_view skill) {
  Impl& d = impl();
  std::lock_guard lock(d.mutex);
  Transaction txn(*d.db);
  d.CheckFence(skill);
  RequireSkill(*d.db, skill);
  const std::optional<std::int64_t> latest = LatestOkVersion(*d.db, skill);
  SetAlias(*d.db, skill, latest, /*pinned=*/false);
  txn.Commit();
  return latest;
}

DeleteOutcome Store::DeleteSkill(std::string_view skill) {
  Impl& d = impl();
  std::lock_guard lock(d.mutex);
  Transaction txn(*d.db);
  d.CheckFence(skill);
  DeleteOutcome outcome = DeleteOutcome::kNotFound;
  {
    Statement s(*d.db, "DELETE FROM skills WHERE name = ?1 RETURNING name");
    s.BindText(1, skill);
    if (s.Step() == StepResult::kRow) outcome = DeleteOutcome::kDeleted;
  }
  txn.Commit();
  return outcome;
}

namespace {

// The versions whose own batches make `version`'s lineage: itself, then its parents up to the
// first learned from scratch (read once, walked in memory), and the batches of that lineage that
// retention removed (each version counts its own).
std::vector<std::int64_t> LineageChain(const Connection& db, std::string_view skill,
                                       std::int64_t version, std::int64_t* thinned) {
  struct Link {
    std::optional<std::int64_t> parent;
    bool base = false;
    std::int64_t thinned = 0;
  };
  std::map<std::int64_t, Link> links;
  {
    Statement s(db,
                "SELECT version, parent_version, lineage_base, thinned_batches FROM model_versions"
                " WHERE skill = ?1");
    s.BindText(1, skill);
    while (s.Step() == StepResult::kRow) {
      links[s.ColumnInt64(0)] = {s.ColumnOptionalInt64(1), s.ColumnInt64(2) != 0, s.ColumnInt64(3)};
    }
  }
  std::vector<std::int64_t> chain;
  *thinned = 0;
  for (std::optional<std::int64_t> v = version; v;) {
    chain.push_back(*v);
    const auto it = links.find(*v);
    if (it == links.end()) break;
    *thinned += it->second.thinned;
    if (it->second.base) break;  // learned from scratch: its lineage ends
    v = it->second.parent;
  }
  return chain;
}

}  // namespace

std::vector<std::int64_t> Store::Lineage(std::string_view skill, std::int64_t version) const {
  Impl& d = impl();
  std::lock_guard lock(d.mutex);
  RequireVersion(*d.db, skill, version);
  std::int64_t thinned = 0;
  const std::vector<std::int64_t> chain = LineageChain(*d.db, skill, version, &thinned);
  const std::set<std::int64_t> members(chain.begin(), chain.end());
  std::set<std::int64_t> batches;
  Statement s(*d.db, "SELECT version, batch_id FROM version_batches WHERE skill = ?1");
  s.BindText(1, skill);
  while (s.Step() == StepResult::kRow) {
    if (members.contains(s.ColumnInt64(0))) batches.insert(s.ColumnInt64(1));
  }
  return {batches.begin(), batches.end()};
}

std::int64_t Store::LineageThinned(std::string_view skill, std::int64_t version) const {
  Impl& d = impl();
  std::lock_guard lock(d.mutex);
  RequireVersion(*d.db, skill, version);
  std::int64_t thinned = 0;
  LineageChain(*d.db, skill, version, &thinned);
  return thinned;
}

std::optional<std::int64_t> Store::PendingCandidate(std::string_view skill) const {
  Impl& d = impl();
  std::lock_guard lock(d.mutex);
  Statement s(*d.db,
              "SELECT MIN(version) FROM model_versions WHERE skill = ?1 AND review = 'pending'");
  s.BindText(1, skill);
  s.Step();
  return s.ColumnOptionalInt64(0);
}

namespace {

ModelVersionInfo RequirePendingCandidate(const Connection& db, std::string_view skill,
                                         std::int64_t version, std::string_view verb) {
  RequireSkill(db, skill);
  const std::optional<ModelVersionInfo> info = LoadVersionInfo(db, skill, version);
  ATTRACTOR_THROW_UNLESS(info.has_value(), std::string(verb) +
                                               " version = " + std::to_string(version) +
                                               ": skill " + Quote(skill) + " has no such version");
  ATTRACTOR_THROW_UNLESS(
      info->review == VersionReview::kPending,
      std::string(verb) + " version = " + std::to_string(version) + ": version " +
          std::to_string(version) + " of skill " + Quote(skill) +
          " is not a candidate awaiting review (" +
          (info->review == VersionReview::kNone ? std::string("it was learned as usual")
                                                : "it was " + std::string(ToString(info->review))) +
          ")");
  return *info;
}

std::vector<std::int64_t> BatchesOf(const Connection& db, std::string_view skill,
                                    std::int64_t version) {
  Statement s(db, "SELECT id FROM batches WHERE skill = ?1 AND model_version = ?2 ORDER BY id");
  s.BindText(1, skill).BindInt64(2, version);
  std::vector<std::int64_t> ids;
  while (s.Step() == StepResult::kRow) ids.push_back(s.ColumnInt64(0));
  return ids;
}

void SetVersionReview(const Connection& db, std::string_view skill, std::int64_t version,
                      VersionReview review) {
  Statement s(db, "UPDATE model_versions SET review = ?1 WHERE skill = ?2 AND version = ?3");
  s.BindText(1, ToString(review)).BindText(2, skill).BindInt64(3, version).Run();
}

}  // namespace

Activation Store::ApproveVersion(std::string_view skill, std::int64_t version) {
  Impl& d = impl();
  std::lock_guard lock(d.mutex);
  Transaction txn(*d.db);
  d.CheckFence(skill);
  RequirePendingCandidate(*d.db, skill, version, "approve");
  SetVersionReview(*d.db, skill, version, VersionReview::kApproved);
  SetBatchReview(*d.db, skill, BatchesOf(*d.db, skill, version), BatchReview::kHeld,
                 BatchReview::kNone, "");
  const SkillInfo info = RequireSkill(*d.db, skill);
  Activation activation = Activation::kPinned;
  if (!info.pinned) {
    SetAlias(*d.db, skill, LatestOkVersion(*d.db, skill), /*pinned=*/false);
    activation = Activation::kActivated;
  }
  txn.Commit();
  return activation;
}

void Store::RejectVersion(std::string_view skill, std::int64_t version, std::string_view reason) {
  Impl& d = impl();
  std::lock_guard lock(d.mutex);
  Transaction txn(*d.db);
  d.CheckFence(skill);
  RequirePendingCandidate(*d.db, skill, version, "reject");
  SetVersionReview(*d.db, skill, version, VersionReview::kRejected);
  SetBatchReview(*d.db, skill, BatchesOf(*d.db, skill, version), BatchReview::kHeld,
                 BatchReview::kExcluded, reason);
  txn.Commit();
}

}  // namespace attractor::server
