#pragma once
// Small helpers shared by the clustering baselines (em_gmm.cpp, crp_gmm.cpp): elapsed time and
// the "Options.field = value: rule" message of a rejected option.
#include <chrono>
#include <sstream>
#include <string>

namespace attractor::core::internal {

inline double SecondsSince(std::chrono::steady_clock::time_point start) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
}

template <typename T>
std::string Str(const T& value) {
  std::ostringstream out;
  out << value;
  return out.str();
}

/// "<options>.<field> = <value>: <rule>", e.g. "EmOptions.k_max = 0: must be >= 1".
inline std::string OptionRule(const std::string& options, const std::string& field, double value,
                              const std::string& rule) {
  return options + "." + field + " = " + Str(value) + ": " + rule;
}

}  // namespace attractor::core::internal
