#include "attractor/server/store.hpp"

#include <fcntl.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cstdint>
#include <filesystem>
#include <map>
#include <memory>
#include <mutex>
#include <optional>
#include <set>
#include <span>
#include <sstream>
#include <string>
#include <string_view>
#include <system_error>
#include <tuple>
#include <utility>
#include <vector>

#include "attractor/model/error.hpp"
#include "postgres_internal.hpp"
#include "sqlite_internal.hpp"

namespace attractor::server {
namespace {

using internal::Connection;
using internal::Database;
using internal::PgConnection;
using internal::Statement;
using internal::StepResult;
using internal::Transaction;

// PRAGMA application_id of an Attractor store: "ATTR" in ASCII. Tells our files apart from any
// other application's SQLite database.
constexpr std::int64_t kApplicationId = 0x41545452;

// Migration i takes the schema from version i to version i + 1; kMigrations.size() must equal
// Store::kSchemaVersion. Each runs in one transaction together with the user_version update.
//
// Foreign keys between versions, batches and the active alias are DEFERRABLE INITIALLY DEFERRED:
// they are checked at COMMIT, so that a cascading delete of a whole skill may remove rows in any
// order.
constexpr const char* kMigrations[] = {
    // 0 -> 1: the initial schema.
    R"sql(
CREATE TABLE skills (
  name TEXT PRIMARY KEY NOT NULL CHECK (length(name) > 0),
  created_at INTEGER NOT NULL,
  active_version INTEGER,
  pinned INTEGER NOT NULL DEFAULT 0 CHECK (pinned IN (0, 1)),
  FOREIGN KEY (name, active_version) REFERENCES model_versions (skill, version)
    DEFERRABLE INITIALLY DEFERRED
) STRICT;

CREATE TABLE model_versions (
  skill TEXT NOT NULL REFERENCES skills (name) ON DELETE CASCADE,
  version INTEGER NOT NULL CHECK (version >= 1),
  parent_version INTEGER CHECK (parent_version IS NULL OR parent_version < version),
  created_at INTEGER NOT NULL,
  status TEXT NOT NULL CHECK (status IN ('ok', 'failed')),
  failure_reason TEXT,
  k INTEGER NOT NULL CHECK (k >= 0),
  stable INTEGER NOT NULL CHECK (stable IN (0, 1)),
  payload BLOB NOT NULL,
  PRIMARY KEY (skill, version),
  FOREIGN KEY (skill, parent_version) REFERENCES model_versions (skill, version)
    DEFERRABLE INITIALLY DEFERRED,
  CHECK ((status = 'failed') = (failure_reason IS NOT NULL))
) STRICT;

CREATE TABLE batches (
  id INTEGER PRIMARY KEY AUTOINCREMENT,
  skill TEXT NOT NULL REFERENCES skills (name) ON DELETE CASCADE,
  robot TEXT NOT NULL CHECK (length(robot) > 0),
  epoch INTEGER NOT NULL,
  sequence INTEGER NOT NULL,
  received_at INTEGER NOT NULL,
  payload BLOB NOT NULL,
  status TEXT NOT NULL CHECK (status IN ('queued', 'learned', 'failed')),
  error TEXT,
  model_version INTEGER,
  UNIQUE (skill, robot, epoch, sequence),
  FOREIGN KEY (skill, model_version) REFERENCES model_versions (skill, version)
    DEFERRABLE INITIALLY DEFERRED,
  CHECK ((status = 'failed') = (error IS NOT NULL)),
  CHECK (status <> 'learned' OR model_version IS NOT NULL),
  CHECK (status <> 'queued' OR model_version IS NULL)
) STRICT;
CREATE INDEX batches_by_status ON batches (skill, status, id);
CREATE INDEX batches_by_version ON batches (skill, model_version);

CREATE TABLE learner_states (
  skill TEXT NOT NULL,
  version INTEGER NOT NULL,
  payload BLOB NOT NULL,
  PRIMARY KEY (skill, version),
  FOREIGN KEY (skill, version) REFERENCES model_versions (skill, version) ON DELETE CASCADE
) STRICT;
)sql",
    // 1 -> 2: the store's identity (daemons on one domain compare it: see Store::StoreId).
    R"sql(
CREATE TABLE store_info (
  key TEXT PRIMARY KEY,
  value TEXT NOT NULL
) STRICT;
INSERT INTO store_info (key, value) VALUES ('store_id', lower(hex(randomblob(16))));
)sql",
    // 2 -> 3: leases, so that daemons sharing a store divide its skills (Store::ClaimSkill).
    R"sql(
CREATE TABLE daemons (
  id TEXT PRIMARY KEY,
  seen_at INTEGER NOT NULL
) STRICT;
CREATE TABLE skill_leases (
  skill TEXT PRIMARY KEY,
  owner TEXT NOT NULL CHECK (length(owner) > 0),
  token INTEGER NOT NULL CHECK (token >= 1),
  expires_at INTEGER NOT NULL
) STRICT;
)sql",
    // 3 -> 4: the registry: what each version was learned with and scored (JSON written by the
    // daemon; empty for versions stored before), the operators' notes and tags.
    R"sql(
