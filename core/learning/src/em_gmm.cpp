// EM-GMM baseline: maximum-likelihood Gaussian mixtures fitted by EM for K = k_min..k_max,
// k-means++ initialisation with restarts, model selection by BIC (ALGORITHM.md section 4).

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
#include "stop_internal.hpp"
#include "text_internal.hpp"

namespace attractor::core {

namespace {

using Clock = std::chrono::steady_clock;

using internal::Str;

std::string Rule(const std::string& field, double value, const std::string& rule) {
  return internal::OptionRule("EmOptions", field, value, rule);
}

// SplitMix64 finaliser: decorrelates the per-(K, restart) seeds derived from options.seed.
std::uint64_t Mix(std::uint64_t z) {
  z += 0x9E3779B97F4A7C15ULL;
  z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ULL;
  z = (z ^ (z >> 27)) * 0x94D049BB133111EBULL;
  return z ^ (z >> 31);
}

// Uniform in [0, 1) from the top 53 bits (portable, unlike std::uniform_real_distribution).
double Uniform(std::mt19937_64& rng) { return static_cast<double>(rng() >> 11) * 0x1.0p-53; }

// Index drawn with probability proportional to weights (non-negative); uniform if all are 0.
int SampleIndex(const Eigen::VectorXd& weights, std::mt19937_64& rng) {
  const int n = static_cast<int>(weights.size());
  const double total = weights.sum();
  if (!(total > 0.0) || !std::isfinite(total)) {
    return std::min(n - 1, static_cast<int>(Uniform(rng) * n));
  }
  const double target = Uniform(rng) * total;
  double acc = 0.0;
  for (int i = 0; i < n; ++i) {
    acc += weights[i];
    if (target < acc) return i;
  }
  for (int i = n - 1; i >= 0; --i) {
    if (weights[i] > 0.0) return i;
  }
  return n - 1;
}

constexpr double kLog2Pi = 1.8378770664093454836;

// One K-component mixture under EM, stored densely for the E-step.
struct EmModel {
  Eigen::VectorXd priors;
  Eigen::MatrixXd means;                     // M x K
  std::vector<Eigen::MatrixXd> covariances;  // K of M x M
};

struct EmRun {
  EmModel model;
  std::vector<double> log_likelihood;  // one per EM iteration
  Eigen::MatrixXd resp;                // K x N responsibilities p(k | x_n) of the final model
  int iterations = 0;
  bool converged = false;
};

class EmFitter {
 public:
  EmFitter(const Eigen::MatrixXd& x, const EmOptions& options)
      : x_(x), options_(options), dim_(static_cast<int>(x.rows())), n_(static_cast<int>(x.cols())) {
    const Eigen::VectorXd mean = x_.rowwise().mean();
    const Eigen::MatrixXd centered = x_.colwise() - mean;
    global_cov_ = centered * centered.transpose() / static_cast<double>(n_);
    const double mean_var = global_cov_.trace() / dim_;
    scale_ = mean_var > 0.0 ? mean_var : 1.0;
    reg_ = options_.regularization * scale_;
    // Guards a degenerate component when regularization is 0; far below any data scale.
    jitter_ = 1e-10 * scale_;
    log_dens_.resize(0, n_);
  }

  EmRun Fit(int k, std::mt19937_64& rng) {
    EmRun run;
    run.model = Initialize(k, rng);
    double previous = EStep(run.model, &run.resp);
    for (int it = 1; it <= options_.max_iterations; ++it) {
      internal::CheckStop();
      internal::ReportProgress("clustering", it, options_.max_iterations);
      MStep(run.resp, &run.model);
      const double current = EStep(run.model, &run.resp);
      run.log_likelihood.push_back(current);
      run.iterations = it;
      if (std::abs(current - previous) <= options_.tolerance * std::abs(previous)) {
        run.converged = true;
        break;
      }
      previous = current;
    }
    return run;
  }

