#include "batch_check.hpp"

#include <algorithm>

#include "attractor/model/error.hpp"
#include "attractor/model/format.hpp"

namespace attractor::server {
BatchVerdict CheckBatch(const attractor_msg_DemonstrationBatch& msg, const dds::BatchLimits& limits,
                        const std::string& skill, const SkillFacts& facts,
                        double attractor_tolerance) {
  BatchVerdict v;
  try {
    v.batch = dds::FromWire(msg, limits);
  } catch (const core::Error& e) {
    v.rejection = e.what();
    return v;
  }
  const core::Demonstrations& demos = v.batch.demonstrations;
  // A batch that does not move has nothing to learn from (the solver needs velocities).
  double speed = 0.0;
  for (const core::Trajectory& t : demos.trajectories()) {
    speed = std::max(speed, t.velocity.cwiseAbs().maxCoeff());
  }
  if (!(speed > 0.0)) {
    v.rejection =
        "trajectories: every velocity is zero (given or derived from positions that never "
        "change): a batch must move to be learned from";
    return v;
  }
  // What the learner is certain to fail on is refused now, not acknowledged and failed later.
  try {
    core::ValidateScale(demos);
  } catch (const core::Error& e) {
    v.rejection = e.what();
    return v;
  }
  if (facts.dim && *facts.dim != demos.dim()) {
    v.rejection = "dim = " + std::to_string(demos.dim()) + ": skill \"" + skill +
                  "\" has dimension " + std::to_string(*facts.dim) + " (its batches and models)";
    return v;
  }
  if (facts.attractor) {
    const core::AttractorCheck check =
        core::CheckAttractor(demos, *facts.attractor, attractor_tolerance);
    if (!check.ok()) {
      // The robot hears its own batch's numbers, never the skill's attractor (the log has it).
      v.rejection = "attractor: the trajectories end at " + core::FormatVector(check.estimate) +
                    ", " + core::FormatNumber(check.offset) + " from skill \"" + skill +
                    "\"'s attractor: must be within " + core::FormatNumber(check.limit) +
                    " (learning.attractor_tolerance = " + core::FormatNumber(attractor_tolerance) +
                    " of the batch's extent)";
      v.detail = "the skill's attractor is " + core::FormatVector(*facts.attractor);
    }
  }
  return v;
}

}  // namespace attractor::server
