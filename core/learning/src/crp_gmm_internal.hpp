#pragma once
// The CRP-GMM sampler behind FitCrpGmm, exposed to the unit tests (which check its stationary
// distribution against the exact posterior of a small problem).

#include <Eigen/Cholesky>
#include <Eigen/Core>
#include <random>
#include <vector>

#include "attractor/learning/gaussian.hpp"

namespace attractor::core::internal {

/// Collapsed Gibbs sampler over the table labels of a Dirichlet-process mixture with a NIW base
/// measure, plus sequentially allocated split-merge moves. Holds references to x and prior.
class CrpSampler {
 public:
  /// x is M x N; split_merge_moves proposals follow every Gibbs pass (0 = plain Gibbs).
  CrpSampler(const Eigen::MatrixXd& x, const NiwPrior& prior, double alpha, int split_merge_moves);

  /// Seats the points one by one in a random order, each given the points seated before it.
  void Initialize(std::mt19937_64& rng);
  /// One Gibbs pass over all points in a random order, then the split-merge proposals.
  void Sweep(std::mt19937_64& rng);
  /// log p(partition) + sum over tables of the NIW log marginal, up to a constant.
  double LogPosterior() const;
  int ActiveTables() const;
  /// Table index of every point (not dense: tables may be empty).
  const std::vector<int>& labels() const { return label_; }

 private:
  struct Table {
    SufficientStats stats;
    double log_ml = 0.0;  // NiwLogMarginal of the table's points
  };

  void Unseat(int i);
  void Seat(int i, std::mt19937_64& rng);
  void SplitMerge(std::mt19937_64& rng);
  int NewTable();
  double LogMarginal(const SufficientStats& stats);
  void RecomputeTables();

  const Eigen::MatrixXd& x_;
  const NiwPrior& prior_;
  double alpha_;
  double log_alpha_;
  int split_merge_moves_;
  int n_;
  int dim_;
  std::vector<int> label_;
  std::vector<Table> tables_;
  std::vector<int> free_;
  std::vector<double> single_ml_;  // log marginal of each point alone
  // Parts of the NIW log marginal that depend only on the prior or the count.
  double log_ml_constant_ = 0.0;
  std::vector<double> log_multi_gamma_;  // log Gamma_M((nu0 + n) / 2), n = 0..N
  std::vector<double> log_kappa_;        // log(kappa0 + n), n = 0..N
  Eigen::VectorXd mean_;
  Eigen::VectorXd dev_;
  Eigen::MatrixXd lambda_n_;
  Eigen::LLT<Eigen::MatrixXd> llt_;
  std::vector<int> order_;
  // Scratch of Seat and SplitMerge.
  SufficientStats scratch_;
  std::vector<int> candidate_;
  std::vector<double> log_weight_;
  std::vector<double> merged_ml_;
  std::vector<int> members_;
  std::vector<char> in_a_;
  SufficientStats side_a_;
  SufficientStats side_b_;
};

}  // namespace attractor::core::internal
