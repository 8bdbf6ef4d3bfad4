#pragma once
/// @file clustering.hpp
/// Gaussian mixtures fitted to trajectory data: the PC-GMM of the paper (collapsed Gibbs
/// sampling of the xi-similarity dependent CRP, section 2 and appendix D) and two baselines,
/// EM with BIC model selection and a CRP-GMM (Dirichlet-process mixture). All three take a
/// PointSet and an options struct and return a ClusterResult.
///
/// Cluster() is the entry point that every learner uses (attractorctl cluster / fit / update,
/// the daemon): it applies the data budget (DataBudgetOptions), runs the chosen method on the
/// points kept, and labels every input point. With the budget, K is a property of the motion,
/// not of the sampling rate.

#include <cstdint>
#include <string>
#include <string_view>
#include <vector>

#include "attractor/learning/similarity.hpp"
#include "attractor/model/demonstrations.hpp"
#include "attractor/model/kinds.hpp"
#include "attractor/model/mixture.hpp"

namespace attractor::core {

/// How the final Gaussians are computed from the points of each cluster.
enum class CovarianceEstimate {
  kEmpirical,      ///< sample mean and covariance of the cluster's points
  kPosteriorMean,  ///< NIW posterior mean of mu and Sigma (deterministic)
};

/// Turning a partition into a mixture (shared by the samplers).
struct FinalizeOptions {
  CovarianceEstimate covariance = CovarianceEstimate::kEmpirical;
  /// Clusters with fewer points are dropped and their points reassigned to the most probable
  /// remaining component. >= 1.
  int min_cluster_size = 3;
  /// Eigenvalue floor of each covariance: smallest/largest >= min_eigen_ratio. In [0, 1].
  double min_eigen_ratio = 0.0;
  /// Absolute eigenvalue floor as a fraction of the data's mean variance. >= 0.
  double min_eigen_relative = 1e-6;
  void Validate() const;
};

struct PcgmmOptions {
  /// Concentration: prior weight of a self-link (paper eq. 5). > 0.
  double alpha = 2.0;
  /// NIW prior: mu0 = data mean, Lambda0 = diag(cov(X)) * lambda0_scale. > 0.
  double kappa0 = 1.0;
  /// NIW degrees of freedom; 0 means M (the reference default). Else > M - 1.
  double nu0 = 0.0;
  double lambda0_scale = 1.0;
  /// Gibbs sweeps over all points. >= 1.
  int sweeps = 50;
  /// Initial links.
  enum class Init {
    kSelf,       ///< every point alone (N tables; the reference)
    kSuccessor,  ///< each point linked to its successor in its trajectory
    kNearest,    ///< each point linked to its most similar neighbour
  };
  Init init = Init::kSuccessor;
  /// Dense N x N similarity (the exact reference) or the sparse neighbour list.
  bool sparse = true;
  SimilarityOptions similarity;
  FinalizeOptions finalize;
  std::uint64_t seed = 1;
  void Validate() const;
};

struct EmOptions {
  /// Model selection over K = k_min..k_max by BIC. 1 <= k_min <= k_max.
  int k_min = 1;
  int k_max = 15;
  /// Restarts per K (k-means++ initialisation each); the best log-likelihood is kept. >= 1.
  int restarts = 3;
  int max_iterations = 300;  ///< >= 1
  double tolerance = 1e-6;   ///< relative log-likelihood change for convergence, > 0
  /// Added to every covariance's diagonal, relative to the data's mean variance. >= 0.
  double regularization = 1e-6;
  std::uint64_t seed = 1;
  void Validate() const;
};

struct CrpOptions {
  double alpha = 1.0;  ///< CRP concentration, > 0
  double kappa0 = 1.0;
  double nu0 = 0.0;  ///< 0 means M
  double lambda0_scale = 1.0;
  int sweeps = 50;  ///< >= 1
  FinalizeOptions finalize;
  std::uint64_t seed = 1;
  void Validate() const;
};

/// The data budget: which points the clustering sees. Bayesian non-parametric mixtures find
/// more components the more points they are given (the same motion at 500 Hz would get five
/// times the components of 100 Hz), so each demonstration is thinned to a spacing derived from
/// the data before clustering: a sample is kept when it lies at least `spacing` from the last
/// kept sample of its trajectory (the first and last samples are always kept). This is a
/// distance, not an arc length, so sensor noise while standing still adds no points. The
/// optimizer (O1/O3) still fits every point.
struct DataBudgetOptions {
  /// The spacing as a fraction of the diagonal of the points' bounding box (unit-free: the
  /// same motion in mm or in m, at any rate, gets the same points). 0 keeps every point (no
  /// budget). In [0, 0.5].
  double relative_spacing = 0.015;
  /// If > 0, the spacing in position units; it overrides relative_spacing. An incremental
  /// update clusters at the spacing its model was fitted with (ModelMetadata). >= 0.
  double spacing = 0.0;
  /// At most this many points are clustered: when the spacing keeps more, it is widened until
  /// they fit (reported in ClusterSummary::budget_capped). Bounds the sampler's time and memory
  /// whatever the batch. >= 2.
  int max_points = 4000;
  /// @throws InvalidArgument naming the field, the value and the rule.
  void Validate() const;
};

/// The points kept by the budget.
struct BudgetedPoints {
  std::vector<int> kept;  ///< Increasing indices into the input points.
  double spacing = 0.0;   ///< The spacing used [position units]; 0 = every point kept.
  bool capped = false;    ///< The spacing was widened to fit max_points.
};

/// Applies the data budget. Trajectories are the runs of consecutive points with the same
/// `demo` and increasing `sample` (the whole set is one run when demo/sample are empty).
/// @throws InvalidArgument for invalid options or points (ValidatePoints).
BudgetedPoints ApplyDataBudget(const PointSet& points, const DataBudgetOptions& options);

/// The columns `indices` of a point set (positions, velocities, demo and sample ids).
PointSet SelectPoints(const PointSet& points, const std::vector<int>& indices);

enum class ClusterTermination {
  kCompleted,      ///< ran the requested sweeps / EM converged
  kMaxIterations,  ///< EM stopped at max_iterations without converging
  kFailed,         ///< no usable mixture (see message)
};

struct ClusterSummary {
  ClusterTermination termination = ClusterTermination::kFailed;
  std::string message;
  ClusterMethod method = ClusterMethod::kPcgmm;
  int K = 0;
  int n_points = 0;
  int dim = 0;
  /// Sweeps run (samplers) or EM iterations of the selected model.
  int iterations = 0;
  /// Index of the MAP sweep (samplers), -1 otherwise.
  int map_iteration = -1;
  /// Log posterior after each sweep (samplers) / log-likelihood per iteration (EM).
  std::vector<double> log_posterior;
  /// Log posterior of the returned partition (samplers) / log-likelihood (EM).
  double log_posterior_map = 0.0;
  /// EM: BIC for each K tried (index 0 is k_min).
  std::vector<double> bic;
  /// PC-GMM: the length scale l used and the mean number of neighbours per point.
  double length_scale = 0.0;
  double mean_neighbors = 0.0;
  /// PC-GMM: mean number of points visited by the split search per point move.
  double split_visits_per_point = 0.0;
  /// Clusters dropped as smaller than min_cluster_size.
  int dropped_clusters = 0;
  /// Cluster(): the points given and the data budget's spacing [position units] (0 = none)
  /// and whether max_points widened it; n_points counts the points clustered.
  int n_input_points = 0;
  double budget_spacing = 0.0;
  bool budget_capped = false;
  double seconds_similarity = 0.0;  ///< length scale + similarity (PC-GMM)
  double seconds_sampler = 0.0;     ///< Gibbs sweeps (samplers) / EM iterations
  double seconds_finalize = 0.0;    ///< partition -> mixture
  double seconds_total = 0.0;
};

struct ClusterResult {
  Mixture mixture;
  /// N: component index of each point in `mixture` (after dropping small clusters). From
  /// Cluster(), N is the number of input points: a point the budget left out takes the label
  /// of the nearer (in position) of the kept samples before and after it in its trajectory.
  std::vector<int> labels;
  /// Cluster(): the indices of the points clustered (the budget's), increasing; the mixture's
  /// priors, means and covariances are those points' own. Empty from the Fit* functions (all).
  std::vector<int> clustered;
  ClusterSummary summary;
};

/// Every clustering option, as the command line (`cluster`, `fit`, `update`) and the daemon's
/// `learning.clustering` take them.
struct ClusteringOptions {
  ClusterMethod method = ClusterMethod::kPcgmm;
  DataBudgetOptions budget;
  PcgmmOptions pcgmm;
  EmOptions em;
  CrpOptions crp;
  /// Seed of the method (overrides the per-method options' seeds).
  std::uint64_t seed = 1;
  /// Validates the budget and the chosen method's options.
  /// @throws InvalidArgument naming the field, the value and the rule.
  void Validate() const;
};

/// Applies the data budget, then clusters the points kept with the chosen method and labels
/// every input point (ClusterResult). @throws InvalidArgument for invalid options or points.
ClusterResult Cluster(const PointSet& points, const ClusteringOptions& options);

/// PC-GMM. @throws InvalidArgument for invalid options or points (N < 2, non-finite).
ClusterResult FitPcgmm(const PointSet& points, const PcgmmOptions& options = {});
/// EM-GMM with BIC. @throws InvalidArgument likewise.
ClusterResult FitEmGmm(const PointSet& points, const EmOptions& options = {});
/// CRP-GMM (collapsed Gibbs on table labels, NIW). @throws InvalidArgument likewise.
ClusterResult FitCrpGmm(const PointSet& points, const CrpOptions& options = {});

/// Builds the mixture for a partition: labels[n] in [0, #clusters) or any non-negative ids.
/// Priors are counts / N (the points actually clustered). Drops small clusters and reassigns
/// their points (FinalizeOptions). The returned labels index the returned mixture.
/// `niw` may be null unless options.covariance is kPosteriorMean.
struct NiwPrior;
ClusterResult MixtureFromLabels(const PointSet& points, const std::vector<int>& labels,
                                const FinalizeOptions& options, const NiwPrior* niw = nullptr);

/// Physical consistency of a mixture on trajectory data: every point with a direction is given
/// to the component most responsible for it, and the mean resultant length of the unit
/// velocities of each component's points is averaged, weighted by points:
/// (1 / N') sum_k |sum_{i in k} v_i / |v_i||, over the N' points with a nonzero velocity. 1 when
/// the points of every component move the same way; near 0 for components that mix opposing
/// motions. @throws InvalidArgument for sizes that disagree or an invalid mixture.
double MeanResultantLength(const Mixture& mixture, const PointSet& points);

/// Checks that a point set is usable for clustering (N >= 2, sizes agree, finite).
/// @throws InvalidArgument naming the field.
void ValidatePoints(const PointSet& points);

}  // namespace attractor::core
