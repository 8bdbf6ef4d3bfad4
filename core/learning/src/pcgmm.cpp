// PC-GMM: collapsed Gibbs sampling of customer links under the xi-similarity dependent CRP with
// an NIW likelihood on positions (paper section 2, appendix D; ALGORITHM.md section 3).
//
// State: one link c_i per point; tables are the connected components of the link graph. Each
// point has exactly one out-link, so the graph is functional and every table holds exactly one
// cycle (often a self-link). Removing i's link therefore splits its table exactly when the set
// of points whose link path leads to i (a breadth-first search over in-links from i) is not the
// whole table. Tables keep their sufficient statistics (n, sum x, sum x x^T) and cached log
// marginal likelihood; a point's move costs O(#distinct candidate tables) likelihood
// evaluations plus the split search.
#include <Eigen/Cholesky>
#include <algorithm>
#include <chrono>
#include <cmath>
#include <limits>
#include <numeric>
#include <string>

#include "attractor/learning/clustering.hpp"
#include "attractor/learning/gaussian.hpp"
#include "attractor/model/error.hpp"
#include "attractor/model/format.hpp"
#include "pcgmm_internal.hpp"
#include "stop_internal.hpp"

namespace attractor::core {

void PcgmmOptions::Validate() const {
  ATTRACTOR_THROW_UNLESS(std::isfinite(alpha) && alpha > 0.0,
                         "PcgmmOptions.alpha = " + std::to_string(alpha) + ": must be > 0");
  ATTRACTOR_THROW_UNLESS(std::isfinite(kappa0) && kappa0 > 0.0,
                         "PcgmmOptions.kappa0 = " + std::to_string(kappa0) + ": must be > 0");
  ATTRACTOR_THROW_UNLESS(
      std::isfinite(nu0) && nu0 >= 0.0,
      "PcgmmOptions.nu0 = " + std::to_string(nu0) + ": must be 0 (= M) or > M - 1");
  ATTRACTOR_THROW_UNLESS(
      std::isfinite(lambda0_scale) && lambda0_scale > 0.0,
      "PcgmmOptions.lambda0_scale = " + std::to_string(lambda0_scale) + ": must be > 0");
  ATTRACTOR_THROW_UNLESS(sweeps >= 1,
                         "PcgmmOptions.sweeps = " + std::to_string(sweeps) + ": must be >= 1");
  similarity.Validate();
  finalize.Validate();
}

namespace internal {

namespace {

std::uint64_t UniformIndex(std::mt19937_64& rng, std::uint64_t bound) { return rng() % bound; }
double Uniform01(std::mt19937_64& rng) {
  return static_cast<double>(rng() >> 11) * (1.0 / 9007199254740992.0);
}

double LogDetSpd(const Eigen::MatrixXd& a) {
  const Eigen::Index m = a.rows();
  if (m == 1) return std::log(a(0, 0));
  if (m == 2) return std::log(a(0, 0) * a(1, 1) - a(0, 1) * a(1, 0));
  if (m == 3) {
    const double det = a(0, 0) * (a(1, 1) * a(2, 2) - a(1, 2) * a(2, 1)) -
                       a(0, 1) * (a(1, 0) * a(2, 2) - a(1, 2) * a(2, 0)) +
                       a(0, 2) * (a(1, 0) * a(2, 1) - a(1, 1) * a(2, 0));
    return std::log(det);
  }
  Eigen::LLT<Eigen::MatrixXd> llt(a);
  return 2.0 * llt.matrixL().toDenseMatrix().diagonal().array().log().sum();
}

}  // namespace

LinkSampler::LinkSampler(const Eigen::MatrixXd& centered, const SparseSimilarity& delta,
                         const NiwPrior& prior_centered, double alpha, std::uint64_t seed)
    : x_(centered),
      delta_(delta),
      alpha_(alpha),
      n_(static_cast<int>(centered.cols())),
      m_(static_cast<int>(centered.rows())),
      kappa0_(prior_centered.kappa0),
      nu0_(prior_centered.nu0),
      lambda0_(prior_centered.lambda0),
      rng_(seed) {
  ATTRACTOR_DEMAND(delta_.rows() == n_);
  // Terms of the log marginal likelihood that depend only on the table size n.
  const double log_det0 = LogDetSpd(lambda0_);
  const double log_pi = std::log(M_PI);
  size_term_.resize(n_ + 1);
  for (int n = 0; n <= n_; ++n) {
    const double nu_n = nu0_ + n;
    const double kappa_n = kappa0_ + n;
    size_term_[n] = LogMultiGamma(m_, nu_n / 2.0) - LogMultiGamma(m_, nu0_ / 2.0) +
                    nu0_ / 2.0 * log_det0 + m_ / 2.0 * (std::log(kappa0_) - std::log(kappa_n)) -
                    n * m_ / 2.0 * log_pi;
  }
  // Normalizer of each point's link prior: sum_j Delta_ij + alpha.
  log_prior_norm_.resize(n_);
  for (int i = 0; i < n_; ++i) {
    double s = alpha_;
    for (int e = delta_.row_start[i]; e < delta_.row_start[i + 1]; ++e) {
      s += delta_.weight[e];
    }
    log_prior_norm_[i] = std::log(s);
  }
  link_.assign(n_, -1);
  in_head_.assign(n_, -1);
  in_next_.assign(n_, -1);
  in_prev_.assign(n_, -1);
  table_.assign(n_, -1);
  stamp_.assign(n_, -1);
  stamp_value_.assign(n_, 0.0);
  visit_mark_.assign(n_, 0);
  tables_.reserve(n_);
}

double LinkSampler::LogMarginal(double n, const Eigen::VectorXd& sum,
                                const Eigen::MatrixXd& outer) const {
  if (n <= 0.0) return 0.0;
  // Lambda_n = Lambda0 + S + kappa0 n / kappa_n d d^T = Lambda0 + outer - sum sum^T / kappa_n
  // (prior mean 0 in centered coordinates).
  lambda_tmp_.noalias() = lambda0_ + outer;
  lambda_tmp_.noalias() -= sum * sum.transpose() / (kappa0_ + n);
  return size_term_[static_cast<size_t>(n)] - (nu0_ + n) / 2.0 * LogDetSpd(lambda_tmp_);
}

int LinkSampler::NewTable() {
  int id;
  if (!free_tables_.empty()) {
    id = free_tables_.back();
    free_tables_.pop_back();
  } else {
    id = static_cast<int>(tables_.size());
    tables_.emplace_back();
  }
  Table& t = tables_[id];
  t.n = 0;
  t.sum = Eigen::VectorXd::Zero(m_);
  t.outer = Eigen::MatrixXd::Zero(m_, m_);
  t.log_marginal = 0.0;
  t.alive = true;
  ++live_tables_;
  return id;
}

void LinkSampler::FreeTable(int id) {
  tables_[id].alive = false;
  free_tables_.push_back(id);
  --live_tables_;
}

void LinkSampler::AddInLink(int i, int j) {
  link_[i] = j;
  in_prev_[i] = -1;
  in_next_[i] = in_head_[j];
  if (in_head_[j] >= 0) in_prev_[in_head_[j]] = i;
  in_head_[j] = i;
}

void LinkSampler::RemoveInLink(int i) {
  const int j = link_[i];
  const int prev = in_prev_[i];
  const int next = in_next_[i];
  if (prev >= 0) {
    in_next_[prev] = next;
  } else {
    in_head_[j] = next;
  }
  if (next >= 0) in_prev_[next] = prev;
  link_[i] = -1;
  in_next_[i] = -1;
  in_prev_[i] = -1;
}

void LinkSampler::Initialize(const std::vector<int>& links) {
  ATTRACTOR_DEMAND(static_cast<int>(links.size()) == n_);
  for (int i = 0; i < n_; ++i) AddInLink(i, links[i]);
  // Tables: connected components over out- and in-links.
  std::vector<int> stack;
  for (int s = 0; s < n_; ++s) {
    if (table_[s] >= 0) continue;
    const int id = NewTable();
    Table& t = tables_[id];
    stack.push_back(s);
    table_[s] = id;
    while (!stack.empty()) {
      const int k = stack.back();
      stack.pop_back();
      t.n += 1;
      t.sum += x_.col(k);
      t.outer.noalias() += x_.col(k) * x_.col(k).transpose();
      const int out = link_[k];
      if (table_[out] < 0) {
        table_[out] = id;
        stack.push_back(out);
      }
      for (int in = in_head_[k]; in >= 0; in = in_next_[in]) {
        if (table_[in] < 0) {
          table_[in] = id;
          stack.push_back(in);
        }
      }
    }
    t.log_marginal = LogMarginal(t.n, t.sum, t.outer);
  }
}

// Removes i's link; splits its table if the points that reach i no longer connect to the rest.
void LinkSampler::Unlink(int i) {
  const int old = link_[i];
  RemoveInLink(i);
  if (old == i) return;  // a self-link: i stays the root of the same table
  // Points whose link path leads to i: BFS over in-links from i.
  ++visit_epoch_;
  bfs_.clear();
  bfs_.push_back(i);
  visit_mark_[i] = visit_epoch_;
  const int tid = table_[i];
  const double table_n = tables_[tid].n;
  for (size_t h = 0; h < bfs_.size(); ++h) {
    const int k = bfs_[h];
    for (int in = in_head_[k]; in >= 0; in = in_next_[in]) {
      if (visit_mark_[in] != visit_epoch_) {
        visit_mark_[in] = visit_epoch_;
        bfs_.push_back(in);
      }
    }
  }
  split_visits_ += static_cast<long long>(bfs_.size());
  if (static_cast<double>(bfs_.size()) == table_n) return;  // the link was on the cycle
  const int nid = NewTable();
  Table& piece = tables_[nid];
  Table& rest = tables_[tid];  // (re)take after NewTable may reallocate
  for (int k : bfs_) {
    table_[k] = nid;
    piece.n += 1;
    piece.sum += x_.col(k);
    piece.outer.noalias() += x_.col(k) * x_.col(k).transpose();
  }
  rest.n -= piece.n;
  rest.sum -= piece.sum;
  rest.outer -= piece.outer;
  piece.log_marginal = LogMarginal(piece.n, piece.sum, piece.outer);
  rest.log_marginal = LogMarginal(rest.n, rest.sum, rest.outer);
}

// Links i -> j; merges the two tables when they differ (relabelling the smaller one).
void LinkSampler::Link(int i, int j) {
  const int ti = table_[i];
  const int tj = table_[j];
  AddInLink(i, j);
  if (ti == tj) return;
  Table& a = tables_[ti];
  Table& b = tables_[tj];
  const int keep = a.n >= b.n ? ti : tj;
  const int drop = keep == ti ? tj : ti;
  Table& k = tables_[keep];
  Table& d = tables_[drop];
  k.n += d.n;
  k.sum += d.sum;
  k.outer += d.outer;
  k.log_marginal = merged_log_marginal_;
  // Relabel the dropped table's points: undirected search from its endpoint of the new link.
  const int start = drop == ti ? i : j;
  bfs_.clear();
  bfs_.push_back(start);
  table_[start] = keep;
  for (size_t h = 0; h < bfs_.size(); ++h) {
    const int p = bfs_[h];
    const int out = link_[p];
    if (out >= 0 && table_[out] == drop) {
      table_[out] = keep;
      bfs_.push_back(out);
    }
    for (int in = in_head_[p]; in >= 0; in = in_next_[in]) {
      if (table_[in] == drop) {
        table_[in] = keep;
        bfs_.push_back(in);
      }
    }
  }
  FreeTable(drop);
}

void LinkSampler::SamplePoint(int i) {
  Unlink(i);
  const int ti = table_[i];
  const Table& own = tables_[ti];
  const int begin = delta_.row_start[i];
  const int end = delta_.row_start[i + 1];

  // Log likelihood ratio of merging i's table with each distinct neighbouring table (0 for i's
  // own table), computed once per table.
  ++stamp_epoch_;
  double max_lr = 0.0;
  distinct_.clear();
  for (int e = begin; e < end; ++e) {
    const int t = table_[delta_.col[e]];
    if (t == ti || stamp_[t] == stamp_epoch_) continue;
    stamp_[t] = stamp_epoch_;
    const Table& other = tables_[t];
    sum_tmp_.noalias() = own.sum + other.sum;
    outer_tmp_.noalias() = own.outer + other.outer;
    const double merged = LogMarginal(own.n + other.n, sum_tmp_, outer_tmp_);
    const double lr = merged - own.log_marginal - other.log_marginal;
    stamp_value_[t] = lr;
    distinct_.push_back({t, merged});
    max_lr = std::max(max_lr, lr);
  }
  // Convert to factors relative to the largest ratio (the own table / self-link have ratio 0).
  const double own_factor = std::exp(-max_lr);
  for (const auto& d : distinct_) {
    stamp_value_[d.table] = std::exp(stamp_value_[d.table] - max_lr);
  }
  auto factor = [&](int t) { return t == ti ? own_factor : stamp_value_[t]; };

  double total = alpha_ * own_factor;
  for (int e = begin; e < end; ++e) {
    total += delta_.weight[e] * factor(table_[delta_.col[e]]);
  }
  double u = Uniform01(rng_) * total - alpha_ * own_factor;
  int choice = i;
  if (u >= 0.0) {
    for (int e = begin; e < end; ++e) {
      const int j = delta_.col[e];
      u -= delta_.weight[e] * factor(table_[j]);
      choice = j;
      if (u < 0.0) break;
    }
  }
  const int tc = table_[choice];
  if (tc != ti) {
    for (const auto& d : distinct_) {
      if (d.table == tc) merged_log_marginal_ = d.merged_log_marginal;
    }
  }
  Link(i, choice);
}

void LinkSampler::Sweep() {
  order_.resize(n_);
  std::iota(order_.begin(), order_.end(), 0);
  for (int k = n_ - 1; k > 0; --k) {
    const auto r = static_cast<int>(UniformIndex(rng_, static_cast<std::uint64_t>(k) + 1));
    std::swap(order_[k], order_[r]);
  }
  for (int i : order_) SamplePoint(i);
}

double LinkSampler::LogPosterior() const {
  double lp = 0.0;
  for (int i = 0; i < n_; ++i) {
    const int j = link_[i];
    double w = alpha_;
    if (j != i) {
      // Weight of the link i -> j: binary search in i's sorted neighbour row.
      const auto b = delta_.col.begin() + delta_.row_start[i];
      const auto e = delta_.col.begin() + delta_.row_start[i + 1];
      const auto it = std::lower_bound(b, e, j);
      ATTRACTOR_DEMAND(it != e && *it == j);
      w = delta_.weight[it - delta_.col.begin()];
    }
    lp += std::log(w) - log_prior_norm_[i];
  }
  for (const Table& t : tables_) {
    if (t.alive) lp += t.log_marginal;
  }
  return lp;
}

std::vector<int> LinkSampler::Labels() const { return table_; }

}  // namespace internal

namespace {
// Dense similarity as a CSR with every nonzero pair: the exact reference path.
SparseSimilarity DenseAsSparse(const Eigen::MatrixXd& dense) {
  SparseSimilarity s;
  const int n = static_cast<int>(dense.rows());
  s.row_start.push_back(0);
  for (int i = 0; i < n; ++i) {
    for (int j = 0; j < n; ++j) {
      if (j != i && dense(i, j) > 0.0) {
        s.col.push_back(j);
        s.weight.push_back(dense(i, j));
      }
    }
    s.row_start.push_back(static_cast<int>(s.col.size()));
  }
  return s;
}

std::vector<int> InitialLinks(const PointSet& points, const SparseSimilarity& delta,
                              PcgmmOptions::Init init) {
  const int n = points.size();
  std::vector<int> links(n);
  std::iota(links.begin(), links.end(), 0);
  const bool have_order = !points.demo.empty() && !points.sample.empty();
  if (init == PcgmmOptions::Init::kSuccessor && have_order) {
    for (int i = 0; i + 1 < n; ++i) {
      if (points.demo[i] == points.demo[i + 1] && points.sample[i + 1] > points.sample[i]) {
        // Only if the successor is a candidate (nonzero prior weight).
        const auto b = delta.col.begin() + delta.row_start[i];
        const auto e = delta.col.begin() + delta.row_start[i + 1];
        const auto it = std::lower_bound(b, e, i + 1);
        if (it != e && *it == i + 1) links[i] = i + 1;
      }
    }
  } else if (init != PcgmmOptions::Init::kSelf) {
    for (int i = 0; i < n; ++i) {
      double best = 0.0;
      for (int e = delta.row_start[i]; e < delta.row_start[i + 1]; ++e) {
        if (delta.weight[e] > best) {
          best = delta.weight[e];
          links[i] = delta.col[e];
        }
      }
    }
  }
  return links;
}

}  // namespace

ClusterResult FitPcgmm(const PointSet& points, const PcgmmOptions& options) {
  const auto t0 = std::chrono::steady_clock::now();
  options.Validate();
  ValidatePoints(points);
  const int m = points.dim();
  const int n = points.size();
  ATTRACTOR_THROW_UNLESS(options.nu0 == 0.0 || options.nu0 > m - 1,
                         "PcgmmOptions.nu0 = " + std::to_string(options.nu0) +
                             ": must be 0 (= M) or > M - 1 = " + std::to_string(m - 1));

  // Similarity.
  const double l = EstimateLengthScale(points.position, options.similarity, options.seed);
  SparseSimilarity delta =
      options.sparse ? ComputeSparseSimilarity(points, l, options.similarity, options.seed)
                     : DenseAsSparse(DenseSimilarity(points, l, options.similarity));
  const auto t1 = std::chrono::steady_clock::now();

  // NIW prior from the data; the sampler works in coordinates centred on the data mean.
  NiwPrior prior = NiwPrior::FromData(points.position, options.kappa0, options.nu0);
  prior.lambda0 *= options.lambda0_scale;
  prior.Validate();
  NiwPrior centered = prior;
  centered.mu0.setZero();
  const Eigen::MatrixXd x = points.position.colwise() - prior.mu0;

  internal::LinkSampler sampler(x, delta, centered, options.alpha, options.seed);
  sampler.Initialize(InitialLinks(points, delta, options.init));

  ClusterSummary summary;
  summary.method = ClusterMethod::kPcgmm;
  summary.length_scale = l;
  summary.mean_neighbors = static_cast<double>(delta.nonzeros()) / n;
  std::vector<int> best_labels;
  double best = -std::numeric_limits<double>::infinity();
  for (int s = 0; s < options.sweeps; ++s) {
    internal::CheckStop();
    sampler.Sweep();
    internal::ReportProgress("clustering", s + 1, options.sweeps);
    const double lp = sampler.LogPosterior();
    summary.log_posterior.push_back(lp);
    if (lp > best) {
      best = lp;
      best_labels = sampler.Labels();
      summary.map_iteration = s;
    }
  }
  summary.iterations = options.sweeps;
  summary.log_posterior_map = best;
  summary.split_visits_per_point =
      static_cast<double>(sampler.split_visits()) / (static_cast<double>(n) * options.sweeps);
  const auto t2 = std::chrono::steady_clock::now();

  ClusterResult result = MixtureFromLabels(points, best_labels, options.finalize, &prior);
  const auto t3 = std::chrono::steady_clock::now();
  const ClusterSummary from_labels = result.summary;
  result.summary = summary;
  result.summary.K = from_labels.K;
  result.summary.n_points = n;
  result.summary.dim = m;
  result.summary.dropped_clusters = from_labels.dropped_clusters;
  result.summary.termination = ClusterTermination::kCompleted;
  result.summary.seconds_similarity = SecondsBetween(t0, t1);
  result.summary.seconds_sampler = SecondsBetween(t1, t2);
  result.summary.seconds_finalize = SecondsBetween(t2, t3);
  result.summary.seconds_total = SecondsBetween(t0, t3);
  result.summary.message = "PC-GMM: K = " + std::to_string(from_labels.K) + " after " +
                           std::to_string(options.sweeps) + " sweeps (MAP at sweep " +
                           std::to_string(summary.map_iteration) + ")";
  return result;
}

}  // namespace attractor::core
