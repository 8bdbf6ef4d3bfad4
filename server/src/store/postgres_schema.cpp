// The shared store's schema and setup on a PostgreSQL server: the schema of Store::kSchemaVersion
// made in an empty database, or an existing Attractor store checked and migrated.
#include <optional>
#include <string>

#include "attractor/model/error.hpp"
#include "postgres_internal.hpp"
#include "store_internal.hpp"

namespace attractor::server::internal {
namespace {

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
    // 4 -> 5: supervision (see the SQLite migration 4 -> 5).
    R"sql(
ALTER TABLE batches ADD COLUMN review TEXT NOT NULL DEFAULT ''
  CHECK (review IN ('', 'held', 'excluded'));
ALTER TABLE batches ADD COLUMN review_reason TEXT NOT NULL DEFAULT '';
ALTER TABLE batches ADD COLUMN resemblance TEXT NOT NULL DEFAULT '';
ALTER TABLE batches ADD COLUMN demos BIGINT;
ALTER TABLE batches ADD COLUMN samples BIGINT;
ALTER TABLE model_versions ADD COLUMN review TEXT NOT NULL DEFAULT ''
  CHECK (review IN ('', 'pending', 'approved', 'rejected'));
ALTER TABLE model_versions ADD COLUMN review_reason TEXT NOT NULL DEFAULT '';
ALTER TABLE model_versions ADD COLUMN lineage_base BIGINT NOT NULL DEFAULT 0;
CREATE TABLE version_batches (
  skill TEXT COLLATE "C" NOT NULL,
  version BIGINT NOT NULL,
  batch_id BIGINT NOT NULL REFERENCES batches (id) ON DELETE CASCADE,
  PRIMARY KEY (skill, version, batch_id),
  FOREIGN KEY (skill, version) REFERENCES model_versions (skill, version) ON DELETE CASCADE
);
INSERT INTO version_batches (skill, version, batch_id)
  SELECT skill, model_version, id FROM batches WHERE model_version IS NOT NULL;
UPDATE model_versions SET lineage_base = 1 WHERE parent_version IS NULL;
)sql",
    // 5 -> 6: retention (see the SQLite migration 5 -> 6).
    R"sql(
ALTER TABLE skills ADD COLUMN thinned_versions BIGINT NOT NULL DEFAULT 0;
ALTER TABLE skills ADD COLUMN thinned_batches BIGINT NOT NULL DEFAULT 0;
ALTER TABLE model_versions ADD COLUMN thinned_batches BIGINT NOT NULL DEFAULT 0;
CREATE INDEX version_batches_by_batch ON version_batches (batch_id);
CREATE INDEX model_versions_by_parent ON model_versions (skill, parent_version);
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

}  // namespace

// Makes the schema in an empty database, or checks that the database is an Attractor store of a
// schema this build reads. One transaction under the store's write lock, so that daemons starting
// together make it once.
void PreparePostgres(const Connection& db) {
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

}  // namespace attractor::server::internal
