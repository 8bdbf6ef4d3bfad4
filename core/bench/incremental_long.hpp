#pragma once
// incremental_eval --long N: learning for ever (issue 34). Per LASA motion, N one-demo batches
// made from its 4 training demos (demo b mod 4 with a smooth offset that fades out at the
// attractor and small white noise), learned one by one as the daemon learns them: a first fit,
// then updates, with the consolidation policy (core::ConsolidationPolicy, the daemon's default
// unless --no-policy) refitting on every batch so far when it says so. At every --every-th batch
// the chain is compared with a full refit on the same batches: K and test e_dot on demos 4-6.
// Bars: K <= 1.3x the refit's and test e_dot <= 1.2x at every compared batch of every motion;
// the program exits 1 when one is missed, naming the worst motion and batch.
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <nlohmann/json.hpp>
#include <optional>
#include <random>
#include <string>
#include <vector>

#include "attractor/learning/incremental.hpp"
#include "attractor/learning/metrics.hpp"
#include "attractor/learning/pipeline.hpp"

namespace attractor::bench {

struct LongOptions {
  int batches = 200;
  int every = 10;  // compare with a refit at every every-th batch
  bool policy = true;
  core::ConsolidationPolicy consolidation;
  double k_bar = 1.3;
  double e_dot_bar = 1.2;
  int history = 8;  // UpdateOptions::history: this many earlier batches (0 = the paper's update)
};

namespace long_run {

using Clock = std::chrono::steady_clock;

inline std::uint64_t NameSeed(const std::string& name) {
  std::uint64_t h = 1469598103934665603ULL;  // FNV-1a
  for (const char c : name) {
    h ^= static_cast<unsigned char>(c);
    h *= 1099511628211ULL;
  }
  return h;
}

// Demo `source` moved by a smooth offset of about 2 % of the extent that fades to zero at the
// attractor (weight (1 - s)^2 along the demo's time), with white noise of 0.1 % of the extent on
// the positions and 2 % of the rms speed on the velocities, also faded out at the end. The
// velocity gets the offset's derivative, so that it stays the derivative of the position.
inline core::Trajectory Perturbed(const core::Trajectory& source, double extent,
                                  std::mt19937_64& rng) {
  std::normal_distribution<double> normal(0.0, 1.0);
  const int m = source.dim();
  const int n = source.size();
  core::Trajectory t = source;
  Eigen::VectorXd offset(m);
  for (int i = 0; i < m; ++i) offset(i) = 0.02 * extent * normal(rng);
  const double t0 = source.time(0);
  const double span = std::max(source.time(n - 1) - t0, 1e-12);
  const double speed = std::sqrt(source.velocity.colwise().squaredNorm().mean());
  for (int j = 0; j < n; ++j) {
    const double s = (source.time(j) - t0) / span;
    const double w = (1.0 - s) * (1.0 - s);
    const double dw = -2.0 * (1.0 - s) / span;
    for (int i = 0; i < m; ++i) {
      t.position(i, j) += w * offset(i) + w * 0.001 * extent * normal(rng);
      t.velocity(i, j) += dw * offset(i) + w * 0.02 * speed * normal(rng);
    }
  }
  return t;
}

inline core::Demonstrations Collect(const std::vector<core::Trajectory>& batches, int count) {
  std::vector<core::Trajectory> all(batches.begin(), batches.begin() + count);
  for (int i = 0; i < count; ++i) all[static_cast<size_t>(i)].id = i;
  return core::Demonstrations(std::move(all));
}

inline double TestEdot(const core::LpvDsParameters& params, const core::Demonstrations& test) {
  const core::LpvDs model(params);
  double sum = 0.0;
  const core::Demonstrations aligned = test.AlignEndpoints(params.attractor);
  int count = 0;
  for (const core::Trajectory& t : aligned.trajectories()) {
    sum += core::ComputeVelocityErrors(model, t.position, t.velocity).e_dot;
    ++count;
  }
  return count > 0 ? sum / count : 0.0;
}

// Up to `count` of the batches 0..last, evenly spread, the newest included (what the daemon
// takes from its stored batches). Empty for count 0.
inline core::Demonstrations HistorySample(const std::vector<core::Trajectory>& batches, int last,
                                          int count) {
  const int take = std::min(last + 1, count);
  std::vector<core::Trajectory> picked;
  for (int i = 0; i < take; ++i) {
    const int at = take == 1 ? last : last - ((take - 1 - i) * last) / (take - 1);
    picked.push_back(batches[static_cast<size_t>(at)]);
    picked.back().id = i;
  }
  return picked.empty() ? core::Demonstrations() : core::Demonstrations(std::move(picked));
}

}  // namespace long_run

struct LongWorst {
  double k_ratio = 0.0, e_dot_ratio = 0.0;
  std::string k_motion, e_dot_motion;
  int k_batch = 0, e_dot_batch = 0;

