#pragma once
/// @file similarity.hpp
/// The xi-similarity of paper eq. 4: Delta_ij = (1 + cos(v_i, v_j)) * exp(-l * d(x_i, x_j)).
///
/// Definitions (ALGORITHM.md section 2):
///  - kPaper: the kernel of eq. 4, exp(-l ||x_i - x_j||^2), with the paper's
///    l = 1/(2 sigma^2), sigma = sqrt(Mo(D)/2), generalized by the sensitivity to
///    l = sensitivity / (2 Mo(D)). Mo(D), the modal squared distance, is taken as the square of
///    the mode of the pairwise distances ||x_i - x_j||: the centre of the tallest bin of their
///    histogram with Scott's-rule bin width. (The mode of the squared distances themselves is
///    ill-defined on trajectory data: along a curve their density diverges at 0, so a histogram's
///    tallest bin is its first one, whose width shrinks with N; l then grew with the number of
///    points, 3.5x from 350 to 3,500 LASA points, and K with it. The mode of the distances is
///    stable under sub-sampling and is what "the length scale of the trajectories" means.)
///  - kReference: what the public MATLAB code does: d = ||x_i - x_j|| (unsquared) in the kernel
///    and in D, Mo = the left edge of the tallest bin (the mean of D when that edge is 0), the
///    same l = sensitivity / (2 Mo(D)).
/// A zero or near-zero velocity carries no direction: its cosine term is 1 (neutral).
/// For N above max_points_for_mode, the mode is estimated on a seeded random subset of points.

#include <Eigen/Core>
#include <cstdint>
#include <vector>

#include "attractor/model/demonstrations.hpp"

namespace attractor::core {

enum class LengthScaleRule { kPaper, kReference };

struct SimilarityOptions {
  /// Distance and mode definitions (see the file comment).
  LengthScaleRule rule = LengthScaleRule::kPaper;
  /// Multiplies the data-driven l (l = sensitivity / (2 Mo(D))). > 0.
  double sensitivity = 2.0;
  /// If > 0, use this l and skip the data-driven estimate.
  double length_scale = 0.0;
  /// Velocities with norm <= this are treated as directionless (cosine term 1). >= 0.
  double min_speed = 1e-9;
  /// The mode of D is computed over at most this many points (a seeded subset beyond). >= 2.
  int max_points_for_mode = 2000;
  /// Sparse form: pairs with Delta < cutoff are dropped (Delta is in [0, 2]). 0 keeps every
  /// pair with nonzero weight. In [0, 2).
  double cutoff = 1e-6;
  /// Sparse form: if > 0, keep at most this many most-similar neighbours per point (0: all
  /// within the cutoff). The default keeps memory and sweep cost linear in N.
  int max_neighbors = 30;
  /// Sparse form with a neighbour cap: the long-range links. Each point also gets this many
  /// links to points drawn uniformly (seeded, without replacement) from all the others outside
  /// its kept neighbours, each weighted by (population / draws), so that the prior mass of
  /// every far table is kept in expectation. Without them the cap removes the dense kernel's
  /// long-range mass, every point's prior splits about evenly between the tables on either
  /// side of it, and K grows with the density (LASA CShape, 707 points: 12 with the cap alone,
  /// 6 dense). 0 = none. When fewer points than this lie outside the neighbours, all of them
  /// are linked with their own weights (the dense entries, exactly). >= 0.
  int long_range_links = 60;
  /// Throws InvalidArgument naming the field and rule.
  void Validate() const;
};

/// The data-driven l for the positions x (M x N, N >= 2). Deterministic given the seed.
double EstimateLengthScale(const Eigen::MatrixXd& x, const SimilarityOptions& options,
                           std::uint64_t seed);

/// Delta for one pair, under the rule's distance.
double XiSimilarity(const Eigen::Ref<const Eigen::VectorXd>& x_i,
                    const Eigen::Ref<const Eigen::VectorXd>& x_j,
                    const Eigen::Ref<const Eigen::VectorXd>& v_i,
                    const Eigen::Ref<const Eigen::VectorXd>& v_j, double length_scale,
                    const SimilarityOptions& options);

/// The dense N x N matrix Delta (diagonal set to 0): the exact reference, O(N^2) memory.
Eigen::MatrixXd DenseSimilarity(const PointSet& points, double length_scale,
                                const SimilarityOptions& options);

/// Compressed sparse rows: the neighbours j != i of point i with Delta_ij >= cutoff,
/// sorted by j. Memory is linear in N for a fixed neighbourhood size.
struct SparseSimilarity {
  std::vector<int> row_start;  ///< N + 1 offsets into col/weight.
  std::vector<int> col;
  std::vector<double> weight;
  int rows() const { return row_start.empty() ? 0 : static_cast<int>(row_start.size()) - 1; }
  std::size_t nonzeros() const { return col.size(); }
};

/// The sparse Delta, found with a KD-tree (no O(N^2) pass): the max_neighbors most similar of
/// the 3 max_neighbors + 1 nearest points, or every point within the radius where the locality
/// kernel alone falls below the cutoff, plus the long-range links (SimilarityOptions). With
/// cutoff 0 and max_neighbors 0 it holds exactly the nonzero entries of DenseSimilarity; with
/// a cap, entries of the long-range links carry the weight Delta_ij x population / draws.
/// Deterministic given the seed (which draws the long-range links).
SparseSimilarity ComputeSparseSimilarity(const PointSet& points, double length_scale,
                                         const SimilarityOptions& options, std::uint64_t seed);

}  // namespace attractor::core
