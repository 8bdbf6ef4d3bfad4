#pragma once
// The store's view of an SQL engine: a connection that prepares statements, runs them and brackets
// transactions, with one implementation per engine (sqlite.cpp: the embedded SQLite file;
// postgres.cpp: a PostgreSQL server through libpq). The store's queries are written once, with
// SQLite's numbered parameters (?1, ?2, ...), in SQL that both engines run; what differs (the
// schema, the checks at open, how a connection is made) lives beside each engine.
//
// Every failure is a StoreError naming the store (its label: a file, or a database URI without
// its password), the operation and the engine's own message, of kind kTransient when the cause is
// the machine or the network rather than the data.

#include <cstdint>
#include <memory>
#include <optional>
#include <string>
#include <string_view>
#include <utility>

#include "attractor/server/store_error.hpp"

namespace attractor::server::internal {

enum class StepResult { kRow, kDone };

// One prepared statement of a connection. Parameters are 1-based, columns 0-based.
class Cursor {
 public:
  Cursor() = default;
  Cursor(const Cursor&) = delete;
  Cursor& operator=(const Cursor&) = delete;
  virtual ~Cursor() = default;

  virtual void BindInt64(int index, std::int64_t value) = 0;
  virtual void BindText(int index, std::string_view value) = 0;
  // A BLOB, never NULL (an empty value is a zero-length BLOB).
  virtual void BindBlob(int index, std::string_view bytes) = 0;
  virtual void BindNull(int index) = 0;

  virtual StepResult Step() = 0;

  virtual bool IsNull(int column) const = 0;
  // Integers and booleans (true = 1).
  virtual std::int64_t ColumnInt64(int column) const = 0;
  virtual std::string ColumnText(int column) const = 0;
  virtual std::string ColumnBlob(int column) const = 0;
};

class Connection {
 public:
  explicit Connection(std::string label) : label_(std::move(label)) {}
  Connection(const Connection&) = delete;
  Connection& operator=(const Connection&) = delete;
  virtual ~Connection() = default;

  // The store in messages: a file path, or the database URI without its password.
  const std::string& label() const { return label_; }

  // Runs SQL without parameters (DDL, settings); every statement in `sql` is run.
  virtual void Exec(const std::string& sql, std::string_view what) const = 0;
  virtual std::unique_ptr<Cursor> Prepare(std::string_view sql) const = 0;

  // A write transaction: it excludes every other writer of the store until it ends, as
  // SQLite's BEGIN IMMEDIATE does, so that two writers never interleave.
  virtual void Begin() const = 0;
  virtual void Commit() const = 0;
  // Best effort, never throws (the engine may already have ended the transaction).
  virtual void Rollback() const noexcept = 0;
  // What the store takes on disk [bytes]: the SQLite file's pages (WAL aside), or the size of
  // the PostgreSQL database.
  virtual std::int64_t SizeBytes() const = 0;
  // Gives the space of removed rows back, outside any transaction: SQLite's incremental vacuum
  // and a truncating checkpoint of its log; PostgreSQL's VACUUM of the store's tables.
  virtual void ReturnSpace() const = 0;

 private:
  std::string label_;
};

// A statement of `db`, with chained binds.
class Statement {
 public:
  Statement(const Connection& db, std::string_view sql);

  Statement& BindInt64(int index, std::int64_t value) {
    cursor_->BindInt64(index, value);
    return *this;
  }
  Statement& BindOptionalInt64(int index, const std::optional<std::int64_t>& value) {
    return value.has_value() ? BindInt64(index, *value) : BindNull(index);
  }
  Statement& BindText(int index, std::string_view value) {
    cursor_->BindText(index, value);
    return *this;
  }
  Statement& BindBlob(int index, std::string_view bytes) {
    cursor_->BindBlob(index, bytes);
    return *this;
  }
  Statement& BindNull(int index) {
    cursor_->BindNull(index);
    return *this;
  }

  StepResult Step() { return cursor_->Step(); }
  // Steps a statement that returns no row.
  void Run();

  bool IsNull(int column) const { return cursor_->IsNull(column); }
  std::int64_t ColumnInt64(int column) const { return cursor_->ColumnInt64(column); }
  std::optional<std::int64_t> ColumnOptionalInt64(int column) const;
  std::string ColumnText(int column) const { return cursor_->ColumnText(column); }
  std::string ColumnBlob(int column) const { return cursor_->ColumnBlob(column); }

 private:
  const Connection& db_;
  std::string sql_;
  std::unique_ptr<Cursor> cursor_;
};

// Begin() on construction; Rollback() on destruction unless committed.
class Transaction {
 public:
  explicit Transaction(const Connection& db) : db_(db) { db_.Begin(); }
  Transaction(const Transaction&) = delete;
  Transaction& operator=(const Transaction&) = delete;
  ~Transaction() {
    if (open_) db_.Rollback();
  }

  void Commit() {
    db_.Commit();
    open_ = false;
  }

 private:
  const Connection& db_;
  bool open_ = true;
};

}  // namespace attractor::server::internal
