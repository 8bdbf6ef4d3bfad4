#pragma once
// Private pieces shared by the model and batch files' code: model_check.cpp (what a valid model
// is), model_proto.cpp (the Protobuf mapping), model_io.cpp (the public entry points) and
// file_io.cpp (whole-file reads).
#include <Eigen/Core>
#include <cstdint>
#include <string>

#include "attractor/model/error.hpp"
#include "attractor/model/format.hpp"
#include "attractor/model/model_io.hpp"

namespace attractor::core::internal {

// google.protobuf.Timestamp's range: 0001-01-01T00:00:00Z .. 9999-12-31T23:59:59.999999999Z.
constexpr std::int64_t kMinTimestampSeconds = -62135596800;
constexpr std::int64_t kMaxTimestampSeconds = 253402300799;
constexpr std::int64_t kMinUnixMs = kMinTimestampSeconds * 1000;
constexpr std::int64_t kMaxUnixMs = kMaxTimestampSeconds * 1000 + 999;

// "field[i]".
inline std::string Idx(const std::string& field, int i) {
  return field + "[" + std::to_string(i) + "]";
}

// "rows x cols" with spaces, as the model and batch messages write shapes (FormatShape writes
// "3x2": the messages, and the tests that check them, keep this form).
inline std::string Shape(Eigen::Index rows, Eigen::Index cols) {
  return std::to_string(rows) + " x " + std::to_string(cols);
}

// Everything LoadModel checks, as InvalidArgument without the source prefix.
void CheckModel(const ModelFile& model, bool require_stable);

// Protobuf string fields must hold UTF-8 (format.hpp): a writer that ignored this would
// produce files that readers refuse.
using core::CheckUtf8;

// @throws DataError(source, 0, 0, what): an error of a whole file or buffer.
[[noreturn]] inline void Fail(const std::string& source, const std::string& what) {
  throw DataError(source, 0, 0, what);
}

// convert(), its InvalidArgument turned into a DataError of `source`.
template <typename Result, typename Fn>
Result Convert(const std::string& source, Fn&& convert) {
  try {
    return convert();
  } catch (const InvalidArgument& e) {
    Fail(source, e.what());
  }
}

}  // namespace attractor::core::internal
