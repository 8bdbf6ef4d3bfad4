// The store: opening and connecting (each engine's schema beside it), the store's identity,
// skills and counts; batches (batches.cpp), versions and the active alias (model_versions.cpp)
// and leases (leases.cpp) are parts of their own.
#include "attractor/server/store.hpp"

#include <sqlite3.h>
#include <unistd.h>

#include <filesystem>
#include <memory>
#include <set>
#include <string>
#include <system_error>

#include "attractor/model/error.hpp"
#include "postgres_internal.hpp"
#include "sqlite_internal.hpp"
#include "store_internal.hpp"

namespace attractor::server {

using namespace internal;  // the connection, statements and row helpers (store_internal.hpp)

std::string_view ToString(BatchReview review) {
  switch (review) {
    case BatchReview::kNone:
      return "";
    case BatchReview::kHeld:
      return "held";
    case BatchReview::kExcluded:
      return "excluded";
  }
  return "unknown";
}

std::string_view ToString(VersionReview review) {
  switch (review) {
    case VersionReview::kNone:
      return "";
    case VersionReview::kPending:
      return "pending";
    case VersionReview::kApproved:
      return "approved";
    case VersionReview::kRejected:
      return "rejected";
  }
  return "unknown";
}

std::string_view ToString(BatchStatus status) {
  switch (status) {
    case BatchStatus::kQueued:
      return "queued";
    case BatchStatus::kLearned:
      return "learned";
    case BatchStatus::kFailed:
      return "failed";
  }
  return "unknown";
}

std::string_view ToString(VersionStatus status) {
  switch (status) {
    case VersionStatus::kOk:
      return "ok";
    case VersionStatus::kFailed:
      return "failed";
  }
  return "unknown";
}

bool IsTransient(const std::exception& e) {
  const auto* store_error = dynamic_cast<const StoreError*>(&e);
  return store_error != nullptr && store_error->transient();
}

std::string_view ToString(InsertOutcome outcome) {
  switch (outcome) {
    case InsertOutcome::kInserted:
      return "inserted";
    case InsertOutcome::kDuplicate:
      return "duplicate";
    case InsertOutcome::kConflict:
      return "conflict";
  }
  return "unknown";
}

std::string_view ToString(Activation activation) {
  switch (activation) {
    case Activation::kActivated:
      return "activated";
    case Activation::kPinned:
      return "pinned";
    case Activation::kNotOk:
      return "not ok";
    case Activation::kHeld:
      return "held for review";
  }
  return "unknown";
}

void NewModelVersion::Validate() const {
  if (parent_version.has_value()) {
    ATTRACTOR_THROW_UNLESS(
        *parent_version >= 1,
        "NewModelVersion.parent_version = " + std::to_string(*parent_version) + ": must be >= 1");
  }
  ATTRACTOR_THROW_UNLESS(k >= 0, "NewModelVersion.k = " + std::to_string(k) + ": must be >= 0");
  if (status == VersionStatus::kFailed) {
    ATTRACTOR_THROW_UNLESS(!failure_reason.empty(),
                           "NewModelVersion.failure_reason = '': must not be empty when status "
                           "is failed");
  } else {
    ATTRACTOR_THROW_UNLESS(failure_reason.empty(),
                           "NewModelVersion.failure_reason = " + Quote(failure_reason) +
                               ": must be empty when status is ok");
  }
  std::set<std::int64_t> seen;
  for (const std::int64_t id : learned_batches) {
    ATTRACTOR_THROW_UNLESS(seen.insert(id).second, "NewModelVersion.learned_batches: batch " +
                                                       std::to_string(id) +
                                                       " is listed twice: must be distinct");
  }
  ATTRACTOR_THROW_UNLESS(!candidate || status == VersionStatus::kOk,
                         "NewModelVersion.candidate: a failed version cannot be a candidate");
  ATTRACTOR_THROW_UNLESS(candidate != review_reason.empty(),
                         "NewModelVersion.review_reason = " + Quote(review_reason) +
                             (candidate ? ": a candidate needs the reason it is held"
                                        : ": must be empty unless the version is a candidate"));
  if (lineage) {
    std::set<std::int64_t> in_lineage;
    for (const std::int64_t id : *lineage) {
      ATTRACTOR_THROW_UNLESS(in_lineage.insert(id).second,
                             "NewModelVersion.lineage: batch " + std::to_string(id) +
                                 " is listed twice: must be distinct");
    }
  }
}

void StoreOptions::Validate() const {
  ATTRACTOR_THROW_UNLESS(
      busy_timeout_ms >= 0,
      "StoreOptions.busy_timeout_ms = " + std::to_string(busy_timeout_ms) + ": must be >= 0");
}

void Store::Impl::CheckFence(std::string_view skill) const {
  if (fence_owner.empty()) return;
  Statement s(*db, "SELECT owner, token, expires_at FROM skill_leases WHERE skill = ?1");
  s.BindText(1, skill);
  const auto held = tokens.find(skill);
  std::string why;
  if (s.Step() != StepResult::kRow) {
    why = "the skill has no lease";
  } else if (s.ColumnText(0) != fence_owner) {
    why = "daemon \"" + s.ColumnText(0) + "\" holds it (token " + std::to_string(s.ColumnInt64(1)) +
          ")";
  } else if (held == tokens.end() || held->second != s.ColumnInt64(1)) {
    why = "its token is " + std::to_string(s.ColumnInt64(1)) + ", this daemon was given " +
          (held == tokens.end() ? std::string("none") : std::to_string(held->second));
  } else if (s.ColumnInt64(2) <= NowMs()) {
    why = "the lease expired " + std::to_string(NowMs() - s.ColumnInt64(2)) + " ms ago";
  } else {
    return;
  }
  throw LeaseLost("store '" + db->label() + "': daemon \"" + fence_owner +
                      "\" no longer holds skill " + Quote(skill) + " (" + why +
                      "): nothing written",
                  std::string(skill));
}

Store::Store(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}
Store::Store(Store&&) noexcept = default;
Store& Store::operator=(Store&&) noexcept = default;
Store::~Store() = default;

Store::Impl& Store::impl() const {
  ATTRACTOR_DEMAND(impl_ != nullptr);  // use after move
  return *impl_;
}

Store Store::Open(const std::filesystem::path& path, const StoreOptions& options) {
  options.Validate();
  ATTRACTOR_THROW_UNLESS(!path.empty(), "Store::Open path = '': must not be empty");
  const std::string label = path.string();
  if (path.has_parent_path()) {
    std::error_code ec;
    std::filesystem::create_directories(path.parent_path(), ec);
    if (ec) {
      throw StoreError("store '" + label + "': cannot create folder '" +
                       path.parent_path().string() + "': " + ec.message());
    }
  }
  std::error_code ec;
  const bool exists = std::filesystem::exists(path, ec);
  if (exists && std::filesystem::is_regular_file(path, ec) &&
      std::filesystem::file_size(path, ec) == 0 && !ec) {
    // New stores are made under another name and renamed when complete (below), so an empty
    // file here is not one of ours: a truncated or lost store, or a placeholder. Opening it
    // would start an empty store and silently drop every skill.
    throw StoreError("store '" + label +
                     "' is an empty file, which attractord never leaves behind (a new store is "
                     "renamed into place only once its schema is written): it may be a "
                     "truncated or lost store. Restore it, or remove the file to start an empty "
                     "store");
  }
  if (!exists) {
    // A crash while the schema is written leaves only the temporary file. Linked, not renamed,
    // into place: when another process made the store meanwhile, the link fails and theirs is
    // opened.
    const std::filesystem::path fresh = path.string() + ".new-" + std::to_string(::getpid());
    const auto remove_fresh = [&] {
      for (const char* suffix : {"", "-wal", "-shm", "-journal"}) {
        std::filesystem::remove(fresh.string() + suffix, ec);
      }
    };
    remove_fresh();
    {
      Database db(fresh.string(), label);
      sqlite3_extended_result_codes(db.get(), 1);
      PrepareSqlite(db, options);
    }  // closing the only connection checkpoints the log into the file
    std::filesystem::create_hard_link(fresh, path, ec);
    if (ec && ec != std::errc::file_exists) {
      ec.clear();
      std::filesystem::rename(fresh, path, ec);  // a filesystem without hard links
    }
    if (ec && ec != std::errc::file_exists) {
      const std::string why = ec.message();
      remove_fresh();
      throw StoreError("store '" + label + "': cannot move the new store into place: " + why);
    }
    remove_fresh();
    SyncFolder(path);
  }
  auto db = std::make_unique<Database>(label, label);
  sqlite3_extended_result_codes(db->get(), 1);
  sqlite3_busy_timeout(db->get(), options.busy_timeout_ms);
  if (sqlite3_db_readonly(db->get(), "main") == 1) {
    throw StoreError("store '" + label +
                     "' can only be read (a read-only file or filesystem): attractord writes "
                     "every batch it accepts, so it does not start on it");
  }
  PrepareSqlite(*db, options);
  return Store(std::make_unique<Impl>(path, std::move(db)));
}

bool Store::IsDatabaseUri(std::string_view location) { return internal::IsPostgresUri(location); }

Store Store::Connect(const std::string& uri, const StoreOptions& options) {
  options.Validate();
  ATTRACTOR_THROW_UNLESS(IsDatabaseUri(uri),
                         "Store::Connect uri = " + Quote(internal::RedactedUri(uri)) +
                             ": must start with postgresql:// or postgres://");
  auto db = std::make_unique<PgConnection>(uri);
  PreparePostgres(*db);
  return Store(std::make_unique<Impl>(std::filesystem::path(), std::move(db)));
}

const std::filesystem::path& Store::path() const { return impl().path; }

const std::string& Store::location() const { return impl().db->label(); }

std::string Store::StoreId() const {
  Impl& d = impl();
  std::lock_guard lock(d.mutex);
  Statement s(*d.db, "SELECT value FROM store_info WHERE key = 'store_id'");
  return s.Step() == StepResult::kRow ? s.ColumnText(0) : std::string();
}

std::vector<SkillInfo> Store::ListSkills() const {
  Impl& d = impl();
  std::lock_guard lock(d.mutex);
  Statement s(*d.db,
              "SELECT name, created_at, active_version, pinned,"
              " (SELECT MAX(version) FROM model_versions WHERE skill = skills.name)"
              " FROM skills ORDER BY name");
  std::vector<SkillInfo> skills;
  while (s.Step() == StepResult::kRow) {
    skills.push_back(ReadSkill(s));
  }
  return skills;
}

std::optional<SkillInfo> Store::GetSkill(std::string_view skill) const {
  Impl& d = impl();
  std::lock_guard lock(d.mutex);
  return LoadSkill(*d.db, skill);
}

StoreCounts Store::Counts() const {
  Impl& d = impl();
  std::lock_guard lock(d.mutex);
  return LoadCounts(*d.db, nullptr);
}

std::int64_t Store::SizeBytes() const {
  Impl& d = impl();
  std::lock_guard lock(d.mutex);
  return d.db->SizeBytes();
}

StoreCounts Store::Counts(std::string_view skill) const {
  Impl& d = impl();
  std::lock_guard lock(d.mutex);
  RequireSkill(*d.db, skill);
  return LoadCounts(*d.db, &skill);
}

}  // namespace attractor::server
