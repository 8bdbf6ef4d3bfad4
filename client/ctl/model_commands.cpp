// attractorctl fit / eval / show / convert: offline learning, evaluation and model files.
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <memory>
#include <optional>
#include <sstream>

#include "attractor/client/cli_checks.hpp"
#include "attractor/learning/metrics.hpp"
#include "attractor/learning/pipeline.hpp"
#include "attractor/model/error.hpp"
#include "attractor/model/format.hpp"
#include "attractor/model/model_io.hpp"
#include "attractor/plot/plot.hpp"
#include "commands.hpp"
#include "common.hpp"

namespace attractor::ctl {
namespace {

void PrintMetrics(const char* label, const core::Metrics& m) {
  std::printf(
      "%s: RMSE %.4g, e_dot %.4g, DTWD %.6g (%.4g per sample), converged %.0f%% (%d of %d within "
      "%.4g), max final distance %.4g, %d points\n",
      label, m.rmse, m.e_dot, m.dtwd, m.dtwd_per_sample, 100.0 * m.converged_fraction,
      static_cast<int>(std::lround(m.converged_fraction * m.n_trajectories)), m.n_trajectories,
      m.tolerance, m.max_final_distance, m.n_points);
}

std::string ShortNumber(double value) {
  std::ostringstream out;
  out << value;
  return out.str();
}

std::int64_t NowUnixMs() {
  return std::chrono::duration_cast<std::chrono::milliseconds>(
             std::chrono::system_clock::now().time_since_epoch())
      .count();
}

// ---- fit ----
struct FitArgs {
  DataArgs data;
  ClusteringArgs clustering;
  std::string variant = "o3";
  std::optional<double> eps;        // unset: relative to the data's rate (OptimizeOptions)
  std::optional<double> tolerance;  // unset: 1 % of the data's extent (MetricsOptions)
  double max_seconds = core::NlpSolverOptions{}.max_seconds;
  bool best_effort = false;
  bool quiet = false;
  std::string out;
  std::string skill;
  std::string plot_dir;  // --plot DIR: the clustering's and the model's figures
  bool json = false;
};

// fit --plot DIR: the clustering first (phys-gmm's habit), then the model with its
// demonstrations and reproductions, as DIR/<model stem>-clustering.png and DIR/<stem>.png.
std::vector<std::string> WriteFitFigures(const FitArgs& a, const core::FitResult& r,
                                         const core::Demonstrations& demos) {
  const int m = r.parameters.dim();
  if (m != 2 && m != 3) {
    std::fprintf(stderr, "attractorctl: --plot: M = %d: only 2-D and 3-D models are drawn\n", m);
    return {};
  }
  std::filesystem::create_directories(a.plot_dir);
  const std::string stem = std::filesystem::path(a.out).stem().string();
  const std::string clustering =
      (std::filesystem::path(a.plot_dir) / (stem + "-clustering.png")).string();
  const std::string model = (std::filesystem::path(a.plot_dir) / (stem + ".png")).string();
  std::vector<bool> clustered(static_cast<std::size_t>(r.points.size()), r.clustered.empty());
  for (const int i : r.clustered) clustered[static_cast<std::size_t>(i)] = true;
  core::ClusteringPlotOptions co;
  co.title = stem + ", " + std::string(core::ToString(r.summary.cluster.method));
  core::PlotClustering(r.points, r.labels, clustered, r.parameters.mixture, co, clustering);
  core::PlotOptions po;
  po.title = stem + ", " + a.variant;
  core::PlotModel(core::LpvDs(r.parameters), &demos, po, model);
  return {clustering, model};
}

int RunFit(const FitArgs& a) {
  // Train metrics use the selected demos at full resolution; the fit uses every S-th sample.
  DataArgs full = a.data;
  full.subsample = 1;
  const core::Demonstrations demos = LoadDemos(full);
  core::FitOptions o;
  o.clustering = MakeClusteringOptions(a.clustering);
  o.optimize.variant = core::ParseStabilityVariant(a.variant);
  o.optimize.stability_margin = a.eps;
  o.subsample = a.data.subsample;
  o.metrics.tolerance = a.tolerance;
  o.optimize.solver.max_seconds = a.max_seconds;
  o.optimize.lyapunov.solver.max_seconds = a.max_seconds;
  ProgressPrinter progress("attractorctl fit", a.quiet);
  o.progress = progress.Callback();
  const core::FitResult r = core::FitModel(demos, o);
  progress.Finish();
  const core::FitSummary& s = r.summary;
  if (s.termination == core::FitTermination::kFailed) {
    std::fprintf(stderr, "attractorctl: fit failed: %s\n", s.message.c_str());
    return kExitFailed;
  }
  // A result that ran into a cap (the solver's time or iteration limit, EM's largest K) is
  // stable but not what the method gives: a failure unless --best-effort.
  const bool capped = core::AnyCap(s.warnings);
  const bool stable = s.termination == core::FitTermination::kStable;
  const bool written = stable && (!capped || a.best_effort);
  const std::string method(core::ToString(o.clustering.method));
  if (written) {
    core::ModelFile file = core::ModelFileFromFit(r, o);
    file.metadata.skill = a.skill;
    file.metadata.created_at_unix_ms = NowUnixMs();
    file.metadata.notes = "attractorctl fit --data " + a.data.path +
                          (a.data.demos.empty() ? "" : " --demos " + a.data.demos) +
                          " --subsample " + std::to_string(a.data.subsample);
    core::SaveModel(file, a.out);
  }
  const std::vector<std::string> figures =
      written && !a.plot_dir.empty() ? WriteFitFigures(a, r, demos) : std::vector<std::string>();
  if (a.json) {
    nlohmann::json j = report::FitJson(r, o, a.variant);
    j["max_seconds"] = a.max_seconds;
    j["best_effort"] = a.best_effort;
    j["out"] = written ? nlohmann::json(a.out) : nlohmann::json(nullptr);
    if (!a.plot_dir.empty()) j["figures"] = figures;
    std::cout << j.dump() << "\n";
  } else {
    std::printf("%s\n", s.message.c_str());
    std::printf(
        "clustering (%s): K = %d from %d of %d points of %s (data budget spacing "
        "%.4g) in %.3f s\n",
        method.c_str(), s.cluster.K, s.n_points_clustered, s.n_points,
        Count(s.n_demos, "demo").c_str(), s.cluster.budget_spacing, s.seconds_cluster);
    std::printf(
        "optimization (%s): %s (%s), %d iterations, %.3f s; worst eigenvalue %.4g (margin "
        "%.3g)\n",
        std::string(core::ToString(s.optimize.variant_used)).c_str(),
        s.optimize.solver_status.c_str(),
        report::SolverStatusInWords(s.optimize.solver_status).c_str(), s.optimize.iterations,
        s.seconds_optimize, s.stability.worst, r.parameters.stability_margin);
    if (s.train) PrintMetrics("train", *s.train);
    PrintWarnings(s.warnings);
    if (written) {
      std::printf("model written to %s%s\n", a.out.c_str(),
                  capped ? " (best effort: it ran into a cap, see the warnings)" : "");
      for (const std::string& f : figures) std::printf("figure written to %s\n", f.c_str());
    }
  }
  if (!stable) {
    std::fprintf(stderr, "attractorctl: model not written: %s\n", s.message.c_str());
    return kExitFailed;
  }
  if (!written) {
    std::fprintf(stderr,
                 "attractorctl: model not written: the fit ran into a cap (see the warnings); "
                 "raise it (e.g. --max-seconds) or keep the result with --best-effort\n");
    return kExitFailed;
  }
  return kExitOk;
}

// ---- eval ----
struct EvalArgs {
  std::string model;
  std::string skill;          // or SKILL [--version V]: a version stored by the daemon
  std::uint64_t version = 0;  // 0 = the active one
  DataArgs data;
  std::optional<double> tolerance;
  std::string reproductions;  // --reproductions OUT.csv
  bool json = false;
};

// The reproductions as a demonstrations CSV (demo,t,x,y[,z],vx,vy[,vz]; x1..xM beyond 3-D), one
// demo per reproduction with its demonstration's id and the model's velocity f(x): a file that
// every verb reads back.
void WriteReproductions(const std::string& path, const core::LpvDs& model,
                        const core::Demonstrations& demos, const core::Metrics& m) {
  std::ofstream out(path);
  ATTRACTOR_THROW_UNLESS(out.good(), "--reproductions " + path + ": cannot write the file");
  out.precision(17);
  const int dim = model.dim();
  std::vector<std::string> names;
  names.reserve(static_cast<size_t>(dim));
  for (int i = 0; i < dim; ++i) {
    names.push_back(dim <= 3 ? std::string(1, "xyz"[i]) : "x" + std::to_string(i + 1));
  }
  out << "demo,t";
  for (const std::string& n : names) out << "," << n;
  for (const std::string& n : names) out << ",v" << n;
  out << "\n";
  core::LpvDsWorkspace ws(model);
  Eigen::VectorXd v(dim);
  for (size_t r = 0; r < m.reproductions.size(); ++r) {
    const core::Reproduction& rep = m.reproductions[r];
    for (Eigen::Index c = 0; c < rep.path.cols(); ++c) {
      const Eigen::VectorXd x = rep.path.col(c);
      model.Evaluate(x, ws, v);
      out << demos[static_cast<int>(r)].id << "," << static_cast<double>(c) * rep.dt;
      for (int i = 0; i < dim; ++i) out << "," << x(i);
      for (int i = 0; i < dim; ++i) out << "," << v(i);
      out << "\n";
    }
  }
  out.close();
  ATTRACTOR_THROW_UNLESS(!out.fail(), "--reproductions " + path + ": writing failed");
}

int RunEval(const GlobalOptions& g, const EvalArgs& a) {
  core::ModelFile file;
  std::string label = a.model;
  if (!a.skill.empty()) {
    if (const int rc = FetchVersion(g, a.skill, a.version, &file, &label); rc != kExitOk) {
      return rc;
    }
    RefuseUnstable(file, label);
  } else if (!a.model.empty()) {
    file = LoadUsableModel(a.model);
  } else {
    throw core::InvalidArgument(
        "eval: give --model FILE (a model file) or SKILL [--version V] (a version the daemon "
        "stored)");
  }
  const core::LpvDs model(file.params);
  // DTW compares with the demonstrations at the resolution given (--subsample applies).
  const core::Demonstrations demos = LoadDemosFor(a.data, file, label);
  // The stop tolerance is the model's (its training data's scale, as a controller uses it), not
  // the evaluated data's: data in other units must not look converged.
  const report::Evaluation e =
      report::Evaluate(file, model, demos, a.tolerance, !a.reproductions.empty());
  const core::Metrics& m = e.metrics;
  const core::BatchResemblance& r = e.resemblance;
  const std::vector<core::FitWarning>& warnings = e.warnings;
  const std::string& tolerance_source = e.tolerance_source;
  if (!a.reproductions.empty()) WriteReproductions(a.reproductions, model, demos, m);
  if (a.json) {
    nlohmann::json j = report::EvaluationJson(e, model.size());
    j["model"] = label;
    if (!a.skill.empty()) {
      j["skill"] = a.skill;
      j["version"] = file.metadata.version;
    }
    j["reproductions"] =
        a.reproductions.empty() ? nlohmann::json(nullptr) : nlohmann::json(a.reproductions);
    std::cout << j.dump() << "\n";
  } else if (r.other_units) {
    // Reproductions judged with the model's tolerance on data of another scale: not said.
    std::printf(
        "eval: RMSE %.4g, e_dot %.4g, DTWD %.6g (%.4g per sample), arrival at x*: not judged "
        "(the data is not in the model's units: see data_other_units), max final distance %.4g, "
        "%d points\n",
        m.rmse, m.e_dot, m.dtwd, m.dtwd_per_sample, m.max_final_distance, m.n_points);
    PrintWarnings(warnings);
  } else {
    PrintMetrics("eval", m);
    if (tolerance_source != "given") {
      std::printf("(arrival judged with the model's %s: %.4g)\n",
                  tolerance_source == "model" ? "training tolerance"
                                              : "tolerance from its region (none recorded)",
                  m.tolerance);
    }
    PrintWarnings(warnings);
  }
  return kExitOk;
}

// ---- show ----
// Either a model file (--model FILE, offline) or a skill of the daemon (SKILL [--version V]).
struct ShowArgs {
  std::string model;
  std::string skill;
  std::uint64_t version = 0;
  bool json = false;
};

// show --json: the model file's own JSON document (schema/attractor-model.v1.schema.json) and a
// `derived` object of what is computed from it.
nlohmann::json ShowJson(const InspectedModel& inspected, const core::StabilityReport& st) {
  const core::ModelFile& f = inspected.file;
  nlohmann::json j = nlohmann::json::parse(core::ModelToJson(f));
  nlohmann::json derived = {{"K", f.params.size()},
                            {"M", f.params.dim()},
                            {"stable", st.stable},
                            {"max_eigenvalue", st.max_eigenvalue}};
  if (inspected.batches_seen) {
    derived["learner_state"] = true;
    derived["batches_seen"] = *inspected.batches_seen;
  }
  j["derived"] = derived;
  return j;
}

// The one verb that reads an unstable model: it shows what is there, says that it is not
// stable, and exits kExitFailed so that scripts see it (LoadUsableModel).
int RunShow(const ShowArgs& a) {
  const InspectedModel inspected = LoadForInspection(a.model);
  const core::ModelFile& f = inspected.file;
  const core::LpvDsParameters& p = f.params;
  const core::StabilityReport st = core::CheckStability(p);
  const int code = st.stable ? kExitOk : kExitFailed;
  if (!st.stable) {
    std::fprintf(stderr,
                 "attractorctl: show: %s is NOT STABLE: it is refused by every verb that "
                 "uses a model\n",
                 a.model.c_str());
  }
  if (a.json) {
    std::cout << ShowJson(inspected, st).dump() << "\n";
    return code;
  }
  if (inspected.batches_seen) {
    std::printf("learner state %s: %llu batches seen; its model:\n", a.model.c_str(),
                static_cast<unsigned long long>(*inspected.batches_seen));
  }
  std::printf("model %s: M = %d, K = %d, %s, margin %.3g, %s\n", a.model.c_str(), p.dim(), p.size(),
              std::string(core::ToString(p.lyapunov)).c_str(), p.stability_margin,
              st.stable ? "stable" : "NOT STABLE");
  if (!f.metadata.skill.empty()) {
    std::printf("skill %s, version %llu (parent %llu)\n", f.metadata.skill.c_str(),
                static_cast<unsigned long long>(f.metadata.version),
                static_cast<unsigned long long>(f.metadata.parent_version));
  }
  std::printf("attractor %s\n", ToJson(p.attractor).dump().c_str());
  for (int k = 0; k < p.size(); ++k) {
    const auto sk = static_cast<size_t>(k);
    std::printf("  component %2d: prior %.4f mean %s max eig %.4g\n", k, p.mixture.priors(k),
                ToJson(p.mixture.means[sk]).dump().c_str(), st.max_eigenvalue[sk]);
  }
  const nlohmann::json doc = nlohmann::json::parse(core::ModelToJson(f));
  if (!doc["metrics"].empty()) std::printf("train metrics %s\n", doc["metrics"].dump().c_str());
  if (!f.metadata.notes.empty()) std::printf("notes: %s\n", f.metadata.notes.c_str());
  return code;
}

// ---- convert ----
struct ConvertArgs {
  std::string in;
  std::string out;
};

int RunConvert(const ConvertArgs& a) {
  core::SaveModel(LoadUsableModel(a.in), a.out);
  std::printf("%s -> %s\n", a.in.c_str(), a.out.c_str());
  return kExitOk;
}

}  // namespace

namespace {
// The model a verb reads: a file (--model FILE), or a version the daemon stored (SKILL
// [--version V], default the active one); not both.
void AddModelSource(CLI::App* cmd, std::string* model, std::string* skill, std::uint64_t* version,
                    const std::string& skill_help) {
  CLI::Option* file = cmd->add_option("--model", *model, "Model file (.pb or .json)");
  CLI::Option* name = cmd->add_option("SKILL", *skill, skill_help);
  CLI::Option* number =
      cmd->add_option("--version", *version, "Version of SKILL (default: the active one)")
          ->check(attractor::client::Positive());
  file->excludes(name);
  file->excludes(number);
  number->needs(name);
}
}  // namespace

void RegisterModelCommands(CLI::App& app, int* exit_code, const GlobalOptions* globals) {
  {
    auto args = std::make_shared<FitArgs>();
    CLI::App* cmd = app.add_subcommand("fit", "Learn a stable LPV-DS from demonstrations");
    AddDataOptions(cmd, &args->data);
    cmd->add_option("--variant", args->variant, "o1 (QLF), o3 (P-QLF, default) or o2")
        ->check(CLI::IsMember({"o1", "o2", "o3"}));
    cmd->add_option("--eps", args->eps,
                    "Stability margin eps > 0 [1/s]; default: " +
                        ShortNumber(core::kDefaultRelativeStabilityMargin) +
                        " x the data's rate rms|v| / rms|x - x*|")
        ->check(attractor::client::Positive());
    cmd->add_option("--tolerance", args->tolerance,
                    "Reproductions count as converged within this distance of x* [position "
                    "units]; default: 1 % of the data's extent (the diagonal of its bounding box)")
        ->check(attractor::client::Positive());
    cmd->add_option("--max-seconds", args->max_seconds,
                    "Wall-clock limit of each optimizer solve [s]; reaching it is a failure unless "
                    "--best-effort")
        ->check(attractor::client::Positive())
        ->capture_default_str();
    cmd->add_flag("--best-effort", args->best_effort,
                  "Keep a stable result that ran into a cap (the time or iteration limit, EM's "
                  "largest K): exit 0 and write the model, with the warnings");
    AddQuietOption(cmd, &args->quiet);
    AddClusteringOptions(cmd, &args->clustering, "Random seed of the clustering");
    cmd->add_option("--skill", args->skill, "Skill name stored in the model");
    cmd->add_option("--out", args->out, "Model file: .pb (binary) or .json")->required();
    cmd->add_option("--plot", args->plot_dir,
                    "Also draw the clustering and the model into this folder "
                    "(<model>-clustering.png, <model>.png)");
    cmd->add_flag("--json", args->json, "Print one JSON object");
    cmd->callback([args, exit_code] { *exit_code = RunFit(*args); });
  }
  {
    auto args = std::make_shared<EvalArgs>();
    CLI::App* cmd = app.add_subcommand(
        "eval",
        "Metrics of a model on demonstrations: a model file (--model FILE) or a version the "
        "daemon stored (SKILL [--version V], default the active one)");
    AddModelSource(cmd, &args->model, &args->skill, &args->version,
                   "Skill of the daemon whose version to evaluate");
    AddDataOptions(cmd, &args->data);
    cmd->add_option("--tolerance", args->tolerance,
                    "Reproductions count as converged within this distance of x* [position "
                    "units]; default: 1 % of the data's extent (the diagonal of its bounding box)")
        ->check(attractor::client::Positive());
    cmd->add_flag("--json", args->json, "Print one JSON object");
    cmd->add_option("--reproductions", args->reproductions,
                    "Also write the reproduced trajectories to this CSV (the data's layout, the "
                    "model's velocities; one demo per reproduction, with its demonstration's id)");
    cmd->callback([args, exit_code, globals] { *exit_code = RunEval(*globals, *args); });
  }
  {
    auto args = std::make_shared<ShowArgs>();
    CLI::App* cmd = app.add_subcommand(
        "show",
        "Print a model: a file (--model FILE, offline) or a version of a skill of the daemon "
        "(SKILL [--version V], default the active version)");
    AddModelSource(cmd, &args->model, &args->skill, &args->version, "Skill of the daemon to show");
    cmd->add_flag("--json", args->json, "Print one JSON object");
    cmd->callback([args, exit_code, globals] {
      if (!args->model.empty()) {
        *exit_code = RunShow(*args);
      } else if (!args->skill.empty()) {
        *exit_code = RunDaemonShow(*globals, args->skill, args->version, args->json);
      } else {
        throw core::InvalidArgument(
            "show: give --model FILE (a model file) or SKILL (ask the "
            "daemon)");
      }
    });
  }
  {
    auto args = std::make_shared<ConvertArgs>();
    CLI::App* cmd = app.add_subcommand("convert", "Convert a model between .pb and .json");
    cmd->add_option("--in", args->in, "Input model file")->required();
    cmd->add_option("--out", args->out, "Output model file")->required();
    cmd->callback([args, exit_code] { *exit_code = RunConvert(*args); });
  }
}

}  // namespace attractor::ctl
