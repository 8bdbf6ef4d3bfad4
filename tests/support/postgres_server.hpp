#pragma once
// A real PostgreSQL server for tests (tests/support/postgres_server.sh). Under ctest the
// `postgres` fixture starts one server for the run and ATTRACTOR_TEST_POSTGRES names its folder;
// a test binary run by hand starts its own in a temporary folder and stops it at exit. Each test
// takes a fresh database (NewDatabase), dropped when the test ends.
//
// When the machine has no PostgreSQL server, available() is false and why() says so: tests skip
// with that message, or fail when ATTRACTOR_REQUIRE_POSTGRES=1 (.ci/run sets it).
#include <unistd.h>

#include <atomic>
#include <cctype>
#include <cstdlib>
#include <filesystem>
#include <stdexcept>
#include <string>
#include <utility>
#include <vector>

#include "process.hpp"

#ifndef ATTRACTOR_POSTGRES_SERVER_SCRIPT
#error "ATTRACTOR_POSTGRES_SERVER_SCRIPT must name tests/support/postgres_server.sh"
#endif

namespace attractor::testing {

class PostgresServer {
 public:
  static PostgresServer& Get() {
    static PostgresServer server;
    return server;
  }

  bool available() const { return !base_uri_.empty(); }
  const std::string& why() const { return why_; }
  // Whether a missing server is a failure rather than a skip.
  static bool required() {
    const char* v = std::getenv("ATTRACTOR_REQUIRE_POSTGRES");
    return v != nullptr && std::string(v) == "1";
  }
  // The folder of the server's socket.
  const std::string& dir() const { return dir_; }

  // The URI of database `name` on this server.
  std::string Uri(const std::string& name) const {
    return "postgresql://attractor@/" + name + "?host=" + dir_ + "&port=5432";
  }

  // Makes an empty database named after `hint` (lowercased, made unique) and returns its URI.
  std::string NewDatabase(const std::string& hint) {
    std::string name = "t" + std::to_string(::getpid()) + "_" + std::to_string(counter_++) + "_";
    for (const char c : hint) {
      if (name.size() >= 60) break;
      name += (std::isalnum(static_cast<unsigned char>(c)) != 0)
                  ? static_cast<char>(std::tolower(static_cast<unsigned char>(c)))
                  : '_';
    }
    Sql("CREATE DATABASE " + name);
    databases_.push_back(name);
    return Uri(name);
  }
  // Drops the databases NewDatabase made (closing their connections).
  void DropDatabases() {
    for (const std::string& name : databases_)
      Sql("DROP DATABASE IF EXISTS " + name + " WITH (FORCE)");
    databases_.clear();
  }

  // Runs SQL on the server's `postgres` database; returns psql's output, throws on failure.
  std::string Sql(const std::string& sql, const std::string& database = "postgres") const {
    const auto [code, output] =
        RunProgram("/usr/bin/psql",
                   {"-X", "-q", "-A", "-t", "-v", "ON_ERROR_STOP=1", Uri(database), "-c", sql},
                   log_dir_ + "/psql.log");
    if (code != 0) throw std::runtime_error("psql '" + sql + "' failed: " + output);
    return output;
  }

  PostgresServer(const PostgresServer&) = delete;
  PostgresServer& operator=(const PostgresServer&) = delete;
  ~PostgresServer() {
    if (own_) RunProgram(ATTRACTOR_POSTGRES_SERVER_SCRIPT, {"stop", dir_}, log_dir_ + "/stop.log");
    std::filesystem::remove_all(log_dir_);
  }

 private:
  PostgresServer() {
    log_dir_ = (std::filesystem::temp_directory_path() /
                ("attractor-pg-client-" + std::to_string(::getpid())))
                   .string();
    std::filesystem::create_directories(log_dir_);
    const char* shared = std::getenv("ATTRACTOR_TEST_POSTGRES");
    if (shared != nullptr && *shared != '\0') {
      dir_ = shared;
    } else {
      dir_ =
          (std::filesystem::temp_directory_path() / ("attractor-pg-" + std::to_string(::getpid())))
              .string();
      const auto [code, output] =
          RunProgram(ATTRACTOR_POSTGRES_SERVER_SCRIPT, {"start", dir_}, log_dir_ + "/start.log");
      if (code != 0) {
        why_ = "no PostgreSQL server for this test (" + output + ")";
        return;
      }
      own_ = true;
    }
    try {
      Sql("SELECT 1");
      base_uri_ = Uri("postgres");
    } catch (const std::exception& e) {
      why_ = std::string("the test PostgreSQL server in ") + dir_ + " does not answer: " + e.what();
    }
  }

  std::string dir_;
  std::string log_dir_;
  std::string base_uri_;
  std::string why_;
  bool own_ = false;
  std::atomic<int> counter_{0};
  std::vector<std::string> databases_;
};

}  // namespace attractor::testing
