#include <libpq-fe.h>

#include <array>
#include <cstdint>
#include <cstring>
#include <memory>
#include <string>
#include <string_view>
#include <vector>

#include "postgres_internal.hpp"

namespace attractor::server::internal {
namespace {

// Type OIDs of the server's built-in types (pg_type.dat; fixed since PostgreSQL 7).
constexpr Oid kBoolOid = 16;
constexpr Oid kByteaOid = 17;
constexpr Oid kInt8Oid = 20;
constexpr Oid kInt2Oid = 21;
constexpr Oid kInt4Oid = 23;
constexpr Oid kTextOid = 25;
constexpr Oid kVarcharOid = 1043;

// Every writer of an Attractor store takes this transaction-scoped advisory lock ("ATTR").
constexpr std::int64_t kWriteLock = 0x41545452;

// Seconds to wait for the server when the URI does not say (libpq's default is forever).
constexpr const char* kConnectTimeoutS = "10";

struct ResultDeleter {
  void operator()(PGresult* r) const { PQclear(r); }
};
using Result = std::unique_ptr<PGresult, ResultDeleter>;

std::string Trimmed(const char* text) {
  std::string s = text != nullptr ? text : "";
  while (!s.empty() && (s.back() == '\n' || s.back() == ' ')) s.pop_back();
  return s;
}

// SQLite's numbered parameters (?1) as PostgreSQL's ($1). The store's SQL has no '?' elsewhere.
std::string DollarParameters(std::string_view sql) {
  std::string out(sql);
  for (std::size_t i = 0; i + 1 < out.size(); ++i) {
    if (out[i] == '?' && out[i + 1] >= '0' && out[i + 1] <= '9') out[i] = '$';
  }
  return out;
}

std::uint64_t BigEndian(const char* bytes, int size) {
  std::uint64_t v = 0;
  for (int i = 0; i < size; ++i) v = (v << 8) | static_cast<unsigned char>(bytes[i]);
  return v;
}

// Checks a result: throws with the server's message and the SQLSTATE's kind unless it is one of
// the statuses expected.
void CheckResult(const PgConnection& db, const PGresult* r, std::string_view what) {
  const ExecStatusType status = PQresultStatus(r);
  if (r != nullptr && (status == PGRES_COMMAND_OK || status == PGRES_TUPLES_OK)) return;
  std::string message;
  std::string sqlstate;
  if (r != nullptr) {
    message = Trimmed(PQresultErrorMessage(r));
    const char* state = PQresultErrorField(r, PG_DIAG_SQLSTATE);
    if (state != nullptr) sqlstate = state;
  }
  if (message.empty()) message = "no result from the server";
  StoreError::Kind kind = KindOfSqlState(sqlstate);
  // A connection that broke mid-statement has no SQLSTATE from the server.
  if (sqlstate.empty()) kind = StoreError::Kind::kTransient;
  db.Fail(what, message + (sqlstate.empty() ? "" : " (SQLSTATE " + sqlstate + ")"), kind);
}

class PgCursor final : public Cursor {
 public:
  PgCursor(const PgConnection& db, std::string_view sql) : db_(db), sql_(DollarParameters(sql)) {}

  void BindInt64(int index, std::int64_t value) override {
    std::string bytes(8, '\0');
    auto u = static_cast<std::uint64_t>(value);
    for (int i = 7; i >= 0; --i) {
      bytes[static_cast<std::size_t>(i)] = static_cast<char>(u & 0xff);
      u >>= 8;
    }
    Set(index, {std::move(bytes), false, kInt8Oid});
  }
  void BindText(int index, std::string_view value) override {
    Set(index, {std::string(value), false, kTextOid});
  }
  void BindBlob(int index, std::string_view bytes) override {
    Set(index, {std::string(bytes), false, kByteaOid});
  }
  void BindNull(int index) override { Set(index, {std::string(), true, 0}); }

  StepResult Step() override {
    if (!result_) Execute();
    if (row_ + 1 < PQntuples(result_.get())) {
      ++row_;
      return StepResult::kRow;
    }
    return StepResult::kDone;
  }