  // Keeps the worse of each ratio, with its motion and batch.
  void Fold(const LongWorst& w) {
    if (w.k_ratio > k_ratio) {
      k_ratio = w.k_ratio;
      k_motion = w.k_motion;
      k_batch = w.k_batch;
    }
    if (w.e_dot_ratio > e_dot_ratio) {
      e_dot_ratio = w.e_dot_ratio;
      e_dot_motion = w.e_dot_motion;
      e_dot_batch = w.e_dot_batch;
    }
  }
};

// One motion; appends its rows to `out` and folds its worst case into `worst`. False when an
// update or a fit failed.
inline bool RunLongMotion(const std::string& motion, const core::Demonstrations& all,
                          const core::FitOptions& fit, const core::UpdateOptions& update,
                          const LongOptions& o, nlohmann::json& out, LongWorst& worst) {
  using namespace long_run;
  const std::vector<int> train_ids{0, 1, 2, 3}, test_ids{4, 5, 6};
  const core::Demonstrations train = all.Select(train_ids);
  const core::Demonstrations test = all.Select(test_ids);
  const double extent = core::Extent(train.trajectories());
  std::mt19937_64 rng(NameSeed(motion));
  std::vector<core::Trajectory> batches;
  batches.reserve(static_cast<size_t>(o.batches));
  for (int b = 0; b < o.batches; ++b) {
    batches.push_back(Perturbed(train.trajectories()[static_cast<size_t>(b % 4)], extent, rng));
  }
  core::FitOptions consolidate_fit = fit;
  consolidate_fit.compute_train_metrics = true;  // its e_dot is the new baseline
  const core::FitResult first = core::FitModel(Collect(batches, 1), consolidate_fit);
  if (first.summary.termination != core::FitTermination::kStable) {
    std::fprintf(stderr, "%s: first fit: %s\n", motion.c_str(), first.summary.message.c_str());
    return false;
  }
  core::LearnerState state = core::StartLearner(first, consolidate_fit);
  nlohmann::json rows = nlohmann::json::array();
  nlohmann::json consolidations = nlohmann::json::array();
  double update_s = 0.0, consolidate_s = 0.0;
  bool ok = true;
  for (int b = 1; b < o.batches; ++b) {
    const core::Demonstrations batch = Collect({batches[static_cast<size_t>(b)]}, 1);
    auto t0 = Clock::now();
    core::UpdateOptions with_history = update;
    if (o.history > 0) with_history.history = HistorySample(batches, b - 1, o.history);
    const core::UpdateResult r = core::Update(state, batch, with_history);
    update_s += std::chrono::duration<double>(Clock::now() - t0).count();
    if (r.summary.termination != core::UpdateTermination::kUpdated) {
      std::fprintf(stderr, "%s: batch %d: %s\n", motion.c_str(), b + 1, r.summary.message.c_str());
      ok = false;
    } else {
      state = r.state;
    }
    if (o.policy) {
      // Measured on the history the update used (the daemon's way), or 8 batches without one.
      const core::Demonstrations sample =
          with_history.history.empty() ? HistorySample(batches, b, 8) : with_history.history;
      const std::string reason =
          core::ConsolidationReason(state, o.consolidation, core::HistoryEdot(state, sample));
      if (!reason.empty()) {
        t0 = Clock::now();
        const core::FitResult c =
            core::Consolidate(state, Collect(batches, b + 1), consolidate_fit);
        consolidate_s += std::chrono::duration<double>(Clock::now() - t0).count();
        const bool stable = c.summary.termination == core::FitTermination::kStable;
        consolidations.push_back({{"batch", b + 1},
                                  {"reason", reason},
                                  {"K_before", state.size()},
                                  {"K_after", stable ? c.parameters.size() : state.size()},
                                  {"stable", stable}});
        if (stable) {
          state = core::StartLearner(c, consolidate_fit);
        } else {
          std::fprintf(stderr, "%s: batch %d: consolidation failed (%s); the chain goes on\n",
                       motion.c_str(), b + 1, c.summary.message.c_str());
        }
      }
    }
    if ((b + 1) % o.every != 0) continue;
    const core::FitResult refit = core::FitModel(Collect(batches, b + 1), fit);
    if (refit.summary.termination != core::FitTermination::kStable) {
      std::fprintf(stderr, "%s: refit at batch %d: %s\n", motion.c_str(), b + 1,
                   refit.summary.message.c_str());
      ok = false;
      continue;
    }
    const int k_refit = refit.parameters.size();
    const double e_inc = TestEdot(state.model.params, test);
    const double e_refit = TestEdot(refit.parameters, test);
    const double k_ratio = static_cast<double>(state.size()) / k_refit;
    const double e_ratio = e_inc / std::max(e_refit, 1e-12);
    worst.Fold(LongWorst{k_ratio, e_ratio, motion, motion, b + 1, b + 1});
    rows.push_back({{"batches", b + 1},
                    {"K", state.size()},
                    {"K_refit", k_refit},
                    {"e_dot", e_inc},
                    {"e_dot_refit", e_refit},
                    {"updates_since_full_fit", state.batches_seen - 1}});
  }
  out[motion] = {{"rows", rows},
                 {"consolidations", consolidations},
                 {"seconds_updates", update_s},
                 {"seconds_consolidations", consolidate_s},
                 {"ok", ok}};
  return ok;
}

}  // namespace attractor::bench
