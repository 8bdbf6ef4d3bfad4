#pragma once
/// @file incremental.hpp
/// Incremental learning of an LPV-DS from batches of demonstrations (paper section 5 and
/// appendix F, ALGORITHM.md section 7). A LearnerState holds a model and, per component, the
/// sufficient statistics of the points behind it and where it came from. Update learns from one
/// new batch only, so its cost does not depend on how many batches came before:
///
///  1. the batch is checked (dimension, attractor within tolerance) and aligned to x*;
///  2. a PC-GMM is fitted to the batch alone, at the model's data-budget spacing;
///  3. each batch component is compared with each existing one by KL divergence in both
///     directions; a pair is the same component when min(KL(old || new), KL(new || old)) < tau.
///     Pairs are matched one-to-one, greedily from the smallest divergence up (MatchComponents);
///  4. matched pairs are merged by moment matching with the counts as weights (their sufficient
///     statistics are combined exactly); unmatched batch components are appended; priors are
///     counts / total count;
///  5. consolidation (UpdateOptions::consolidate): components of the merged model that one
///     Gaussian explains better than two and that move the same way are merged;
///  6. the A_k of the appended components (and of consolidated components that hold one) come
///     from O1 on the batch data, with gamma from the final mixture and every other A_k fixed. A
///     P-QLF model (O2/O3) keeps its P and the new A_k are constrained by A_k^T P + P A_k <= -eps I
///     with that same P (O3 with a known P), so the whole model keeps one Lyapunov function. Merged
///     components keep their A_k unless UpdateOptions::reestimate_merged;
///  7. the result is checked (CheckStability); only a stable model is returned as an update.
///
/// Every A_k satisfies the same condition with the same x* and the gammas are convex weights,
/// so the updated DS is globally asymptotically stable (paper theorem 1); step 7 verifies it.
///
/// Thread safety: all functions are reentrant; LearnerState is plain data.

#include <Eigen/Core>
#include <cstdint>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "attractor/learning/clustering.hpp"
#include "attractor/learning/optimize.hpp"
#include "attractor/learning/pipeline.hpp"
#include "attractor/learning/stop.hpp"
#include "attractor/model/demonstrations.hpp"
#include "attractor/model/lpvds.hpp"
#include "attractor/model/model_io.hpp"

namespace attractor::core {

/// Sufficient statistics and provenance of one component of a learner's mixture.
struct ComponentRecord {
  /// Points behind the component, > 0. Not necessarily an integer: a state rebuilt from a model
  /// file takes n_k = prior_k * n_points.
  double n = 0.0;
  /// Mean of those points, size M [position units].
  Eigen::VectorXd mean;
  /// Scatter sum (x - mean)(x - mean)^T of those points, M x M, symmetric positive semidefinite.
  Eigen::MatrixXd scatter;
  /// Sum of the unit velocities v/|v| of those points (directionless ones skipped), size M: the
  /// component's mean direction of motion, which the consolidation compares. A state rebuilt
  /// from a model file takes n_k times the unit vector of A_k (mu_k - x*).
  Eigen::VectorXd direction;
  /// The batch that created the component: 0 is the initial fit, b the b-th update.
  std::int64_t created_batch = 0;
  /// The last batch merged into the component, -1 when none was.
  std::int64_t last_merged_batch = -1;

  bool operator==(const ComponentRecord&) const = default;
};

/// Everything Update needs to learn from the next batch: the model and one record per component.
/// Invariants (Validate): model valid and stable; components.size() == K; priors = n_k / sum n
/// (relative error <= 1e-9); batches are numbered 0 .. batches_seen - 1.
struct LearnerState {
  ModelFile model;
  /// One record per component of model.params, in the same order.
  std::vector<ComponentRecord> components;
  /// Batches learned from so far, the initial fit included (>= 1). The next batch is number
  /// batches_seen.
  std::int64_t batches_seen = 1;
  /// The full fit this state descends from (the first fit, a refit or a consolidation): its K
  /// (>= 1) and its training e_dot (unset when not computed). batches_seen - 1 updates have
  /// followed it. What ConsolidationReason measures drift against.
  int fit_k = 1;
  std::optional<double> fit_e_dot;

  int size() const { return model.params.size(); }
  int dim() const { return model.params.dim(); }
  /// sum_k n_k.
  double total_points() const;

