#pragma once
// Command-line helpers shared by the evaluation programs in core/bench/.
#include <sstream>
#include <string>
#include <vector>

namespace attractor::bench {

/// "a,b,,c" -> {"a", "b", "c"}: a comma-separated list, empty items dropped.
inline std::vector<std::string> SplitList(const std::string& s) {
  std::vector<std::string> out;
  std::stringstream ss(s);
  for (std::string item; std::getline(ss, item, ',');) {
    if (!item.empty()) out.push_back(item);
  }
  return out;
}

}  // namespace attractor::bench
