#include "attractor/model/kinds.hpp"

#include <string>

#include "attractor/model/error.hpp"
#include "attractor/model/format.hpp"

namespace attractor::core {

std::string_view ToString(ClusterMethod method) {
  switch (method) {
    case ClusterMethod::kPcgmm:
      return "pcgmm";
    case ClusterMethod::kEm:
      return "em";
    case ClusterMethod::kCrp:
      return "crp";
  }
  return "unknown";
}

ClusterMethod ParseClusterMethod(std::string_view text) {
  if (text == "pcgmm") return ClusterMethod::kPcgmm;
  if (text == "em") return ClusterMethod::kEm;
  if (text == "crp") return ClusterMethod::kCrp;
  throw InvalidArgument("clustering method '" + std::string(text) +
                        "' is unknown: expected one of pcgmm, em, crp");
}

std::string_view ToString(StabilityVariant variant) {
  switch (variant) {
    case StabilityVariant::kO1:
      return "o1";
    case StabilityVariant::kO2:
      return "o2";
    case StabilityVariant::kO3:
      return "o3";
  }
  return "unknown";
}

StabilityVariant ParseStabilityVariant(std::string_view text) {
  const std::string lower = AsciiLower(text);
  if (lower == "o1") return StabilityVariant::kO1;
  if (lower == "o2") return StabilityVariant::kO2;
  if (lower == "o3") return StabilityVariant::kO3;
  throw InvalidArgument("stability variant \"" + std::string(text) +
                        "\": must be one of o1, o2, o3");
}

}  // namespace attractor::core