  /// @throws InvalidArgument naming the field, the value and the rule (the model's own checks
  /// are ValidateModel's, reported with the source "LearnerState.model").
  void Validate() const;
};

/// The learner state of a model learned offline (batch 0). Component k gets n_k = prior_k *
/// n_points, mean mu_k and scatter max(n_k - 1, 0) Sigma_k: exactly the statistics of the points
/// behind a component whose covariance is the empirical one (FinalizeOptions' kEmpirical, the
/// default), up to the covariance floors. n_points is the number of points the fit clustered
/// (FitSummary::n_points, ModelMetadata::n_points).
/// @throws InvalidArgument for an invalid or unstable model or n_points < K (fewer than one
/// point per component).
LearnerState StartLearner(const ModelFile& model, double n_points);

/// The learner state of FitModel's result (ModelFileFromFit, and the statistics as
/// StartLearner(model, n_points_clustered) rebuilds them, with each component's direction summed
/// exactly over the points the fit clustered). @throws InvalidArgument unless fit is stable.
LearnerState StartLearner(const FitResult& fit, const FitOptions& options);

/// One matched pair of MatchComponents.
struct ComponentMatch {
  int existing = 0;          ///< Index in the existing mixture.
  int batch = 0;             ///< Index in the batch mixture.
  double kl_forward = 0.0;   ///< KL(existing || batch) [nats].
  double kl_backward = 0.0;  ///< KL(batch || existing) [nats].
  double score() const { return kl_forward < kl_backward ? kl_forward : kl_backward; }
};

/// The one-to-one matching of a batch mixture against the existing one.
struct ComponentMatching {
  /// KL(existing_i || batch_j) and KL(batch_j || existing_i), K_existing x K_batch.
  Eigen::MatrixXd kl_forward;
  Eigen::MatrixXd kl_backward;
  /// Accepted pairs in the order they were accepted (increasing score). Each existing and each
  /// batch index appears at most once; every score is < tau.
  std::vector<ComponentMatch> pairs;
  /// Per batch component: the index of the existing component it merges with, or -1.
  std::vector<int> batch_to_existing;
  /// Per existing component: the batch component merged into it, or -1.
  std::vector<int> existing_to_batch;
};

/// Matches components one-to-one: every pair (i, j) with min(KL(existing_i || batch_j),
/// KL(batch_j || existing_i)) < tau is a candidate; candidates are taken in increasing order of
/// that score (ties by existing index, then batch index) and accepted when neither side is taken.
/// Greedy rather than an assignment that minimizes the total divergence (Hungarian): a pair below
/// tau is the same component by the paper's criterion, and the closest such pairs are the most
/// certain; an optimal assignment may give up the closest pair to fit in a second, weaker one.
/// @throws InvalidArgument for tau <= 0 or not finite, or mixtures of different dimensions.
ComponentMatching MatchComponents(const Mixture& existing, const Mixture& batch, double tau);

struct UpdateOptions {
  /// KL threshold [nats]: a batch component and an existing one are the same component when
  /// either divergence is below tau (the paper's default is 1). > 0.
  double tau = 1.0;
  /// Re-estimate the A_k of merged components too (O1/O3 on the batch data, every other
  /// component fixed). Off keeps them, as the paper's reference does.
  bool reestimate_merged = false;
  /// A sample of the skill's earlier demonstrations (bounded by the caller: the daemon takes a
  /// few stored batches spread over the history). Non-empty: after the merge every A_k is solved
  /// again (O1, or O3 with the model's P) on the batch and these together, so that the DS fits
  /// the merged mixture where the old data lies too; components whose gamma moved keep
  /// following their data. Empty: the paper's update (only the new components' A_k, on the
  /// batch). Must have the model's dimension.
  Demonstrations history;
  /// Consolidation after the merge: the updated model's components are agglomerated while
  /// some pair is better explained by one Gaussian than by two (NIW marginal likelihood of the
  /// union over the product, computed exactly from the records, with the NIW prior a refit on
  /// all the data would use) and the two move the same way (their mean directions of motion,
  /// ComponentRecord::direction, within 90 degrees). A merged component whose parts all have an
  /// A_k gets the A that best reproduces what theirs predict over their points, under the
  /// model's condition; one that holds a new component is solved with the new ones on the
  /// batch. Without it a one-demo batch, cut into segments elsewhere than the model's, adds most
  /// of its components: K grew to 23.6 after 7 one-demo LASA batches against 6.8 for a refit;
  /// with it 7.3.
  bool consolidate = true;
  /// Clustering of the batch (method, data budget, seed). Unless clustering.budget.spacing is
  /// set, the batch is clustered at the spacing recorded in the model
  /// (ModelMetadata::clustering_spacing), so every batch of a skill gets the same resolution.
  ClusteringOptions clustering;
  /// Learn from every subsample-th sample (and the last) of each demonstration. >= 1.
  int subsample = 1;
  /// Largest accepted distance between the batch's attractor (the mean of its final points) and
  /// the model's x*, as a fraction of the diagonal of the batch's bounding box. In (0, 1].
  double attractor_tolerance = 0.02;
  /// Translate each demonstration of the batch so that it ends exactly at the model's x*.
  bool align_endpoints = true;
  /// Solver settings of the A_k problem (solver, ridge, repair tolerance). The variant and the
  /// margin are the model's: O1 for a QLF model, O3 with the model's P for a P-QLF model, and
  /// the model's stability_margin; the fields variant, stability_margin and
  /// relative_stability_margin here are ignored.
  OptimizeOptions optimize;
  /// @throws InvalidArgument naming the field, the value and the rule.
  /// Stops the update early (a raised flag, a time budget): it then fails, leaving the state
  /// unchanged, with UpdateSummary::stopped set. Default: never.
  StopToken stop;
  /// Told of the progress of the batch's clustering and the solver (stop.hpp). Default: none.
  ProgressFn progress;
  void Validate() const;
};

enum class UpdateTermination {
  kUpdated,   ///< A new, verified stable state (it may differ from the old only in statistics).
  kUnstable,  ///< The updated model failed the stability check; the old state is returned.
  kFailed,    ///< Clustering or the A_k solve failed; the old state is returned.
};
/// "updated", "unstable", "failed".
std::string_view ToString(UpdateTermination termination);

/// A batch component merged into an existing one.
struct MergedComponent {
  int model_index = 0;       ///< Index in the old and in the new model (merging keeps the index).
  int batch_index = 0;       ///< Index in the batch's PC-GMM.
  double kl_forward = 0.0;   ///< KL(old || batch) [nats].
  double kl_backward = 0.0;  ///< KL(batch || old) [nats].
  double n_before = 0.0;     ///< Points behind the old component.
  double n_batch = 0.0;      ///< Points behind the batch component.
  bool a_reestimated = false;
};

/// A batch component appended to the model.
struct AddedComponent {
  int model_index = 0;  ///< Index in the new model (>= K_before).
  int batch_index = 0;  ///< Index in the batch's PC-GMM.
  double n = 0.0;       ///< Points behind it.
  /// The existing component with the smallest min(KL) and that divergence (-1 and +inf for an
  /// empty model).
  int nearest_existing = -1;
  double nearest_kl = 0.0;
  std::string reason;  ///< E.g. "no existing component within tau = 1 (nearest 3: KL 4.2)".
};

/// Two components merged by the consolidation (UpdateOptions::consolidate), in the order done.
struct ConsolidatedComponent {
  int kept = 0;     ///< Index, in the model at that step, of the component that absorbed the other.
  int removed = 0;  ///< Index of the absorbed one (> kept; later indices shift down by one).
  /// Index of the merged component in the returned model.
  int result_index = 0;
  /// log p(union) - log p(kept) - log p(removed), NIW marginal likelihoods [nats], > 0.
  double log_bayes_factor = 0.0;
  /// Cosine of the angle between the two components' velocities at their means, > 0.
  double cosine = 0.0;
  double n_kept = 0.0;  ///< Points behind each before the merge.
  double n_removed = 0.0;
  /// How the merged component's A_k was found, recorded on every merge into it: from the batch
  /// solve (it holds a component new in this batch, or one re-estimated), else fitted to what
  /// its parts' A_k predict over their points (a_fitted; false: that solve failed and it is
  /// their count-weighted mean, also stable).
  bool a_from_batch = false;
  bool a_fitted = false;
};

/// An existing component that no batch component merged into.
struct KeptComponent {
  int model_index = 0;
  /// The batch component with the smallest min(KL) and that divergence.
  int nearest_batch = -1;
  double nearest_kl = 0.0;
  std::string reason;
};

struct UpdateSummary {
  UpdateTermination termination = UpdateTermination::kFailed;
  std::string message;
  /// Why the update was stopped early (StopToken::reason()), "" when it ran to its end.
  std::string stopped;
  /// The number of this batch (the old state's batches_seen).
  std::int64_t batch = 0;
  int k_before = 0;  ///< Components of the old model.
  int k_batch = 0;   ///< Components of the batch's PC-GMM.
  int k_after = 0;   ///< Components of the new model (k_before when not kUpdated).
  std::vector<MergedComponent> merged;
  std::vector<AddedComponent> added;
  std::vector<KeptComponent> kept;
  /// The full divergence matrices (K_before x K_batch) behind the decisions.
  ComponentMatching matching;
  int n_demos = 0;
  int n_points = 0;            ///< Batch points fitted (after sub-sampling).
  int n_points_clustered = 0;  ///< Batch points clustered (the data budget's).
  /// How much the batch (aligned as it is learned) looks like the old model's motion, before it
  /// is learned; ResemblanceWarnings(resemblance) says when it looks like another.
  BatchResemblance resemblance;
  /// ||batch attractor - x*|| and the largest accepted value [position units].
  double attractor_offset = 0.0;
  double attractor_limit = 0.0;
  /// Whether an A_k solve ran (false when every batch component merged and nothing is
  /// re-estimated: the A_k are unchanged).
  bool optimized = false;
  /// The consolidation's merges, in order (indices of merged/added/kept above are those of the
  /// model before it).
  std::vector<ConsolidatedComponent> consolidated;
  /// The stability check of the new model (when clustering and the solve succeeded).
  bool stable = false;
  StabilityReport stability;
  ClusterSummary cluster;
  OptimizeSummary optimize;
  double seconds_cluster = 0.0;      ///< PC-GMM on the batch.
  double seconds_match = 0.0;        ///< KL matrices, matching, merging.
  double seconds_consolidate = 0.0;  ///< The consolidation (with its A fits).
  double seconds_optimize = 0.0;     ///< The A_k solve.
  double seconds_total = 0.0;
};

struct UpdateResult {
  /// The new state when summary.termination == kUpdated, else the old state unchanged.
  LearnerState state;
  UpdateSummary summary;
  /// kUnstable only: the updated parameters that failed the stability check, for inspection
  /// (the daemon stores them as a failed version). Never publish them.
  std::optional<LpvDsParameters> rejected;
};

/// Learns from one new batch (file comment). Only the batch's points are touched: the old data
/// is represented by the state's statistics alone. New model: old components first (merged ones
/// moved by moment matching, the others exactly unchanged), then the added ones; metadata as the
/// old model's except n_points (the total count) and metrics (cleared: they described the old
/// model). Deterministic given options.pcgmm.seed.
/// @throws InvalidArgument for invalid options or state, an empty batch, a batch of another
/// dimension, a batch whose attractor is farther than the tolerance from x*, or batch data the
/// solver cannot use (all velocities zero). Expected outcomes (no stable model, a failed solve)
/// are in the summary.
UpdateResult Update(const LearnerState& state, const Demonstrations& batch,
                    const UpdateOptions& options = {});

/// What an update's user needs to know (FitWarning): a batch that looks like another motion
/// (ResemblanceWarnings), and when the A_k solve ran, its caps and the clustering's (SolveWarnings;
/// `clustering` gives the caps).
std::vector<FitWarning> UpdateWarnings(const UpdateSummary& summary,
                                       const ClusteringOptions& clustering);

// ---- Consolidation: bounding the drift of a long chain of updates ----

/// A chain of updates learns each batch against the model it meets, never against the whole
/// history, and drifts from what a full fit on the same demonstrations would learn: components
/// pile up (K grows) and the fit to older motions loosens. The remedy is a consolidation: a full
/// fit on every demonstration kept (through the data budget, so its cost is bounded whatever the
/// history), which becomes the next version and the new baseline. This policy says when.
/// Each threshold is measured against the last full fit (LearnerState::fit_k, fit_e_dot); 0
/// turns it off.
struct ConsolidationPolicy {
  /// After this many updates since the last full fit (LearnerState::batches_seen - 1). >= 0.
  int every_updates = 25;
  /// When K exceeds this many times the last full fit's K, and by at least 2 components.
  /// 0 or > 1.
  double max_k_ratio = 1.2;
  /// When the chain's e_dot on its history (the daemon: the model after the update on the
  /// sample of stored batches the update used, UpdateOptions::history) exceeds this many times
  /// the last full fit's training e_dot (when that is known). 0 or > 1.
  double max_e_dot_ratio = 1.2;
  /// The two ratios are looked at from this many updates since the last full fit on (a chain
  /// of one or two updates is consolidated by the count alone). >= 1.
  int min_updates = 3;

