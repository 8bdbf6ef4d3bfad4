#pragma once
// A PRAGMA's integer value read from a SQLite file with SQLite itself (not through the store),
// for tests of what the store makes of the file (e.g. its auto_vacuum mode).
#include <sqlite3.h>

#include <filesystem>
#include <optional>
#include <string>

namespace attractor::testing {

/// `PRAGMA name` of the file at `path`; none when it cannot be read.
inline std::optional<int> SqlitePragma(const std::filesystem::path& path, const std::string& name) {
  sqlite3* db = nullptr;
  std::optional<int> value;
  if (sqlite3_open(path.c_str(), &db) == SQLITE_OK) {
    sqlite3_stmt* s = nullptr;
    const std::string sql = "PRAGMA " + name;
    if (sqlite3_prepare_v2(db, sql.c_str(), -1, &s, nullptr) == SQLITE_OK &&
        sqlite3_step(s) == SQLITE_ROW) {
      value = sqlite3_column_int(s, 0);
    }
    sqlite3_finalize(s);
  }
  sqlite3_close(db);
  return value;
}

}  // namespace attractor::testing
