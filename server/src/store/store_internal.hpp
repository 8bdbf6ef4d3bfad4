#pragma once
// What the store's parts share (store.cpp, batches.cpp, model_versions.cpp, leases.cpp): the
// Store's state (one connection and its lock, the fencing state) and the row helpers every query
// of both engines uses. The schemas and their setup are beside each engine (sqlite_schema.cpp,
// postgres_schema.cpp).
#include <cstdint>
#include <filesystem>
#include <functional>
#include <map>
#include <memory>
#include <mutex>
#include <optional>
#include <span>
#include <string>
#include <string_view>
#include <vector>

#include "attractor/server/store.hpp"
#include "sql_internal.hpp"

namespace attractor::server {

struct Store::Impl {
  Impl(std::filesystem::path p, std::unique_ptr<internal::Connection> d)
      : path(std::move(p)), db(std::move(d)) {}

  std::filesystem::path path;  // empty for a database server
  std::unique_ptr<internal::Connection> db;
  // Guards db (one connection is used by one thread at a time) and the fencing state.
  std::mutex mutex;
  // FenceWrites: the daemon whose leases every write checks, and the tokens it holds.
  std::string fence_owner;
  std::map<std::string, std::int64_t, std::less<>> tokens;

  // In a write transaction: throws LeaseLost unless fencing is off or fence_owner holds the
  // skill's live lease with the token it was given.
  void CheckFence(std::string_view skill) const;

  // fn(db) in a fenced write transaction on an existing version of the skill (the registry's
  // tags and note); its result is returned after the commit.
  template <typename Fn>
  auto WriteVersion(std::string_view skill, std::int64_t version, Fn&& fn);
};

namespace internal {

inline constexpr const char* kBatchColumns =
    "id, skill, robot, epoch, sequence, received_at, payload, status, error, model_version,"
    " review, review_reason, resemblance, demos, samples";
// kBatchColumns with an empty payload: for listings.
inline constexpr const char* kBatchSummaryColumns =
    "id, skill, robot, epoch, sequence, received_at, NULL, status, error, model_version,"
    " review, review_reason, resemblance, demos, samples";
inline constexpr const char* kVersionColumns =
    "skill, version, parent_version, created_at, status, failure_reason, k, stable, parameters,"
    " metrics, note, review, review_reason";
inline constexpr int kVersionColumnCount = 13;
// The versions that may be (or become) active: ok, and not a pending or rejected candidate.
inline constexpr const char* kActivatable = "status = 'ok' AND review IN ('', 'approved')";

// The store's clock (lease expiry, received_at, created_at): Unix milliseconds.
std::int64_t NowMs();
// 'text', for messages.
std::string Quote(std::string_view s);
std::string_view StatusText(BatchStatus status);
BatchStatus ParseBatchStatus(const Connection& db, const std::string& text);
VersionStatus ParseVersionStatus(const Connection& db, const std::string& text);
BatchReview ParseBatchReview(const Connection& db, const std::string& text);
VersionReview ParseVersionReview(const Connection& db, const std::string& text);
// Reads a row selected with kBatchColumns.
BatchRecord ReadBatch(const Connection& db, const Statement& s);
// Reads a row selected with kVersionColumns (tags are loaded by LoadTags).
ModelVersionInfo ReadVersionInfo(const Connection& db, const Statement& s);
// The tags of `versions` (of one skill; version 0 = all of them, else that one).
void LoadTags(const Connection& db, std::string_view skill, std::int64_t version,
              std::span<ModelVersionInfo> versions);
void RequireSkillName(std::string_view skill, std::string_view function);
// Reads a row of (name, created_at, active_version, pinned, the newest version).
SkillInfo ReadSkill(const Statement& s);
std::optional<SkillInfo> LoadSkill(const Connection& db, std::string_view skill);
SkillInfo RequireSkill(const Connection& db, std::string_view skill);
void EnsureSkill(const Connection& db, std::string_view skill);
std::optional<ModelVersionInfo> LoadVersionInfo(const Connection& db, std::string_view skill,
                                                std::int64_t version);
// An existing version of an existing skill, or InvalidArgument naming it.
void RequireVersion(const Connection& db, std::string_view skill, std::int64_t version);
std::optional<BatchRecord> LoadBatch(const Connection& db, std::int64_t batch_id);
// The queued batch `batch_id` without its payload (a batch may be tens of MB), or
// InvalidArgument.
BatchRecord RequireQueuedBatch(const Connection& db, std::int64_t batch_id);
// One UPDATE of the batch's row (SQLite rewrites a row with its payload on every UPDATE, so a
// big batch's outcome is one statement): status, model_version, error and, when given, the
// resemblance.
void SetBatchOutcome(const Connection& db, std::int64_t batch_id, BatchStatus status,
                     std::optional<std::int64_t> model_version, std::string_view error,
                     std::optional<std::string_view> resemblance = std::nullopt);
// The newest version that may be active (kActivatable).
std::optional<std::int64_t> LatestOkVersion(const Connection& db, std::string_view skill);
// Moves the batches of `ids` whose review is `from` to `to` (with `reason`, kept unless `to` is
// kNone); returns those that moved. `ids` must be the skill's (else InvalidArgument).
std::vector<std::int64_t> SetBatchReview(const Connection& db, std::string_view skill,
                                         std::span<const std::int64_t> ids, BatchReview from,
                                         BatchReview to, std::string_view reason);
void SetAlias(const Connection& db, std::string_view skill, std::optional<std::int64_t> active,
              bool pinned);
std::vector<BatchRecord> LoadBatches(const Connection& db, std::string_view skill,
                                     bool queued_only);
// Counts, over all skills when `skill` is null.
StoreCounts LoadCounts(const Connection& db, const std::string_view* skill);

}  // namespace internal
}  // namespace attractor::server
