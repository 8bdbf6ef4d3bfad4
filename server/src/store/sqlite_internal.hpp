#pragma once
// The embedded engine: one SQLite file (sql_internal.hpp's Connection over SQLite's C API).
// Every SQLite return code is turned into a StoreError here, with the store's path, the operation
// and SQLite's own message.

#include <sqlite3.h>

#include <filesystem>
#include <memory>
#include <string>
#include <string_view>

#include "sql_internal.hpp"

namespace attractor::server {
struct StoreOptions;  // store.hpp
}  // namespace attractor::server

namespace attractor::server::internal {

// How a SQLite result code is classified (StoreError::Kind): disk full, I/O, busy, locked, no
// memory, read-only and cannot-open are transient.
StoreError::Kind KindOf(int rc);

class Database final : public Connection {
 public:
  // Opens (creating) the file read-write. `label` names the store in error messages.
  Database(const std::string& path, std::string label);
  ~Database() override;

  sqlite3* get() const { return db_; }

  void Exec(const std::string& sql, std::string_view what) const override;
  std::unique_ptr<Cursor> Prepare(std::string_view sql) const override;
  // BEGIN IMMEDIATE: takes the write lock at once, so that two writers never deadlock upgrading
  // a read lock.
  void Begin() const override;
  void Commit() const override;
  void Rollback() const noexcept override;
  std::int64_t SizeBytes() const override;
  void ReturnSpace() const override;

  // Throws StoreError("store '<label>': <what>: <SQLite's message>").
  [[noreturn]] void Fail(std::string_view what, int rc) const;

 private:
  sqlite3* db_ = nullptr;
};

// The schema and setup of the embedded store (sqlite_schema.cpp): checks that the file is empty
// or an Attractor store of a schema this build reads (and, with options.check_integrity, sound),
// runs the migrations and sets the connection's pragmas (WAL, synchronous = FULL, foreign keys).
void PrepareSqlite(const Database& db, const StoreOptions& options);
// Makes a rename in the folder of `path` durable (best effort).
void SyncFolder(const std::filesystem::path& path);

}  // namespace attractor::server::internal
