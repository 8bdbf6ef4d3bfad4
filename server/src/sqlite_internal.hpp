#pragma once
// One thin RAII layer over SQLite's C API: a connection, a prepared statement with bound
// parameters, and an IMMEDIATE transaction. Every SQLite return code is turned into a StoreError
// here, with the store's path, the operation and SQLite's own message.

#include <sqlite3.h>

#include <cstdint>
#include <optional>
#include <string>
#include <string_view>

#include "attractor/server/store.hpp"

namespace attractor::server::internal {

// How a SQLite result code is classified (StoreError::Kind): disk full, I/O, busy, locked, no
// memory, read-only and cannot-open are transient.
StoreError::Kind KindOf(int rc);

class Database {
 public:
  // Opens (creating) the file read-write. `label` names the store in error messages.
  Database(const std::string& path, std::string label);
  Database(Database&& other) noexcept;
  Database& operator=(Database&&) = delete;
  Database(const Database&) = delete;
  Database& operator=(const Database&) = delete;
  ~Database();

  sqlite3* get() const { return db_; }
  const std::string& label() const { return label_; }

  // Runs SQL without parameters (DDL, PRAGMA); all statements in `sql` are run.
  void Exec(const std::string& sql, std::string_view what) const;
  std::int64_t Changes() const;
  std::int64_t LastInsertRowId() const;

  // Throws StoreError("store '<label>': <what>: <SQLite's message>").
  [[noreturn]] void Fail(std::string_view what, int rc) const;

 private:
  sqlite3* db_ = nullptr;
  std::string label_;
};

enum class StepResult { kRow, kDone };

class Statement {
 public:
  Statement(const Database& db, std::string_view sql);
  Statement(const Statement&) = delete;
  Statement& operator=(const Statement&) = delete;
  ~Statement();

  // Parameters are 1-based, as in SQLite.
  Statement& BindInt64(int index, std::int64_t value);
  Statement& BindOptionalInt64(int index, const std::optional<std::int64_t>& value);
  Statement& BindText(int index, std::string_view value);
  // Binds a BLOB, never NULL (an empty value is a zero-length BLOB).
  Statement& BindBlob(int index, std::string_view bytes);
  Statement& BindNull(int index);

  StepResult Step();
  // Steps a statement that returns no row.
  void Run();

  // Columns are 0-based, as in SQLite.
  bool IsNull(int column) const;
  std::int64_t ColumnInt64(int column) const;
  std::optional<std::int64_t> ColumnOptionalInt64(int column) const;
  std::string ColumnText(int column) const;
  Bytes ColumnBlob(int column) const;

 private:
  void Check(int rc, std::string_view what) const;

  const Database& db_;
  sqlite3_stmt* stmt_ = nullptr;
  std::string sql_;
};

// BEGIN IMMEDIATE on construction (takes the write lock at once, so that two writers never
// deadlock upgrading a read lock); ROLLBACK on destruction unless committed.
class Transaction {
 public:
  explicit Transaction(const Database& db);
  Transaction(const Transaction&) = delete;
  Transaction& operator=(const Transaction&) = delete;
  ~Transaction();

  void Commit();

 private:
  const Database& db_;
  bool open_ = true;
};

}  // namespace attractor::server::internal