 private:
  // k-means++ seeding followed by a few Lloyd iterations; the hard partition gives the first
  // priors, means and covariances.
  EmModel Initialize(int k, std::mt19937_64& rng) {
    Eigen::MatrixXd centers(dim_, k);
    const int first = std::min(n_ - 1, static_cast<int>(Uniform(rng) * n_));
    centers.col(0) = x_.col(first);
    Eigen::VectorXd d2 = (x_.colwise() - centers.col(0)).colwise().squaredNorm().transpose();
    for (int c = 1; c < k; ++c) {
      const int pick = SampleIndex(d2, rng);
      centers.col(c) = x_.col(pick);
      d2 = d2.cwiseMin((x_.colwise() - centers.col(c)).colwise().squaredNorm().transpose());
    }

    std::vector<int> label(static_cast<size_t>(n_), 0);
    constexpr int kLloydIterations = 10;
    for (int it = 0; it < kLloydIterations; ++it) {
      bool changed = false;
      for (int i = 0; i < n_; ++i) {
        Eigen::Index best = 0;
        (centers.colwise() - x_.col(i)).colwise().squaredNorm().minCoeff(&best);
        if (label[static_cast<size_t>(i)] != static_cast<int>(best)) {
          label[static_cast<size_t>(i)] = static_cast<int>(best);
          changed = true;
        }
      }
      Eigen::MatrixXd sums = Eigen::MatrixXd::Zero(dim_, k);
      Eigen::VectorXd counts = Eigen::VectorXd::Zero(k);
      for (int i = 0; i < n_; ++i) {
        sums.col(label[static_cast<size_t>(i)]) += x_.col(i);
        counts[label[static_cast<size_t>(i)]] += 1.0;
      }
      for (int c = 0; c < k; ++c) {
        if (counts[c] > 0.0) centers.col(c) = sums.col(c) / counts[c];
      }
      if (!changed && it > 0) break;
    }

    // Hard responsibilities feed the ordinary M-step.
    Eigen::MatrixXd resp = Eigen::MatrixXd::Zero(k, n_);
    for (int i = 0; i < n_; ++i) resp(label[static_cast<size_t>(i)], i) = 1.0;
    EmModel model;
    log_dens_.resize(0, n_);  // no E-step yet: an empty cluster is re-seeded on point 0
    MStep(resp, &model);
    return model;
  }

  // Returns the log-likelihood of the model and writes p(k | x_n) (K x N), computed in the log
  // domain (log-sum-exp over components per point).
  double EStep(const EmModel& model, Eigen::MatrixXd* resp) {
    const int k = static_cast<int>(model.priors.size());
    log_dens_.resize(k, n_);
    for (int c = 0; c < k; ++c) {
      Eigen::LLT<Eigen::MatrixXd> llt(model.covariances[static_cast<size_t>(c)]);
      ATTRACTOR_DEMAND(llt.info() == Eigen::Success);
      const Eigen::MatrixXd l = llt.matrixL();
      const double log_det = 2.0 * l.diagonal().array().log().sum();
      diff_ = x_.colwise() - model.means.col(c);
      l.triangularView<Eigen::Lower>().solveInPlace(diff_);
      const double offset = std::log(model.priors[c]) - 0.5 * (log_det + dim_ * kLog2Pi);
      log_dens_.row(c) = (offset - 0.5 * diff_.colwise().squaredNorm().array()).matrix();
    }
    const Eigen::RowVectorXd max = log_dens_.colwise().maxCoeff();
    *resp = log_dens_;
    resp->rowwise() -= max;
    // Plain array expressions so that exp vectorizes; the clamp keeps it off the slow underflow
    // path (exp(-700) ~ 1e-304 is as good as 0 next to the maximum's 1).
    *resp = resp->array().max(-700.0).exp().matrix();
    const Eigen::RowVectorXd sums = resp->colwise().sum();
    resp->array().rowwise() /= sums.array();
    return max.sum() + sums.array().log().sum();
  }

  void MStep(const Eigen::MatrixXd& resp, EmModel* model) {
    const int k = static_cast<int>(resp.rows());
    Eigen::VectorXd nk = resp.rowwise().sum();
    model->priors.resize(k);
    model->means.resize(dim_, k);
    model->covariances.resize(static_cast<size_t>(k));
    // A component that lost (almost) all its points is re-seeded on the worst-explained point
    // with the data covariance so that K stays as requested.
    constexpr double kMinMass = 1e-6;
    for (int c = 0; c < k; ++c) {
      Eigen::MatrixXd& cov = model->covariances[static_cast<size_t>(c)];
      if (nk[c] < kMinMass) {
        int worst = 0;
        if (log_dens_.rows() == k) {
          Eigen::VectorXd best_per_point = log_dens_.colwise().maxCoeff().transpose();
          best_per_point.minCoeff(&worst);
        }
        nk[c] = kMinMass;
        model->means.col(c) = x_.col(worst);
        cov = global_cov_;
      } else {
        weight_ = resp.row(c);  // contiguous copy of a strided row
        model->means.col(c) = x_ * weight_.transpose() / nk[c];
        diff_ = x_.colwise() - model->means.col(c);
        weighted_ = diff_.array().rowwise() * weight_.array();
        cov.noalias() = weighted_ * diff_.transpose();
        cov /= nk[c];
      }
      cov = 0.5 * (cov + cov.transpose()).eval();
      cov.diagonal().array() += reg_;
      if (Eigen::LLT<Eigen::MatrixXd>(cov).info() != Eigen::Success) {
        cov.diagonal().array() += jitter_ + std::abs(cov.diagonal().maxCoeff()) * 1e-12;
      }
    }
    model->priors = nk / nk.sum();
  }