  bool IsNull(int column) const override { return PQgetisnull(result_.get(), row_, column) == 1; }
  std::int64_t ColumnInt64(int column) const override {
    if (IsNull(column)) return 0;
    const char* v = PQgetvalue(result_.get(), row_, column);
    const int size = PQgetlength(result_.get(), row_, column);
    const Oid type = PQftype(result_.get(), column);
    switch (type) {
      case kInt8Oid:
        if (size == 8) return static_cast<std::int64_t>(BigEndian(v, 8));
        break;
      case kInt4Oid:
        if (size == 4) return static_cast<std::int32_t>(BigEndian(v, 4));
        break;
      case kInt2Oid:
        if (size == 2) return static_cast<std::int16_t>(BigEndian(v, 2));
        break;
      case kBoolOid:
        if (size == 1) return v[0] != 0 ? 1 : 0;
        break;
      default:
        break;
    }
    db_.Fail(
        "read column " + std::to_string(column) + " of \"" + sql_ + "\"",
        "type " + std::to_string(type) + " of " + std::to_string(size) + " bytes is not an integer",
        StoreError::Kind::kPermanent);
  }
  std::string ColumnText(int column) const override {
    if (IsNull(column)) return {};
    const Oid type = PQftype(result_.get(), column);
    if (type != kTextOid && type != kVarcharOid) {
      db_.Fail("read column " + std::to_string(column) + " of \"" + sql_ + "\"",
               "type " + std::to_string(type) + " is not text", StoreError::Kind::kPermanent);
    }
    return Raw(column);
  }
  std::string ColumnBlob(int column) const override {
    return IsNull(column) ? std::string() : Raw(column);
  }

 private:
  struct Param {
    std::string value;
    bool null = false;
    Oid type = 0;
  };

  void Set(int index, Param p) {
    if (index < 1) {
      db_.Fail("bind \"" + sql_ + "\"", "parameter " + std::to_string(index) + " is not >= 1",
               StoreError::Kind::kPermanent);
    }
    const auto i = static_cast<std::size_t>(index - 1);
    if (params_.size() <= i) params_.resize(i + 1);
    params_[i] = std::move(p);
  }

  std::string Raw(int column) const {
    const char* v = PQgetvalue(result_.get(), row_, column);
    const int size = PQgetlength(result_.get(), row_, column);
    return std::string(v, static_cast<std::size_t>(size));
  }

  void Execute() {
    const std::size_t n = params_.size();
    std::vector<Oid> types(n);
    std::vector<const char*> values(n);
    std::vector<int> lengths(n);
    std::vector<int> formats(n, 1);  // binary: no escaping, no text round trip
    for (std::size_t i = 0; i < n; ++i) {
      types[i] = params_[i].type;
      values[i] = params_[i].null ? nullptr : params_[i].value.data();
      lengths[i] = static_cast<int>(params_[i].value.size());
    }
    result_.reset(PQexecParams(db_.get(), sql_.c_str(), static_cast<int>(n), types.data(),
                               values.data(), lengths.data(), formats.data(), /*resultFormat=*/1));
    CheckResult(db_, result_.get(), "run \"" + sql_ + "\"");
  }

