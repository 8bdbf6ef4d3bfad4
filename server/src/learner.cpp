#include "learner.hpp"

#include <spdlog/spdlog.h>

#include "attractor/core/error.hpp"
#include "attractor/core/format.hpp"
#include "attractor/core/model_io.hpp"
#include "attractor/core/pipeline.hpp"
#include "attractor/dds/convert.hpp"

namespace attractor::server {
namespace {

void Stamp(core::ModelMetadata& m, const VersionName& name) {
  m.skill = name.skill;
  m.version = static_cast<std::uint64_t>(name.version);
  m.parent_version = name.parent ? static_cast<std::uint64_t>(*name.parent) : 0;
  m.created_at_unix_ms = dds::UnixMillisNow();
  if (!name.notes.empty()) m.notes = name.notes;
}

NewModelVersion Version(const core::ModelFile& file, const VersionName& name) {
  NewModelVersion nv;
  nv.parent_version = name.parent;
  nv.k = file.params.size();
  nv.payload = core::SerializeModel(file);
  nv.created_at_ms = file.metadata.created_at_unix_ms;
  return nv;
}

}  // namespace

core::Demonstrations CombineBatches(const std::vector<BatchRecord>& batches) {
  std::vector<core::Trajectory> all;
  for (const BatchRecord& b : batches) {
    const core::DemonstrationBatch batch =
        core::ParseDemonstrations(b.payload, {}, "stored batch " + std::to_string(b.id));
    for (core::Trajectory t : batch.demonstrations.trajectories()) {
      t.id = static_cast<int>(all.size());
      all.push_back(std::move(t));
    }
  }
  return core::Demonstrations(std::move(all));
}

// What the user of the skill needs to know about a version (caps hit, demonstrations that end
// apart, ...): logged; the version is learned as usual (the daemon has no one to ask for best
// effort, and a capped model is still checked stable).
namespace {
void LogWarnings(const VersionName& name, const std::vector<core::FitWarning>& warnings) {
  for (const core::FitWarning& w : warnings) {
    spdlog::warn("{} v{}: {} [{}]", name.skill, name.version, w.message, w.code);
  }
}
}  // namespace

LearnOutcome Learn(const std::optional<Head>& head, const core::Demonstrations& demos,
                   const VersionName& name, const core::FitOptions& fit_options,
                   const core::UpdateOptions& update_options) {
  const auto t0 = std::chrono::steady_clock::now();
  LearnOutcome out;
  if (!head) {
    const core::FitResult fit = core::FitModel(demos, fit_options);
    out.learn_s = core::SecondsSince(t0);
    if (fit.summary.termination == core::FitTermination::kFailed) {
      out.failure = "fit failed: " + fit.summary.message;
      out.stopped = fit.summary.stopped;
      return out;
    }
    LogWarnings(name, fit.summary.warnings);
    core::ModelFile file = core::ModelFileFromFit(fit, fit_options);
    Stamp(file.metadata, name);
    NewModelVersion nv = Version(file, name);
    if (fit.summary.termination == core::FitTermination::kStable) {
      core::LearnerState state = core::StartLearner(fit, fit_options);
      state.model = file;
      nv.learner_state = core::SerializeLearnerState(state);
      nv.stable = true;
    } else {
      nv.status = VersionStatus::kFailed;
      nv.failure_reason = "unstable: " + fit.summary.message;
    }
    out.version = std::move(nv);
    return out;
  }
  core::UpdateResult r;
  try {
    r = core::Update(head->state, demos, update_options);
  } catch (const core::InvalidArgument& e) {
    out.learn_s = core::SecondsSince(t0);
    out.failure = std::string("update rejected the batch: ") + e.what();
    return out;
  }
  out.learn_s = core::SecondsSince(t0);
  switch (r.summary.termination) {
    case core::UpdateTermination::kUpdated: {
      if (r.summary.optimized) {
        LogWarnings(name, core::SolveWarnings(r.summary.optimize, r.summary.cluster,
                                              update_options.clustering));
      }
      core::LearnerState next = std::move(r.state);
      Stamp(next.model.metadata, name);
      NewModelVersion nv = Version(next.model, name);
      nv.learner_state = core::SerializeLearnerState(next);
      nv.stable = true;
      out.version = std::move(nv);
      return out;
    }
    case core::UpdateTermination::kUnstable: {
      core::ModelFile file;
      file.params = std::move(*r.rejected);
      file.metadata = head->state.model.metadata;
      file.metadata.metrics = {};
      Stamp(file.metadata, name);
      NewModelVersion nv = Version(file, name);
      nv.status = VersionStatus::kFailed;
      nv.failure_reason = "unstable: " + r.summary.message;
      out.version = std::move(nv);
      return out;
    }
    case core::UpdateTermination::kFailed:
      out.failure = "update failed: " + r.summary.message;
      out.stopped = r.summary.stopped;
      return out;
  }
  out.failure = "update: unknown termination";
  return out;
}

}  // namespace attractor::server
