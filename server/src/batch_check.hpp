#pragma once
// Everything a demonstration batch must satisfy before the daemon stores it, in one pure
// function: the wire rules (dds::FromWire with the configured limits), motion, and the skill's
// facts (its dimension; its attractor within the tolerance of the batch's extent). No store, no
// DDS writes: the ingest stores and acknowledges what this accepts.
#include <attractor.h>

#include <optional>
#include <string>

#include "attractor/dds/convert.hpp"
#include "attractor/model/model_io.hpp"
#include "registry.hpp"

namespace attractor::server {

struct BatchVerdict {
  /// The decoded batch; meaningful when there is no rejection.
  core::DemonstrationBatch batch;
  /// Why the batch is refused, naming the field, the value and the rule; unset = accepted.
  /// Sent to the robot: it carries the batch's own values, never the skill's.
  std::optional<std::string> rejection;
  /// More for the daemon's log (e.g. the skill's attractor), "" when none.
  std::string detail;
};

BatchVerdict CheckBatch(const attractor_msg_DemonstrationBatch& msg, const dds::BatchLimits& limits,
                        const std::string& skill, const SkillFacts& facts,
                        double attractor_tolerance);

}  // namespace attractor::server
