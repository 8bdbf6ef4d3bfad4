// The embedded store's schema and setup: its migrations, the checks at open (an Attractor
// file of a schema this build reads, its integrity), WAL with synchronous = FULL, foreign keys.
#include <fcntl.h>
#include <sqlite3.h>
#include <unistd.h>

#include <filesystem>
#include <sstream>
#include <string>

#include "attractor/model/error.hpp"
#include "sqlite_internal.hpp"
#include "store_internal.hpp"

namespace attractor::server::internal {
namespace {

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
    // 4 -> 5: supervision. A batch's review ('' | 'held': learned into a candidate that awaits
    // an operator | 'excluded': taken out of learning) with its reason, its resemblance to the
    // model it met (JSON) and its size; a version's review ('' | 'pending': a candidate, never
    // active until approved | 'approved' | 'rejected') and its lineage: the batches it was
    // learned from, explicit for a version learned from scratch (lineage_base = 1: a fit, a
    // refit), else its parent's plus its own. Versions of earlier schemas: their batches.
    R"sql(
ALTER TABLE batches ADD COLUMN review TEXT NOT NULL DEFAULT ''
  CHECK (review IN ('', 'held', 'excluded'));
ALTER TABLE batches ADD COLUMN review_reason TEXT NOT NULL DEFAULT '';
ALTER TABLE batches ADD COLUMN resemblance TEXT NOT NULL DEFAULT '';
ALTER TABLE batches ADD COLUMN demos INTEGER;
ALTER TABLE batches ADD COLUMN samples INTEGER;
ALTER TABLE model_versions ADD COLUMN review TEXT NOT NULL DEFAULT ''
  CHECK (review IN ('', 'pending', 'approved', 'rejected'));
ALTER TABLE model_versions ADD COLUMN review_reason TEXT NOT NULL DEFAULT '';
ALTER TABLE model_versions ADD COLUMN lineage_base INTEGER NOT NULL DEFAULT 0;
CREATE TABLE version_batches (
  skill TEXT NOT NULL,
  version INTEGER NOT NULL,
  batch_id INTEGER NOT NULL REFERENCES batches (id) ON DELETE CASCADE,
  PRIMARY KEY (skill, version, batch_id),
  FOREIGN KEY (skill, version) REFERENCES model_versions (skill, version) ON DELETE CASCADE
) STRICT;
INSERT INTO version_batches (skill, version, batch_id)
  SELECT skill, model_version, id FROM batches WHERE model_version IS NOT NULL;
UPDATE model_versions SET lineage_base = 1 WHERE parent_version IS NULL;
)sql",
    // 5 -> 6: retention (Store::ApplyRetention). What it removed: per skill, and per version the
    // batches of its own lineage; indexes for the removals (a removed batch's lineage rows, a
    // removed version's children).
    R"sql(
ALTER TABLE skills ADD COLUMN thinned_versions INTEGER NOT NULL DEFAULT 0;
ALTER TABLE skills ADD COLUMN thinned_batches INTEGER NOT NULL DEFAULT 0;
ALTER TABLE model_versions ADD COLUMN thinned_batches INTEGER NOT NULL DEFAULT 0;
CREATE INDEX version_batches_by_batch ON version_batches (batch_id);
CREATE INDEX model_versions_by_parent ON model_versions (skill, parent_version);
)sql",
};
static_assert(std::size(kMigrations) == Store::kSchemaVersion, "one migration per schema version");

std::int64_t PragmaInt(const Database& db, const char* pragma) {
  Statement s(db, std::string("PRAGMA ") + pragma);
  if (s.Step() != StepResult::kRow) {
    throw StoreError("store '" + db.label() + "': PRAGMA " + pragma + " returned no value");
  }
  return s.ColumnInt64(0);
}

}  // namespace

// Makes a rename in the folder of `path` durable (best effort: a folder that cannot be opened
// for syncing, e.g. on some network filesystems, is skipped).
void SyncFolder(const std::filesystem::path& path) {
  const std::filesystem::path folder = path.has_parent_path() ? path.parent_path() : ".";
  const int fd = ::open(folder.c_str(), O_RDONLY | O_DIRECTORY);
  if (fd < 0) return;
  ::fsync(fd);
  ::close(fd);
}

// Checks that the file is empty or an Attractor store, runs the migrations and sets the
// connection's pragmas.
void PrepareSqlite(const Database& db, const StoreOptions& options) {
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

  // Incremental vacuum (see the migrations below): a new file takes it before anything is
  // written to it.
  if (user_version == 0) db.Exec("PRAGMA auto_vacuum = INCREMENTAL", "set auto_vacuum");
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

  // Incremental vacuum, so that Store::ReturnSpace can shrink the file after retention: an
  // older file is rewritten once (VACUUM) when it is migrated to the schema that brought
  // retention. Best effort: another connection that
  // reads the file makes VACUUM fail, and the space of removed rows is then reused, not returned.
  const bool convert_vacuum = user_version > 0 && user_version < 6;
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
  if (convert_vacuum && PragmaInt(db, "auto_vacuum") != 2) {
    try {
      db.Exec("PRAGMA auto_vacuum = INCREMENTAL; VACUUM", "convert to incremental vacuum");
    } catch (const StoreError&) {
      // Left as it is: see above.
    }
  }
}

}  // namespace attractor::server::internal
