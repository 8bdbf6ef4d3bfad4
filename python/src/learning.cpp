// attractor.cluster, attractor.fit and attractor.Learner: the CLI's cluster, fit and update,
// from numpy, with the same options, defaults, results and reports.
#include <chrono>
#include <filesystem>

#include "attractor/learning/clustering_options.hpp"
#include "attractor/learning/incremental.hpp"
#include "attractor/learning/pipeline.hpp"
#include "attractor/model/format.hpp"
#include "attractor/model/kinds.hpp"
#include "attractor/model/names.hpp"
#include "attractor/report/report.hpp"
#include "bindings.hpp"

namespace attractor::python {
namespace {

std::int64_t NowUnixMs() {
  return std::chrono::duration_cast<std::chrono::milliseconds>(
             std::chrono::system_clock::now().time_since_epoch())
      .count();
}

// As attractorctl cluster: each demonstration moved to end at x* (the mean end point), so that
// cluster and fit give the same mixture from the same data and seed.
std::shared_ptr<Clustering> Cluster(const core::Demonstrations& raw, std::uint64_t seed,
                                    int subsample, const py::kwargs& kwargs) {
  const core::ClusteringOptions options = ClusteringFromKwargs(kwargs, seed, "cluster");
  ATTRACTOR_THROW_UNLESS(subsample >= 1,
                         "subsample = " + std::to_string(subsample) + ": must be >= 1");
  auto out = std::make_shared<Clustering>();
  const core::Demonstrations demos =
      raw.Subsample(subsample).AlignEndpoints(raw.EstimateAttractor());
  out->points = core::Flatten(demos);
  out->n_demos = demos.size();
  {
    py::gil_scoped_release release;
    out->result = core::Cluster(out->points, options);
  }
  out->report = report::ClusterJson(out->result, options, out->n_demos);
  return out;
}

std::shared_ptr<Model> Fit(const core::Demonstrations& demos, const std::string& variant,
                           std::uint64_t seed, std::optional<double> eps,
                           std::optional<double> tolerance, std::optional<double> max_seconds,
                           int subsample, bool best_effort, const py::object& attractor,
                           const std::string& skill, const py::kwargs& kwargs) {
  // As attractorctl fit: train metrics on the demonstrations at full resolution, the fit on
  // every subsample-th sample.
  core::FitOptions o;
  o.clustering = ClusteringFromKwargs(kwargs, seed, "fit");
  o.optimize.variant = core::ParseStabilityVariant(variant);
  o.optimize.stability_margin = eps;
  o.subsample = subsample;
  o.metrics.tolerance = tolerance;
  if (max_seconds) {
    o.optimize.solver.max_seconds = *max_seconds;
    o.optimize.lyapunov.solver.max_seconds = *max_seconds;
  }
  if (!attractor.is_none()) o.attractor = ToVector(attractor, "attractor", demos.dim());
  if (!skill.empty()) core::ValidateSkillName(skill, "skill");
  o.Validate();
  core::FitResult r;
  RunInterruptible([&](const core::StopToken& stop, const core::ProgressFn& progress) {
    core::FitOptions run = o;
    run.stop = stop;
    run.progress = progress;
    r = core::FitModel(demos, run);
  });
  const core::FitSummary& s = r.summary;
  nlohmann::json summary = report::FitJson(r, o, variant);
  summary["max_seconds"] = o.optimize.solver.max_seconds;
  summary["best_effort"] = best_effort;
  if (s.termination == core::FitTermination::kFailed) {
    throw FitFailed("fit failed: " + s.message, summary);
  }
  if (s.termination != core::FitTermination::kStable) {
    throw FitFailed("fit: the model is not stable, so none is returned: " + s.message, summary);
  }
  if (core::AnyCap(s.warnings) && !best_effort) {
    throw FitFailed(
        "fit: the fit ran into a cap (see .report['warnings']); raise it (e.g. max_seconds) or "
        "keep the result with best_effort=True",
        summary);
  }
  core::ModelFile file = core::ModelFileFromFit(r, o);
  file.metadata.skill = skill;
  file.metadata.created_at_unix_ms = NowUnixMs();
  file.metadata.notes = "attractor.fit (Python)";
  return std::make_shared<Model>(std::move(file), std::move(summary));
}

std::shared_ptr<Learner> LoadLearnerFile(const py::object& path_obj) {
  const std::string path = PathText(path_obj);
  if (!std::filesystem::exists(path)) {
    PyErr_SetFromErrnoWithFilename(PyExc_FileNotFoundError, path.c_str());
    throw py::error_already_set();
  }
  auto out = std::make_shared<Learner>();
  py::gil_scoped_release release;
  out->state = core::LoadLearner(path);
  return out;
}

std::shared_ptr<Learner> StartFrom(const Model& model) {
  model.RequireStable("Learner");
  ATTRACTOR_THROW_UNLESS(model.file.metadata.n_points > 0,
                         "Learner: the model has no n_points (metadata.provenance.n_points = 0): "
                         "the counts behind its components are unknown, so it cannot be updated");
  auto out = std::make_shared<Learner>();
  out->state = core::StartLearner(model.file, static_cast<double>(model.file.metadata.n_points));
  return out;
}

// As attractorctl update: the learner advances only when the update gives a model (a failure
// raises FitError and leaves it as it was).
py::object Update(Learner& learner, const core::Demonstrations& demos, double tau,
                  std::uint64_t seed, int subsample, bool reestimate_merged, bool consolidate,
                  bool best_effort, const std::optional<core::Demonstrations>& history,
                  const py::kwargs& kwargs) {
  const core::LearnerState& state = learner.state;
  ATTRACTOR_THROW_UNLESS(demos.dim() == state.model.params.dim(),
                         "demos has dimension M = " + std::to_string(demos.dim()) +
                             ", the model M = " + std::to_string(state.model.params.dim()) +
                             ": must agree");
  core::UpdateOptions o;
  o.tau = tau;
  o.subsample = subsample;
  o.clustering = ClusteringFromKwargs(kwargs, seed, "update");
  o.reestimate_merged = reestimate_merged;
  o.consolidate = consolidate;
  if (history) {
    ATTRACTOR_THROW_UNLESS(history->dim() == state.model.params.dim(),
                           "history has dimension M = " + std::to_string(history->dim()) +
                               ", the model M = " + std::to_string(state.model.params.dim()) +
                               ": must agree");
    o.history = *history;
  }
  core::UpdateResult r;
  RunInterruptible([&](const core::StopToken& stop, const core::ProgressFn& progress) {
    core::UpdateOptions run = o;
    run.stop = stop;
    run.progress = progress;
    r = core::Update(state, demos, run);
  });
  const core::UpdateSummary& s = r.summary;
  const std::vector<core::FitWarning> warnings = core::UpdateWarnings(s, o.clustering);
  nlohmann::json summary = report::UpdateJson(s, warnings);
  summary["seed"] = seed;
  summary["tau"] = tau;
  const bool capped = core::AnyCap(warnings);
  if (s.termination != core::UpdateTermination::kUpdated) {
    throw FitFailed("update: " + s.message, summary);
  }
  if (capped && !best_effort) {
    throw FitFailed(
        "update: the update ran into a cap (see .report['warnings']); best_effort=True keeps it",
        summary);
  }
  // The daemon's default consolidation policy: when due, fit every demonstration again.
  summary["consolidation_due"] = core::ConsolidationReason(
      r.state, core::ConsolidationPolicy{},
      o.history.empty() ? std::nullopt
                        : std::optional<double>(core::HistoryEdot(r.state, o.history)));
  learner.state = r.state;
  core::ModelMetadata& meta = learner.state.model.metadata;
  meta.created_at_unix_ms = NowUnixMs();
  meta.seed = seed;
  meta.metrics.fit_time_s = s.seconds_total;
  meta.notes = "attractor.Learner.update (Python, batch " + std::to_string(s.batch) + ")";
  return JsonToPython(summary);
}

}  // namespace

void BindLearning(py::module_& m) {
  py::class_<Clustering, std::shared_ptr<Clustering>>(
      m, "Clustering", "A mixture fitted to demonstrations' points (attractor.cluster).")
      .def_property_readonly("K", [](const Clustering& c) { return c.result.mixture.size(); })
      .def_property_readonly("M", [](const Clustering& c) { return c.points.dim(); })
      .def_property_readonly(
          "labels", [](const Clustering& c) { return py::array_t<int>(py::cast(c.result.labels)); },
          "Each point's component, (N,).")
      .def_property_readonly(
          "priors", [](const Clustering& c) { return VectorToArray(c.result.mixture.priors); })
      .def_property_readonly(
          "means",
          [](const Clustering& c) { return StackVectors(c.result.mixture.means, c.points.dim()); },
          "(K, M).")
      .def_property_readonly(
          "covariances",
          [](const Clustering& c) {
            return StackMatrices(c.result.mixture.covariances, c.points.dim(), c.points.dim());
          },
          "(K, M, M).")
      .def_property_readonly(
          "points", [](const Clustering& c) { return ColumnsToSamples(c.points.position); },
          "The points clustered (each demonstration moved to end at x*), (N, M).")
      .def_property_readonly(
          "clustered",
          [](const Clustering& c) {
            py::array_t<bool> out(c.points.size());
            bool* data = out.mutable_data();
            std::fill(data, data + c.points.size(), false);
            for (const int i : c.result.clustered) data[i] = true;
            return out;
          },
          "Per point, whether the data budget kept it (the mixture is theirs), (N,).")
      .def_property_readonly(
          "demo", [](const Clustering& c) { return py::array_t<int>(py::cast(c.points.demo)); },
          "Each point's trajectory id, (N,).")
      .def_property_readonly(
          "summary", [](const Clustering& c) { return JsonToPython(c.report); },
          "The report, as attractorctl cluster --json.")
      .def("__repr__", [](const Clustering& c) {
        return "<attractor.Clustering: " + std::string(c.report.value("method", "")) +
               ", K = " + std::to_string(c.result.mixture.size()) + ", " +
               std::to_string(c.points.size()) + " points>";
      });

  m.def("cluster", &Cluster, py::arg("demos"), py::kw_only(), py::arg("seed") = 1,
        py::arg("subsample") = 1,
        "Fits a mixture to the demonstrations' points as attractorctl cluster: the keywords are "
        "its clustering options (method, relative_spacing, spacing, max_points, sweeps, alpha, "
        "rule, sensitivity, similarity, neighbors, long_range_links, min_cluster_size, k_max), "
        "the same defaults.");

  m.def("fit", &Fit, py::arg("demos"), py::arg("variant") = "o3", py::kw_only(),
        py::arg("seed") = 1, py::arg("eps") = py::none(), py::arg("tolerance") = py::none(),
        py::arg("max_seconds") = py::none(), py::arg("subsample") = 1,
        py::arg("best_effort") = false, py::arg("attractor") = py::none(), py::arg("skill") = "",
        "Learns a stable model as attractorctl fit: variant \"o1\" (QLF), \"o3\" (P-QLF, "
        "default) or \"o2\"; eps the stability margin (default relative to the data's rate); "
        "tolerance the reproductions' stop tolerance (default 1 % of the extent); the "
        "clustering options as keywords. Raises FitError (with .report) when no stable model "
        "comes out, or the fit ran into a cap without best_effort=True. Ctrl-C stops it.");

  py::class_<Learner, std::shared_ptr<Learner>>(
      m, "Learner",
      "Incremental learning (paper section 5), as attractorctl update: a learner state with "
      "each component's statistics, updated batch by batch, saved and resumed.")
      .def(py::init(&StartFrom), py::arg("model"),
           "A learner starting from a model of attractor.fit or attractor.load_model (its "
           "statistics rebuilt from the priors and the points behind the mixture, as "
           "attractorctl update does from a model file).")
      .def("update", &Update, py::arg("demos"), py::kw_only(), py::arg("tau") = 1.0,
           py::arg("seed") = 1, py::arg("subsample") = 1, py::arg("reestimate_merged") = false,
           py::arg("consolidate") = true, py::arg("best_effort") = false,
           py::arg("history") = py::none(),
           "Learns one new batch: the report (as attractorctl update --json) is returned and "
           ".model is the updated model. history: earlier demonstrations of the skill, on "
           "which every A_k is then solved again with the batch (attractorctl update "
           "--history). The report's consolidation_due says when the chain has drifted far "
           "enough to fit every demonstration again (the daemon's policy). Raises FitError "
           "(the learner unchanged) when the update gives no model.")
      .def_property_readonly(
          "model", [](const Learner& l) { return std::make_shared<Model>(l.state.model); },
          "The current model.")
      .def_property_readonly("batches_seen", [](const Learner& l) { return l.state.batches_seen; })
      .def(
          "save",
          [](const Learner& l, const py::object& path) {
            const std::string p = PathText(path);
            py::gil_scoped_release release;
            core::SaveLearnerState(l.state, p);
          },
          py::arg("path"),
          "Writes the learner state (.pb or .json), as attractorctl update --state-out.")
      .def("__repr__", [](const Learner& l) {
        return "<attractor.Learner: K = " + std::to_string(l.state.model.params.size()) + ", " +
               std::to_string(l.state.batches_seen) + " batches seen>";
      });

  m.def("load_learner", &LoadLearnerFile, py::arg("path"),
        "A learner from a learner-state file (attractorctl update --state-out, Learner.save) "
        "or a model file.");
}

}  // namespace attractor::python
