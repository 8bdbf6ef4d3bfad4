// attractorctl update: incremental learning from one new batch of demonstrations (paper
// section 5). Reads a model file (from `fit` or `update`) or a learner state, writes the updated
// model (and, with --state-out, the learner state with exact statistics and provenance).
#include <chrono>
#include <cmath>
#include <cstdio>
#include <iostream>
#include <limits>
#include <memory>

#include "attractor/client/cli_checks.hpp"
#include "attractor/learning/incremental.hpp"
#include "attractor/model/error.hpp"
#include "attractor/model/model_io.hpp"
#include "commands.hpp"
#include "common.hpp"

namespace attractor::ctl {
namespace {

struct UpdateArgs {
  std::string model;
  DataArgs data;
  double tau = 1.0;
  ClusteringArgs clustering;
  bool reestimate_merged = false;
  bool no_consolidate = false;
  std::vector<std::string> history;  // --history FILE...: earlier demonstrations
  std::string out;
  std::string state_out;
  bool json = false;
  bool quiet = false;
  bool best_effort = false;
};

std::int64_t NowUnixMs() {
  return std::chrono::duration_cast<std::chrono::milliseconds>(
             std::chrono::system_clock::now().time_since_epoch())
      .count();
}

void PrintSummary(const core::UpdateSummary& s) {
  std::printf("%s\n", s.message.c_str());
  std::printf(
      "batch: %d points of %s (%d clustered, data budget spacing %.4g), K = %d in %.3f s; "
      "attractor offset %.4g (limit %.4g)\n",
      s.n_points, Count(s.n_demos, "demo").c_str(), s.n_points_clustered, s.cluster.budget_spacing,
      s.k_batch, s.seconds_cluster, s.attractor_offset, s.attractor_limit);
  for (const core::MergedComponent& m : s.merged) {
    std::printf(
        "  merged: batch %d into component %d (KL old||new %.4g, new||old %.4g; n %.0f + "
        "%.0f)%s\n",
        m.batch_index, m.model_index, m.kl_forward, m.kl_backward, m.n_before, m.n_batch,
        m.a_reestimated ? ", A re-estimated" : "");
  }
  for (const core::AddedComponent& a : s.added) {
    std::printf("  added:  batch %d as component %d (n %.0f): %s\n", a.batch_index, a.model_index,
                a.n, a.reason.c_str());
  }
  for (const core::KeptComponent& k : s.kept) {
    std::printf("  kept:   component %d: %s\n", k.model_index, k.reason.c_str());
  }
  for (const core::ConsolidatedComponent& c : s.consolidated) {
    std::printf(
        "  consolidated: component %d into %d (log Bayes factor %.3g, directions cos %.2f; n "
        "%.0f + %.0f)%s\n",
        c.removed, c.kept, c.log_bayes_factor, c.cosine, c.n_kept, c.n_removed,
        c.a_from_batch ? ", A from the batch"
        : c.a_fitted   ? ", A fitted to its parts'"
                       : ", A = count-weighted mean");
  }
  if (s.optimized) {
    std::printf("A_k of the new components (%s): %s (%s), %d iterations, %.3f s\n",
                std::string(core::ToString(s.optimize.variant_used)).c_str(),
                s.optimize.solver_status.c_str(),
                report::SolverStatusInWords(s.optimize.solver_status).c_str(),
                s.optimize.iterations, s.seconds_optimize);
  } else {
    std::printf("no new component: every A_k unchanged, no solve\n");
  }
  std::printf("total %.3f s\n", s.seconds_total);
}

int RunUpdate(const UpdateArgs& a) {
  RefuseUnstable(LoadForInspection(a.model).file, a.model);  // the rule's message and exit code
  const core::LearnerState state = core::LoadLearner(a.model);
  // Learn at every S-th sample (Update sub-samples after aligning the end points).
  DataArgs full = a.data;
  full.subsample = 1;
  const core::Demonstrations demos = LoadDemos(full);
  ATTRACTOR_THROW_UNLESS(demos.dim() == state.model.params.dim(),
                         "--data " + a.data.path + " has dimension " + std::to_string(demos.dim()) +
                             ", the model " + a.model + " has dimension " +
                             std::to_string(state.model.params.dim()));
  core::UpdateOptions o;
  o.tau = a.tau;
  o.subsample = a.data.subsample;
  o.clustering = MakeClusteringOptions(a.clustering);
  o.reestimate_merged = a.reestimate_merged;
  o.consolidate = !a.no_consolidate;
  if (!a.history.empty()) {
    // Earlier demonstrations of the skill: every A_k is solved again on them and the batch (the
    // daemon's learning.history_batches), as the files' demonstrations in the order given.
    std::vector<core::Trajectory> earlier;
    for (const std::string& path : a.history) {
      DataArgs h;
      h.path = path;
      const core::Demonstrations d = LoadDemos(h);
      ATTRACTOR_THROW_UNLESS(d.dim() == state.model.params.dim(),
                             "--history " + path + " has dimension " + std::to_string(d.dim()) +
                                 ", the model " + a.model + " has dimension " +
                                 std::to_string(state.model.params.dim()));
      for (core::Trajectory t : d.trajectories()) {
        t.id = static_cast<int>(earlier.size());
        earlier.push_back(std::move(t));
      }
    }
    o.history = core::Demonstrations(std::move(earlier));
  }
  ProgressPrinter progress("attractorctl update", a.quiet);
  o.progress = progress.Callback();
  const core::UpdateResult r = core::Update(state, demos, o);
  progress.Finish();
  const core::UpdateSummary& s = r.summary;
  const std::vector<core::FitWarning> warnings = core::UpdateWarnings(s, o.clustering);
  const bool capped = core::AnyCap(warnings);
  const bool updated =
      s.termination == core::UpdateTermination::kUpdated && (!capped || a.best_effort);
  if (updated) {
    core::ModelFile file = r.state.model;
    file.metadata.created_at_unix_ms = NowUnixMs();
    file.metadata.seed = a.clustering.seed;
    file.metadata.metrics.fit_time_s = s.seconds_total;
    file.metadata.notes = "attractorctl update --model " + a.model + " --data " + a.data.path +
                          (a.data.demos.empty() ? "" : " --demos " + a.data.demos) +
                          " --subsample " + std::to_string(a.data.subsample) + " (batch " +
                          std::to_string(s.batch) + ")";
    core::SaveModel(file, a.out);
    if (!a.state_out.empty()) {
      core::LearnerState next = r.state;
      next.model = file;
      core::SaveLearnerState(next, a.state_out);
    }
  }
  // The daemon's consolidation policy (its defaults), for a chain of updates kept offline: when
  // due, a fit on every demonstration of the chain learns what the updates drifted from.
  std::string due;
  if (updated) {
    const std::optional<double> e_dot =
        o.history.empty() ? std::nullopt
                          : std::optional<double>(core::HistoryEdot(r.state, o.history));
    due = core::ConsolidationReason(r.state, core::ConsolidationPolicy{}, e_dot);
  }
  if (a.json) {
    nlohmann::json j = report::UpdateJson(s, warnings);
    j["consolidation_due"] = due;
    j["seed"] = a.clustering.seed;
    j["tau"] = a.tau;
    j["out"] = updated ? nlohmann::json(a.out) : nlohmann::json(nullptr);
    j["state_out"] =
        updated && !a.state_out.empty() ? nlohmann::json(a.state_out) : nlohmann::json(nullptr);
    std::cout << j.dump() << "\n";
  } else {
    PrintSummary(s);
    PrintWarnings(warnings);
    if (!due.empty()) {
      std::printf(
          "consolidation due: %s; fit every demonstration of the chain again (attractorctl fit) "
          "to learn what the updates drifted from\n",
          due.c_str());
    }
    if (updated) {
      std::printf("model written to %s\n", a.out.c_str());
      if (!a.state_out.empty()) std::printf("learner state written to %s\n", a.state_out.c_str());
    }
  }
  if (!updated) {
    std::fprintf(stderr, "attractorctl: model not written: %s\n",
                 capped ? "the update ran into a cap (see the warnings); --best-effort keeps it"
                        : s.message.c_str());
    return kExitFailed;
  }
  return kExitOk;
}

}  // namespace

void RegisterUpdate(CLI::App& app, int* exit_code) {
  auto args = std::make_shared<UpdateArgs>();
  CLI::App* cmd = app.add_subcommand(
      "update", "Update a model from a new batch of demonstrations (incremental learning)");
  cmd->add_option("--model", args->model,
                  "Model file (.pb or .json, from fit or update) or learner state (--state-out)")
      ->required();
  AddDataOptions(cmd, &args->data);
  cmd->add_option("--tau", args->tau,
                  "KL threshold: a new component merges with an existing one when either KL "
                  "divergence is below it (default 1)")
      ->check(attractor::client::Positive());
  AddClusteringOptions(cmd, &args->clustering, "Random seed of the batch's clustering (default 1)");
  cmd->add_flag("--reestimate-merged", args->reestimate_merged,
                "Also re-estimate the A_k of merged components on the batch");
  cmd->add_flag("--no-consolidate", args->no_consolidate,
                "Skip the consolidation after the KL merge (components that one Gaussian "
                "explains better than two, moving the same way, are merged by default)");
  cmd->add_option("--history", args->history,
                  "Earlier demonstrations of the skill (CSV or bag files, as --data): every A_k "
                  "is then solved again on them and the batch, as the daemon does with a sample "
                  "of its stored batches (learning.history_batches)")
      ->check(CLI::ExistingFile);
  cmd->add_option("--out", args->out, "Updated model file: .pb (binary) or .json")->required();
  cmd->add_option("--state-out", args->state_out,
                  "Also write the learner state (exact statistics and provenance; pass it as "
                  "--model next time)");
  cmd->add_flag("--best-effort", args->best_effort,
                "Keep a stable update whose solve ran into a cap (time or iteration limit)");
  AddQuietOption(cmd, &args->quiet);
  cmd->add_flag("--json", args->json, "Print one JSON object");
  cmd->callback([args, exit_code] { *exit_code = RunUpdate(*args); });
}

}  // namespace attractor::ctl