  const Eigen::MatrixXd& x_;
  const EmOptions& options_;
  int dim_;
  int n_;
  Eigen::MatrixXd global_cov_;
  double scale_ = 1.0;
  double reg_ = 0.0;
  double jitter_ = 0.0;
  Eigen::MatrixXd log_dens_;   // K x N: log prior + log density of the current E-step
  Eigen::MatrixXd diff_;       // M x N scratch
  Eigen::MatrixXd weighted_;   // M x N scratch
  Eigen::RowVectorXd weight_;  // N scratch
};

// Free parameters of a full-covariance K-component mixture in M dimensions.
double ParameterCount(int k, int m) {
  return (k - 1) + static_cast<double>(k) * m + static_cast<double>(k) * m * (m + 1) / 2.0;
}

}  // namespace

void EmOptions::Validate() const {
  ATTRACTOR_THROW_UNLESS(k_min >= 1, Rule("k_min", k_min, "must be >= 1"));
  ATTRACTOR_THROW_UNLESS(k_max >= k_min, Rule("k_max", k_max, "must be >= k_min = " + Str(k_min)));
  ATTRACTOR_THROW_UNLESS(restarts >= 1, Rule("restarts", restarts, "must be >= 1"));
  ATTRACTOR_THROW_UNLESS(max_iterations >= 1,
                         Rule("max_iterations", max_iterations, "must be >= 1"));
  ATTRACTOR_THROW_UNLESS(tolerance > 0.0 && std::isfinite(tolerance),
                         Rule("tolerance", tolerance, "must be finite and > 0"));
  ATTRACTOR_THROW_UNLESS(regularization >= 0.0 && std::isfinite(regularization),
                         Rule("regularization", regularization, "must be finite and >= 0"));
}

ClusterResult FitEmGmm(const PointSet& points, const EmOptions& options) {
  const Clock::time_point start = Clock::now();
  options.Validate();
  ValidatePoints(points);

  const Eigen::MatrixXd& x = points.position;
  const int n = points.size();
  const int m = points.dim();
  // More components than points cannot be estimated: the range is capped at N.
  const int k_hi = std::min(options.k_max, n);
  const int k_lo = std::min(options.k_min, k_hi);

  EmFitter fitter(x, options);
  ClusterResult result;
  ClusterSummary& summary = result.summary;
  summary.method = ClusterMethod::kEm;
  summary.n_points = n;
  summary.dim = m;

  const Clock::time_point em_start = Clock::now();
  EmRun selected;
  double best_bic = std::numeric_limits<double>::infinity();
  int best_k = 0;
  for (int k = k_lo; k <= k_hi; ++k) {
    EmRun best_run;
    double best_ll = -std::numeric_limits<double>::infinity();
    for (int r = 0; r < options.restarts; ++r) {
      std::mt19937_64 rng(Mix(options.seed ^ Mix((static_cast<std::uint64_t>(k) << 32) |
                                                 static_cast<std::uint32_t>(r))));
      EmRun run = fitter.Fit(k, rng);
      const double ll = run.log_likelihood.back();
      if (ll > best_ll || r == 0) {
        best_ll = ll;
        best_run = std::move(run);
      }
    }
    const double bic = -2.0 * best_ll + ParameterCount(k, m) * std::log(static_cast<double>(n));
    summary.bic.push_back(bic);
    if (bic < best_bic || best_k == 0) {
      best_bic = bic;
      best_k = k;
      selected = std::move(best_run);
    }
  }
  summary.seconds_sampler = SecondsSince(em_start);

  const Clock::time_point finalize_start = Clock::now();
  Mixture& mixture = result.mixture;
  mixture.priors = selected.model.priors;
  for (int c = 0; c < best_k; ++c) {
    mixture.means.emplace_back(selected.model.means.col(c));
    mixture.covariances.push_back(selected.model.covariances[static_cast<size_t>(c)]);
  }
  result.labels.resize(static_cast<size_t>(n));
  for (int i = 0; i < n; ++i) {
    Eigen::Index best = 0;
    selected.resp.col(i).maxCoeff(&best);
    result.labels[static_cast<size_t>(i)] = static_cast<int>(best);
  }
  summary.seconds_finalize = SecondsSince(finalize_start);

  summary.K = best_k;
  summary.iterations = selected.iterations;
  summary.log_posterior = selected.log_likelihood;
  summary.log_posterior_map = selected.log_likelihood.back();
  summary.termination =
      selected.converged ? ClusterTermination::kCompleted : ClusterTermination::kMaxIterations;
  std::ostringstream message;
  message << "EM-GMM: K = " << best_k << " by BIC over K = " << k_lo << ".." << k_hi;
  if (k_hi < options.k_max) message << " (k_max capped at N = " << n << ")";
  message << ", " << options.restarts << " restart(s) each; log-likelihood "
          << summary.log_posterior_map << ", BIC " << best_bic << "; "
          << (selected.converged ? "converged in " : "no convergence after ") << selected.iterations
          << " iteration(s)";
  summary.message = message.str();
  summary.seconds_total = SecondsSince(start);
  return result;
}

}  // namespace attractor::core
