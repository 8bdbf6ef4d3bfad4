#include <cstdint>
#include <optional>
#include <string>
#include <string_view>

#include "sql_internal.hpp"

namespace attractor::server::internal {

Statement::Statement(const Connection& db, std::string_view sql)
    : db_(db), sql_(sql), cursor_(db.Prepare(sql)) {}

void Statement::Run() {
  if (Step() != StepResult::kDone) {
    throw StoreError("store '" + db_.label() + "': run \"" + sql_ + "\": returned a row");
  }
}

std::optional<std::int64_t> Statement::ColumnOptionalInt64(int column) const {
  if (IsNull(column)) return std::nullopt;
  return ColumnInt64(column);
}

}  // namespace attractor::server::internal