  const PgConnection& db_;
  std::string sql_;
  std::vector<Param> params_;
  Result result_;
  int row_ = -1;
};

}  // namespace

bool IsPostgresUri(std::string_view location) {
  return location.starts_with("postgresql://") || location.starts_with("postgres://");
}

std::string RedactedUri(const std::string& uri) {
  char* error = nullptr;
  PQconninfoOption* options = PQconninfoParse(uri.c_str(), &error);
  if (options == nullptr) {
    const std::string why = Trimmed(error);
    PQfreemem(error);
    return "postgresql://(a URI libpq cannot parse: " + why + ")";
  }
  std::string user;
  std::string host;
  std::string port;
  std::string dbname;
  for (const PQconninfoOption* o = options; o->keyword != nullptr; ++o) {
    if (o->val == nullptr) continue;
    const std::string_view key = o->keyword;
    if (key == "user") user = o->val;
    if (key == "host") host = o->val;
    if (key == "port") port = o->val;
    if (key == "dbname") dbname = o->val;
  }
  PQconninfoFree(options);
  std::string out = "postgresql://";
  if (!user.empty()) out += user + "@";
  out += host;
  if (!port.empty()) out += ":" + port;
  out += "/" + dbname;
  return out;
}

StoreError::Kind KindOfSqlState(std::string_view sqlstate) {
  if (sqlstate.size() != 5) return StoreError::Kind::kPermanent;
  const std::string_view cls = sqlstate.substr(0, 2);
  // 08 connection, 53 insufficient resources (disk full, out of memory, too many connections),
  // 57 operator intervention (shutdown, cannot connect now), 58 system error (I/O).
  if (cls == "08" || cls == "53" || cls == "57" || cls == "58") {
    return StoreError::Kind::kTransient;
  }
  // Serialization failure, deadlock, lock not available, read-only transaction (a standby), a
  // transaction the server ended for idling (Setup: the process was paused).
  for (const std::string_view code : {"40001", "40P01", "55P03", "25006", "25P03"}) {
    if (sqlstate == code) return StoreError::Kind::kTransient;
  }
  return StoreError::Kind::kPermanent;
}

PgConnection::PgConnection(const std::string& uri) : Connection(RedactedUri(uri)), uri_(uri) {
  // connect_timeout first, so that one in the URI (expanded from dbname) overrides it.
  const std::array<const char*, 4> keywords = {"connect_timeout", "application_name", "dbname",
                                               nullptr};
  const std::array<const char*, 4> values = {kConnectTimeoutS, "attractord", uri_.c_str(), nullptr};
  conn_ = PQconnectdbParams(keywords.data(), values.data(), /*expand_dbname=*/1);
  if (conn_ == nullptr || PQstatus(conn_) != CONNECTION_OK) {
    const std::string why = conn_ != nullptr ? Trimmed(PQerrorMessage(conn_)) : "out of memory";
    PQfinish(conn_);
    conn_ = nullptr;
    throw StoreError("store '" + label() + "': cannot connect: " + why,
                     StoreError::Kind::kTransient);
  }
  Setup();
}

PgConnection::~PgConnection() {
  if (conn_ != nullptr) PQfinish(conn_);
}

void PgConnection::Setup() const {
  // A batch is acknowledged as soon as its commit returns: the commit must be on disk (the
  // server's default, which a database or role setting may have changed).
  // A daemon paused (SIGSTOP, a frozen VM) inside a transaction would hold its row locks, and
  // every other daemon's statements that need them would wait for ever: no takeover. The
  // server ends a transaction left idle this long (the daemons' transactions send their
  // statements back to back), which frees the locks; the paused daemon, once it runs again,
  // finds its transaction gone (a transient error) and its lease taken.
  Result r(PQexec(conn_,
                  "SET synchronous_commit = on; SET client_min_messages = warning; "
                  "SET idle_in_transaction_session_timeout = '10s'"));
  CheckResult(*this, r.get(), "set up the session");
}

pg_conn* PgConnection::get() const {
  if (PQstatus(conn_) == CONNECTION_OK) return conn_;
  if (in_transaction_) {
    Fail("run a statement", "the connection to the server was lost inside a transaction",
         StoreError::Kind::kTransient);
  }
  PQreset(conn_);
  if (PQstatus(conn_) != CONNECTION_OK) {
    Fail("reconnect", Trimmed(PQerrorMessage(conn_)), StoreError::Kind::kTransient);
  }
  Setup();
  return conn_;
}

void PgConnection::Exec(const std::string& sql, std::string_view what) const {
  Result r(PQexec(get(), sql.c_str()));
  CheckResult(*this, r.get(), what);
}

std::unique_ptr<Cursor> PgConnection::Prepare(std::string_view sql) const {
  return std::make_unique<PgCursor>(*this, sql);
}

void PgConnection::Begin() const {
  Exec("BEGIN", "begin transaction");
  in_transaction_ = true;
  try {
    Exec("SELECT pg_advisory_xact_lock(" + std::to_string(kWriteLock) + ")", "take the write lock");
  } catch (...) {
    Rollback();  // the Transaction is not made, so its destructor does not end it
    throw;
  }
}

void PgConnection::Commit() const {
  Result r(PQexec(get(), "COMMIT"));
  in_transaction_ = false;
  CheckResult(*this, r.get(), "commit");
  // COMMIT of a transaction that failed reports ROLLBACK, not an error.
  if (std::strcmp(PQcmdStatus(r.get()), "COMMIT") != 0) {
    Fail("commit",
         std::string("the server rolled the transaction back (") + PQcmdStatus(r.get()) + ")",
         StoreError::Kind::kTransient);
  }
}

void PgConnection::Rollback() const noexcept {
  if (!in_transaction_) return;
  in_transaction_ = false;
  if (PQstatus(conn_) == CONNECTION_OK) PQclear(PQexec(conn_, "ROLLBACK"));
}

void PgConnection::Fail(std::string_view what, const std::string& message,
                        StoreError::Kind kind) const {
  throw StoreError("store '" + label() + "': " + std::string(what) + ": " + message, kind);
}

std::int64_t PgConnection::SizeBytes() const {
  Statement s(*this, "SELECT pg_database_size(current_database())");
  return s.Step() == StepResult::kRow ? s.ColumnInt64(0) : 0;
}

void PgConnection::ReturnSpace() const {
  // Plain VACUUM (not FULL): no lock that stops the other daemons; the space is reused by new
  // rows, and trailing empty pages go back to the file system.
  Exec("VACUUM batches, model_versions, version_batches, learner_states", "vacuum");
}

}  // namespace attractor::server::internal