ALTER TABLE model_versions ADD COLUMN parameters TEXT NOT NULL DEFAULT '';
ALTER TABLE model_versions ADD COLUMN metrics TEXT NOT NULL DEFAULT '';
ALTER TABLE model_versions ADD COLUMN note TEXT NOT NULL DEFAULT '';
CREATE TABLE version_tags (
  skill TEXT NOT NULL,
  version INTEGER NOT NULL,
  tag TEXT NOT NULL CHECK (length(tag) > 0),
  tagged_at INTEGER NOT NULL,
  PRIMARY KEY (skill, version, tag),
  FOREIGN KEY (skill, version) REFERENCES model_versions (skill, version) ON DELETE CASCADE
) STRICT;
)sql",
};
static_assert(std::size(kMigrations) == Store::kSchemaVersion, "one migration per schema version");

constexpr const char* kBatchColumns =
    "id, skill, robot, epoch, sequence, received_at, payload, status, error, model_version";
constexpr const char* kVersionColumns =
    "skill, version, parent_version, created_at, status, failure_reason, k, stable, parameters,"
    " metrics, note";
constexpr int kVersionColumnCount = 11;

std::int64_t NowMs() {
  return std::chrono::duration_cast<std::chrono::milliseconds>(
             std::chrono::system_clock::now().time_since_epoch())
      .count();
}

std::string Quote(std::string_view s) { return "'" + std::string(s) + "'"; }

std::string_view StatusText(BatchStatus status) { return ToString(status); }

BatchStatus ParseBatchStatus(const Connection& db, const std::string& text) {
  if (text == "queued") return BatchStatus::kQueued;
  if (text == "learned") return BatchStatus::kLearned;
  if (text == "failed") return BatchStatus::kFailed;
  throw StoreError("store '" + db.label() + "': unknown batch status " + Quote(text));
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

std::int64_t PragmaInt(const Database& db, const char* pragma) {
  Statement s(db, std::string("PRAGMA ") + pragma);
  if (s.Step() != StepResult::kRow) {
    throw StoreError("store '" + db.label() + "': PRAGMA " + pragma + " returned no value");
  }
  return s.ColumnInt64(0);
}

void RequireSkillName(std::string_view skill, std::string_view function) {
  ATTRACTOR_THROW_UNLESS(!skill.empty(), std::string(function) + " skill = '': must not be empty");
}

std::optional<SkillInfo> LoadSkill(const Connection& db, std::string_view skill) {
  Statement s(db,
              "SELECT name, created_at, active_version, pinned,"
              " (SELECT MAX(version) FROM model_versions WHERE skill = skills.name)"
              " FROM skills WHERE name = ?1");
  s.BindText(1, skill);
  if (s.Step() != StepResult::kRow) return std::nullopt;
  SkillInfo info;
  info.name = s.ColumnText(0);
  info.created_at_ms = s.ColumnInt64(1);
  info.active_version = s.ColumnOptionalInt64(2);
  info.pinned = s.ColumnInt64(3) != 0;
  info.latest_version = s.ColumnOptionalInt64(4);
  return info;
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
  std::optional<BatchRecord> batch = LoadBatch(db, batch_id);
  ATTRACTOR_THROW_UNLESS(batch.has_value(), "unknown batch " + std::to_string(batch_id));
  ATTRACTOR_THROW_UNLESS(batch->status == BatchStatus::kQueued,
                         "batch " + std::to_string(batch_id) + " of skill " + Quote(batch->skill) +
                             " is " + std::string(StatusText(batch->status)) + ", not queued");
  return *batch;
}

void SetBatchOutcome(const Connection& db, std::int64_t batch_id, BatchStatus status,
                     std::optional<std::int64_t> model_version, std::string_view error) {
  Statement s(db, "UPDATE batches SET status = ?1, model_version = ?2, error = ?3 WHERE id = ?4");
  s.BindText(1, ToString(status)).BindOptionalInt64(2, model_version);
  if (status == BatchStatus::kFailed) {
    s.BindText(3, error);
  } else {
    s.BindNull(3);
  }
  s.BindInt64(4, batch_id).Run();
}

std::optional<std::int64_t> LatestOkVersion(const Connection& db, std::string_view skill) {
  Statement s(db, "SELECT MAX(version) FROM model_versions WHERE skill = ?1 AND status = 'ok'");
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
                      (queued_only ? " AND status = 'queued'" : "") + " ORDER BY id");
  s.BindText(1, skill);
  std::vector<BatchRecord> batches;
  while (s.Step() == StepResult::kRow) batches.push_back(ReadBatch(db, s));
  return batches;
}

