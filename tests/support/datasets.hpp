#pragma once
// Where the tests find ../shared/datasets: $ATTRACTOR_DATASETS, else the build's default path.
// Tests that need a dataset call ATTRACTOR_REQUIRE_DATASET(path) and are skipped, with a visible
// message, when it is absent (.ci/run sets ATTRACTOR_DATASETS and fails when the folder is
// missing).

#include <gtest/gtest.h>

#include <cstdlib>
#include <filesystem>
#include <string>

namespace attractor::testing {

inline std::string DatasetsDir() {
  const char* env = std::getenv("ATTRACTOR_DATASETS");
  if (env != nullptr && *env != '\0') return env;
#ifdef ATTRACTOR_DEFAULT_DATASETS
  return ATTRACTOR_DEFAULT_DATASETS;
#else
  return "../shared/datasets";
#endif
}

/// "<datasets>/<relative>", e.g. DatasetPath("lasa/Angle.csv").
inline std::string DatasetPath(const std::string& relative) {
  return (std::filesystem::path(DatasetsDir()) / relative).string();
}

}  // namespace attractor::testing

#define ATTRACTOR_REQUIRE_DATASET(var, relative)                                           \
  const std::string var = ::attractor::testing::DatasetPath(relative);                     \
  if (!std::filesystem::exists(var)) {                                                     \
    GTEST_SKIP() << "dataset not found: " << var                                           \
                 << " (set ATTRACTOR_DATASETS to the folder holding lasa/ and pcgmm-2d/)"; \
  }
