#include "attractor/report/report.hpp"

#include <cmath>
#include <string>

#include "attractor/model/error.hpp"
#include "attractor/model/format.hpp"

namespace attractor::report {
namespace {

// JSON has no infinity: an absent nearest component is null.
nlohmann::json Finite(double v) { return std::isfinite(v) ? nlohmann::json(v) : nlohmann::json(); }

}  // namespace

nlohmann::json VectorJson(const Eigen::VectorXd& v) {
  nlohmann::json out = nlohmann::json::array();
  for (Eigen::Index i = 0; i < v.size(); ++i) out.push_back(v(i));
  return out;
}

nlohmann::json MixtureJson(const core::Mixture& mixture) {
  nlohmann::json components = nlohmann::json::array();
  for (int k = 0; k < mixture.size(); ++k) {
    const Eigen::MatrixXd& cov = mixture.covariances[static_cast<size_t>(k)];
    nlohmann::json data = nlohmann::json::array();
    for (Eigen::Index r = 0; r < cov.rows(); ++r) {
      for (Eigen::Index c = 0; c < cov.cols(); ++c) data.push_back(cov(r, c));
    }
    components.push_back(
        {{"prior", mixture.priors(k)},
         {"mean", {{"data", VectorJson(mixture.means[static_cast<size_t>(k)])}}},
         {"covariance", {{"rows", cov.rows()}, {"cols", cov.cols()}, {"data", data}}}});
  }
  return {{"components", components}};
}

nlohmann::json BudgetJson(const core::ClusterSummary& s) {
  return {{"n_points_input", s.n_input_points},
          {"n_points_clustered", s.n_points},
          {"spacing", s.budget_spacing},
          {"budget_capped", s.budget_capped}};
}

nlohmann::json WarningsJson(const std::vector<core::FitWarning>& warnings) {
  nlohmann::json out = nlohmann::json::array();
  for (const core::FitWarning& w : warnings) {
    out.push_back({{"code", w.code}, {"message", w.message}, {"cap", w.cap}});
  }
  return out;
}

nlohmann::json MetricsJson(const core::Metrics& m) {
  return {{"rmse", m.rmse},
          {"e_dot", m.e_dot},
          {"dtwd", m.dtwd},
          {"dtwd_per_sample", m.dtwd_per_sample},
          {"converged_fraction", m.converged_fraction},
          {"max_final_distance", m.max_final_distance},
          {"n_points", m.n_points},
          {"n_trajectories", m.n_trajectories},
          {"extent", m.extent},
          {"tolerance", m.tolerance}};
}

nlohmann::json FitJson(const core::FitResult& r, const core::FitOptions& o,
                       std::string_view variant_requested) {
  const core::FitSummary& s = r.summary;
  nlohmann::json j{{"K", r.parameters.size()},
                   {"M", r.parameters.dim()},
                   {"method", std::string(core::ToString(o.clustering.method))},
                   {"variant", std::string(core::ToString(s.optimize.variant_used))},
                   {"variant_requested", std::string(variant_requested)},
                   {"stable", s.termination == core::FitTermination::kStable},
                   {"stability_margin", r.parameters.stability_margin},
                   {"worst_eigenvalue", s.stability.worst},
                   {"attractor", VectorJson(r.parameters.attractor)},
                   {"n_points", s.n_points},
                   {"n_demos", s.n_demos},
                   {"seed", o.clustering.seed},
                   {"n_points_clustered", s.n_points_clustered},
                   {"budget", BudgetJson(s.cluster)},
                   {"seconds_cluster", s.seconds_cluster},
                   {"seconds_optimize", s.seconds_optimize},
                   {"seconds_metrics", s.seconds_metrics},
                   {"seconds_total", s.seconds_total},
                   {"solver_status", s.optimize.solver_status},
                   {"optimizer_status", s.optimize.solver_status},
                   {"optimizer_termination", std::string(core::ToString(s.optimize.termination))},
                   {"warnings", WarningsJson(s.warnings)},
                   {"capped", core::AnyCap(s.warnings)},
                   {"message", s.message}};
  if (s.train) j["train"] = MetricsJson(*s.train);
  return j;
}

nlohmann::json ClusterJson(const core::ClusterResult& r, const core::ClusteringOptions& options,
                           int n_demos) {
  const core::ClusterSummary& s = r.summary;
  nlohmann::json j;
  j["mixture"] = MixtureJson(r.mixture);
  j["method"] = std::string(core::ToString(options.method));
  j["K"] = s.K;
  j["M"] = s.dim;
  j["n_points"] = s.n_points;
  j["n_demos"] = n_demos;
  j["seed"] = options.seed;
  j["budget"] = BudgetJson(s);
  j["iterations"] = s.iterations;
  j["map_iteration"] = s.map_iteration;
  j["log_posterior"] = s.log_posterior_map;
  j["log_posterior_per_iteration"] = s.log_posterior;
  j["length_scale"] = s.length_scale;
  j["dropped_clusters"] = s.dropped_clusters;
  j["seconds_similarity"] = s.seconds_similarity;
  j["seconds_sampler"] = s.seconds_sampler;
  j["seconds_finalize"] = s.seconds_finalize;
  j["seconds_total"] = s.seconds_total;
  j["message"] = s.message;
  return j;
}

nlohmann::json UpdateJson(const core::UpdateSummary& s,
                          const std::vector<core::FitWarning>& warnings) {
  nlohmann::json merged = nlohmann::json::array();
  for (const core::MergedComponent& m : s.merged) {
    merged.push_back({{"model_index", m.model_index},
                      {"batch_index", m.batch_index},
                      {"kl_forward", m.kl_forward},
                      {"kl_backward", m.kl_backward},
                      {"n_before", m.n_before},
                      {"n_batch", m.n_batch},
                      {"a_reestimated", m.a_reestimated}});
  }
  nlohmann::json added = nlohmann::json::array();
  for (const core::AddedComponent& a : s.added) {
    added.push_back({{"model_index", a.model_index},
                     {"batch_index", a.batch_index},
                     {"n", a.n},
                     {"nearest_existing", a.nearest_existing},
                     {"nearest_kl", Finite(a.nearest_kl)},
                     {"reason", a.reason}});
  }
  nlohmann::json consolidated = nlohmann::json::array();
  for (const core::ConsolidatedComponent& c : s.consolidated) {
    consolidated.push_back({{"kept", c.kept},
                            {"removed", c.removed},
                            {"result_index", c.result_index},
                            {"log_bayes_factor", c.log_bayes_factor},
                            {"cosine", c.cosine},
                            {"n_kept", c.n_kept},
                            {"n_removed", c.n_removed},
                            {"a_from_batch", c.a_from_batch},
                            {"a_fitted", c.a_fitted}});
  }
  nlohmann::json kept = nlohmann::json::array();
  for (const core::KeptComponent& k : s.kept) {
    kept.push_back({{"model_index", k.model_index},
                    {"nearest_batch", k.nearest_batch},
                    {"nearest_kl", Finite(k.nearest_kl)},
                    {"reason", k.reason}});
  }
  return {{"termination", std::string(core::ToString(s.termination))},
          {"message", s.message},
          {"batch", s.batch},
          {"K_before", s.k_before},
          {"K_batch", s.k_batch},
          {"K_after", s.k_after},
          {"merged", merged},
          {"consolidated", consolidated},
          {"added", added},
          {"kept", kept},
          {"stable", s.stable},
          {"worst_eigenvalue", Finite(s.stability.worst)},
          {"optimized", s.optimized},
          {"solver_status", s.optimize.solver_status},
          {"optimizer_status", s.optimize.solver_status},
          {"n_points", s.n_points},
          {"n_points_clustered", s.n_points_clustered},
          {"budget", BudgetJson(s.cluster)},
          {"n_demos", s.n_demos},
          {"attractor_offset", s.attractor_offset},
          {"resemblance",
           {{"e_dot", s.resemblance.e_dot},
            {"outside_fraction", s.resemblance.outside_fraction},
            {"n_points", s.resemblance.n_points},
            {"unlike", s.resemblance.unlike}}},
          {"attractor_limit", s.attractor_limit},
          {"seconds_cluster", s.seconds_cluster},
          {"seconds_match", s.seconds_match},
          {"seconds_consolidate", s.seconds_consolidate},
          {"seconds_optimize", s.seconds_optimize},
          {"seconds_total", s.seconds_total},
          {"warnings", WarningsJson(warnings)},
          {"capped", core::AnyCap(warnings)}};
}

Evaluation Evaluate(const core::ModelFile& file, const core::LpvDs& model,
                    const core::Demonstrations& demos, std::optional<double> tolerance,
                    bool keep_reproductions) {
  Evaluation e;
  core::MetricsOptions mo;
  mo.keep_reproductions = keep_reproductions;
  e.tolerance_source = tolerance                         ? "given"
                       : file.metadata.metrics.tolerance ? "model"
                                                         : "model_region";
  mo.tolerance = tolerance ? *tolerance : core::DefaultTolerance(file);
  e.metrics = core::ComputeMetrics(model, demos, mo);
  e.warnings = core::MetricsWarnings(e.metrics);
  e.resemblance = core::CompareWithModel(model, demos, file.metadata.metrics.extent);
  const core::BatchResemblance& r = e.resemblance;
  if (r.other_units) {
    e.warnings.push_back({"data_other_units", core::OtherUnitsText(r, "data"), false});
  }
  if (r.unlike) {
    e.warnings.push_back(
        {"data_unlike_model",
         "the data does not look like the motion the model learned: the model's direction error "
         "on it is e_dot = " +
             core::FormatNumber(r.e_dot) + " and " +
             core::FormatNumber(100.0 * r.outside_fraction) +
             " % of its points lie outside every component's " +
             core::FormatNumber(100.0 * core::kResemblanceCoverage) +
             " % ellipsoid: the figures describe another motion than the model's",
         false});
  }
  return e;
}

nlohmann::json EvaluationJson(const Evaluation& e, int components) {
  const core::BatchResemblance& r = e.resemblance;
  nlohmann::json j = MetricsJson(e.metrics);
  j["warnings"] = WarningsJson(e.warnings);
  j["tolerance_source"] = e.tolerance_source;
  j["judged"] = e.judged();
  j["resemblance"] = {{"e_dot", r.e_dot},
                      {"outside_fraction", r.outside_fraction},
                      {"unlike", r.unlike},
                      {"data_extent", r.batch_extent},
                      {"model_extent", r.model_extent},
                      {"extent_ratio", r.extent_ratio},
                      {"far_outside_fraction", r.far_outside_fraction},
                      {"other_units", r.other_units}};
  j["K"] = components;
  j["dtw_per_demo"] = e.metrics.dtw;
  return j;
}

std::string SolverStatusInWords(std::string_view status) {
  if (status.empty()) return "";
  if (status == "Solve_Succeeded") return "converged: the optimum to Ipopt's tolerance";
  if (status == "Objective_Stalled") {
    return "converged: the objective stopped improving over the last iterations, so this "
           "iterate is the optimum to within the stall tolerance; nothing to do";
  }
  if (status == "Solved_To_Acceptable_Level") {
    return "acceptable: close to the optimum, within Ipopt's acceptable tolerance";
  }
  if (status == "Time_Limit_Exceeded" || status == "Maximum_CpuTime_Exceeded") {
    return "stopped at the time limit: the best iterate so far, possibly not the optimum";
  }
  if (status == "Maximum_Iterations_Exceeded") {
    return "stopped at the iteration limit: the best iterate so far, possibly not the optimum";
  }
  return "the solver did not converge (" + std::string(status) +
         "): the model kept is the verified fallback the message names";
}

}  // namespace attractor::report
