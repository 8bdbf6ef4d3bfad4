// The incremental update (paper section 4): match the batch's components to the model's by KL
// divergence, merge the matched ones by their counts, solve O1 (or O3) for the new ones with the
// old ones fixed, and consolidate. Kept as one file (about 780 lines) on purpose: every step works
// on the same private sufficient statistics (ComponentRecord, SufficientStats and their moments),
// which would otherwise have to become an internal header of their own for one user.
#include "attractor/learning/incremental.hpp"

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <limits>
#include <sstream>
#include <tuple>
#include <utility>

#include "attractor/learning/gaussian.hpp"
#include "attractor/learning/metrics.hpp"
#include "attractor/model/error.hpp"
#include "attractor/model/format.hpp"
#include "incremental_internal.hpp"
#include "stop_internal.hpp"

namespace attractor::core {
namespace {

using internal::AddDirection;
using internal::DirectionFromModel;

constexpr double kInf = std::numeric_limits<double>::infinity();
// Consolidation candidates: mean directions of motion within acos(this) of each other.
constexpr double kConsolidationMinCosine = 0.0;
// Relative tolerance of priors = n_k / sum n (division and file round trips are far below it).
constexpr double kPriorTolerance = 1e-9;
// Relative asymmetry and negative-eigenvalue tolerance of a scatter matrix.
constexpr double kScatterTolerance = 1e-9;

using Clock = std::chrono::steady_clock;
std::string Field(int k, const char* name) {
  return "LearnerState.components[" + std::to_string(k) + "]." + name;
}

// Exact combination of two sets' (n, mean, scatter).
ComponentRecord Combine(const ComponentRecord& a, double n_b, const Eigen::VectorXd& mean_b,
                        const Eigen::MatrixXd& scatter_b) {
  ComponentRecord out = a;
  const double n = a.n + n_b;
  const Eigen::VectorXd d = mean_b - a.mean;
  out.n = n;
  out.mean = a.mean + (n_b / n) * d;
  out.scatter = a.scatter + scatter_b + (a.n * n_b / n) * d * d.transpose();
  out.scatter = 0.5 * (out.scatter + out.scatter.transpose());
  return out;
}

ComponentRecord Combine(const ComponentRecord& a, const ComponentRecord& b) {
  ComponentRecord out = Combine(a, b.n, b.mean, b.scatter);
  out.direction = a.direction + b.direction;
  return out;
}

// Priors = counts / total.
Eigen::VectorXd PriorsFromCounts(const std::vector<ComponentRecord>& records) {
  Eigen::VectorXd priors(static_cast<Eigen::Index>(records.size()));
  double total = 0.0;
  for (const ComponentRecord& r : records) total += r.n;
  for (size_t k = 0; k < records.size(); ++k) {
    priors(static_cast<Eigen::Index>(k)) = records[k].n / total;
  }
  return priors;
}

// Statistics per label of the batch's clustering (labels index the batch mixture).
std::vector<ComponentRecord> BatchRecords(const PointSet& points, const std::vector<int>& labels,
                                          int k_batch, std::int64_t batch) {
  const int m = points.dim();
  std::vector<ComponentRecord> out(static_cast<size_t>(k_batch));
  std::vector<Eigen::VectorXd> sum(static_cast<size_t>(k_batch), Eigen::VectorXd::Zero(m));
  for (int i = 0; i < points.size(); ++i) {
    const auto k = static_cast<size_t>(labels[static_cast<size_t>(i)]);
    out[k].n += 1.0;
    sum[k] += points.position.col(i);
  }
  for (size_t k = 0; k < out.size(); ++k) {
    ATTRACTOR_DEMAND(out[k].n > 0.0);
    out[k].mean = sum[k] / out[k].n;
    out[k].scatter = Eigen::MatrixXd::Zero(m, m);
    out[k].created_batch = batch;
    out[k].last_merged_batch = -1;
  }
  for (int i = 0; i < points.size(); ++i) {
    const auto k = static_cast<size_t>(labels[static_cast<size_t>(i)]);
    const Eigen::VectorXd d = points.position.col(i) - out[k].mean;
    out[k].scatter.noalias() += d * d.transpose();
    if (out[k].direction.size() == 0) out[k].direction = Eigen::VectorXd::Zero(m);
    AddDirection(out[k].direction, points.velocity.col(i));
  }
  return out;
}

UpdateResult Unchanged(const LearnerState& state, UpdateSummary summary, Clock::time_point t0) {
  summary.k_after = summary.k_before;
  summary.seconds_total = SecondsBetween(t0, Clock::now());
  return UpdateResult{state, std::move(summary), std::nullopt};
}

// O1 (QLF model) or O3 with the model's P for the components marked free, on the batch points,
// every other component fixed at its current A_k; the margin is the model's.
OptimizeResult SolveFree(const LpvDsParameters& params, const std::vector<bool>& free,
                         const PointSet& points, const OptimizeOptions& solver,
                         const LpvDsParameters& old) {
  OptimizeOptions o = solver;
  o.variant = old.lyapunov == LyapunovType::kQlf ? StabilityVariant::kO1 : StabilityVariant::kO3;
  o.stability_margin = old.stability_margin;
  KnownParameters known;
  for (size_t k = 0; k < free.size(); ++k) {
    if (free[k]) continue;
    known.fixed.push_back(static_cast<int>(k));
    known.fixed_a.push_back(params.a[k]);
  }
  if (o.variant == StabilityVariant::kO3) known.p = old.p;
  OptimizeResult r = OptimizeLpvDs(params.mixture, points, old.attractor, o, known);
  internal::CheckStop();  // the solver stops early when asked; its result is not an update
  return r;
}

// Second moment about x* of a component's points: sum (x - x*)(x - x*)^T, exact from the record.
Eigen::MatrixXd SecondMoment(const ComponentRecord& r, const Eigen::VectorXd& attractor) {
  const Eigen::VectorXd d = r.mean - attractor;
  return r.scatter + r.n * d * d.transpose();
}

// The A of one linear DS that best reproduces, in least squares over the points behind a group
// of components, what each component's own A_i predicts there:
//   min_A sum_i tr((A_i - A) S_i (A_i - A)^T),  S_i = sum over i's points of (x - x*)(x - x*)^T,
// subject to the model's stability condition (O1, or O3 with its P) and margin. The data term
// is tr(A S A^T) - 2 tr(A R^T) + const with S = sum S_i, R = sum A_i S_i; it is handed to
// OptimizeLpvDs as M pseudo-points x* + L e_c with velocities R L^-T e_c (S = L L^T), which
// reproduce S and R exactly. Returns nullopt when the solve fails.
std::optional<Eigen::MatrixXd> GroupDynamics(const LpvDsParameters& params,
                                             const std::vector<Eigen::MatrixXd>& a,
                                             const std::vector<Eigen::MatrixXd>& second_moment,
                                             double n, const OptimizeOptions& solver) {
  const int m = params.dim();
  Eigen::MatrixXd s = Eigen::MatrixXd::Zero(m, m);
  Eigen::MatrixXd r = Eigen::MatrixXd::Zero(m, m);
  for (size_t i = 0; i < a.size(); ++i) {
    s += second_moment[i];
    r += a[i] * second_moment[i];
  }
  s += 1e-9 * s.trace() / m * Eigen::MatrixXd::Identity(m, m);
  const Eigen::LLT<Eigen::MatrixXd> llt(s);
  if (llt.info() != Eigen::Success) return std::nullopt;
  const Eigen::MatrixXd l = llt.matrixL();
  PointSet pseudo;
  pseudo.position = l.colwise() + params.attractor;
  // R L^-T: solve L X^T = R^T for X.
  pseudo.velocity = l.triangularView<Eigen::Lower>().solve(r.transpose()).transpose();
  Mixture one;
  one.priors = Eigen::VectorXd::Ones(1);
  one.means = {params.attractor + l.rowwise().mean()};
  one.covariances = {s / std::max(n, 1.0)};
  OptimizeOptions o = solver;
  o.variant = params.lyapunov == LyapunovType::kQlf ? StabilityVariant::kO1 : StabilityVariant::kO3;
  o.stability_margin = params.stability_margin;
  KnownParameters known;
  if (o.variant == StabilityVariant::kO3) known.p = params.p;
  try {
    const OptimizeResult res = OptimizeLpvDs(one, pseudo, params.attractor, o, known);
    if (res.summary.termination == OptimizeTermination::kFailed) return std::nullopt;
    return res.parameters.a[0];
  } catch (const InvalidArgument&) {
    return std::nullopt;  // e.g. degenerate pseudo data; the caller keeps a stable fallback
  }
}

SufficientStats StatsOf(const ComponentRecord& r) {
  SufficientStats st(static_cast<int>(r.mean.size()));
  st.n = r.n;
  st.sum = r.n * r.mean;
  st.outer = r.scatter + r.n * r.mean * r.mean.transpose();
  return st;
}

// Greedy agglomeration of the model's components (UpdateOptions::consolidate). The NIW prior
// is the one a refit on all the data behind the state would use: mu0 = their mean, kappa0 = 1,
// nu0 = M, Lambda0 = diag of their covariance (exact, from the records). Pairs are candidates
// when the components' own velocities at their means, A_k (mu_k - x*), point within 90 degrees
// of each other (the xi-similarity's directionality: opposing motions never merge); the
// candidate with the largest log Bayes factor > 0 is merged (exact statistics, moment-matched
// Gaussian, count-weighted mean of the two A_k: a convex combination, so the stability
// condition with the same P and margin still holds), until no candidate is left.
// free[k] (updated alongside: a merge is free when either part is) marks the components whose
// A_k the batch solve that follows will fit (new ones have no A_k yet); the others get theirs
// from GroupDynamics here.
std::vector<ConsolidatedComponent> Consolidate(LpvDsParameters& params,
                                               std::vector<ComponentRecord>& records,
                                               std::vector<bool>& free, std::int64_t batch,
                                               const OptimizeOptions& solver) {
  std::vector<ConsolidatedComponent> out;
  const int m = params.dim();
  Mixture& mix = params.mixture;
  ComponentRecord all = records[0];
  for (size_t k = 1; k < records.size(); ++k) {
    all = Combine(all, records[k].n, records[k].mean, records[k].scatter);
  }
  NiwPrior prior;
  prior.mu0 = all.mean;
  prior.kappa0 = 1.0;
  prior.nu0 = m;
  const double scale = std::max(all.n - 1.0, 1.0);
  prior.lambda0 = Eigen::MatrixXd((all.scatter.diagonal() / scale).asDiagonal());
  for (int d = 0; d < m; ++d) {
    // A degenerate axis (all points in a plane) would make Lambda0 singular.
    if (!(prior.lambda0(d, d) > 0.0)) prior.lambda0(d, d) = std::numeric_limits<double>::min();
  }
  std::vector<double> lml(records.size());
  for (size_t k = 0; k < records.size(); ++k) lml[k] = NiwLogMarginal(prior, StatsOf(records[k]));
  // Per current component: the A_k and second moments of the original components in it.
  std::vector<std::vector<Eigen::MatrixXd>> member_a(records.size());
  std::vector<std::vector<Eigen::MatrixXd>> member_s(records.size());
  for (size_t k = 0; k < records.size(); ++k) {
    member_a[k] = {params.a[k]};
    member_s[k] = {SecondMoment(records[k], params.attractor)};
  }
  for (;;) {
    const int kk = static_cast<int>(records.size());
    double best = 0.0;
    int bi = -1;
    int bj = -1;
    double best_cos = 0.0;
    for (int i = 0; i < kk; ++i) {
      const auto si = static_cast<size_t>(i);
      const Eigen::VectorXd& vi = records[si].direction;
      for (int j = i + 1; j < kk; ++j) {
        const auto sj = static_cast<size_t>(j);
        const Eigen::VectorXd& vj = records[sj].direction;
        const double norms = vi.norm() * vj.norm();
        const double cosine = norms > 0.0 ? vi.dot(vj) / norms : 0.0;
        if (!(cosine > kConsolidationMinCosine)) continue;
        const ComponentRecord u =
            Combine(records[si], records[sj].n, records[sj].mean, records[sj].scatter);
        const double bf = NiwLogMarginal(prior, StatsOf(u)) - lml[si] - lml[sj];
        if (bf > best) {
          best = bf;
          bi = i;
          bj = j;
          best_cos = cosine;
        }
      }
    }
    if (bi < 0) break;
    const auto si = static_cast<size_t>(bi);
    const auto sj = static_cast<size_t>(bj);
    ConsolidatedComponent c;
    c.kept = bi;
    c.removed = bj;
    c.log_bayes_factor = best;
    c.cosine = best_cos;
    c.n_kept = records[si].n;
    c.n_removed = records[sj].n;
    const double wi = records[si].n;
    const double wj = records[sj].n;
    auto [mean, cov] =
        MomentMatch(wi, mix.means[si], mix.covariances[si], wj, mix.means[sj], mix.covariances[sj]);
    mix.means[si] = std::move(mean);
    mix.covariances[si] = 0.5 * (cov + cov.transpose());
    // The count-weighted mean of the two A_k (stable; replaced by GroupDynamics below, or by
    // the batch solve when the merge is free).
    params.a[si] = (wi * params.a[si] + wj * params.a[sj]) / (wi + wj);
    params.b[si] = -(params.a[si] * params.attractor);
    member_a[si].insert(member_a[si].end(), member_a[sj].begin(), member_a[sj].end());
    member_s[si].insert(member_s[si].end(), member_s[sj].begin(), member_s[sj].end());
    member_a.erase(member_a.begin() + bj);
    member_s.erase(member_s.begin() + bj);
    ComponentRecord u = Combine(records[si], records[sj]);
    u.created_batch = std::min(records[si].created_batch, records[sj].created_batch);
    u.last_merged_batch = u.created_batch < batch ? batch : -1;
    records[si] = std::move(u);
    lml[si] = NiwLogMarginal(prior, StatsOf(records[si]));
    records.erase(records.begin() + bj);
    free[si] = free[si] || free[sj];
    free.erase(free.begin() + bj);
    lml.erase(lml.begin() + bj);
    mix.means.erase(mix.means.begin() + bj);
    mix.covariances.erase(mix.covariances.begin() + bj);
    params.a.erase(params.a.begin() + bj);
    params.b.erase(params.b.begin() + bj);
    for (ConsolidatedComponent& earlier : out) {
      // Keep result_index pointing at the same component as indices shift.
      if (earlier.result_index == bj) earlier.result_index = bi;
      if (earlier.result_index > bj) --earlier.result_index;
    }
    c.result_index = bi;
    out.push_back(c);
  }
  mix.priors = PriorsFromCounts(records);
  // One A per merged component: fitted to what all its original components' A_k predict.
  for (size_t k = 0; k < records.size(); ++k) {
    if (member_a[k].size() < 2) continue;
    if (free[k]) {
      for (ConsolidatedComponent& c : out) {
        if (c.result_index == static_cast<int>(k)) c.a_from_batch = true;
      }
      continue;
    }
    const std::optional<Eigen::MatrixXd> fitted =
        GroupDynamics(params, member_a[k], member_s[k], records[k].n, solver);
    for (ConsolidatedComponent& c : out) {
      if (c.result_index == static_cast<int>(k)) c.a_fitted = fitted.has_value();
    }
    if (!fitted) continue;  // the count-weighted mean stays: also stable
    params.a[k] = *fitted;
    params.b[k] = -(params.a[k] * params.attractor);
  }
  return out;
}

}  // namespace

double LearnerState::total_points() const {
  double total = 0.0;
  for (const ComponentRecord& r : components) total += r.n;
  return total;
}

void LearnerState::Validate() const {
  try {
    ValidateModel(model, LoadOptions{}, "LearnerState.model");
  } catch (const DataError& e) {
    throw InvalidArgument(e.what());
  }
  ATTRACTOR_THROW_UNLESS(batches_seen >= 1, "LearnerState.batches_seen = " +
                                                std::to_string(batches_seen) + ": must be >= 1");
  ATTRACTOR_THROW_UNLESS(fit_k >= 1,
                         "LearnerState.fit_k = " + std::to_string(fit_k) + ": must be >= 1");
  ATTRACTOR_THROW_UNLESS(!fit_e_dot || (std::isfinite(*fit_e_dot) && *fit_e_dot >= 0.0),
                         "LearnerState.fit_e_dot = " + FormatNumber(fit_e_dot.value_or(0.0)) +
                             ": must be finite and >= 0");
  const int k = size();
  const int m = dim();
  ATTRACTOR_THROW_UNLESS(static_cast<int>(components.size()) == k,
                         "LearnerState.components has " + std::to_string(components.size()) +
                             " records, expected K = " + std::to_string(k) +
                             " (one per component of the model)");
  for (int c = 0; c < k; ++c) {
    const ComponentRecord& r = components[static_cast<size_t>(c)];
    ATTRACTOR_THROW_UNLESS(std::isfinite(r.n) && r.n > 0.0,
                           Field(c, "n") + " = " + FormatNumber(r.n) + ": must be finite and > 0");
    ATTRACTOR_THROW_UNLESS(r.mean.size() == m, Field(c, "mean") + " has size " +
                                                   std::to_string(r.mean.size()) +
                                                   ", expected M = " + std::to_string(m));
    ATTRACTOR_THROW_UNLESS(r.mean.allFinite(), Field(c, "mean") + " has a non-finite entry");
    ATTRACTOR_THROW_UNLESS(r.scatter.rows() == m && r.scatter.cols() == m,
                           Field(c, "scatter") + " is " + std::to_string(r.scatter.rows()) + "x" +
                               std::to_string(r.scatter.cols()) + ", expected " +
                               std::to_string(m) + "x" + std::to_string(m));
    ATTRACTOR_THROW_UNLESS(r.scatter.allFinite(), Field(c, "scatter") + " has a non-finite entry");
    const double scale = r.scatter.cwiseAbs().maxCoeff();
    const double asym = (r.scatter - r.scatter.transpose()).cwiseAbs().maxCoeff();
    ATTRACTOR_THROW_UNLESS(
        asym <= kScatterTolerance * scale,
        Field(c, "scatter") + " is not symmetric (max |S - S^T| = " + FormatNumber(asym) + ")");
    if (scale > 0.0) {
      const Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> eig(r.scatter, Eigen::EigenvaluesOnly);
      ATTRACTOR_THROW_UNLESS(eig.eigenvalues().minCoeff() >= -kScatterTolerance * scale,
                             Field(c, "scatter") + " has the negative eigenvalue " +
                                 FormatNumber(eig.eigenvalues().minCoeff()) +
                                 ": must be positive semidefinite");
    }
    ATTRACTOR_THROW_UNLESS(r.direction.size() == m, Field(c, "direction") + " has size " +
                                                        std::to_string(r.direction.size()) +
                                                        ", expected M = " + std::to_string(m));
    ATTRACTOR_THROW_UNLESS(r.direction.allFinite() && r.direction.norm() <= r.n * (1.0 + 1e-9),
                           Field(c, "direction") + " has norm " + FormatNumber(r.direction.norm()) +
                               ": must be finite and <= n = " + FormatNumber(r.n) +
                               " (a sum of n unit vectors)");
    ATTRACTOR_THROW_UNLESS(r.created_batch >= 0 && r.created_batch < batches_seen,
                           Field(c, "created_batch") + " = " + std::to_string(r.created_batch) +
                               ": must be in [0, batches_seen = " + std::to_string(batches_seen) +
                               ")");
    ATTRACTOR_THROW_UNLESS(
        r.last_merged_batch == -1 ||
            (r.last_merged_batch > r.created_batch && r.last_merged_batch < batches_seen),
        Field(c, "last_merged_batch") + " = " + std::to_string(r.last_merged_batch) +
            ": must be -1 (never merged) or in (created_batch = " +
            std::to_string(r.created_batch) + ", batches_seen = " + std::to_string(batches_seen) +
            ")");
  }
  const double total = total_points();
  for (int c = 0; c < k; ++c) {
    const double expected = components[static_cast<size_t>(c)].n / total;
    const double prior = model.params.mixture.priors(c);
    ATTRACTOR_THROW_UNLESS(std::abs(prior - expected) <= kPriorTolerance * expected,
                           "LearnerState.model.mixture.priors[" + std::to_string(c) +
                               "] = " + FormatNumber(prior) +
                               ", expected n_k / sum n = " + FormatNumber(expected) +
                               ": priors must be the counts over their total");
  }
}

LearnerState StartLearner(const ModelFile& model, double n_points) {
  try {
    ValidateModel(model, LoadOptions{}, "StartLearner: model");
  } catch (const DataError& e) {
    throw InvalidArgument(e.what());
  }
  const int k = model.params.size();
  ATTRACTOR_THROW_UNLESS(std::isfinite(n_points) && n_points >= k,
                         "StartLearner: n_points = " + FormatNumber(n_points) +
                             ": must be >= K = " + std::to_string(k) +
                             " (at least one point per component)");
  LearnerState state;
  state.model = model;
  state.batches_seen = 1;
  state.fit_k = k;
  state.fit_e_dot = model.metadata.metrics.e_dot;
  state.components.resize(static_cast<size_t>(k));
  const Mixture& mix = model.params.mixture;
  for (int c = 0; c < k; ++c) {
    ComponentRecord& r = state.components[static_cast<size_t>(c)];
    r.n = mix.priors(c) * n_points;
    r.mean = mix.means[static_cast<size_t>(c)];
    r.scatter = std::max(r.n - 1.0, 0.0) * mix.covariances[static_cast<size_t>(c)];
    r.direction = DirectionFromModel(model.params, c, r.n);
    r.created_batch = 0;
    r.last_merged_batch = -1;
  }
  state.model.params.mixture.priors = PriorsFromCounts(state.components);
  return state;
}

LearnerState StartLearner(const FitResult& fit, const FitOptions& options) {
  ATTRACTOR_THROW_UNLESS(fit.summary.termination == FitTermination::kStable,
                         "StartLearner: the fit is " +
                             std::string(ToString(fit.summary.termination)) +
                             ", expected a stable model (" + fit.summary.message + ")");
  const ModelFile model = ModelFileFromFit(fit, options);
  LearnerState state = StartLearner(model, static_cast<double>(fit.summary.n_points_clustered));
  if (!fit.clustered.empty() && fit.labels.size() == static_cast<size_t>(fit.points.size())) {
    for (ComponentRecord& r : state.components) r.direction.setZero();
    for (int i : fit.clustered) {
      const auto k = static_cast<size_t>(fit.labels[static_cast<size_t>(i)]);
      AddDirection(state.components[k].direction, fit.points.velocity.col(i));
    }
  }
  return state;
}

void ConsolidationPolicy::Validate() const {
  ATTRACTOR_THROW_UNLESS(every_updates >= 0, "ConsolidationPolicy.every_updates = " +
                                                 std::to_string(every_updates) + ": must be >= 0");
  ATTRACTOR_THROW_UNLESS(min_updates >= 1, "ConsolidationPolicy.min_updates = " +
                                               std::to_string(min_updates) + ": must be >= 1");
  ATTRACTOR_THROW_UNLESS(
      max_k_ratio == 0.0 || (std::isfinite(max_k_ratio) && max_k_ratio > 1.0),
      "ConsolidationPolicy.max_k_ratio = " + FormatNumber(max_k_ratio) + ": must be 0 or > 1");
  ATTRACTOR_THROW_UNLESS(
      max_e_dot_ratio == 0.0 || (std::isfinite(max_e_dot_ratio) && max_e_dot_ratio > 1.0),
      "ConsolidationPolicy.max_e_dot_ratio = " + FormatNumber(max_e_dot_ratio) +
          ": must be 0 or > 1");
}

std::string ConsolidationReason(const LearnerState& state, const ConsolidationPolicy& policy,
                                std::optional<double> e_dot) {
  policy.Validate();
  const std::int64_t updates = state.batches_seen - 1;
  if (policy.every_updates > 0 && updates >= policy.every_updates) {
    return std::to_string(updates) + " updates since the last full fit (every_updates " +
           std::to_string(policy.every_updates) + ")";
  }
  if (updates < policy.min_updates) return "";
  const int k = state.size();
  if (policy.max_k_ratio > 0.0 && k >= state.fit_k + 2 && k > policy.max_k_ratio * state.fit_k) {
    return "K " + std::to_string(k) + " > " + FormatNumber(policy.max_k_ratio) + " x " +
           std::to_string(state.fit_k) + " of the last full fit (max_k_ratio)";
  }
  if (policy.max_e_dot_ratio > 0.0 && e_dot && state.fit_e_dot && *state.fit_e_dot > 0.0 &&
      *e_dot > policy.max_e_dot_ratio * *state.fit_e_dot) {
    const auto four = [](double v) {
      char text[32];
      std::snprintf(text, sizeof text, "%.4f", v);
      return std::string(text);
    };
    return "training e_dot " + four(*e_dot) + " > " + FormatNumber(policy.max_e_dot_ratio) + " x " +
           four(*state.fit_e_dot) + " of the last full fit (max_e_dot_ratio)";
  }
  return "";
}

double HistoryEdot(const LearnerState& state, const Demonstrations& history) {
  if (history.empty()) return 0.0;
  ATTRACTOR_THROW_UNLESS(history.dim() == state.dim(),
                         "HistoryEdot: the history has dimension " + std::to_string(history.dim()) +
                             ", the model " + std::to_string(state.dim()));
  const LpvDs model(state.model.params);
  const Demonstrations aligned = history.AlignEndpoints(state.model.params.attractor);
  double sum = 0.0;
  for (const Trajectory& t : aligned.trajectories()) {
    sum += ComputeVelocityErrors(model, t.position, t.velocity).e_dot;
  }
  return sum / static_cast<double>(aligned.size());
}

FitResult Consolidate(const LearnerState& state, const Demonstrations& demonstrations,
                      FitOptions options) {
  state.Validate();
  ATTRACTOR_THROW_UNLESS(!demonstrations.empty(), "Consolidate: no demonstrations: must have >= 1");
  ATTRACTOR_THROW_UNLESS(demonstrations.dim() == state.dim(),
                         "Consolidate: the demonstrations have dimension " +
                             std::to_string(demonstrations.dim()) + ", the model " +
                             std::to_string(state.dim()));
  // A P-QLF model stays one: its users rely on a P (the controller's Lyapunov function).
  if (state.model.params.lyapunov == LyapunovType::kPqlf &&
      options.optimize.variant == StabilityVariant::kO1) {
    options.optimize.variant = StabilityVariant::kO3;
  }
  return FitModel(demonstrations, options);
}

ComponentMatching MatchComponents(const Mixture& existing, const Mixture& batch, double tau) {
  ATTRACTOR_THROW_UNLESS(
      std::isfinite(tau) && tau > 0.0,
      "MatchComponents: tau = " + FormatNumber(tau) + ": must be finite and > 0");
  ATTRACTOR_THROW_UNLESS(existing.size() == 0 || batch.size() == 0 || existing.dim() == batch.dim(),
                         "MatchComponents: the existing mixture has dimension " +
                             std::to_string(existing.dim()) + ", the batch mixture " +
                             std::to_string(batch.dim()));
  const int ke = existing.size();
  const int kb = batch.size();
  ComponentMatching out;
  out.kl_forward.resize(ke, kb);
  out.kl_backward.resize(ke, kb);
  out.batch_to_existing.assign(static_cast<size_t>(kb), -1);
  out.existing_to_batch.assign(static_cast<size_t>(ke), -1);
  std::vector<ComponentMatch> candidates;
  for (int i = 0; i < ke; ++i) {
    const auto si = static_cast<size_t>(i);
    for (int j = 0; j < kb; ++j) {
      const auto sj = static_cast<size_t>(j);
      ComponentMatch c;
      c.existing = i;
      c.batch = j;
      c.kl_forward = KlDivergence(existing.means[si], existing.covariances[si], batch.means[sj],
                                  batch.covariances[sj]);
      c.kl_backward = KlDivergence(batch.means[sj], batch.covariances[sj], existing.means[si],
                                   existing.covariances[si]);
      out.kl_forward(i, j) = c.kl_forward;
      out.kl_backward(i, j) = c.kl_backward;
      if (c.score() < tau) candidates.push_back(c);
    }
  }
  std::sort(candidates.begin(), candidates.end(),
            [](const ComponentMatch& a, const ComponentMatch& b) {
              return std::make_tuple(a.score(), a.existing, a.batch) <
                     std::make_tuple(b.score(), b.existing, b.batch);
            });
  for (const ComponentMatch& c : candidates) {
    if (out.existing_to_batch[static_cast<size_t>(c.existing)] != -1 ||
        out.batch_to_existing[static_cast<size_t>(c.batch)] != -1) {
      continue;
    }
    out.existing_to_batch[static_cast<size_t>(c.existing)] = c.batch;
    out.batch_to_existing[static_cast<size_t>(c.batch)] = c.existing;
    out.pairs.push_back(c);
  }
  return out;
}

void UpdateOptions::Validate() const {
  ATTRACTOR_THROW_UNLESS(std::isfinite(tau) && tau > 0.0,
                         "UpdateOptions.tau = " + FormatNumber(tau) + ": must be finite and > 0");
  ATTRACTOR_THROW_UNLESS(
      subsample >= 1, "UpdateOptions.subsample = " + std::to_string(subsample) + ": must be >= 1");
  ATTRACTOR_THROW_UNLESS(
      std::isfinite(attractor_tolerance) && attractor_tolerance > 0.0 && attractor_tolerance <= 1.0,
      "UpdateOptions.attractor_tolerance = " + FormatNumber(attractor_tolerance) +
          ": must be in (0, 1]");
  clustering.Validate();
  // The variant and margin are the model's; check the rest with values that are always valid.
  OptimizeOptions o = optimize;
  o.variant = StabilityVariant::kO1;
  o.stability_margin = 1.0;
  o.Validate();
}

std::vector<FitWarning> UpdateWarnings(const UpdateSummary& summary,
                                       const ClusteringOptions& clustering) {
  std::vector<FitWarning> out = ResemblanceWarnings(summary.resemblance);
  if (summary.termination == UpdateTermination::kUpdated && summary.optimized) {
    for (FitWarning& w : SolveWarnings(summary.optimize, summary.cluster, clustering)) {
      out.push_back(std::move(w));
    }
  }
  return out;
}

std::string_view ToString(UpdateTermination termination) {
  switch (termination) {
    case UpdateTermination::kUpdated:
      return "updated";
    case UpdateTermination::kUnstable:
      return "unstable";
    case UpdateTermination::kFailed:
      return "failed";
  }
  return "unknown";
}

namespace {
UpdateResult UpdateUntilStopped(const LearnerState& state, const Demonstrations& batch,
                                const UpdateOptions& options, Clock::time_point t0);
}  // namespace

UpdateResult Update(const LearnerState& state, const Demonstrations& batch,
                    const UpdateOptions& options) {
  const auto t0 = Clock::now();
  const internal::StopScope scope(options.stop);
  const internal::ProgressScope progress(&options.progress);
  try {
    return UpdateUntilStopped(state, batch, options, t0);
  } catch (const internal::StopRequested& e) {
    UpdateSummary summary;
    summary.batch = state.batches_seen;
    summary.k_before = state.model.params.size();
    summary.n_demos = batch.size();
    summary.termination = UpdateTermination::kFailed;
    summary.stopped = e.what();
    summary.message = std::string("stopped: ") + e.what();
    return Unchanged(state, std::move(summary), t0);
  }
}

namespace {

// Update, throwing internal::StopRequested at a check point when asked to stop.
UpdateResult UpdateUntilStopped(const LearnerState& state, const Demonstrations& batch,
                                const UpdateOptions& options, Clock::time_point t0) {
  options.Validate();
  state.Validate();
  ATTRACTOR_THROW_UNLESS(!batch.empty(), "Update: the batch has no demonstration");
  const LpvDsParameters& old = state.model.params;
  const int m = old.dim();
  ATTRACTOR_THROW_UNLESS(batch.dim() == m, "Update: the batch has dimension " +
                                               std::to_string(batch.dim()) + ", the model has " +
                                               std::to_string(m) +
                                               ": a batch must have the model's dimension");
  ATTRACTOR_THROW_UNLESS(options.history.empty() || options.history.dim() == m,
                         "Update: UpdateOptions.history has dimension " +
                             std::to_string(options.history.dim()) + ", the model has " +
                             std::to_string(m));

  UpdateSummary summary;
  summary.batch = state.batches_seen;
  summary.k_before = old.size();
  summary.n_demos = batch.size();

  // The attractor: the batch must lead to the model's x* (within a tolerance of its extent).
  const AttractorCheck check = CheckAttractor(batch, old.attractor, options.attractor_tolerance);
  summary.attractor_offset = check.offset;
  summary.attractor_limit = check.limit;
  ATTRACTOR_THROW_UNLESS(
      check.ok(),
      "Update: the batch's attractor " + FormatVector(check.estimate) + " is " +
          FormatNumber(check.offset) + " from the model's " + FormatVector(old.attractor) +
          ", more than UpdateOptions.attractor_tolerance = " +
          FormatNumber(options.attractor_tolerance) + " x the batch's bounding-box diagonal " +
          FormatNumber(check.extent) + " = " + FormatNumber(check.limit) +
          ": the batch does not lead to this model's target (another skill?)");

  const Demonstrations aligned =
      options.align_endpoints ? batch.AlignEndpoints(old.attractor) : batch;
  const PointSet points = Flatten(aligned.Subsample(options.subsample));
  summary.n_points = points.size();
  summary.resemblance = CompareWithModel(LpvDs(old), aligned, state.model.metadata.metrics.extent);

  // 1. PC-GMM on the batch alone, at the model's data-budget spacing when it has one (so that
  //    every batch of a skill is clustered at the same resolution).
  ClusteringOptions clustering = options.clustering;
  if (clustering.budget.spacing <= 0.0 && state.model.metadata.clustering_spacing &&
      *state.model.metadata.clustering_spacing > 0.0) {
    clustering.budget.spacing = *state.model.metadata.clustering_spacing;
  }
  const ClusterResult cluster = Cluster(points, clustering);
  const auto t1 = Clock::now();
  summary.cluster = cluster.summary;
  summary.seconds_cluster = SecondsBetween(t0, t1);
  if (cluster.summary.termination == ClusterTermination::kFailed || cluster.mixture.size() == 0) {
    summary.termination = UpdateTermination::kFailed;
    summary.message = "batch " + std::to_string(summary.batch) +
                      ": clustering failed: " + cluster.summary.message;
    return Unchanged(state, std::move(summary), t0);
  }
  const Mixture& new_mix = cluster.mixture;
  const int kb = new_mix.size();
  summary.k_batch = kb;
  std::vector<int> clustered_labels;
  clustered_labels.reserve(cluster.clustered.size());
  for (int i : cluster.clustered)
    clustered_labels.push_back(cluster.labels[static_cast<size_t>(i)]);
  const std::vector<ComponentRecord> batch_records =
      BatchRecords(SelectPoints(points, cluster.clustered), clustered_labels, kb, summary.batch);
  summary.n_points_clustered = static_cast<int>(cluster.clustered.size());

  // 2. One-to-one matching by bidirectional KL.
  summary.matching = MatchComponents(old.mixture, new_mix, options.tau);
  const ComponentMatching& match = summary.matching;
  const auto score = [&match](int i, int j) {
    return std::min(match.kl_forward(i, j), match.kl_backward(i, j));
  };

  // 3. Merge matched pairs (moment matching with the counts), append the rest.
  LearnerState next = state;
  Mixture& mix = next.model.params.mixture;
  std::vector<ComponentRecord>& records = next.components;
  const int k0 = old.size();
  for (const ComponentMatch& p : match.pairs) {
    const auto i = static_cast<size_t>(p.existing);
    const auto j = static_cast<size_t>(p.batch);
    const ComponentRecord& a = state.components[i];
    const ComponentRecord& b = batch_records[j];
    auto [mean, cov] = MomentMatch(a.n, old.mixture.means[i], old.mixture.covariances[i], b.n,
                                   new_mix.means[j], new_mix.covariances[j]);
    mix.means[i] = std::move(mean);
    mix.covariances[i] = 0.5 * (cov + cov.transpose());
    records[i] = Combine(a, b);
    records[i].last_merged_batch = summary.batch;
    MergedComponent mc;
    mc.model_index = p.existing;
    mc.batch_index = p.batch;
    mc.kl_forward = p.kl_forward;
    mc.kl_backward = p.kl_backward;
    mc.n_before = a.n;
    mc.n_batch = b.n;
    mc.a_reestimated = options.reestimate_merged;
    summary.merged.push_back(mc);
  }
  for (int j = 0; j < kb; ++j) {
    if (match.batch_to_existing[static_cast<size_t>(j)] != -1) continue;
    AddedComponent ac;
    ac.model_index = static_cast<int>(records.size());
    ac.batch_index = j;
    ac.n = batch_records[static_cast<size_t>(j)].n;
    ac.nearest_kl = kInf;
    for (int i = 0; i < k0; ++i) {
      if (score(i, j) < ac.nearest_kl) {
        ac.nearest_kl = score(i, j);
        ac.nearest_existing = i;
      }
    }
    if (ac.nearest_existing < 0) {
      ac.reason = "the model has no component to merge with";
    } else if (ac.nearest_kl >= options.tau) {
      ac.reason = "no existing component within tau = " + FormatNumber(options.tau) + " (nearest " +
                  std::to_string(ac.nearest_existing) + ": KL " + FormatNumber(ac.nearest_kl) + ")";
    } else {
      ac.reason = "every existing component within tau = " + FormatNumber(options.tau) +
                  " was matched to a closer batch component (nearest " +
                  std::to_string(ac.nearest_existing) + ": KL " + FormatNumber(ac.nearest_kl) + ")";
    }
    mix.means.push_back(new_mix.means[static_cast<size_t>(j)]);
    mix.covariances.push_back(new_mix.covariances[static_cast<size_t>(j)]);
    records.push_back(batch_records[static_cast<size_t>(j)]);
    summary.added.push_back(ac);
  }
  for (int i = 0; i < k0; ++i) {
    if (match.existing_to_batch[static_cast<size_t>(i)] != -1) continue;
    KeptComponent kc;
    kc.model_index = i;
    kc.nearest_kl = kInf;
    for (int j = 0; j < kb; ++j) {
      if (score(i, j) < kc.nearest_kl) {
        kc.nearest_kl = score(i, j);
        kc.nearest_batch = j;
      }
    }
    kc.reason =
        kc.nearest_kl >= options.tau
            ? "no batch component within tau = " + FormatNumber(options.tau) + " (nearest " +
                  std::to_string(kc.nearest_batch) + ": KL " + FormatNumber(kc.nearest_kl) + ")"
            : "every batch component within tau = " + FormatNumber(options.tau) +
                  " was matched to a closer existing component (nearest " +
                  std::to_string(kc.nearest_batch) + ": KL " + FormatNumber(kc.nearest_kl) + ")";
    summary.kept.push_back(kc);
  }
  mix.priors = PriorsFromCounts(records);
  int k1 = static_cast<int>(records.size());
  const auto t2 = Clock::now();
  summary.seconds_match = SecondsBetween(t1, t2);

  // 4. Consolidation: components of the updated model that one Gaussian explains better than
  //    two (NIW Bayes factor > 1) and that move the same way are merged. A merge of components
  //    that all have an A_k gets the A fitted to what theirs predict; one with a new component
  //    is solved with the new ones in step 5.
  LpvDsParameters& params = next.model.params;
  params.a.resize(static_cast<size_t>(k1), Eigen::MatrixXd::Zero(m, m));
  params.b.resize(static_cast<size_t>(k1), Eigen::VectorXd::Zero(m));
  std::vector<bool> free(static_cast<size_t>(k1), false);
  for (int k = k0; k < k1; ++k) free[static_cast<size_t>(k)] = true;
  if (options.reestimate_merged) {
    for (const ComponentMatch& p : match.pairs) free[static_cast<size_t>(p.existing)] = true;
  }
  // With a sample of the history: every A_k, on the batch and the history together.
  const bool refresh = !options.history.empty();
  if (refresh) std::fill(free.begin(), free.end(), true);
  if (options.consolidate && k1 > 1) {
    summary.consolidated =
        Consolidate(params, next.components, free, summary.batch, options.optimize);
    k1 = static_cast<int>(next.components.size());
  }
  const auto t3 = Clock::now();
  summary.seconds_consolidate = SecondsBetween(t2, t3);

  // 5. A_k of the added, the consolidated-with-added (and, as an option, the merged)
  //    components: O1, or O3 with the model's P, on the batch data with every other component
  //    held fixed.
  const bool any_free = std::find(free.begin(), free.end(), true) != free.end();
  if (any_free) {
    PointSet solved_on;
    if (refresh) {
      const Demonstrations mine = aligned.Subsample(options.subsample);
      const Demonstrations history =
          (options.align_endpoints ? options.history.AlignEndpoints(old.attractor)
                                   : options.history)
              .Subsample(options.subsample);
      std::vector<Trajectory> both(mine.trajectories().begin(), mine.trajectories().end());
      both.insert(both.end(), history.trajectories().begin(), history.trajectories().end());
      for (size_t i = 0; i < both.size(); ++i) both[i].id = static_cast<int>(i);
      solved_on = Flatten(Demonstrations(std::move(both)));
    }
    const OptimizeResult opt =
        SolveFree(params, free, refresh ? solved_on : points, options.optimize, old);
    summary.optimize = opt.summary;
    summary.optimized = true;
    summary.seconds_optimize = SecondsBetween(t3, Clock::now());
    if (opt.summary.termination == OptimizeTermination::kFailed) {
      summary.termination = UpdateTermination::kFailed;
      summary.message = "batch " + std::to_string(summary.batch) +
                        ": the A_k solve failed: " + opt.summary.message;
      return Unchanged(state, std::move(summary), t0);
    }
    for (int k = 0; k < k1; ++k) {
      const auto sk = static_cast<size_t>(k);
      if (!free[sk]) continue;  // fixed: exactly their A_k and b_k
      params.a[sk] = opt.parameters.a[sk];
      params.b[sk] = -(params.a[sk] * old.attractor);
    }
  }

  // 6. Verify: never return an unstable model as an update.
  summary.stability = CheckStability(params);
  summary.stable = summary.stability.stable;
  if (!summary.stable) {
    summary.termination = UpdateTermination::kUnstable;
    summary.message =
        "batch " + std::to_string(summary.batch) +
        ": the updated model failed the stability check: " + summary.stability.message;
    UpdateResult result = Unchanged(state, std::move(summary), t0);
    result.rejected = std::move(params);
    return result;
  }
  next.batches_seen = state.batches_seen + 1;
  next.model.metadata.n_points = static_cast<std::uint64_t>(std::llround(next.total_points()));
  // Fitted points add up along the lineage (unknown stays unknown: an older parent file).
  if (state.model.metadata.n_points_fitted) {
    next.model.metadata.n_points_fitted =
        *state.model.metadata.n_points_fitted + static_cast<std::uint64_t>(summary.n_points);
  }
  // No training metrics for an update; the data's scale (extent and the reproductions' stop
  // tolerance) is the first fit's, which controllers default to.
  TrainingMetrics scale;
  scale.extent = state.model.metadata.metrics.extent;
  scale.tolerance = state.model.metadata.metrics.tolerance;
  next.model.metadata.metrics = scale;

  summary.termination = UpdateTermination::kUpdated;
  summary.k_after = k1;
  summary.seconds_total = SecondsBetween(t0, Clock::now());
  summary.message =
      "batch " + std::to_string(summary.batch) + ": K " + std::to_string(k0) + " -> " +
      std::to_string(k1) + " (batch K " + std::to_string(kb) + ": " +
      std::to_string(summary.merged.size()) + " merged, " + std::to_string(summary.added.size()) +
      " added; " + std::to_string(summary.kept.size()) + " kept; " +
      std::to_string(summary.consolidated.size()) + " consolidated), stable, worst eigenvalue " +
      FormatNumber(summary.stability.worst) + " (margin " + FormatNumber(old.stability_margin) +
      ")";
  return UpdateResult{std::move(next), std::move(summary), std::nullopt};
}

}  // namespace
}  // namespace attractor::core
