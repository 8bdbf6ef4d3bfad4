// CRP-GMM baseline: a Dirichlet-process Gaussian mixture with a Normal-Inverse-Wishart base
// measure, fitted by collapsed Gibbs sampling of the table labels (ALGORITHM.md section 4).
//
// Single-site Gibbs moves cannot split a table that has absorbed two well-separated groups
// early on (each point alone at a new table is improbable), so every sweep also makes a fixed
// number of sequentially allocated split-merge proposals (Dahl 2003). The number is fixed, not
// adapted to the state: a state-dependent number of Metropolis-Hastings steps would bias the
// stationary distribution (the unit test compares it with the exact posterior).

#include <Eigen/Cholesky>
#include <Eigen/Core>
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <limits>
#include <random>
#include <sstream>
#include <string>
#include <utility>
#include <vector>

#include "attractor/learning/clustering.hpp"
#include "attractor/learning/gaussian.hpp"
#include "attractor/model/error.hpp"
#include "attractor/model/format.hpp"
#include "crp_gmm_internal.hpp"
#include "stop_internal.hpp"
#include "text_internal.hpp"

namespace attractor::core {

namespace {

using Clock = std::chrono::steady_clock;

// Split-merge proposals per sweep. Each allocates the members of one or two tables, so three
// cost at most about 6 N marginal evaluations, comparable with a Gibbs pass over a few tables.
constexpr int kSplitMergeMoves = 3;

constexpr double kLogPi = 1.1447298858494001741;

using internal::Str;

std::string Rule(const std::string& field, double value, const std::string& rule) {
  return internal::OptionRule("CrpOptions", field, value, rule);
}

// Uniform in [0, 1) from the top 53 bits (portable, unlike std::uniform_real_distribution).
double Uniform(std::mt19937_64& rng) { return static_cast<double>(rng() >> 11) * 0x1.0p-53; }

int UniformIndex(int n, std::mt19937_64& rng) {
  return std::min(n - 1, static_cast<int>(Uniform(rng) * n));
}

// Fisher-Yates with our own draws, so the order is the same with every standard library.
void Shuffle(std::vector<int>* order, std::mt19937_64& rng) {
  for (int i = static_cast<int>(order->size()) - 1; i > 0; --i) {
    std::swap((*order)[static_cast<size_t>(i)],
              (*order)[static_cast<size_t>(UniformIndex(i + 1, rng))]);
  }
}

// log(1 + exp(v)) without overflow.
double Log1pExp(double v) {
  return v > 0.0 ? v + std::log1p(std::exp(-v)) : std::log1p(std::exp(v));
}

}  // namespace

namespace internal {

CrpSampler::CrpSampler(const Eigen::MatrixXd& x, const NiwPrior& prior, double alpha,
                       int split_merge_moves)
    : x_(x),
      prior_(prior),
      alpha_(alpha),
      log_alpha_(std::log(alpha)),
      split_merge_moves_(split_merge_moves),
      n_(static_cast<int>(x.cols())),
      dim_(static_cast<int>(x.rows())),
      label_(static_cast<size_t>(n_), -1),
      order_(static_cast<size_t>(n_)),
      scratch_(dim_),
      side_a_(dim_),
      side_b_(dim_) {
  const Eigen::LLT<Eigen::MatrixXd> llt0(prior_.lambda0);
  ATTRACTOR_DEMAND(llt0.info() == Eigen::Success);  // the caller validated the prior
  const double log_det0 = 2.0 * llt0.matrixL().toDenseMatrix().diagonal().array().log().sum();
  log_ml_constant_ = -LogMultiGamma(dim_, 0.5 * prior_.nu0) + 0.5 * prior_.nu0 * log_det0 +
                     0.5 * dim_ * std::log(prior_.kappa0);
  log_multi_gamma_.resize(static_cast<size_t>(n_) + 1);
  log_kappa_.resize(static_cast<size_t>(n_) + 1);
  for (int c = 0; c <= n_; ++c) {
    log_multi_gamma_[static_cast<size_t>(c)] = LogMultiGamma(dim_, 0.5 * (prior_.nu0 + c));
    log_kappa_[static_cast<size_t>(c)] = std::log(prior_.kappa0 + c);
  }
  single_ml_.resize(static_cast<size_t>(n_));
  for (int i = 0; i < n_; ++i) {
    SufficientStats one(dim_);
    one.Add(x_.col(i));
    single_ml_[static_cast<size_t>(i)] = LogMarginal(one);
  }
}

void CrpSampler::Initialize(std::mt19937_64& rng) {
  for (int i = 0; i < n_; ++i) order_[static_cast<size_t>(i)] = i;
  Shuffle(&order_, rng);
  for (int i : order_) Seat(i, rng);
}

void CrpSampler::Sweep(std::mt19937_64& rng) {
  for (int i = 0; i < n_; ++i) order_[static_cast<size_t>(i)] = i;
  Shuffle(&order_, rng);
  for (int i : order_) {
    Unseat(i);
    Seat(i, rng);
  }
  for (int move = 0; move < split_merge_moves_; ++move) SplitMerge(rng);
  RecomputeTables();
}

double CrpSampler::LogPosterior() const {
  double total = std::lgamma(alpha_) - std::lgamma(alpha_ + n_);
  for (const Table& t : tables_) {
    if (t.stats.n <= 0.0) continue;
    total += log_alpha_ + std::lgamma(t.stats.n) + t.log_ml;
  }
  return total;
}

int CrpSampler::ActiveTables() const {
  int count = 0;
  for (const Table& t : tables_) count += t.stats.n > 0.0 ? 1 : 0;
  return count;
}

void CrpSampler::Unseat(int i) {
  const int t = label_[static_cast<size_t>(i)];
  Table& table = tables_[static_cast<size_t>(t)];
  table.stats.Remove(x_.col(i));
  if (table.stats.n < 0.5) {
    table.stats = SufficientStats(dim_);
    table.log_ml = 0.0;
    free_.push_back(t);
  } else {
    table.log_ml = LogMarginal(table.stats);
  }
  label_[static_cast<size_t>(i)] = -1;
}

// Existing table t has weight n_t p(x | table t), a new table alpha p(x).
void CrpSampler::Seat(int i, std::mt19937_64& rng) {
  candidate_.clear();
  log_weight_.clear();
  merged_ml_.clear();
  for (size_t t = 0; t < tables_.size(); ++t) {
    const Table& table = tables_[t];
    if (table.stats.n < 0.5) continue;
    scratch_ = table.stats;
    scratch_.Add(x_.col(i));
    const double merged = LogMarginal(scratch_);
    candidate_.push_back(static_cast<int>(t));
    merged_ml_.push_back(merged);
    log_weight_.push_back(std::log(table.stats.n) + merged - table.log_ml);
  }
  candidate_.push_back(-1);
  merged_ml_.push_back(single_ml_[static_cast<size_t>(i)]);
  log_weight_.push_back(log_alpha_ + single_ml_[static_cast<size_t>(i)]);

  const double max = *std::max_element(log_weight_.begin(), log_weight_.end());
  double total = 0.0;
  for (double& w : log_weight_) {
    w = std::exp(w - max);
    total += w;
  }
  const double target = Uniform(rng) * total;
  size_t pick = log_weight_.size() - 1;
  double acc = 0.0;
  for (size_t c = 0; c < log_weight_.size(); ++c) {
    acc += log_weight_[c];
    if (target < acc) {
      pick = c;
      break;
    }
  }

  const int t = candidate_[pick] >= 0 ? candidate_[pick] : NewTable();
  Table& table = tables_[static_cast<size_t>(t)];
  table.stats.Add(x_.col(i));
  table.log_ml = merged_ml_[pick];
  label_[static_cast<size_t>(i)] = t;
}

// Pick two points. If they share a table, propose splitting it: the two points anchor two new
// tables and the other members, in a random order, join one of them with probability
// proportional to n_side p(x | side). Otherwise propose merging their tables; the reverse split
// probability follows the same allocation with every member forced to its current side.
void CrpSampler::SplitMerge(std::mt19937_64& rng) {
  if (n_ < 2) return;
  const int i = UniformIndex(n_, rng);
  int j = UniformIndex(n_ - 1, rng);
  if (j >= i) ++j;
  const int ti = label_[static_cast<size_t>(i)];
  const int tj = label_[static_cast<size_t>(j)];
  const bool split = ti == tj;

  members_.clear();
  for (int k = 0; k < n_; ++k) {
    const int t = label_[static_cast<size_t>(k)];
    if ((t == ti || t == tj) && k != i && k != j) members_.push_back(k);
  }
  Shuffle(&members_, rng);

  side_a_ = SufficientStats(dim_);
  side_b_ = SufficientStats(dim_);
  side_a_.Add(x_.col(i));
  side_b_.Add(x_.col(j));
  double ml_a = single_ml_[static_cast<size_t>(i)];
  double ml_b = single_ml_[static_cast<size_t>(j)];
  double log_q = 0.0;  // log probability of the allocation under the split proposal
  in_a_.assign(members_.size(), 0);
  for (size_t m = 0; m < members_.size(); ++m) {
    const int k = members_[m];
    scratch_ = side_a_;
    scratch_.Add(x_.col(k));
    const double ml_a_plus = LogMarginal(scratch_);
    scratch_ = side_b_;
    scratch_.Add(x_.col(k));
    const double ml_b_plus = LogMarginal(scratch_);
    const double la = std::log(side_a_.n) + ml_a_plus - ml_a;
    const double lb = std::log(side_b_.n) + ml_b_plus - ml_b;
    const double log_pa = -Log1pExp(lb - la);
    const double log_pb = -Log1pExp(la - lb);
    const bool to_a =
        split ? std::log(Uniform(rng)) < log_pa : label_[static_cast<size_t>(k)] == ti;
    if (to_a) {
      side_a_.Add(x_.col(k));
      ml_a = ml_a_plus;
      log_q += log_pa;
    } else {
      side_b_.Add(x_.col(k));
      ml_b = ml_b_plus;
      log_q += log_pb;
    }
    in_a_[m] = to_a ? 1 : 0;
  }

  double ml_merged = 0.0;
  if (split) {
    ml_merged = tables_[static_cast<size_t>(ti)].log_ml;
  } else {
    scratch_ = side_a_;
    scratch_.Merge(side_b_);
    ml_merged = LogMarginal(scratch_);
  }
  // log p(split partition) - log p(merged partition).
  const double log_ratio = log_alpha_ + std::lgamma(side_a_.n) + std::lgamma(side_b_.n) -
                           std::lgamma(side_a_.n + side_b_.n) + ml_a + ml_b - ml_merged;
  const double log_accept = split ? log_ratio - log_q : log_q - log_ratio;
  if (!(std::log(Uniform(rng)) < log_accept)) return;

  if (split) {
    const int t_new = NewTable();  // before taking references: may grow tables_
    Table& a = tables_[static_cast<size_t>(ti)];
    Table& b = tables_[static_cast<size_t>(t_new)];
    a.stats = side_a_;
    a.log_ml = ml_a;
    b.stats = side_b_;
    b.log_ml = ml_b;
    label_[static_cast<size_t>(j)] = t_new;
    for (size_t m = 0; m < members_.size(); ++m) {
      if (in_a_[m] == 0) label_[static_cast<size_t>(members_[m])] = t_new;
    }
  } else {
    Table& a = tables_[static_cast<size_t>(ti)];
    a.stats = scratch_;
    a.log_ml = ml_merged;
    Table& b = tables_[static_cast<size_t>(tj)];
    b.stats = SufficientStats(dim_);
    b.log_ml = 0.0;
    free_.push_back(tj);
    label_[static_cast<size_t>(j)] = ti;
    for (int k : members_) label_[static_cast<size_t>(k)] = ti;
  }
}

// NiwLogMarginal with the terms that depend only on the prior or on the count precomputed and
// no allocation (ALGORITHM.md section 3 gives the formula).
double CrpSampler::LogMarginal(const SufficientStats& stats) {
  const long count = std::lround(stats.n);
  if (count <= 0) return 0.0;
  const double n = static_cast<double>(count);
  mean_ = stats.sum / n;
  dev_ = mean_ - prior_.mu0;
  lambda_n_ = prior_.lambda0 + stats.outer;
  lambda_n_.noalias() -= n * mean_ * mean_.transpose();
  lambda_n_.noalias() += (prior_.kappa0 * n / (prior_.kappa0 + n)) * dev_ * dev_.transpose();
  llt_.compute(lambda_n_);
  // Rounding in the raw moments can only break this for degenerate data; NiwLogMarginal then
  // reports it.
  if (llt_.info() != Eigen::Success) return NiwLogMarginal(prior_, stats);
  const double log_det_n = 2.0 * llt_.matrixLLT().diagonal().array().log().sum();
  const size_t c = static_cast<size_t>(count);
  return log_multi_gamma_[c] + log_ml_constant_ - 0.5 * (prior_.nu0 + n) * log_det_n -
         0.5 * dim_ * log_kappa_[c] - 0.5 * n * dim_ * kLogPi;
}

int CrpSampler::NewTable() {
  if (!free_.empty()) {
    const int t = free_.back();
    free_.pop_back();
    return t;
  }
  tables_.push_back(Table{SufficientStats(dim_), 0.0});
  return static_cast<int>(tables_.size()) - 1;
}

// Rebuilds every table's statistics from its points, so rounding from the running additions
// and removals never accumulates across sweeps.
void CrpSampler::RecomputeTables() {
  for (Table& t : tables_) t.stats = SufficientStats(dim_);
  for (int i = 0; i < n_; ++i) {
    tables_[static_cast<size_t>(label_[static_cast<size_t>(i)])].stats.Add(x_.col(i));
  }
  for (Table& t : tables_) t.log_ml = t.stats.n > 0.0 ? LogMarginal(t.stats) : 0.0;
}

}  // namespace internal

namespace {

// mu0 = data mean, Lambda0 = diag(cov(X)) * lambda0_scale (unbiased variances).
NiwPrior MakePrior(const Eigen::MatrixXd& x, const CrpOptions& options, double nu0) {
  const double n = static_cast<double>(x.cols());
  NiwPrior prior;
  prior.mu0 = x.rowwise().mean();
  prior.kappa0 = options.kappa0;
  prior.nu0 = nu0;
  const Eigen::VectorXd var =
      (x.colwise() - prior.mu0).rowwise().squaredNorm() / std::max(1.0, n - 1.0);
  // A constant coordinate would make Lambda0 singular: give it a tiny variance relative to the
  // others (or 1 when every coordinate is constant).
  const double mean_var = var.mean();
  const double floor = mean_var > 0.0 ? 1e-12 * mean_var : 1.0;
  prior.lambda0 = (var.cwiseMax(floor) * options.lambda0_scale).asDiagonal();
  return prior;
}

}  // namespace

void CrpOptions::Validate() const {
  ATTRACTOR_THROW_UNLESS(alpha > 0.0 && std::isfinite(alpha),
                         Rule("alpha", alpha, "must be finite and > 0"));
  ATTRACTOR_THROW_UNLESS(kappa0 > 0.0 && std::isfinite(kappa0),
                         Rule("kappa0", kappa0, "must be finite and > 0"));
  ATTRACTOR_THROW_UNLESS(nu0 >= 0.0 && std::isfinite(nu0),
                         Rule("nu0", nu0, "must be 0 (meaning M) or > M - 1"));
  ATTRACTOR_THROW_UNLESS(lambda0_scale > 0.0 && std::isfinite(lambda0_scale),
                         Rule("lambda0_scale", lambda0_scale, "must be finite and > 0"));
  ATTRACTOR_THROW_UNLESS(sweeps >= 1, Rule("sweeps", sweeps, "must be >= 1"));
  finalize.Validate();
}

ClusterResult FitCrpGmm(const PointSet& points, const CrpOptions& options) {
  const Clock::time_point start = Clock::now();
  options.Validate();
  ValidatePoints(points);
  const int n = points.size();
  const int m = points.dim();
  const double nu0 = options.nu0 == 0.0 ? static_cast<double>(m) : options.nu0;
  ATTRACTOR_THROW_UNLESS(
      nu0 > m - 1.0, Rule("nu0", options.nu0, "must be 0 (meaning M) or > M - 1 = " + Str(m - 1)));
  const NiwPrior prior = MakePrior(points.position, options, nu0);
  prior.Validate();

  const Clock::time_point sampler_start = Clock::now();
  std::mt19937_64 rng(options.seed);
  internal::CrpSampler sampler(points.position, prior, options.alpha, kSplitMergeMoves);
  sampler.Initialize(rng);
  std::vector<double> log_posterior;
  log_posterior.reserve(static_cast<size_t>(options.sweeps));
  std::vector<int> map_labels;
  double map_value = -std::numeric_limits<double>::infinity();
  int map_sweep = -1;
  int map_tables = 0;
  for (int s = 0; s < options.sweeps; ++s) {
    internal::CheckStop();
    sampler.Sweep(rng);
    internal::ReportProgress("clustering", s + 1, options.sweeps);
    const double value = sampler.LogPosterior();
    log_posterior.push_back(value);
    if (value > map_value || map_sweep < 0) {
      map_value = value;
      map_sweep = s;
      map_labels = sampler.labels();
      map_tables = sampler.ActiveTables();
    }
  }
  const double seconds_sampler = SecondsSince(sampler_start);

  const Clock::time_point finalize_start = Clock::now();
  ClusterResult result = MixtureFromLabels(points, map_labels, options.finalize, &prior);
  ClusterSummary& summary = result.summary;
  summary.seconds_finalize = SecondsSince(finalize_start);
  summary.seconds_sampler = seconds_sampler;
  summary.method = ClusterMethod::kCrp;
  summary.n_points = n;
  summary.dim = m;
  summary.K = result.mixture.size();
  summary.iterations = options.sweeps;
  summary.map_iteration = map_sweep;
  summary.log_posterior = std::move(log_posterior);
  summary.log_posterior_map = map_value;
  summary.termination = ClusterTermination::kCompleted;
  std::ostringstream message;
  message << "CRP-GMM: K = " << summary.K << " from " << map_tables << " table(s) at MAP sweep "
          << map_sweep << " of " << options.sweeps << " (log posterior " << map_value << "), "
          << summary.dropped_clusters
          << " cluster(s) below min_cluster_size = " << options.finalize.min_cluster_size
          << " dropped";
  summary.message = message.str();
  summary.seconds_total = SecondsSince(start);
  return result;
}

}  // namespace attractor::core
