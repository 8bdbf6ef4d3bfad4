#pragma once
/// @file error.hpp
/// The three tiers of errors used throughout Attractor:
///  - bad caller input: an exception derived from attractor::core::Error whose message names the
///    field, the value received and the rule it broke (ATTRACTOR_THROW_UNLESS);
///  - a broken internal invariant: abort with file and line (ATTRACTOR_DEMAND);
///  - an expected outcome (no convergence, infeasible, timeout): a value in a Summary, never an
///    exception.

#include <stdexcept>
#include <string>

namespace attractor::core {

/// Base of every exception Attractor throws for bad input.
class Error : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

/// A caller passed an argument or option that breaks a documented rule.
class InvalidArgument : public Error {
 public:
  using Error::Error;
};

/// A file or record could not be read; the message carries the file, line and column.
class DataError : public Error {
 public:
  DataError(std::string file, int line, int column, const std::string& what);
  const std::string& file() const { return file_; }
  int line() const { return line_; }
  int column() const { return column_; }

 private:
  std::string file_;
  int line_;
  int column_;
};

namespace internal {
[[noreturn]] void Abort(const char* condition, const char* file, int line, const char* message);
}  // namespace internal

}  // namespace attractor::core

/// Throws InvalidArgument(message) unless `condition` holds. `message` is any expression
/// convertible to std::string; it is evaluated only on failure.
#define ATTRACTOR_THROW_UNLESS(condition, message)                       \
  do {                                                                   \
    if (!(condition)) throw ::attractor::core::InvalidArgument(message); \
  } while (0)

/// Aborts with file and line unless `condition` holds: for invariants that only a bug can break.
#define ATTRACTOR_DEMAND(condition)                                                           \
  do {                                                                                        \
    if (!(condition)) ::attractor::core::internal::Abort(#condition, __FILE__, __LINE__, ""); \
  } while (0)