// Counts, over all skills when `skill` is null.
StoreCounts LoadCounts(const Connection& db, const std::string_view* skill) {
  const std::string where = skill != nullptr ? " WHERE skill = ?1" : "";
  StoreCounts counts;
  {
    Statement s(db, "SELECT status, COUNT(*) FROM batches" + where + " GROUP BY status");
    if (skill != nullptr) s.BindText(1, *skill);
    while (s.Step() == StepResult::kRow) {
      const std::int64_t n = s.ColumnInt64(1);
      switch (ParseBatchStatus(db, s.ColumnText(0))) {
        case BatchStatus::kQueued:
          counts.batches_queued = n;
          break;
        case BatchStatus::kLearned:
          counts.batches_learned = n;
          break;
        case BatchStatus::kFailed:
          counts.batches_failed = n;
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
  if (skill != nullptr) {
    counts.skills = 1;
  } else {
    Statement s(db, "SELECT COUNT(*) FROM skills");
    s.Step();
    counts.skills = s.ColumnInt64(0);
  }
  return counts;
}

// Checks that the file is empty or an Attractor store, runs the migrations and sets the
// connection's pragmas.
// Makes a rename in the folder of `path` durable (best effort: a folder that cannot be opened
// for syncing, e.g. on some network filesystems, is skipped).
void SyncFolder(const std::filesystem::path& path) {
  const std::filesystem::path folder = path.has_parent_path() ? path.parent_path() : ".";
  const int fd = ::open(folder.c_str(), O_RDONLY | O_DIRECTORY);
  if (fd < 0) return;
  ::fsync(fd);
  ::close(fd);
}

void Prepare(const Database& db, const StoreOptions& options) {
  std::int64_t application_id = 0;
  try {
    // The first read of the file: garbage fails here with "file is not a database".
    application_id = PragmaInt(db, "application_id");
  } catch (const StoreError&) {
    // SQLite keeps the connection's last message ("file is not a database").
    throw StoreError("store '" + db.label() +
                     "' is not an Attractor store (not an SQLite database, or damaged): " +
                     sqlite3_errmsg(db.get()));
  }
  std::int64_t user_version = PragmaInt(db, "user_version");
  if (application_id != kApplicationId) {
    Statement s(db, "SELECT COUNT(*) FROM sqlite_schema");
    s.Step();
    const std::int64_t objects = s.ColumnInt64(0);
    if (application_id != 0 || user_version != 0 || objects != 0) {
      throw StoreError("store '" + db.label() +
                       "' is not an Attractor store: it is an SQLite database with "
                       "application_id " +
                       std::to_string(application_id) + " (expected " +
                       std::to_string(kApplicationId) + "), user_version " +
                       std::to_string(user_version) + " and " + std::to_string(objects) +
                       " schema objects");
    }
  }
  if (user_version > Store::kSchemaVersion) {
    throw StoreError("store '" + db.label() + "' has schema version " +
                     std::to_string(user_version) + ", newer than this build supports (" +
                     std::to_string(Store::kSchemaVersion) + "): use a newer attractord");
  }
  if (options.check_integrity && user_version > 0) {
    Statement s(db, "PRAGMA quick_check(5)");
    std::string problems;
    while (s.Step() == StepResult::kRow) {
      const std::string line = s.ColumnText(0);
      if (line == "ok") continue;
      // A row may hold several lines, headed by "*** in database main ***".
      std::istringstream lines(line);
      for (std::string part; std::getline(lines, part);) {
        if (part.empty() || part.starts_with("*** in database")) continue;
        problems += (problems.empty() ? "" : "; ") + part;
      }
    }
    if (!problems.empty()) {
      throw StoreError("store '" + db.label() + "' failed its integrity check: " + problems);
    }
  }

  // WAL: readers do not block the writer, and a commit appends to the log instead of rewriting
  // pages in place.
  {
    Statement s(db, "PRAGMA journal_mode = WAL");
    s.Step();
    if (s.ColumnText(0) != "wal") {
      throw StoreError("store '" + db.label() + "': cannot switch to WAL mode (journal_mode is " +
                       Quote(s.ColumnText(0)) + ")");
    }
  }
  // FULL, not NORMAL: in WAL mode NORMAL survives a process crash but may lose the last commits
  // on power loss or an OS crash, because the log is synced only at checkpoints. A batch is
  // acknowledged, and a version published, as soon as its commit returns, so every commit is
  // synced to disk before it returns.
  db.Exec("PRAGMA synchronous = FULL", "set synchronous = FULL");
  db.Exec("PRAGMA foreign_keys = ON", "enable foreign keys");
  if (PragmaInt(db, "foreign_keys") != 1) {
    throw StoreError("store '" + db.label() + "': this SQLite does not enforce foreign keys");
  }

  while (user_version < Store::kSchemaVersion) {
    Transaction txn(db);
    // Another process may have migrated the file since we read its version.
    user_version = PragmaInt(db, "user_version");
    if (user_version >= Store::kSchemaVersion) break;
    db.Exec(kMigrations[user_version],
            "migrate schema to version " + std::to_string(user_version + 1));
    // PRAGMAs take no bound parameters; both values are compile-time constants.
    db.Exec("PRAGMA application_id = " + std::to_string(kApplicationId) +
                "; PRAGMA user_version = " + std::to_string(user_version + 1),
            "set schema version");
    txn.Commit();
    ++user_version;
  }
}

// The schema of a store on a PostgreSQL server (Store::kSchemaVersion), with the concepts and
// constraints of the SQLite one: 64-bit integers, BYTEA payloads, byte-order ("C") collation of
// names so that listings sort as in SQLite, and the circular foreign key of the active alias
// added once both tables exist. store_info holds the application's mark, the schema version and
// the store's identity.
constexpr const char* kPostgresSchema = R"sql(
CREATE TABLE store_info (
  key TEXT PRIMARY KEY,
  value TEXT NOT NULL
);
CREATE TABLE skills (
  name TEXT COLLATE "C" PRIMARY KEY CHECK (length(name) > 0),
  created_at BIGINT NOT NULL,
  active_version BIGINT,
  pinned BIGINT NOT NULL DEFAULT 0 CHECK (pinned IN (0, 1))
);
CREATE TABLE model_versions (
  skill TEXT COLLATE "C" NOT NULL REFERENCES skills (name) ON DELETE CASCADE,
  version BIGINT NOT NULL CHECK (version >= 1),
  parent_version BIGINT CHECK (parent_version IS NULL OR parent_version < version),
  created_at BIGINT NOT NULL,
  status TEXT NOT NULL CHECK (status IN ('ok', 'failed')),
  failure_reason TEXT,
  k BIGINT NOT NULL CHECK (k >= 0),
  stable BIGINT NOT NULL CHECK (stable IN (0, 1)),
  payload BYTEA NOT NULL,
  PRIMARY KEY (skill, version),
  FOREIGN KEY (skill, parent_version) REFERENCES model_versions (skill, version)
    DEFERRABLE INITIALLY DEFERRED,
  CHECK ((status = 'failed') = (failure_reason IS NOT NULL))
);
ALTER TABLE skills ADD FOREIGN KEY (name, active_version)
  REFERENCES model_versions (skill, version) DEFERRABLE INITIALLY DEFERRED;
CREATE TABLE batches (
  id BIGINT GENERATED ALWAYS AS IDENTITY PRIMARY KEY,
  skill TEXT COLLATE "C" NOT NULL REFERENCES skills (name) ON DELETE CASCADE,
  robot TEXT COLLATE "C" NOT NULL CHECK (length(robot) > 0),
  epoch BIGINT NOT NULL,
  sequence BIGINT NOT NULL,
  received_at BIGINT NOT NULL,
  payload BYTEA NOT NULL,
  status TEXT NOT NULL CHECK (status IN ('queued', 'learned', 'failed')),
  error TEXT,
  model_version BIGINT,
  UNIQUE (skill, robot, epoch, sequence),
  FOREIGN KEY (skill, model_version) REFERENCES model_versions (skill, version)
    DEFERRABLE INITIALLY DEFERRED,
  CHECK ((status = 'failed') = (error IS NOT NULL)),
  CHECK (status <> 'learned' OR model_version IS NOT NULL),
  CHECK (status <> 'queued' OR model_version IS NULL)
);
CREATE INDEX batches_by_status ON batches (skill, status, id);
CREATE INDEX batches_by_version ON batches (skill, model_version);
CREATE TABLE daemons (
  id TEXT COLLATE "C" PRIMARY KEY,
  seen_at BIGINT NOT NULL
);
CREATE TABLE skill_leases (
  skill TEXT COLLATE "C" PRIMARY KEY,
  owner TEXT COLLATE "C" NOT NULL CHECK (length(owner) > 0),
  token BIGINT NOT NULL CHECK (token >= 1),
  expires_at BIGINT NOT NULL
);
CREATE TABLE learner_states (
  skill TEXT COLLATE "C" NOT NULL,
  version BIGINT NOT NULL,
  payload BYTEA NOT NULL,
  PRIMARY KEY (skill, version),
  FOREIGN KEY (skill, version) REFERENCES model_versions (skill, version) ON DELETE CASCADE
);
INSERT INTO store_info (key, value) VALUES
  ('application', 'attractor'),
  ('store_id', md5(random()::text || clock_timestamp()::text || pg_backend_pid()::text));
)sql";
// The schema above is version 3; migration i takes a PostgreSQL store from version 3 + i to
// 4 + i, as the SQLite migrations of the same numbers do.
constexpr int kPostgresBaseVersion = 3;
constexpr const char* kPostgresMigrations[] = {
    // 3 -> 4: the registry (see the SQLite migration 3 -> 4).
    R"sql(
ALTER TABLE model_versions ADD COLUMN parameters TEXT NOT NULL DEFAULT '';
ALTER TABLE model_versions ADD COLUMN metrics TEXT NOT NULL DEFAULT '';
ALTER TABLE model_versions ADD COLUMN note TEXT NOT NULL DEFAULT '';
CREATE TABLE version_tags (
  skill TEXT COLLATE "C" NOT NULL,
  version BIGINT NOT NULL,
  tag TEXT COLLATE "C" NOT NULL CHECK (length(tag) > 0),
  tagged_at BIGINT NOT NULL,
  PRIMARY KEY (skill, version, tag),
  FOREIGN KEY (skill, version) REFERENCES model_versions (skill, version) ON DELETE CASCADE
);
)sql",
};
static_assert(kPostgresBaseVersion + std::size(kPostgresMigrations) == Store::kSchemaVersion,
              "one PostgreSQL migration per schema version after the base");

std::optional<std::string> InfoValue(const Connection& db, std::string_view key) {
  Statement s(db, "SELECT value FROM store_info WHERE key = ?1");
  s.BindText(1, key);
  if (s.Step() != StepResult::kRow) return std::nullopt;
  return s.ColumnText(0);
}

// Makes the schema in an empty database, or checks that the database is an Attractor store of a
// schema this build reads. One transaction under the store's write lock, so that daemons starting
// together make it once.
void PrepareShared(const Connection& db) {
  Transaction txn(db);
  bool exists = false;
  {
    Statement s(db, "SELECT to_regclass('store_info') IS NOT NULL");
    s.Step();
    exists = s.ColumnInt64(0) != 0;
  }
  if (!exists) {
    std::int64_t tables = 0;
    {
      Statement s(db,
                  "SELECT COUNT(*) FROM pg_catalog.pg_tables WHERE schemaname = current_schema()");
      s.Step();
      tables = s.ColumnInt64(0);
    }
    if (tables != 0) {
      throw StoreError("store '" + db.label() + "' is not an Attractor store: the database has " +
                       std::to_string(tables) +
                       " tables in its schema and no store_info table. Use an empty database");
    }
    db.Exec(kPostgresSchema, "make the schema");
    db.Exec("INSERT INTO store_info (key, value) VALUES ('schema_version', '" +
                std::to_string(kPostgresBaseVersion) + "')",
            "record the schema version");
  } else {
    const std::optional<std::string> application = InfoValue(db, "application");
    if (application != "attractor") {
      throw StoreError("store '" + db.label() +
                       "' is not an Attractor store: its store_info table has application " +
                       Quote(application.value_or("(none)")) + ", expected 'attractor'");
    }
  }
  const std::string version = InfoValue(db, "schema_version").value_or("?");
  int number = 0;
  for (int v = kPostgresBaseVersion; v <= Store::kSchemaVersion; ++v) {
    if (version == std::to_string(v)) number = v;
  }
  if (number == 0) {
    throw StoreError("store '" + db.label() + "' has schema version " + Quote(version) +
                     ", which this build does not read (it reads " +
                     std::to_string(kPostgresBaseVersion) + " to " +
                     std::to_string(Store::kSchemaVersion) + "): use a matching attractord");
  }
  for (; number < Store::kSchemaVersion; ++number) {
    const std::string to = std::to_string(number + 1);
    db.Exec(kPostgresMigrations[number - kPostgresBaseVersion], "migrate schema to version " + to);
    db.Exec("UPDATE store_info SET value = '" + to + "' WHERE key = 'schema_version'",
            "set schema version");
  }
  txn.Commit();
}

}  // namespace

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
}

