#pragma once
/// @file report.hpp
/// The JSON reports of offline learning and evaluation: what `attractorctl --json` prints for
/// fit, cluster, update and eval, and what the Python package returns as dicts. One place, so
/// that every front end gives the same figures under the same keys (the CLI's JSON Schema,
/// schema/attractor-cli.v1.schema.json, describes them). Also the evaluation of a model on
/// data (Evaluate): metrics with the model's own stop tolerance, and how much the data looks
/// like the model's motion.

#include <Eigen/Core>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "attractor/learning/clustering.hpp"
#include "attractor/learning/incremental.hpp"
#include "attractor/learning/metrics.hpp"
#include "attractor/learning/pipeline.hpp"
#include "attractor/model/mixture.hpp"
#include "attractor/model/model_io.hpp"

namespace attractor::report {

/// [v0, v1, ...].
nlohmann::json VectorJson(const Eigen::VectorXd& v);
/// The mixture as the model file writes it (schema/attractor-model.v1.schema.json, `mixture`):
/// {"components": [{"prior", "mean": {"data"}, "covariance": {"rows", "cols", "data" row-major}}]}.
nlohmann::json MixtureJson(const core::Mixture& mixture);
/// The data budget a clustering used: n_points_input, n_points_clustered, spacing,
/// budget_capped.
nlohmann::json BudgetJson(const core::ClusterSummary& summary);
/// [{"code", "message", "cap"}].
nlohmann::json WarningsJson(const std::vector<core::FitWarning>& warnings);
/// What an optimizer status (FitSummary's optimize.solver_status, Ipopt's names plus
/// "Objective_Stalled" and "Time_Limit_Exceeded") means for the model, in words, e.g.
/// "converged: the objective stopped improving; the model is final". Empty for "" (no solve).
std::string SolverStatusInWords(std::string_view status);

/// rmse, e_dot, dtwd, dtwd_per_sample, converged_fraction, max_final_distance, n_points,
/// n_trajectories, extent, tolerance.
nlohmann::json MetricsJson(const core::Metrics& metrics);

/// A fit's report (`fit --json` without the file and option echoes): K, M, method, variant,
/// variant_requested, stable, stability_margin, worst_eigenvalue, attractor, n_points, n_demos,
/// seed, n_points_clustered, budget, seconds_*, solver_status, optimizer_status,
/// optimizer_termination, warnings, capped, message and, when computed, train.
nlohmann::json FitJson(const core::FitResult& fit, const core::FitOptions& options,
                       std::string_view variant_requested);

/// A clustering's report (`cluster --json` without `out`): mixture, method, K, M, n_points,
/// n_demos, seed, budget, iterations, map_iteration, log_posterior(_per_iteration),
/// length_scale, dropped_clusters, seconds_*, message.
nlohmann::json ClusterJson(const core::ClusterResult& result,
                           const core::ClusteringOptions& options, int n_demos);

/// An incremental update's report (`update --json` without the file echoes): termination,
/// message, the K's, merged / consolidated / added / kept components, stability, the budget,
/// attractor offset and limit, resemblance, timings, optimizer_status, warnings and capped.
nlohmann::json UpdateJson(const core::UpdateSummary& summary,
                          const std::vector<core::FitWarning>& warnings);

/// A model evaluated on demonstrations (`eval`).
struct Evaluation {
  core::Metrics metrics;
  /// How much the data looks like the model's motion, in its units.
  core::BatchResemblance resemblance;
  /// The metrics' warnings (reproduction_left_data, not_converged), then data_other_units and
  /// data_unlike_model.
  std::vector<core::FitWarning> warnings;
  /// Where the stop tolerance came from: "given", "model" (the tolerance recorded at training)
  /// or "model_region" (none recorded: DefaultTolerance's region rule).
  std::string tolerance_source;
  /// Whether arrival at x* is judged: false for data in other units than the model's.
  bool judged() const { return !resemblance.other_units; }
};

/// Evaluates `model` (the LpvDs of `file`) on `demos` (aligned to its x*, of its dimension):
/// the stop tolerance is `tolerance` when given, else the model's own (core::DefaultTolerance),
/// never the evaluated data's, so that data in other units does not look converged.
/// @throws core::InvalidArgument for demonstrations of another dimension or a bad tolerance.
Evaluation Evaluate(const core::ModelFile& file, const core::LpvDs& model,
                    const core::Demonstrations& demos, std::optional<double> tolerance,
                    bool keep_reproductions);

/// `eval --json` without the model's name: MetricsJson, warnings, tolerance_source, judged,
/// resemblance, K, dtw_per_demo.
nlohmann::json EvaluationJson(const Evaluation& evaluation, int components);

}  // namespace attractor::report
