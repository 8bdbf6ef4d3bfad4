#include <sqlite3.h>

#include <cstdint>
#include <limits>
#include <string>
#include <string_view>
#include <utility>

#include "sqlite_internal.hpp"

namespace attractor::server::internal {

Database::Database(const std::string& path, std::string label) : label_(std::move(label)) {
  const int flags =
      SQLITE_OPEN_READWRITE | SQLITE_OPEN_CREATE | SQLITE_OPEN_NOMUTEX | SQLITE_OPEN_EXRESCODE;
  const int rc = sqlite3_open_v2(path.c_str(), &db_, flags, nullptr);
  if (rc != SQLITE_OK) {
    // db_ may be a handle carrying the message, or null when SQLite could not allocate one.
    const std::string message = db_ != nullptr ? sqlite3_errmsg(db_) : sqlite3_errstr(rc);
    sqlite3_close_v2(db_);
    db_ = nullptr;
    throw StoreError("store '" + label_ + "': cannot open: " + message, KindOf(rc));
  }
}

Database::Database(Database&& other) noexcept
    : db_(std::exchange(other.db_, nullptr)), label_(std::move(other.label_)) {}

Database::~Database() {
  // close_v2 defers the close until every statement is finalised; all our statements are
  // scoped, so this closes at once (and checkpoints the WAL when it is the last connection).
  if (db_ != nullptr) sqlite3_close_v2(db_);
}

void Database::Exec(const std::string& sql, std::string_view what) const {
  const int rc = sqlite3_exec(db_, sql.c_str(), nullptr, nullptr, nullptr);
  if (rc != SQLITE_OK) Fail(what, rc);
}

std::int64_t Database::Changes() const { return sqlite3_changes64(db_); }

std::int64_t Database::LastInsertRowId() const { return sqlite3_last_insert_rowid(db_); }

StoreError::Kind KindOf(int rc) {
  switch (rc & 0xff) {  // the primary code of an extended one
    case SQLITE_FULL:
    case SQLITE_IOERR:
    case SQLITE_BUSY:
    case SQLITE_LOCKED:
    case SQLITE_NOMEM:
    case SQLITE_READONLY:
    case SQLITE_CANTOPEN:
    case SQLITE_PROTOCOL:
      return StoreError::Kind::kTransient;
    default:
      return StoreError::Kind::kPermanent;
  }
}

void Database::Fail(std::string_view what, int rc) const {
  std::string message = db_ != nullptr ? sqlite3_errmsg(db_) : sqlite3_errstr(rc);
  throw StoreError("store '" + label_ + "': " + std::string(what) + ": " + message + " (" +
                       sqlite3_errstr(rc) + ", code " + std::to_string(rc) + ")",
                   KindOf(rc));
}

Statement::Statement(const Database& db, std::string_view sql) : db_(db), sql_(sql) {
  const int rc =
      sqlite3_prepare_v2(db_.get(), sql.data(), static_cast<int>(sql.size()), &stmt_, nullptr);
  if (rc != SQLITE_OK) db_.Fail("prepare \"" + sql_ + "\"", rc);
}

Statement::~Statement() { sqlite3_finalize(stmt_); }

void Statement::Check(int rc, std::string_view what) const {
  if (rc != SQLITE_OK) db_.Fail(std::string(what) + " for \"" + sql_ + "\"", rc);
}

Statement& Statement::BindInt64(int index, std::int64_t value) {
  Check(sqlite3_bind_int64(stmt_, index, value), "bind");
  return *this;
}

Statement& Statement::BindOptionalInt64(int index, const std::optional<std::int64_t>& value) {
  return value.has_value() ? BindInt64(index, *value) : BindNull(index);
}

Statement& Statement::BindText(int index, std::string_view value) {
  Check(
      sqlite3_bind_text64(stmt_, index, value.data(), value.size(), SQLITE_TRANSIENT, SQLITE_UTF8),
      "bind");
  return *this;
}

Statement& Statement::BindBlob(int index, std::string_view bytes) {
  // A null pointer would bind NULL rather than an empty BLOB.
  if (bytes.empty()) {
    Check(sqlite3_bind_zeroblob(stmt_, index, 0), "bind");
  } else {
    Check(sqlite3_bind_blob64(stmt_, index, bytes.data(), bytes.size(), SQLITE_TRANSIENT), "bind");
  }
  return *this;
}

Statement& Statement::BindNull(int index) {
  Check(sqlite3_bind_null(stmt_, index), "bind");
  return *this;
}

StepResult Statement::Step() {
  const int rc = sqlite3_step(stmt_);
  if (rc == SQLITE_ROW) return StepResult::kRow;
  if (rc == SQLITE_DONE) return StepResult::kDone;
  db_.Fail("run \"" + sql_ + "\"", rc);
}

void Statement::Run() {
  if (Step() != StepResult::kDone) db_.Fail("run \"" + sql_ + "\" (returned a row)", SQLITE_MISUSE);
}

bool Statement::IsNull(int column) const {
  return sqlite3_column_type(stmt_, column) == SQLITE_NULL;
}

std::int64_t Statement::ColumnInt64(int column) const {
  return sqlite3_column_int64(stmt_, column);
}

std::optional<std::int64_t> Statement::ColumnOptionalInt64(int column) const {
  if (IsNull(column)) return std::nullopt;
  return ColumnInt64(column);
}

std::string Statement::ColumnText(int column) const {
  const unsigned char* text = sqlite3_column_text(stmt_, column);
  if (text == nullptr) return {};
  const int size = sqlite3_column_bytes(stmt_, column);
  return std::string(reinterpret_cast<const char*>(text), static_cast<std::size_t>(size));
}

Bytes Statement::ColumnBlob(int column) const {
  const void* data = sqlite3_column_blob(stmt_, column);
  const int size = sqlite3_column_bytes(stmt_, column);  // after column_blob, as documented
  if (data == nullptr || size == 0) return {};
  return Bytes(static_cast<const char*>(data), static_cast<std::size_t>(size));
}

Transaction::Transaction(const Database& db) : db_(db) {
  db_.Exec("BEGIN IMMEDIATE", "begin transaction");
}

Transaction::~Transaction() {
  // Best effort: after a failed statement SQLite may already have rolled back.
  if (open_ && sqlite3_get_autocommit(db_.get()) == 0) {
    sqlite3_exec(db_.get(), "ROLLBACK", nullptr, nullptr, nullptr);
  }
}

void Transaction::Commit() {
  db_.Exec("COMMIT", "commit");
  open_ = false;
}

}  // namespace attractor::server::internal