void StoreOptions::Validate() const {
  ATTRACTOR_THROW_UNLESS(
      busy_timeout_ms >= 0,
      "StoreOptions.busy_timeout_ms = " + std::to_string(busy_timeout_ms) + ": must be >= 0");
}

struct Store::Impl {
  Impl(std::filesystem::path p, std::unique_ptr<Connection> d)
      : path(std::move(p)), db(std::move(d)) {}

  std::filesystem::path path;  // empty for a database server
  std::unique_ptr<Connection> db;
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
      Prepare(db, options);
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
  Prepare(*db, options);
  return Store(std::make_unique<Impl>(path, std::move(db)));
}

bool Store::IsDatabaseUri(std::string_view location) { return internal::IsPostgresUri(location); }

Store Store::Connect(const std::string& uri, const StoreOptions& options) {
  options.Validate();
  ATTRACTOR_THROW_UNLESS(IsDatabaseUri(uri),
                         "Store::Connect uri = " + Quote(internal::RedactedUri(uri)) +
                             ": must start with postgresql:// or postgres://");
  auto db = std::make_unique<PgConnection>(uri);
  PrepareShared(*db);
  return Store(std::make_unique<Impl>(std::filesystem::path(), std::move(db)));
}

const std::filesystem::path& Store::path() const { return impl().path; }

