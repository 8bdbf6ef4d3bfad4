#pragma once
// Whole-file reads and atomic writes shared by the model and learner-state files (file_io.cpp).
#include <string>

#include "attractor/model/model_io.hpp"

namespace attractor::core::internal {

/// Reads a whole regular file of at most options.max_bytes.
/// @throws DataError(path, 0, 0, ...) for a missing, irregular, oversized or unreadable file.
std::string ReadFile(const std::string& path, const LoadOptions& options);

/// Writes content to path through path + ".tmp" renamed into place (readers never see a partial
/// file). @throws Error when writing or renaming fails.
void WriteFileAtomic(const std::string& path, const std::string& content);

}  // namespace attractor::core::internal
