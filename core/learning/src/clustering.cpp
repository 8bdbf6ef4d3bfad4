// Shared parts of the clustering methods: names, option checks, and partition -> mixture.
#include "attractor/learning/clustering.hpp"

#include <Eigen/Eigenvalues>
#include <algorithm>
#include <chrono>
#include <cmath>
#include <limits>
#include <map>
#include <numeric>
#include <sstream>
#include <string>

#include "attractor/learning/gaussian.hpp"
#include "attractor/model/error.hpp"
#include "attractor/model/format.hpp"
#include "stop_internal.hpp"
#include "subspace_internal.hpp"

namespace attractor::core {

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

// ---- The data budget and Cluster() ----

namespace attractor::core {

namespace {
// [begin, end) ranges of the trajectories of a point set: runs of one demo id with increasing
// sample index; the whole set when it has no trajectory information.
std::vector<std::pair<int, int>> Runs(const PointSet& points) {
  const int n = points.size();
  std::vector<std::pair<int, int>> runs;
  if (points.demo.empty() || points.sample.empty()) {
    runs.emplace_back(0, n);
    return runs;
  }
  int begin = 0;
  for (int i = 1; i <= n; ++i) {
    if (i == n || points.demo[static_cast<size_t>(i)] != points.demo[static_cast<size_t>(i - 1)] ||
        points.sample[static_cast<size_t>(i)] <= points.sample[static_cast<size_t>(i - 1)]) {
      runs.emplace_back(begin, i);
      begin = i;
    }
  }
  return runs;
}

std::vector<int> Thin(const PointSet& points, const std::vector<std::pair<int, int>>& runs,
                      double spacing) {
  std::vector<int> kept;
  const double h2 = spacing * spacing;
  for (const auto& [begin, end] : runs) {
    kept.push_back(begin);
    int last = begin;
    for (int i = begin + 1; i + 1 < end; ++i) {
      if ((points.position.col(i) - points.position.col(last)).squaredNorm() >= h2) {
        kept.push_back(i);
        last = i;
      }
    }
    if (end - 1 > begin) kept.push_back(end - 1);
  }
  return kept;
}

}  // namespace

void DataBudgetOptions::Validate() const {
  ATTRACTOR_THROW_UNLESS(
      std::isfinite(relative_spacing) && relative_spacing >= 0.0 && relative_spacing <= 0.5,
      "DataBudgetOptions.relative_spacing = " + FormatNumber(relative_spacing) +
          ": must be in [0, 0.5] (a fraction of the data's bounding-box "
          "diagonal; 0 = keep every point)");
  ATTRACTOR_THROW_UNLESS(std::isfinite(spacing) && spacing >= 0.0,
                         "DataBudgetOptions.spacing = " + FormatNumber(spacing) +
                             ": must be finite and >= 0 (0 = relative_spacing decides)");
  ATTRACTOR_THROW_UNLESS(max_points >= 2, "DataBudgetOptions.max_points = " +
                                              std::to_string(max_points) + ": must be >= 2");
}

PointSet SelectPoints(const PointSet& points, const std::vector<int>& indices) {
  PointSet out;
  const int m = points.dim();
  const auto k = static_cast<Eigen::Index>(indices.size());
  out.position.resize(m, k);
  out.velocity.resize(m, k);
  const bool ids = !points.demo.empty() && !points.sample.empty();
  if (ids) {
    out.demo.reserve(indices.size());
    out.sample.reserve(indices.size());
  }
  for (Eigen::Index c = 0; c < k; ++c) {
    const int i = indices[static_cast<size_t>(c)];
    ATTRACTOR_DEMAND(i >= 0 && i < points.size());
    out.position.col(c) = points.position.col(i);
    out.velocity.col(c) = points.velocity.col(i);
    if (ids) {
      out.demo.push_back(points.demo[static_cast<size_t>(i)]);
      out.sample.push_back(points.sample[static_cast<size_t>(i)]);
    }
  }
  return out;
}

double MeanResultantLength(const Mixture& mixture, const PointSet& points) {
  mixture.Validate();
  ATTRACTOR_THROW_UNLESS(mixture.dim() == points.dim(),
                         "MeanResultantLength: the mixture has dimension " +
                             std::to_string(mixture.dim()) + ", the points " +
                             std::to_string(points.dim()));
  ATTRACTOR_THROW_UNLESS(
      points.velocity.rows() == points.dim() && points.velocity.cols() == points.size(),
      "MeanResultantLength: points.velocity must be M x N like the positions");
  const Eigen::MatrixXd r = Responsibilities(mixture, points.position);
  std::vector<Eigen::VectorXd> sum(static_cast<size_t>(mixture.size()),
                                   Eigen::VectorXd::Zero(points.dim()));
  int counted = 0;
  for (int i = 0; i < points.size(); ++i) {
    const double norm = points.velocity.col(i).norm();
    if (!(norm > 0.0) || !std::isfinite(norm)) continue;
    Eigen::Index k = 0;
    r.col(i).maxCoeff(&k);
    sum[static_cast<size_t>(k)] += points.velocity.col(i) / norm;
    ++counted;
  }
  double total = 0.0;
  for (const Eigen::VectorXd& s : sum) total += s.norm();
  return counted > 0 ? total / counted : 0.0;
}

BudgetedPoints ApplyDataBudget(const PointSet& points, const DataBudgetOptions& options) {
  options.Validate();
  ValidatePoints(points);
  const int n = points.size();
  BudgetedPoints out;
  const double diagonal =
      (points.position.rowwise().maxCoeff() - points.position.rowwise().minCoeff()).norm();
  double h = options.spacing > 0.0 ? options.spacing : options.relative_spacing * diagonal;
  const auto runs = Runs(points);
  if (h > 0.0) {
    out.kept = Thin(points, runs, h);
  } else {
    out.kept.resize(static_cast<size_t>(n));
    std::iota(out.kept.begin(), out.kept.end(), 0);
  }
  if (static_cast<int>(out.kept.size()) > options.max_points) {
    // Widen the spacing until the points fit (the count falls about as 1/h along a path).
    out.capped = true;
    if (h <= 0.0) h = std::max(diagonal, std::numeric_limits<double>::min()) * 1e-3;
    // Beyond the diagonal only the trajectories' end points remain.
    const double limit = 2.0 * std::max(diagonal, h);
    while (static_cast<int>(out.kept.size()) > options.max_points && h <= limit) {
      const double ratio =
          static_cast<double>(out.kept.size()) / static_cast<double>(options.max_points);
      h *= std::max(1.05, ratio);
      out.kept = Thin(points, runs, h);
    }
    if (static_cast<int>(out.kept.size()) > options.max_points) {
      // More trajectories than the budget has room for end points: an even stride over them.
      std::vector<int> strided;
      strided.reserve(static_cast<size_t>(options.max_points));
      const double step =
          static_cast<double>(out.kept.size()) / static_cast<double>(options.max_points);
      for (int r = 0; r < options.max_points; ++r) {
        strided.push_back(out.kept[static_cast<size_t>(std::floor(r * step))]);
      }
      out.kept = std::move(strided);
    }
  }
  out.spacing = h;
  return out;
}

void ClusteringOptions::Validate() const {
  budget.Validate();
  switch (method) {
    case ClusterMethod::kPcgmm:
      pcgmm.Validate();
      break;
    case ClusterMethod::kEm:
      em.Validate();
      break;
    case ClusterMethod::kCrp:
      crp.Validate();
      break;
  }
}

namespace {

// The coordinates of `points` that keep their value (spread at most kStillRelativeSpread of the
// extent): a clustering sees only the others (a Gaussian of full rank cannot fit a still axis).
std::vector<int> StillCoordinates(const PointSet& points) {
  if (points.size() == 0) return {};
  std::vector<int> still = internal::StillCoordinates(points.position.rowwise().minCoeff(),
                                                      points.position.rowwise().maxCoeff());
  if (static_cast<int>(still.size()) == points.dim()) still.clear();
  return still;
}

// The mixture of the moving coordinates, lifted: a still coordinate at its value in every mean,
// with one small variance for every component (it cancels in the activations).
Mixture LiftMixture(const Mixture& reduced, const std::vector<int>& moving,
                    const std::vector<int>& still, const Eigen::VectorXd& still_values, int m) {
  Mixture out;
  out.priors = reduced.priors;
  const double variance = internal::SharedStillVariance(reduced.covariances);
  for (int k = 0; k < reduced.size(); ++k) {
    const auto i = static_cast<std::size_t>(k);
    Eigen::VectorXd mean(m);
    Eigen::MatrixXd cov = Eigen::MatrixXd::Zero(m, m);
    for (std::size_t a = 0; a < moving.size(); ++a) {
      mean(moving[a]) = reduced.means[i](static_cast<Eigen::Index>(a));
      for (std::size_t b = 0; b < moving.size(); ++b) {
        cov(moving[a], moving[b]) =
            reduced.covariances[i](static_cast<Eigen::Index>(a), static_cast<Eigen::Index>(b));
      }
    }
    for (std::size_t s = 0; s < still.size(); ++s) {
      mean(still[s]) = still_values(static_cast<Eigen::Index>(s));
      cov(still[s], still[s]) = variance;
    }
    out.means.push_back(mean);
    out.covariances.push_back(cov);
  }
  return out;
}

}  // namespace

ClusterResult Cluster(const PointSet& points, const ClusteringOptions& options) {
  const auto t0 = std::chrono::steady_clock::now();
  options.Validate();
  const BudgetedPoints budget = ApplyDataBudget(points, options.budget);
  PointSet kept = SelectPoints(points, budget.kept);
  // Still coordinates: clustered without them, the mixture lifted back (see StillCoordinates).
  const std::vector<int> still = StillCoordinates(kept);
  std::vector<int> moving;
  Eigen::VectorXd still_values(static_cast<Eigen::Index>(still.size()));
  const int full_dim = kept.dim();
  if (!still.empty()) {
    for (int d = 0; d < full_dim; ++d) {
      if (std::find(still.begin(), still.end(), d) == still.end()) moving.push_back(d);
    }
    for (std::size_t s = 0; s < still.size(); ++s) {
      still_values(static_cast<Eigen::Index>(s)) = kept.position.row(still[s]).mean();
    }
    PointSet reduced;
    reduced.position.resize(static_cast<Eigen::Index>(moving.size()), kept.size());
    reduced.velocity.resize(static_cast<Eigen::Index>(moving.size()), kept.size());
    for (std::size_t a = 0; a < moving.size(); ++a) {
      reduced.position.row(static_cast<Eigen::Index>(a)) = kept.position.row(moving[a]);
      reduced.velocity.row(static_cast<Eigen::Index>(a)) = kept.velocity.row(moving[a]);
    }
    reduced.demo = kept.demo;
    reduced.sample = kept.sample;
    kept = std::move(reduced);
  }
  ClusterResult r;
  switch (options.method) {
    case ClusterMethod::kPcgmm: {
      PcgmmOptions o = options.pcgmm;
      o.seed = options.seed;
      r = FitPcgmm(kept, o);
      break;
    }
    case ClusterMethod::kEm: {
      EmOptions o = options.em;
      o.seed = options.seed;
      r = FitEmGmm(kept, o);
      break;
    }
    case ClusterMethod::kCrp: {
      CrpOptions o = options.crp;
      o.seed = options.seed;
      r = FitCrpGmm(kept, o);
      break;
    }
  }
  if (!still.empty() && r.mixture.size() > 0) {
    r.mixture = LiftMixture(r.mixture, moving, still, still_values, full_dim);
  }
  r.summary.n_input_points = points.size();
  r.summary.budget_spacing = budget.spacing;
  r.summary.budget_capped = budget.capped;
  // Labels of every input point: the kept points' own; the others take the label of the
  // nearer kept sample of their trajectory (before or after), or the most probable component.
  const int n = points.size();
  std::vector<int> labels(static_cast<size_t>(n), -1);
  std::vector<int> kept_at(static_cast<size_t>(n), -1);
  for (size_t c = 0; c < budget.kept.size(); ++c) {
    kept_at[static_cast<size_t>(budget.kept[c])] = static_cast<int>(c);
    labels[static_cast<size_t>(budget.kept[c])] = r.labels[c];
  }
  if (budget.kept.size() < static_cast<size_t>(n) && r.mixture.size() > 0) {
    std::vector<GaussianDensity> densities;
    bool have_densities = false;
    for (const auto& [begin, end] : Runs(points)) {
      internal::CheckStop();  // a trajectory at a time
      std::vector<int> next(static_cast<size_t>(end - begin), -1);
      int after = -1;
      for (int i = end - 1; i >= begin; --i) {
        if (kept_at[static_cast<size_t>(i)] >= 0) after = i;
        next[static_cast<size_t>(i - begin)] = after;
      }
      int before = -1;
      for (int i = begin; i < end; ++i) {
        if (kept_at[static_cast<size_t>(i)] >= 0) {
          before = i;
          continue;
        }
        const int a = next[static_cast<size_t>(i - begin)];
        int source = before;
        if (source < 0 ||
            (a >= 0 && (points.position.col(a) - points.position.col(i)).squaredNorm() <
                           (points.position.col(before) - points.position.col(i)).squaredNorm())) {
          source = a;
        }
        if (source >= 0) {
          labels[static_cast<size_t>(i)] = labels[static_cast<size_t>(source)];
          continue;
        }
        if (!have_densities) {
          for (int k = 0; k < r.mixture.size(); ++k) {
            densities.emplace_back(r.mixture.means[static_cast<size_t>(k)],
                                   r.mixture.covariances[static_cast<size_t>(k)]);
          }
          have_densities = true;
        }
        double best = -std::numeric_limits<double>::infinity();
        for (int k = 0; k < r.mixture.size(); ++k) {
          const double lp = std::log(r.mixture.priors(k)) +
                            densities[static_cast<size_t>(k)].LogDensity(points.position.col(i));
          if (lp > best) {
            best = lp;
            labels[static_cast<size_t>(i)] = k;
          }
        }
      }
    }
  }
  r.labels = std::move(labels);
  r.clustered = budget.kept;
  r.summary.seconds_total =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  return r;
}

}  // namespace attractor::core
