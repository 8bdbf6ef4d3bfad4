// xi-similarity (paper eq. 4): length scale from the mode of the pairwise distances, dense and
// sparse (KD-tree) forms.
#include "attractor/learning/similarity.hpp"

#include <algorithm>
#include <cmath>
#include <nanoflann.hpp>
#include <numeric>
#include <random>
#include <string>

#include "attractor/model/error.hpp"

namespace attractor::core {

void SimilarityOptions::Validate() const {
  ATTRACTOR_THROW_UNLESS(std::isfinite(sensitivity) && sensitivity > 0.0,
                         "SimilarityOptions.sensitivity = " + std::to_string(sensitivity) +
                             ": must be finite and > 0");
  ATTRACTOR_THROW_UNLESS(std::isfinite(length_scale) && length_scale >= 0.0,
                         "SimilarityOptions.length_scale = " + std::to_string(length_scale) +
                             ": must be finite and >= 0 (0 = estimate from the data)");
  ATTRACTOR_THROW_UNLESS(
      std::isfinite(min_speed) && min_speed >= 0.0,
      "SimilarityOptions.min_speed = " + std::to_string(min_speed) + ": must be finite and >= 0");
  ATTRACTOR_THROW_UNLESS(max_points_for_mode >= 2, "SimilarityOptions.max_points_for_mode = " +
                                                       std::to_string(max_points_for_mode) +
                                                       ": must be >= 2");
  ATTRACTOR_THROW_UNLESS(cutoff >= 0.0 && cutoff < 2.0,
                         "SimilarityOptions.cutoff = " + std::to_string(cutoff) +
                             ": must be in [0, 2) (Delta lies in [0, 2])");
  ATTRACTOR_THROW_UNLESS(max_neighbors >= 0,
                         "SimilarityOptions.max_neighbors = " + std::to_string(max_neighbors) +
                             ": must be >= 0 (0 = no limit)");
  ATTRACTOR_THROW_UNLESS(long_range_links >= 0, "SimilarityOptions.long_range_links = " +
                                                    std::to_string(long_range_links) +
                                                    ": must be >= 0 (0 = none)");
}

namespace {

// The distance entering the locality kernel under each rule: squared (eq. 4) or not.
inline double RuleDistance(double squared, LengthScaleRule rule) {
  return rule == LengthScaleRule::kPaper ? squared : std::sqrt(squared);
}

// Shifted cosine 1 + cos(angle(v_i, v_j)) given the velocities' norms; 1 (neutral) when either
// velocity is directionless.
inline double Directionality(const Eigen::Ref<const Eigen::VectorXd>& v_i,
                             const Eigen::Ref<const Eigen::VectorXd>& v_j, double norm_i,
                             double norm_j, double min_speed) {
  if (norm_i <= min_speed || norm_j <= min_speed) return 1.0;
  const double c = v_i.dot(v_j) / (norm_i * norm_j);
  return 1.0 + std::clamp(c, -1.0, 1.0);
}

// Appends to row (i's kept neighbours) `draws` links drawn uniformly without replacement from
// the points j != i outside the row, each weighted Delta_ij x population / draws; or, when the
// population is no larger than the draws, every one of them with its own weight. mark is an
// N-vector of -1 on entry and on exit.
void AddLongRangeLinks(const PointSet& points, const Eigen::VectorXd& speed, int i,
                       double length_scale, const SimilarityOptions& options, int draws,
                       std::mt19937_64& rng, std::vector<int>& mark, std::vector<int>& population,
                       std::vector<std::pair<int, double>>& row) {
  const int n = points.size();
  mark[static_cast<size_t>(i)] = i;
  for (const auto& entry : row) mark[static_cast<size_t>(entry.first)] = i;
  const int size = n - 1 - static_cast<int>(row.size());
  auto weight = [&](int j) {
    const double dir = Directionality(points.velocity.col(i), points.velocity.col(j), speed(i),
                                      speed(j), options.min_speed);
    const double d2 = (points.position.col(i) - points.position.col(j)).squaredNorm();
    return dir * std::exp(-length_scale * RuleDistance(d2, options.rule));
  };
  if (size > 0 && size <= 2 * draws) {
    population.clear();
    for (int j = 0; j < n; ++j) {
      if (mark[static_cast<size_t>(j)] != i) population.push_back(j);
    }
    const int take = std::min(size, draws);
    for (int r = 0; r < take; ++r) {  // partial Fisher-Yates
      const auto pick = static_cast<int>(r + rng() % static_cast<std::uint64_t>(size - r));
      std::swap(population[static_cast<size_t>(r)], population[static_cast<size_t>(pick)]);
    }
    population.resize(static_cast<size_t>(take));
  } else if (size > 0) {
    population.clear();
    while (static_cast<int>(population.size()) < draws) {  // rejection: the population is large
      const auto j = static_cast<int>(rng() % static_cast<std::uint64_t>(n));
      if (mark[static_cast<size_t>(j)] == i) continue;
      mark[static_cast<size_t>(j)] = i;
      population.push_back(j);
    }
  } else {
    population.clear();
  }
  const double scale =
      population.empty() ? 1.0 : static_cast<double>(size) / static_cast<double>(population.size());
  for (int j : population) {
    const double value = weight(j);
    if (value > 0.0 && value >= options.cutoff) row.emplace_back(j, value * scale);
  }
}

}  // namespace

double EstimateLengthScale(const Eigen::MatrixXd& x, const SimilarityOptions& options,
                           std::uint64_t seed) {
  options.Validate();
  if (options.length_scale > 0.0) return options.length_scale;
  const int n = static_cast<int>(x.cols());
  ATTRACTOR_THROW_UNLESS(n >= 2,
                         "EstimateLengthScale: " + std::to_string(n) + " points, need at least 2");
  ATTRACTOR_THROW_UNLESS(x.allFinite(), "EstimateLengthScale: positions must be finite");

  // The points over which D is taken: all, or a seeded subset without replacement.
  std::vector<int> subset(static_cast<size_t>(n));
  std::iota(subset.begin(), subset.end(), 0);
  if (n > options.max_points_for_mode) {
    std::mt19937_64 rng(seed);
    std::shuffle(subset.begin(), subset.end(), rng);
    subset.resize(static_cast<size_t>(options.max_points_for_mode));
    std::sort(subset.begin(), subset.end());
  }
  const int s = static_cast<int>(subset.size());
  std::vector<double> d;
  d.reserve(static_cast<size_t>(s) * static_cast<size_t>(s - 1) / 2);
  for (int a = 0; a < s; ++a) {
    for (int b = a + 1; b < s; ++b) {
      // Both rules take the mode over the (unsquared) distances; see similarity.hpp.
      d.push_back((x.col(subset[a]) - x.col(subset[b])).norm());
    }
  }
  const double count = static_cast<double>(d.size());
  const double mean = std::accumulate(d.begin(), d.end(), 0.0) / count;
  double var = 0.0;
  double lo = d.front();
  double hi = d.front();
  for (double v : d) {
    var += (v - mean) * (v - mean);
    lo = std::min(lo, v);
    hi = std::max(hi, v);
  }
  const double sd = std::sqrt(var / count);
  double mode = mean;
  if (hi > lo && sd > 0.0) {
    // Scott's rule: bin width 3.49 sd n^(-1/3), over [lo, hi].
    const double width = 3.49 * sd * std::pow(count, -1.0 / 3.0);
    const int bins = std::clamp(static_cast<int>(std::ceil((hi - lo) / width)), 1, 1 << 20);
    const double w = (hi - lo) / bins;
    std::vector<int> hist(static_cast<size_t>(bins), 0);
    for (double v : d)
      hist[static_cast<size_t>(std::min(bins - 1, static_cast<int>((v - lo) / w)))]++;
    const int tallest = static_cast<int>(std::max_element(hist.begin(), hist.end()) - hist.begin());
    if (options.rule == LengthScaleRule::kPaper) {
      mode = lo + (tallest + 0.5) * w;
    } else {
      const double edge = lo + tallest * w;
      mode = edge > 0.0 ? edge : mean;
    }
  }
  ATTRACTOR_THROW_UNLESS(mode > 0.0,
                         "EstimateLengthScale: all points coincide; the length "
                         "scale is undefined (set SimilarityOptions.length_scale)");
  // kPaper: Mo(D) of the squared distances is the square of the modal distance.
  const double mode_of_d = options.rule == LengthScaleRule::kPaper ? mode * mode : mode;
  return options.sensitivity / (2.0 * mode_of_d);
}

double XiSimilarity(const Eigen::Ref<const Eigen::VectorXd>& x_i,
                    const Eigen::Ref<const Eigen::VectorXd>& x_j,
                    const Eigen::Ref<const Eigen::VectorXd>& v_i,
                    const Eigen::Ref<const Eigen::VectorXd>& v_j, double length_scale,
                    const SimilarityOptions& options) {
  const double dir = Directionality(v_i, v_j, v_i.norm(), v_j.norm(), options.min_speed);
  return dir * std::exp(-length_scale * RuleDistance((x_i - x_j).squaredNorm(), options.rule));
}

Eigen::MatrixXd DenseSimilarity(const PointSet& points, double length_scale,
                                const SimilarityOptions& options) {
  options.Validate();
  const int n = points.size();
  const Eigen::VectorXd speed = points.velocity.colwise().norm().transpose();
  Eigen::MatrixXd delta = Eigen::MatrixXd::Zero(n, n);
  for (int j = 0; j < n; ++j) {
    for (int i = j + 1; i < n; ++i) {
      const double dir = Directionality(points.velocity.col(i), points.velocity.col(j), speed(i),
                                        speed(j), options.min_speed);
      const double d2 = (points.position.col(i) - points.position.col(j)).squaredNorm();
      const double value = dir * std::exp(-length_scale * RuleDistance(d2, options.rule));
      delta(i, j) = value;
      delta(j, i) = value;
    }
  }
  return delta;
}

SparseSimilarity ComputeSparseSimilarity(const PointSet& points, double length_scale,
                                         const SimilarityOptions& options, std::uint64_t seed) {
  options.Validate();
  ATTRACTOR_THROW_UNLESS(std::isfinite(length_scale) && length_scale > 0.0,
                         "ComputeSparseSimilarity: length_scale = " + std::to_string(length_scale) +
                             ": must be finite and > 0");
  const int n = points.size();
  const int m = points.dim();
  const Eigen::VectorXd speed = points.velocity.colwise().norm().transpose();

  using Tree = nanoflann::KDTreeEigenMatrixAdaptor<Eigen::MatrixXd, -1, nanoflann::metric_L2,
                                                   /*row_major=*/false>;
  Tree tree(m, std::cref(points.position), /*leaf_max_size=*/16);
  tree.index->buildIndex();

  // Delta <= 2 exp(-l d), so pairs beyond the distance where 2 exp(-l d) = cutoff cannot pass.
  const bool has_cutoff = options.cutoff > 0.0;
  const double kernel_limit = has_cutoff ? std::log(2.0 / options.cutoff) / length_scale : 0.0;
  const double radius_sq =
      options.rule == LengthScaleRule::kPaper ? kernel_limit : kernel_limit * kernel_limit;
  // With a neighbour cap, the candidates are the nearest points by distance (3x the cap), of
  // which the cap most similar are kept; with a cutoff only, every point inside the radius.
  const bool capped = options.max_neighbors > 0;
  const int knn = capped ? std::min(n, 3 * options.max_neighbors + 1) : 0;

  SparseSimilarity out;
  out.row_start.reserve(static_cast<size_t>(n) + 1);
  out.row_start.push_back(0);
  std::vector<std::pair<Eigen::Index, double>> found;
  std::vector<Eigen::Index> knn_index(static_cast<size_t>(knn));
  std::vector<double> knn_dist(static_cast<size_t>(knn));
  std::vector<std::pair<int, double>> row;
  // Long-range links (with a cap only): a seeded uniform draw without replacement from the
  // points outside the kept neighbours.
  const int draws = capped ? options.long_range_links : 0;
  std::mt19937_64 rng(seed ^ 0x5f3759df9e3779b9ULL);
  std::vector<int> mark(static_cast<size_t>(draws > 0 ? n : 0), -1);
  std::vector<int> population;
  nanoflann::SearchParams params;
  params.sorted = false;
  for (int i = 0; i < n; ++i) {
    found.clear();
    const double* query = points.position.col(i).data();
    if (capped) {
      const size_t got =
          tree.index->knnSearch(query, static_cast<size_t>(knn), knn_index.data(), knn_dist.data());
      for (size_t r = 0; r < got; ++r) {
        if (!has_cutoff || knn_dist[r] <= radius_sq) found.emplace_back(knn_index[r], knn_dist[r]);
      }
    } else if (has_cutoff) {
      tree.index->radiusSearch(query, radius_sq, found, params);
    } else {
      for (int j = 0; j < n; ++j) {
        found.emplace_back(j, (points.position.col(i) - points.position.col(j)).squaredNorm());
      }
    }
    row.clear();
    for (const auto& [j_index, d2] : found) {
      const int j = static_cast<int>(j_index);
      if (j == i) continue;
      const double dir = Directionality(points.velocity.col(i), points.velocity.col(j), speed(i),
                                        speed(j), options.min_speed);
      const double value = dir * std::exp(-length_scale * RuleDistance(d2, options.rule));
      if (value > 0.0 && value >= options.cutoff) row.emplace_back(j, value);
    }
    if (capped && static_cast<int>(row.size()) > options.max_neighbors) {
      std::nth_element(row.begin(), row.begin() + options.max_neighbors, row.end(),
                       [](const auto& a, const auto& b) {
                         return a.second != b.second ? a.second > b.second : a.first < b.first;
                       });
      row.resize(static_cast<size_t>(options.max_neighbors));
    }
    if (draws > 0) {
      AddLongRangeLinks(points, speed, i, length_scale, options, draws, rng, mark, population, row);
    }
    std::sort(row.begin(), row.end());
    for (const auto& [j, value] : row) {
      out.col.push_back(j);
      out.weight.push_back(value);
    }
    out.row_start.push_back(static_cast<int>(out.col.size()));
  }
  return out;
}

}  // namespace attractor::core
