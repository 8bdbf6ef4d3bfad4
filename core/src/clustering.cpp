// Shared parts of the clustering methods: names, option checks, and partition -> mixture.
#include "attractor/core/clustering.hpp"

#include <Eigen/Eigenvalues>
#include <algorithm>
#include <cmath>
#include <limits>
#include <map>
#include <string>

#include "attractor/core/error.hpp"
#include "attractor/core/gaussian.hpp"

namespace attractor::core {

std::string_view ToString(ClusterMethod method) {
  switch (method) {
    case ClusterMethod::kPcgmm:
      return "pcgmm";
    case ClusterMethod::kEm:
      return "em";
    case ClusterMethod::kCrp:
      return "crp";
  }
  return "unknown";
}

ClusterMethod ParseClusterMethod(std::string_view text) {
  if (text == "pcgmm") return ClusterMethod::kPcgmm;
  if (text == "em") return ClusterMethod::kEm;
  if (text == "crp") return ClusterMethod::kCrp;
  throw InvalidArgument("clustering method '" + std::string(text) +
                        "' is unknown: expected one of pcgmm, em, crp");
}

void FinalizeOptions::Validate() const {
  ATTRACTOR_THROW_UNLESS(
      min_cluster_size >= 1,
      "FinalizeOptions.min_cluster_size = " + std::to_string(min_cluster_size) + ": must be >= 1");
  ATTRACTOR_THROW_UNLESS(min_eigen_ratio >= 0.0 && min_eigen_ratio <= 1.0,
                         "FinalizeOptions.min_eigen_ratio = " + std::to_string(min_eigen_ratio) +
                             ": must be in [0, 1]");
  ATTRACTOR_THROW_UNLESS(std::isfinite(min_eigen_relative) && min_eigen_relative >= 0.0,
                         "FinalizeOptions.min_eigen_relative = " +
                             std::to_string(min_eigen_relative) + ": must be finite and >= 0");
}

void ValidatePoints(const PointSet& points) {
  const int m = points.dim();
  const int n = points.size();
  ATTRACTOR_THROW_UNLESS(m >= 1, "points.position has " + std::to_string(m) +
                                     " rows: the state dimension must be >= 1");
  ATTRACTOR_THROW_UNLESS(n >= 2, "points: " + std::to_string(n) + " points, need at least 2");
  ATTRACTOR_THROW_UNLESS(points.velocity.rows() == m && points.velocity.cols() == n,
                         "points.velocity is " + std::to_string(points.velocity.rows()) + " x " +
                             std::to_string(points.velocity.cols()) + ", expected " +
                             std::to_string(m) + " x " + std::to_string(n) +
                             " (the size of points.position)");
  ATTRACTOR_THROW_UNLESS(points.demo.empty() || static_cast<int>(points.demo.size()) == n,
                         "points.demo has " + std::to_string(points.demo.size()) +
                             " entries, expected 0 or " + std::to_string(n));
  ATTRACTOR_THROW_UNLESS(points.sample.empty() || static_cast<int>(points.sample.size()) == n,
                         "points.sample has " + std::to_string(points.sample.size()) +
                             " entries, expected 0 or " + std::to_string(n));
  for (int i = 0; i < n; ++i) {
    for (int d = 0; d < m; ++d) {
      ATTRACTOR_THROW_UNLESS(std::isfinite(points.position(d, i)),
                             "points.position(" + std::to_string(d) + ", " + std::to_string(i) +
                                 ") = " + std::to_string(points.position(d, i)) +
                                 ": must be finite");
      ATTRACTOR_THROW_UNLESS(std::isfinite(points.velocity(d, i)),
                             "points.velocity(" + std::to_string(d) + ", " + std::to_string(i) +
                                 ") = " + std::to_string(points.velocity(d, i)) +
                                 ": must be finite");
    }
  }
}

namespace {

// Mean variance of the data over dimensions: the scale of absolute eigenvalue floors.
double MeanVariance(const Eigen::MatrixXd& x) {
  const Eigen::VectorXd mean = x.rowwise().mean();
  const double n = static_cast<double>(x.cols());
  return (x.colwise() - mean).squaredNorm() / std::max(1.0, n - 1.0) /
         static_cast<double>(x.rows());
}

}  // namespace

ClusterResult MixtureFromLabels(const PointSet& points, const std::vector<int>& labels,
                                const FinalizeOptions& options, const NiwPrior* niw) {
  options.Validate();
  const int n = points.size();
  const int m = points.dim();
  ATTRACTOR_THROW_UNLESS(static_cast<int>(labels.size()) == n,
                         "labels has " + std::to_string(labels.size()) + " entries, expected " +
                             std::to_string(n) + " (one per point)");
  ATTRACTOR_THROW_UNLESS(options.covariance != CovarianceEstimate::kPosteriorMean || niw != nullptr,
                         "FinalizeOptions.covariance = kPosteriorMean needs the NIW prior");

  // Relabel densely in order of first appearance, collecting statistics per cluster.
  std::map<int, int> dense;
  std::vector<SufficientStats> stats;
  std::vector<int> dense_labels(n);
  for (int i = 0; i < n; ++i) {
    ATTRACTOR_THROW_UNLESS(labels[i] >= 0, "labels[" + std::to_string(i) + "] = " +
                                               std::to_string(labels[i]) + ": must be >= 0");
    auto [it, inserted] = dense.try_emplace(labels[i], static_cast<int>(stats.size()));
    if (inserted) stats.emplace_back(m);
    stats[it->second].Add(points.position.col(i));
    dense_labels[i] = it->second;
  }

  // Keep clusters with enough points; if none has, keep the largest one.
  const int clusters = static_cast<int>(stats.size());
  std::vector<int> keep_index(clusters, -1);
  int kept = 0;
  for (int c = 0; c < clusters; ++c) {
    if (stats[c].n >= options.min_cluster_size) keep_index[c] = kept++;
  }
  if (kept == 0) {
    int largest = 0;
    for (int c = 1; c < clusters; ++c) {
      if (stats[c].n > stats[largest].n) largest = c;
    }
    keep_index[largest] = kept++;
  }

  const double floor_abs =
      options.min_eigen_relative *
      std::max(MeanVariance(points.position), std::numeric_limits<double>::min());
  auto make_component = [&](const SufficientStats& s, Eigen::VectorXd& mean, Eigen::MatrixXd& cov) {
    if (options.covariance == CovarianceEstimate::kPosteriorMean) {
      const NiwPosterior post = Posterior(*niw, s);
      mean = post.mu_n;
      cov = post.nu_n > m + 1 ? post.MeanCovariance() : post.ModeCovariance();
    } else {
      mean = s.Mean();
      cov = s.n > 1 ? Eigen::MatrixXd(s.Scatter() / (s.n - 1.0)) : Eigen::MatrixXd::Zero(m, m);
    }
    cov = FloorEigenvalues(cov, options.min_eigen_ratio, floor_abs);
  };

  ClusterResult result;
  Mixture& mix = result.mixture;
  mix.means.resize(kept);
  mix.covariances.resize(kept);
  for (int c = 0; c < clusters; ++c) {
    const int k = keep_index[c];
    if (k >= 0) make_component(stats[c], mix.means[k], mix.covariances[k]);
  }

  // Reassign the points of dropped clusters to the most probable kept component, then recompute
  // the kept components from their final members so that means, covariances and priors agree
  // with the labels.
  result.labels.resize(n);
  const bool any_dropped = kept < clusters;
  if (any_dropped) {
    Eigen::VectorXd weights(kept);
    for (int c = 0; c < clusters; ++c) {
      const int k = keep_index[c];
      if (k >= 0) weights(k) = stats[c].n;
    }
    weights /= weights.sum();
    std::vector<GaussianDensity> densities;
    densities.reserve(kept);
    for (int k = 0; k < kept; ++k) {
      densities.emplace_back(mix.means[k], mix.covariances[k]);
    }
    std::vector<SufficientStats> final_stats(kept, SufficientStats(m));
    for (int i = 0; i < n; ++i) {
      int k = keep_index[dense_labels[i]];
      if (k < 0) {
        double best = -std::numeric_limits<double>::infinity();
        for (int j = 0; j < kept; ++j) {
          const double lp = std::log(weights(j)) + densities[j].LogDensity(points.position.col(i));
          if (lp > best) {
            best = lp;
            k = j;
          }
        }
      }
      result.labels[i] = k;
      final_stats[k].Add(points.position.col(i));
    }
    for (int k = 0; k < kept; ++k) {
      make_component(final_stats[k], mix.means[k], mix.covariances[k]);
    }
  } else {
    for (int i = 0; i < n; ++i) {
      result.labels[i] = keep_index[dense_labels[i]];
    }
  }

  mix.priors = Eigen::VectorXd::Zero(kept);
  for (int i = 0; i < n; ++i) mix.priors(result.labels[i]) += 1.0;
  mix.priors /= static_cast<double>(n);

  result.summary.K = kept;
  result.summary.n_points = n;
  result.summary.dim = m;
  result.summary.dropped_clusters = clusters - kept;
  return result;
}

}  // namespace attractor::core
