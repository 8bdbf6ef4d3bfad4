#include "attractor/model/error.hpp"

#include <cstdio>
#include <cstdlib>

namespace attractor::core {

DataError::DataError(std::string file, int line, int column, const std::string& what)
    : Error(line > 0
                ? file + ":" + std::to_string(line) + ":" + std::to_string(column) + ": " + what
                : file + ": " + what),
      file_(std::move(file)),
      line_(line),
      column_(column) {}

namespace internal {
void Abort(const char* condition, const char* file, int line, const char* message) {
  std::fprintf(stderr, "attractor: internal invariant broken: %s at %s:%d %s\n", condition, file,
               line, message);
  std::abort();
}
}  // namespace internal

}  // namespace attractor::core
