#include <sqlite3.h>

#include <cstdint>
#include <limits>
#include <memory>
#include <string>
#include <string_view>
#include <utility>

#include "sqlite_internal.hpp"

namespace attractor::server::internal {

Database::Database(const std::string& path, std::string label) : Connection(std::move(label)) {
  const int flags =
      SQLITE_OPEN_READWRITE | SQLITE_OPEN_CREATE | SQLITE_OPEN_NOMUTEX | SQLITE_OPEN_EXRESCODE;
  const int rc = sqlite3_open_v2(path.c_str(), &db_, flags, nullptr);
  if (rc != SQLITE_OK) {
    // db_ may be a handle carrying the message, or null when SQLite could not allocate one.
    const std::string message = db_ != nullptr ? sqlite3_errmsg(db_) : sqlite3_errstr(rc);
    sqlite3_close_v2(db_);
    db_ = nullptr;
    throw StoreError("store '" + this->label() + "': cannot open: " + message, KindOf(rc));
  }
}

Database::~Database() {
  // close_v2 defers the close until every statement is finalised; all our statements are
  // scoped, so this closes at once (and checkpoints the WAL when it is the last connection).
  if (db_ != nullptr) sqlite3_close_v2(db_);
}

void Database::Exec(const std::string& sql, std::string_view what) const {
  const int rc = sqlite3_exec(db_, sql.c_str(), nullptr, nullptr, nullptr);
  if (rc != SQLITE_OK) Fail(what, rc);
}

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
  throw StoreError("store '" + label() + "': " + std::string(what) + ": " + message + " (" +
                       sqlite3_errstr(rc) + ", code " + std::to_string(rc) + ")",
                   KindOf(rc));
}

namespace {

class SqliteCursor final : public Cursor {
 public:
  SqliteCursor(const Database& db, std::string_view sql) : db_(db), sql_(sql) {
    const int rc =
        sqlite3_prepare_v2(db_.get(), sql.data(), static_cast<int>(sql.size()), &stmt_, nullptr);
    if (rc != SQLITE_OK) db_.Fail("prepare \"" + sql_ + "\"", rc);
  }
  ~SqliteCursor() override { sqlite3_finalize(stmt_); }

  void BindInt64(int index, std::int64_t value) override {
    Check(sqlite3_bind_int64(stmt_, index, value), "bind");
  }
  void BindText(int index, std::string_view value) override {
    Check(sqlite3_bind_text64(stmt_, index, value.data(), value.size(), SQLITE_TRANSIENT,
                              SQLITE_UTF8),
          "bind");
  }
  void BindBlob(int index, std::string_view bytes) override {
    // A null pointer would bind NULL rather than an empty BLOB.
    if (bytes.empty()) {
      Check(sqlite3_bind_zeroblob(stmt_, index, 0), "bind");
    } else {
      Check(sqlite3_bind_blob64(stmt_, index, bytes.data(), bytes.size(), SQLITE_TRANSIENT),
            "bind");
    }
  }
  void BindNull(int index) override { Check(sqlite3_bind_null(stmt_, index), "bind"); }

  StepResult Step() override {
    const int rc = sqlite3_step(stmt_);
    if (rc == SQLITE_ROW) return StepResult::kRow;
    if (rc == SQLITE_DONE) return StepResult::kDone;
    db_.Fail("run \"" + sql_ + "\"", rc);
  }

  bool IsNull(int column) const override {
    return sqlite3_column_type(stmt_, column) == SQLITE_NULL;
  }
  std::int64_t ColumnInt64(int column) const override {
    return sqlite3_column_int64(stmt_, column);
  }
  std::string ColumnText(int column) const override {
    const unsigned char* text = sqlite3_column_text(stmt_, column);
    if (text == nullptr) return {};
    const int size = sqlite3_column_bytes(stmt_, column);
    return std::string(reinterpret_cast<const char*>(text), static_cast<std::size_t>(size));
  }
  std::string ColumnBlob(int column) const override {
    const void* data = sqlite3_column_blob(stmt_, column);
    const int size = sqlite3_column_bytes(stmt_, column);  // after column_blob, as documented
    if (data == nullptr || size == 0) return {};
    return std::string(static_cast<const char*>(data), static_cast<std::size_t>(size));
  }

 private:
  void Check(int rc, std::string_view what) const {
    if (rc != SQLITE_OK) db_.Fail(std::string(what) + " for \"" + sql_ + "\"", rc);
  }

  const Database& db_;
  sqlite3_stmt* stmt_ = nullptr;
  std::string sql_;
};

}  // namespace

std::unique_ptr<Cursor> Database::Prepare(std::string_view sql) const {
  return std::make_unique<SqliteCursor>(*this, sql);
}

void Database::Begin() const { Exec("BEGIN IMMEDIATE", "begin transaction"); }

void Database::Commit() const { Exec("COMMIT", "commit"); }

void Database::Rollback() const noexcept {
  // After a failed statement SQLite may already have rolled back.
  if (sqlite3_get_autocommit(db_) == 0) sqlite3_exec(db_, "ROLLBACK", nullptr, nullptr, nullptr);
}

std::int64_t Database::SizeBytes() const {
  Statement pages(*this, "PRAGMA page_count");
  Statement size(*this, "PRAGMA page_size");
  if (pages.Step() != StepResult::kRow || size.Step() != StepResult::kRow) return 0;
  return pages.ColumnInt64(0) * size.ColumnInt64(0);
}

void Database::ReturnSpace() const {
  // The freed pages leave the file at the checkpoint; readers that hold an older snapshot make
  // the checkpoint partial (SQLITE_BUSY is not an error here), and a later one finishes it.
  Exec("PRAGMA incremental_vacuum", "incremental vacuum");
  sqlite3_wal_checkpoint_v2(db_, nullptr, SQLITE_CHECKPOINT_TRUNCATE, nullptr, nullptr);
}

}  // namespace attractor::server::internal
