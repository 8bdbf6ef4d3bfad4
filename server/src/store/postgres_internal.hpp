#pragma once
// The shared engine: a PostgreSQL database through libpq (sql_internal.hpp's Connection). Every
// libpq failure becomes a StoreError with the store's label (the URI without its password), the
// operation and the server's message; its kind follows the SQLSTATE (connection, resources,
// shutdown, serialization and lock failures are transient). A connection that broke is re-made
// at the next statement outside a transaction, so a restarted server is a transient failure, not
// a dead daemon.

#include <memory>
#include <string>
#include <string_view>

#include "sql_internal.hpp"

struct pg_conn;

namespace attractor::server::internal {

// Whether `location` is a PostgreSQL connection URI (postgresql:// or postgres://).
bool IsPostgresUri(std::string_view location);

// "postgresql://user@host:port/db" of a connection string, without its password.
std::string RedactedUri(const std::string& uri);

// Transient SQLSTATE classes and codes (see the file comment).
StoreError::Kind KindOfSqlState(std::string_view sqlstate);

class PgConnection final : public Connection {
 public:
  // Connects; @throws StoreError (transient when the server cannot be reached).
  explicit PgConnection(const std::string& uri);
  ~PgConnection() override;

  void Exec(const std::string& sql, std::string_view what) const override;
  std::unique_ptr<Cursor> Prepare(std::string_view sql) const override;
  // BEGIN, then a transaction-scoped advisory lock that every writer of the store takes.
  void Begin() const override;
  void Commit() const override;
  void Rollback() const noexcept override;
  std::int64_t SizeBytes() const override;
  void ReturnSpace() const override;

  // The live connection, re-made when it broke and no transaction is open.
  pg_conn* get() const;
  bool in_transaction() const { return in_transaction_; }

  // Throws StoreError("store '<label>': <what>: <the server's message>").
  [[noreturn]] void Fail(std::string_view what, const std::string& message,
                         StoreError::Kind kind) const;

 private:
  void Setup() const;

  std::string uri_;
  mutable pg_conn* conn_ = nullptr;
  mutable bool in_transaction_ = false;
};

// The schema and setup of a shared store (postgres_schema.cpp): makes the schema in an empty
// database, or checks that the database is an Attractor store of a schema this build reads and
// migrates it; one transaction under the store's write lock, so that daemons starting together
// make it once.
void PreparePostgres(const Connection& db);

}  // namespace attractor::server::internal
