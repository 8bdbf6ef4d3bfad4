#include "learner.hpp"

#include <spdlog/spdlog.h>

#include "attractor/learning/metrics.hpp"
#include "attractor/learning/pipeline.hpp"
#include "attractor/model/error.hpp"
#include "attractor/model/format.hpp"
#include "attractor/model/lpvds.hpp"
#include "attractor/model/model_io.hpp"
#include "attractor/model/names.hpp"

namespace attractor::server {

void Stamp(core::ModelMetadata& m, const VersionName& name) {
  m.skill = name.skill;
  m.version = static_cast<std::uint64_t>(name.version);
  m.parent_version = name.parent ? static_cast<std::uint64_t>(*name.parent) : 0;
  m.created_at_unix_ms = core::UnixMillisNow();
  if (!name.notes.empty()) m.notes = name.notes;
}

namespace {

using json = nlohmann::json;

json Optional(const std::optional<double>& v) { return v ? json(*v) : json(nullptr); }

json ClusteringJson(const core::ClusteringOptions& c) {
  json j{{"method", std::string(core::ToString(c.method))},
         {"seed", c.seed},
         {"data_budget",
          {{"relative_spacing", c.budget.relative_spacing},
           {"spacing", c.budget.spacing},
           {"max_points", c.budget.max_points}}}};
  switch (c.method) {
    case core::ClusterMethod::kPcgmm:
      j["pcgmm"] = {{"alpha", c.pcgmm.alpha}, {"sweeps", c.pcgmm.sweeps}};
      break;
    case core::ClusterMethod::kEm:
      j["em"] = {{"k_min", c.em.k_min},
                 {"k_max", c.em.k_max},
                 {"restarts", c.em.restarts},
                 {"max_iterations", c.em.max_iterations}};
      break;
    case core::ClusterMethod::kCrp:
      j["crp"] = {{"alpha", c.crp.alpha}, {"sweeps", c.crp.sweeps}};
      break;
  }
  return j;
}

json OptimizeJson(const core::OptimizeOptions& o) {
  return json{{"variant", std::string(core::ToString(o.variant))},
              {"stability_margin", Optional(o.stability_margin)},
              {"relative_stability_margin", o.relative_stability_margin},
              {"max_seconds", o.solver.max_seconds},
              {"max_iterations", o.solver.max_iterations}};
}

// The version's parameters: what the model says, plus the options it was learned with.
std::string ParametersJson(const core::ModelFile& file, const VersionName& name, bool updated,
                           const core::FitOptions& fit, const core::UpdateOptions& update) {
  json p = ModelParametersJson(file);
  p["source"] = !name.source.empty() ? name.source : updated ? "update" : "fit";
  if (updated) {
    json optimize = OptimizeJson(update.optimize);
    optimize.erase("variant");  // an update keeps the model's own variant (and its P)
    p["options"] = {{"clustering", ClusteringJson(update.clustering)},
                    {"optimize", std::move(optimize)},
                    {"subsample", update.subsample},
                    {"align_endpoints", update.align_endpoints},
                    {"merge",
                     {{"tau", update.tau},
                      {"reestimate_merged", update.reestimate_merged},
                      {"consolidate", update.consolidate}}},
                    {"attractor_tolerance", update.attractor_tolerance}};
  } else {
    p["options"] = {{"clustering", ClusteringJson(fit.clustering)},
                    {"optimize", OptimizeJson(fit.optimize)},
                    {"subsample", fit.subsample},
                    {"align_endpoints", fit.align_endpoints}};
  }
  return p.dump();
}

// `warnings`: what learning the version found (logged too), kept with its metrics.
NewModelVersion Version(const core::ModelFile& file, const VersionName& name, bool updated,
                        const core::FitOptions& fit, const core::UpdateOptions& update,
                        const std::vector<core::FitWarning>& warnings) {
  NewModelVersion nv;
  nv.parent_version = name.parent;
  nv.k = file.params.size();
  nv.payload = core::SerializeModel(file);
  nv.created_at_ms = file.metadata.created_at_unix_ms;
  nv.parameters = ParametersJson(file, name, updated, fit, update);
  json metrics = MetricsJson(file);
  json listed = json::array();
  for (const core::FitWarning& w : warnings) {
    listed.push_back({{"code", w.code}, {"message", w.message}, {"cap", w.cap}});
  }
  metrics["warnings"] = std::move(listed);
  nv.metrics = metrics.dump();
  return nv;
}

}  // namespace

json ResemblanceJson(const core::BatchResemblance& r,
                     const std::vector<core::FitWarning>& warnings) {
  json listed = json::array();
  for (const core::FitWarning& w : warnings) {
    listed.push_back({{"code", w.code}, {"message", w.message}});
  }
  return json{{"e_dot", r.e_dot},
              {"outside_fraction", r.outside_fraction},
              {"n_points", r.n_points},
              {"unlike", r.unlike},
              {"batch_extent", r.batch_extent},
              {"model_extent", r.model_extent},
              {"extent_ratio", r.extent_ratio},
              {"far_outside_fraction", r.far_outside_fraction},
              {"other_units", r.other_units},
              {"warnings", std::move(listed)}};
}

json MetricsJson(const core::ModelFile& model) {
  const core::TrainingMetrics& m = model.metadata.metrics;
  return json{
      {"rmse", Optional(m.rmse)},
      {"e_dot", Optional(m.e_dot)},
      {"dtwd", Optional(m.dtwd)},
      {"dtwd_per_sample", Optional(m.dtwd_per_sample)},
      {"fit_time_s", Optional(m.fit_time_s)},
      {"converged_fraction", Optional(m.converged_fraction)},
      {"max_final_distance", Optional(m.max_final_distance)},
      {"extent", Optional(m.extent)},
      {"tolerance", Optional(m.tolerance)},
      {"n_points", model.metadata.n_points},
      {"n_points_clustered", model.metadata.n_points},
      {"n_points_fitted",
       model.metadata.n_points_fitted ? json(*model.metadata.n_points_fitted) : json(nullptr)}};
}

json ModelParametersJson(const core::ModelFile& model) {
  const core::ModelMetadata& m = model.metadata;
  return json{{"variant", m.variant ? std::string(core::ToString(*m.variant)) : std::string()},
              {"clustering", m.method ? std::string(core::ToString(*m.method)) : std::string()},
              {"seed", m.seed},
              {"stability_margin", model.params.stability_margin},
              {"lyapunov", std::string(core::ToString(model.params.lyapunov))},
              {"clustering_spacing", Optional(m.clustering_spacing)}};
}

NewModelVersion ImportedVersion(core::ModelFile model, const VersionName& name) {
  Stamp(model.metadata, name);
  const core::LearnerState state =
      core::StartLearner(model, static_cast<double>(model.metadata.n_points));
  NewModelVersion nv;
  nv.parent_version = name.parent;
  nv.k = model.params.size();
  nv.stable = true;
  nv.payload = core::SerializeModel(model);
  nv.created_at_ms = model.metadata.created_at_unix_ms;
  nv.learner_state = core::SerializeLearnerState(state);
  json parameters = ModelParametersJson(model);
  parameters["source"] = name.source.empty() ? "import" : name.source;
  nv.parameters = parameters.dump();
  nv.metrics = MetricsJson(model).dump();
  return nv;
}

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

// An update's training metrics (core::Update computes none): the new model on the demonstrations
// of the batch it learned, at full resolution, aligned as the update aligned them, with the first
// fit's stop tolerance (the skill's scale, kept in the model).
namespace {
void TrainingMetricsOfUpdate(core::ModelFile& model, const core::Demonstrations& demos,
                             const core::UpdateOptions& options, double learn_s) {
  core::MetricsOptions mo;
  mo.tolerance = model.metadata.metrics.tolerance;
  const core::Demonstrations evaluated =
      options.align_endpoints ? demos.AlignEndpoints(model.params.attractor) : demos;
  const core::Metrics m = core::ComputeMetrics(core::LpvDs(model.params), evaluated, mo);
  core::TrainingMetrics& t = model.metadata.metrics;
  t.rmse = m.rmse;
  t.e_dot = m.e_dot;
  t.dtwd = m.dtwd;
  t.dtwd_per_sample = m.dtwd_per_sample;
  t.converged_fraction = m.converged_fraction;
  t.max_final_distance = m.max_final_distance;
  t.fit_time_s = learn_s;
  if (!t.tolerance) t.tolerance = m.tolerance;
  if (!t.extent) t.extent = m.extent;
}
}  // namespace

LearnOutcome Learn(const std::optional<Head>& head, const core::Demonstrations& demos,
                   const VersionName& name, const core::FitOptions& fit_options,
                   const core::UpdateOptions& update_options,
                   const core::ConsolidationPolicy* consolidation) {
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
    NewModelVersion nv =
        Version(file, name, false, fit_options, update_options, fit.summary.warnings);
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
  // A batch that looks like another motion (or units) is said: in the log and in the version's
  // metrics; what becomes of it is the caller's policy (learning.on_unlike_batch).
  const std::vector<core::FitWarning> warnings =
      core::UpdateWarnings(r.summary, update_options.clustering);
  LogWarnings(name, warnings);
  out.resemblance = r.summary.resemblance;
  out.resemblance_warnings = core::ResemblanceWarnings(r.summary.resemblance);
  switch (r.summary.termination) {
    case core::UpdateTermination::kUpdated: {
      core::LearnerState next = std::move(r.state);
      const auto t_metrics = std::chrono::steady_clock::now();
      TrainingMetricsOfUpdate(next.model, demos, update_options, out.learn_s);
      out.metrics_s = core::SecondsSince(t_metrics);
      Stamp(next.model.metadata, name);
      NewModelVersion nv = Version(next.model, name, true, fit_options, update_options, warnings);
      if (consolidation != nullptr) {
        // Drift on the history the update was solved with (else on its own batch).
        const std::optional<double> e_dot =
            update_options.history.empty()
                ? next.model.metadata.metrics.e_dot
                : std::optional<double>(core::HistoryEdot(next, update_options.history));
        out.consolidation_due = core::ConsolidationReason(next, *consolidation, e_dot);
        json metrics = json::parse(nv.metrics);
        metrics["drift"] = {{"updates_since_full_fit", next.batches_seen - 1},
                            {"K_full_fit", next.fit_k},
                            {"e_dot_full_fit", Optional(next.fit_e_dot)},
                            {"e_dot_history", Optional(e_dot)},
                            {"history_demos", update_options.history.size()},
                            {"consolidation_due", out.consolidation_due}};
        nv.metrics = metrics.dump();
      }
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
      NewModelVersion nv = Version(file, name, true, fit_options, update_options, warnings);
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
