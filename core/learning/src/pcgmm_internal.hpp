#pragma once
// The collapsed Gibbs sampler over customer links (private to attractor_core; tests include it).
#include <Eigen/Core>
#include <cstdint>
#include <random>
#include <vector>

#include "attractor/learning/gaussian.hpp"
#include "attractor/learning/similarity.hpp"

namespace attractor::core::internal {

class LinkSampler {
 public:
  /// centered: M x N positions minus the data mean; prior_centered: NIW prior with mu0 = 0.
  /// delta: the candidate links of every point and their prior weights (rows sorted by column).
  LinkSampler(const Eigen::MatrixXd& centered, const SparseSimilarity& delta,
              const NiwPrior& prior_centered, double alpha, std::uint64_t seed);

  /// Sets the links (links[i] is i or one of i's candidates) and builds the tables.
  void Initialize(const std::vector<int>& links);
  /// One Gibbs sweep over all points in a fresh random order.
  void Sweep();
  /// log p(C | Delta, alpha) + sum over tables of log p(X_table | lambda).
  double LogPosterior() const;
  /// Table id of each point (ids are not dense).
  std::vector<int> Labels() const;
  const std::vector<int>& links() const { return link_; }
  int tables() const { return live_tables_; }
  long long split_visits() const { return split_visits_; }
  /// NIW log marginal of a table from its statistics, in centered coordinates.
  double LogMarginal(double n, const Eigen::VectorXd& sum, const Eigen::MatrixXd& outer) const;

 private:
  struct Table {
    double n = 0.0;
    Eigen::VectorXd sum;
    Eigen::MatrixXd outer;
    double log_marginal = 0.0;
    bool alive = false;
  };
  struct Candidate {
    int table;
    double merged_log_marginal;
  };

  int NewTable();
  void FreeTable(int id);
  void AddInLink(int i, int j);
  void RemoveInLink(int i);
  void Unlink(int i);
  void Link(int i, int j);
  void SamplePoint(int i);

  const Eigen::MatrixXd& x_;
  const SparseSimilarity& delta_;
  double alpha_;
  int n_;
  int m_;
  double kappa0_;
  double nu0_;
  Eigen::MatrixXd lambda0_;
  std::mt19937_64 rng_;

  std::vector<double> size_term_;
  std::vector<double> log_prior_norm_;
  std::vector<int> link_;
  std::vector<int> in_head_, in_next_, in_prev_;  // intrusive lists of in-links
  std::vector<int> table_;
  std::vector<Table> tables_;
  std::vector<int> free_tables_;
  int live_tables_ = 0;

  // Scratch.
  std::vector<int> stamp_;
  std::vector<double> stamp_value_;
  int stamp_epoch_ = 0;
  std::vector<int> visit_mark_;
  int visit_epoch_ = 0;
  std::vector<int> bfs_;
  std::vector<int> order_;
  std::vector<Candidate> distinct_;
  Eigen::VectorXd sum_tmp_;
  Eigen::MatrixXd outer_tmp_;
  mutable Eigen::MatrixXd lambda_tmp_;
  double merged_log_marginal_ = 0.0;
  long long split_visits_ = 0;
};

}  // namespace attractor::core::internal
