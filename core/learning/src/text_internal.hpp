#pragma once
// Small helpers shared by the clustering baselines (em_gmm.cpp, crp_gmm.cpp): the
// "Options.field = value: rule" message of a rejected option (elapsed time: core/format.hpp).
#include <sstream>
#include <string>

namespace attractor::core::internal {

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