  bool enabled() const { return every_updates > 0 || max_k_ratio > 0.0 || max_e_dot_ratio > 0.0; }
  /// @throws InvalidArgument naming the field, the value and the rule.
  void Validate() const;
};

/// Why `state` is due for a consolidation under `policy`, in words ("K 9 > 1.2 x 6 of the last
/// full fit"), or "" when it is not. `e_dot`: the chain's e_dot on its history, when known.
/// @throws InvalidArgument for an invalid policy.
std::string ConsolidationReason(const LearnerState& state, const ConsolidationPolicy& policy,
                                std::optional<double> e_dot = std::nullopt);

/// The e_dot of the state's model on `history` (aligned to its x*): the mean over the
/// trajectories of each one's e_dot (ComputeVelocityErrors). ConsolidationReason's `e_dot`.
/// 0 for an empty history. @throws InvalidArgument for another dimension.
double HistoryEdot(const LearnerState& state, const Demonstrations& history);

/// The consolidation of `state` from `demonstrations` (every demonstration the skill keeps, the
/// state's own history): a full fit (FitModel) with `options`, in the state's own Lyapunov
/// variant (a P-QLF model is refitted with O3, a QLF model with options' O1 or O3 as given).
/// Start the next state with StartLearner(result, options) when it is stable.
/// @throws InvalidArgument for demonstrations of another dimension than the state's.
FitResult Consolidate(const LearnerState& state, const Demonstrations& demonstrations,
                      FitOptions options);

// ---- Storage (Protobuf message attractor.v1.LearnerState, core/model/proto/attractor.proto) ----

/// The LearnerState.format_version this code writes and the newest it reads.
inline constexpr std::uint32_t kLearnerStateFormatVersion = 2;

/// Binary Protobuf encoding. @throws InvalidArgument when the state breaks a rule
/// (LearnerState::Validate).
std::string SerializeLearnerState(const LearnerState& state);
/// Reads a binary state and validates it (LearnerState::Validate; the model must be stable, so
/// options.require_stable does not apply, only options.max_bytes).
/// @throws DataError(source, 0, 0, what) naming the field, the value and the rule.
LearnerState ParseLearnerState(std::string_view bytes, const LoadOptions& options = {},
                               const std::string& source = "<binary learner state>");
/// Protobuf JSON encoding (indented, .proto field names). @throws InvalidArgument likewise.
std::string LearnerStateToJson(const LearnerState& state);
/// Reads a JSON state; unknown fields are errors. @throws DataError.
LearnerState LearnerStateFromJson(std::string_view json, const LoadOptions& options = {},
                                  const std::string& source = "<json learner state>");
/// Files: binary for .pb/.bin, JSON for .json, written via a temporary file renamed into place.
/// @throws InvalidArgument for another extension or an invalid state; Error when writing fails.
void SaveLearnerState(const LearnerState& state, const std::string& path);
/// @throws InvalidArgument for an unknown extension; DataError(path, 0, 0, ...) otherwise.
LearnerState LoadLearnerState(const std::string& path, const LoadOptions& options = {});

/// Reads either a learner state file or a model file (LoadModel), telling them apart by content;
/// a model becomes StartLearner(model, metadata.n_points). This is what `attractorctl update`
/// reads, so that a model from `attractorctl fit` can be updated directly (its statistics are
/// then rebuilt from the priors, as StartLearner documents).
/// @throws InvalidArgument for an unknown extension; DataError(path, 0, 0, ...) for an invalid
/// file of either kind, or a model without n_points.
LearnerState LoadLearner(const std::string& path, const LoadOptions& options = {});

}  // namespace attractor::core