const std::string& Store::location() const { return impl().db->label(); }

namespace {

// One batch into an open transaction.
InsertBatchResult InsertOne(const Connection& db, std::string_view skill, const BatchKey& key,
                            const Bytes& payload) {
  EnsureSkill(db, skill);
  InsertBatchResult result;
  {
    Statement s(db,
                "INSERT INTO batches (skill, robot, epoch, sequence, received_at, payload, status)"
                " VALUES (?1, ?2, ?3, ?4, ?5, ?6, 'queued')"
                " ON CONFLICT (skill, robot, epoch, sequence) DO NOTHING RETURNING id");
    s.BindText(1, skill)
        .BindText(2, key.robot)
        .BindInt64(3, key.epoch)
        .BindInt64(4, key.sequence)
        .BindInt64(5, NowMs())
        .BindBlob(6, payload);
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
  const NewBatch batch{std::string(skill), key, payload};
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
  for (const NewBatch& b : batches) results.push_back(InsertOne(*d.db, b.skill, b.key, b.payload));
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
                         " FROM batches WHERE skill = ?1 AND status = 'queued' ORDER BY id"
                         " LIMIT ?2");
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
  {
    Statement s(*d.db,
                "INSERT INTO model_versions (skill, version, parent_version, created_at, status,"
                " failure_reason, k, stable, payload, parameters, metrics)"
                " VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8, ?9, ?10, ?11)");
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
                    version.failure_reason);
  }
  const SkillInfo info = RequireSkill(*d.db, skill);
  if (!ok) {
    result.activation = Activation::kNotOk;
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

// The version's info, or InvalidArgument naming it.
void RequireVersion(const Connection& db, std::string_view skill, std::int64_t version) {
  RequireSkill(db, skill);
  ATTRACTOR_THROW_UNLESS(
      LoadVersionInfo(db, skill, version).has_value(),
      "version = " + std::to_string(version) + ": skill " + Quote(skill) + " has no such version");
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
    SkillInfo info;
    info.name = s.ColumnText(0);
    info.created_at_ms = s.ColumnInt64(1);
    info.active_version = s.ColumnOptionalInt64(2);
    info.pinned = s.ColumnInt64(3) != 0;
    info.latest_version = s.ColumnOptionalInt64(4);
    skills.push_back(std::move(info));
  }
  return skills;
}

std::optional<SkillInfo> Store::GetSkill(std::string_view skill) const {
  Impl& d = impl();
  std::lock_guard lock(d.mutex);
  return LoadSkill(*d.db, skill);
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
    Statement s(*d.db,
                "SELECT MAX(version) FROM model_versions"
                " WHERE skill = ?1 AND status = 'ok' AND version < ?2");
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

void CheckLeaseArguments(std::string_view daemon, std::int64_t ttl_ms, std::string_view what) {
  ATTRACTOR_THROW_UNLESS(!daemon.empty(), std::string(what) + " daemon = '': must not be empty");
  ATTRACTOR_THROW_UNLESS(
      ttl_ms >= 1, std::string(what) + " ttl_ms = " + std::to_string(ttl_ms) + ": must be >= 1");
}

void MarkAlive(const Connection& db, std::string_view daemon, std::int64_t now) {
  Statement s(db,
              "INSERT INTO daemons (id, seen_at) VALUES (?1, ?2)"
              " ON CONFLICT (id) DO UPDATE SET seen_at = excluded.seen_at");
  s.BindText(1, daemon).BindInt64(2, now).Run();
}

void WriteLease(const Connection& db, const Lease& lease) {
  Statement s(db,
              "INSERT INTO skill_leases (skill, owner, token, expires_at) VALUES (?1, ?2, ?3, ?4)"
              " ON CONFLICT (skill) DO UPDATE SET owner = excluded.owner,"
              " token = excluded.token, expires_at = excluded.expires_at");
  s.BindText(1, lease.skill)
      .BindText(2, lease.owner)
      .BindInt64(3, lease.token)
      .BindInt64(4, lease.expires_at_ms)
      .Run();
}

Lease ReadLease(const Statement& s) {
  return Lease{s.ColumnText(0), s.ColumnText(1), s.ColumnInt64(2), s.ColumnInt64(3)};
}

}  // namespace

std::vector<Lease> Store::Heartbeat(std::string_view daemon, std::int64_t ttl_ms) {
  CheckLeaseArguments(daemon, ttl_ms, "Heartbeat");
  Impl& d = impl();
  std::lock_guard lock(d.mutex);
  Transaction txn(*d.db);
  const std::int64_t now = NowMs();
  MarkAlive(*d.db, daemon, now);
  {
    // An expired lease that nobody took is still this daemon's: renewing it is safe.
    Statement s(*d.db, "UPDATE skill_leases SET expires_at = ?1 WHERE owner = ?2");
    s.BindInt64(1, now + ttl_ms).BindText(2, daemon).Run();
  }
  std::vector<Lease> held;
  {
    Statement s(*d.db,
                "SELECT skill, owner, token, expires_at FROM skill_leases WHERE owner = ?1"
                " ORDER BY skill");
    s.BindText(1, daemon);
    while (s.Step() == StepResult::kRow) held.push_back(ReadLease(s));
  }
  txn.Commit();
  if (d.fence_owner == daemon) {
    d.tokens.clear();
    for (const Lease& l : held) d.tokens[l.skill] = l.token;
  }
  return held;
}

Lease Store::ClaimSkill(std::string_view skill, std::string_view daemon, std::int64_t ttl_ms) {
  CheckLeaseArguments(daemon, ttl_ms, "ClaimSkill");
  Impl& d = impl();
  std::lock_guard lock(d.mutex);
  Transaction txn(*d.db);
  const std::int64_t now = NowMs();
  MarkAlive(*d.db, daemon, now);
  std::optional<Lease> current;
  {
    Statement s(*d.db, "SELECT skill, owner, token, expires_at FROM skill_leases WHERE skill = ?1");
    s.BindText(1, skill);
    if (s.Step() == StepResult::kRow) current = ReadLease(s);
  }
  if (current && current->owner != daemon && current->expires_at_ms > now) return *current;
  if (!current || current->owner != daemon) {
    // Free (never held, released, or its owner stopped renewing): the least loaded live daemon
    // takes it. Loads count live leases; a daemon is live while its heartbeat is younger than
    // the time to live.
    Statement s(*d.db,
                "SELECT daemons.id, (SELECT COUNT(*) FROM skill_leases"
                " WHERE skill_leases.owner = daemons.id AND skill_leases.expires_at > ?2)"
                " FROM daemons WHERE daemons.seen_at > ?1 OR daemons.id = ?3");
    s.BindInt64(1, now - ttl_ms).BindInt64(2, now).BindText(3, daemon);
    std::string best;
    std::int64_t best_load = 0;
    while (s.Step() == StepResult::kRow) {
      const std::string id = s.ColumnText(0);
      const std::int64_t load = s.ColumnInt64(1);
      if (best.empty() || std::tie(load, id) < std::tie(best_load, best)) {
        best = id;
        best_load = load;
      }
    }
    if (best != daemon) {
      // Given to that daemon now, so that whichever daemon looks first decides: the others
      // (that one included) then find a live lease, whatever order they see the skill in.
      Lease given{std::string(skill), best, current ? current->token + 1 : 1, now + ttl_ms};
      WriteLease(*d.db, given);
      txn.Commit();
      return given;
    }
  }
  Lease lease{std::string(skill), std::string(daemon),
              current ? current->token + (current->owner == daemon ? 0 : 1) : 1, now + ttl_ms};
  WriteLease(*d.db, lease);
  txn.Commit();
  if (d.fence_owner == daemon) d.tokens[lease.skill] = lease.token;
  return lease;
}

void Store::ReleaseLeases(std::string_view daemon) {
  Impl& d = impl();
  std::lock_guard lock(d.mutex);
  Transaction txn(*d.db);
  {
    // Expired now, token kept: the next owner's token is still larger.
    Statement s(*d.db, "UPDATE skill_leases SET expires_at = 0 WHERE owner = ?1");
    s.BindText(1, daemon).Run();
  }
  {
    Statement s(*d.db, "DELETE FROM daemons WHERE id = ?1");
    s.BindText(1, daemon).Run();
  }
  txn.Commit();
  if (d.fence_owner == daemon) d.tokens.clear();
}

std::vector<Lease> Store::ListLeases() const {
  Impl& d = impl();
  std::lock_guard lock(d.mutex);
  Statement s(*d.db, "SELECT skill, owner, token, expires_at FROM skill_leases ORDER BY skill");
  std::vector<Lease> leases;
  while (s.Step() == StepResult::kRow) leases.push_back(ReadLease(s));
  return leases;
}

void Store::FenceWrites(std::string daemon) {
  ATTRACTOR_THROW_UNLESS(!daemon.empty(), "FenceWrites daemon = '': must not be empty");
  Impl& d = impl();
  std::lock_guard lock(d.mutex);
  d.fence_owner = std::move(daemon);
  d.tokens.clear();
}

StoreCounts Store::Counts() const {
  Impl& d = impl();
  std::lock_guard lock(d.mutex);
  return LoadCounts(*d.db, nullptr);
}

StoreCounts Store::Counts(std::string_view skill) const {
  Impl& d = impl();
  std::lock_guard lock(d.mutex);
  RequireSkill(*d.db, skill);
  return LoadCounts(*d.db, &skill);
}

}  // namespace attractor::server
