// Incremental learning on the LASA motions (paper section 5): the 4 training demos arrive as
// 2 batches (demos 0-1, then 2-3) or as 4 batches of one demo; each incremental model is compared
// with a full refit on all 4 demos (test e_dot and DTWD on demos 4-6, the README's protocol).
// Then the demos 0..6 arrive one per batch, and the time of each update is compared with the time
// of a refit on all the demos seen so far, as the history grows to 7 batches.
// Sub-sampling 2 (--subsample), PC-GMM, seed 1. Prints Markdown tables; exits non-zero if an update
// does not return a stable model or a reproduction of a test demo fails to converge within the
// protocol's 20,000 steps (100 s). A stable model can take longer: with O3, P is estimated from the
// first batch and kept, and a P fitted to one demo can leave slow regions for the later components.
// Every update consolidates its components (UpdateOptions::consolidate) unless --no-consolidate.
//   build/release/core/incremental_eval [--motions Angle,CShape] [--variant o1|o3] [--tau 1]
//                                       [--subsample 2] [--no-consolidate] [--repeats 3]
//                                       [--relative-spacing H]
//                                       [--json FILE]
//   build/release/core/incremental_eval --long 200 [--every 10] [--no-policy]
//                                       [--every-updates N] [--max-k-ratio R]
//                                       [--max-e-dot-ratio R] [--min-updates N] [--history N]
//                                       [--motions ...] [--json FILE]
// --long N: learning for ever (incremental_long.hpp): N one-demo batches per motion with the
// consolidation policy, compared with a refit at every --every-th batch; full resolution
// (--subsample 1) unless --subsample is given.
#include <algorithm>
#include <array>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>
#include <string>
#include <vector>

#include "attractor/learning/incremental.hpp"
#include "attractor/learning/metrics.hpp"
#include "attractor/learning/pipeline.hpp"
#include "attractor/model/error.hpp"
#include "attractor/model/format.hpp"
#include "bench_args.hpp"
#include "incremental_long.hpp"

namespace {

using namespace attractor::core;
using Clock = std::chrono::steady_clock;

constexpr int kMaxBatches = 7;

double Since(Clock::time_point t0) {
  return std::chrono::duration<double>(Clock::now() - t0).count();
}

struct Scored {
  int k = 0;
  bool ok = false;  // stable model (every update kUpdated)
  double e_dot = 0.0, dtwd = 0.0, dtwd_per_sample = 0.0, converged = 0.0;
  double seconds = 0.0;  // total learning time (all batches)
};

struct Config {
  FitOptions fit;
  UpdateOptions update;
};

Metrics Test(const LpvDsParameters& params, const Demonstrations& test) {
  const LpvDs model(params);
  MetricsOptions mo;
  mo.keep_reproductions = false;
  return ComputeMetrics(model, test.AlignEndpoints(params.attractor), mo);
}

// First batch by FitModel, the others by Update. Returns the final state; `ok` false on any
// failure. Per-batch seconds and K go to the optional vectors.
LearnerState LearnInBatches(const Demonstrations& all, const std::vector<std::vector<int>>& batches,
                            const Config& c, bool* ok, std::vector<double>* seconds,
                            std::vector<int>* k) {
  *ok = true;
  auto t0 = Clock::now();
  const FitResult fit = FitModel(all.Select(batches[0]), c.fit);
  const double s0 = Since(t0);
  if (fit.summary.termination != FitTermination::kStable) {
    std::fprintf(stderr, "initial fit: %s\n", fit.summary.message.c_str());
    *ok = false;
    return {};
  }
  LearnerState state = StartLearner(fit, c.fit);
  if (seconds != nullptr) seconds->push_back(s0);
  if (k != nullptr) k->push_back(state.size());
  for (size_t b = 1; b < batches.size(); ++b) {
    t0 = Clock::now();
    const UpdateResult r = Update(state, all.Select(batches[b]), c.update);
    const double sb = Since(t0);
    if (r.summary.termination != UpdateTermination::kUpdated) {
      std::fprintf(stderr, "batch %zu: %s\n", b, r.summary.message.c_str());
      *ok = false;
      return state;
    }
    state = r.state;
    if (seconds != nullptr) seconds->push_back(sb);
    if (k != nullptr) k->push_back(state.size());
  }
  return state;
}

int RunLong(const std::string& dir, const std::vector<std::string>& motions, const Config& c,
            const attractor::bench::LongOptions& o, const std::string& variant,
            const std::string& json_path) {
  try {
    o.consolidation.Validate();
  } catch (const InvalidArgument& e) {
    std::fprintf(stderr, "incremental_eval: %s\n", e.what());
    return 2;
  }
  std::printf(
      "\n### Learning for ever: %d one-demo batches per motion (PC-GMM + %s, sub-sample %d), "
      "%s, compared with a refit every %d batches (test demos 4-6)\n\n",
      o.batches, variant.c_str(), c.fit.subsample,
      o.policy ? ("consolidation every " + std::to_string(o.consolidation.every_updates) +
                  " updates, K > " + FormatNumber(o.consolidation.max_k_ratio) +
                  "x or training e_dot > " + FormatNumber(o.consolidation.max_e_dot_ratio) +
                  "x the last full fit's")
                     .c_str()
               : "no consolidation policy",
      o.every);
  std::printf(
      "| motion | consolidations | final K / refit K | worst K / refit K (batch) | final test "
      "e_dot / refit | worst test e_dot / refit (batch) | updates [s] | consolidations [s] |\n");
  std::printf("|---|---|---|---|---|---|---|---|\n");
  nlohmann::json out = nlohmann::json::object();
  attractor::bench::LongWorst worst;
  bool all_ok = true;
  double mean_k = 0.0, mean_e = 0.0;
  for (const std::string& motion : motions) {
    const Demonstrations all = LoadCsv(dir + "/" + motion + ".csv");
    attractor::bench::LongWorst mine;
    const bool ok = attractor::bench::RunLongMotion(motion, all, c.fit, c.update, o, out, mine);
    all_ok = all_ok && ok;
    const nlohmann::json& m = out[motion];
    const nlohmann::json& last = m["rows"].back();
    const double k_final = last["K"].get<double>() / last["K_refit"].get<double>();
    const double e_final =
        last["e_dot"].get<double>() / std::max(last["e_dot_refit"].get<double>(), 1e-12);
    mean_k += mine.k_ratio;
    mean_e += mine.e_dot_ratio;
    std::printf("| %s | %zu | %d / %d (%.2f) | %.2f (%d) | %.3f | %.3f (%d) | %.2f | %.2f |\n",
                motion.c_str(), m["consolidations"].size(), last["K"].get<int>(),
                last["K_refit"].get<int>(), k_final, mine.k_ratio, mine.k_batch, e_final,
                mine.e_dot_ratio, mine.e_dot_batch, m["seconds_updates"].get<double>(),
                m["seconds_consolidations"].get<double>());
    std::fflush(stdout);
    worst.Fold(mine);
  }
  const double n = static_cast<double>(motions.size());
  std::printf("| **mean of the worst** | | | %.2f | | %.3f | | |\n", mean_k / n, mean_e / n);
  std::printf("| **worst** | | | %.2f (%s, %d) | | %.3f (%s, %d) | | |\n", worst.k_ratio,
              worst.k_motion.c_str(), worst.k_batch, worst.e_dot_ratio, worst.e_dot_motion.c_str(),
              worst.e_dot_batch);
  const bool k_ok = worst.k_ratio <= o.k_bar;
  const bool e_ok = worst.e_dot_ratio <= o.e_dot_bar;
  out["worst"] = {{"K_ratio", worst.k_ratio},
                  {"K_motion", worst.k_motion},
                  {"K_batch", worst.k_batch},
                  {"e_dot_ratio", worst.e_dot_ratio},
                  {"e_dot_motion", worst.e_dot_motion},
                  {"e_dot_batch", worst.e_dot_batch},
                  {"K_bar", o.k_bar},
                  {"e_dot_bar", o.e_dot_bar},
                  {"ok", all_ok && k_ok && e_ok}};
  if (!json_path.empty()) {
    std::ofstream(json_path) << nlohmann::json{{"long", out}}.dump(1) << "\n";
  }
  std::printf(
      "\nK within %.1fx of the refit at every compared batch: %s; test e_dot within %.1fx: "
      "%s%s\n",
      o.k_bar, k_ok ? "yes" : "NO", o.e_dot_bar, e_ok ? "yes" : "NO",
      all_ok ? "" : "; SOME UPDATE OR FIT FAILED");
  return all_ok && k_ok && e_ok ? 0 : 1;
}

}  // namespace

int main(int argc, char** argv) {
  const char* env = std::getenv("ATTRACTOR_DATASETS");
  const std::string dir =
      std::string(env != nullptr && *env ? env : ATTRACTOR_DEFAULT_DATASETS) + "/lasa";
  std::vector<std::string> motions;
  std::string json_path, variant = "o1";
  double tau = 1.0;
  int repeats = 3;
  int subsample = 2;
  bool consolidate = true;
  double relative_spacing = DataBudgetOptions{}.relative_spacing;
  attractor::bench::LongOptions long_options;
  bool long_mode = false, subsample_given = false;
  for (int i = 1; i < argc; i += 2) {
    const std::string flag = argv[i];
    if (flag == "--no-consolidate" || flag == "--no-policy") {
      (flag == "--no-policy" ? long_options.policy : consolidate) = false;
      --i;  // no value
      continue;
    }
    if (i + 1 >= argc) {
      std::fprintf(stderr, "%s needs a value\n", flag.c_str());
      return 2;
    }
    if (flag == "--subsample") {
      subsample = std::max(1, std::atoi(argv[i + 1]));
      subsample_given = true;
    } else if (flag == "--long") {
      long_mode = true;
      long_options.batches = std::max(2, std::atoi(argv[i + 1]));
    } else if (flag == "--history") {
      long_options.history = std::max(0, std::atoi(argv[i + 1]));
    } else if (flag == "--every") {
      long_options.every = std::max(1, std::atoi(argv[i + 1]));
    } else if (flag == "--every-updates") {
      long_options.consolidation.every_updates = std::atoi(argv[i + 1]);
    } else if (flag == "--max-k-ratio") {
      long_options.consolidation.max_k_ratio = std::strtod(argv[i + 1], nullptr);
    } else if (flag == "--min-updates") {
      long_options.consolidation.min_updates = std::atoi(argv[i + 1]);
    } else if (flag == "--max-e-dot-ratio") {
      long_options.consolidation.max_e_dot_ratio = std::strtod(argv[i + 1], nullptr);
    } else if (flag == "--relative-spacing") {
      relative_spacing = std::strtod(argv[i + 1], nullptr);
    } else if (flag == "--motions") {
      motions = attractor::bench::SplitList(argv[i + 1]);
    } else if (flag == "--variant") {
      variant = argv[i + 1];
    } else if (flag == "--tau") {
      tau = std::atof(argv[i + 1]);
    } else if (flag == "--repeats") {
      repeats = std::max(1, std::atoi(argv[i + 1]));
    } else if (flag == "--json") {
      json_path = argv[i + 1];
    } else {
      std::fprintf(stderr, "unknown flag %s\n", flag.c_str());
      return 2;
    }
  }
  if (!std::filesystem::exists(dir)) {
    std::fprintf(stderr, "incremental_eval: %s not found (set ATTRACTOR_DATASETS)\n", dir.c_str());
    return 2;
  }
  if (motions.empty()) {
    for (const auto& e : std::filesystem::directory_iterator(dir)) {
      if (e.path().extension() == ".csv") motions.push_back(e.path().stem().string());
    }
    std::sort(motions.begin(), motions.end());
  }

  if (long_mode && !subsample_given) subsample = 1;
  Config c;
  c.fit.clustering.method = ClusterMethod::kPcgmm;
  c.fit.optimize.variant = ParseStabilityVariant(variant);
  c.fit.subsample = subsample;
  c.fit.clustering.seed = 1;
  c.fit.compute_train_metrics = false;
  c.update.subsample = subsample;
  c.update.consolidate = consolidate;
  c.fit.clustering.budget.relative_spacing = relative_spacing;
  c.update.clustering.budget.relative_spacing = relative_spacing;
  c.update.tau = tau;
  c.update.clustering.seed = 1;

  if (long_mode) return RunLong(dir, motions, c, long_options, variant, json_path);

  const std::vector<int> test_ids{4, 5, 6};
  const std::vector<std::vector<int>> two{{0, 1}, {2, 3}}, four{{0}, {1}, {2}, {3}};
  std::vector<std::vector<int>> seven;
  seven.reserve(kMaxBatches);
  for (int d = 0; d < kMaxBatches; ++d) seven.push_back({d});

  bool all_good = true;
  nlohmann::json out = nlohmann::json::object();
  std::printf(
      "\n### Incremental vs full refit (PC-GMM + %s, tau %g, %s; train demos 0-3 sub-sampled "
      "by %d, test demos 4-6)\n\n",
      variant.c_str(), tau, consolidate ? "consolidation" : "no consolidation", subsample);
  std::printf(
      "| motion | K refit | e_dot refit | DTWD refit | K 2 batches | e_dot 2b | DTWD 2b | "
      "K 4 batches | e_dot 4b | DTWD 4b | converged refit/2b/4b |\n");
  std::printf("|---|---|---|---|---|---|---|---|---|---|---|\n");
  std::vector<Scored> mean(3);
  // Per batch count b (1..7): update time of the b-th batch and refit time on demos 0..b-1.
  std::vector<double> t_update(kMaxBatches, 0.0), t_refit(kMaxBatches, 0.0);
  std::vector<double> k_inc(kMaxBatches, 0.0), k_refit(kMaxBatches, 0.0);
  for (const std::string& motion : motions) {
    const Demonstrations all = LoadCsv(dir + "/" + motion + ".csv");
    const Demonstrations test = all.Select(test_ids);
    std::vector<Scored> row(3);
    // Full refit on the 4 demos.
    {
      const std::vector<int> ids{0, 1, 2, 3};
      const auto t0 = Clock::now();
      const FitResult fit = FitModel(all.Select(ids), c.fit);
      row[0].seconds = Since(t0);
      row[0].ok = fit.summary.termination == FitTermination::kStable;
      row[0].k = fit.parameters.size();
      if (row[0].ok) {
        const Metrics m = Test(fit.parameters, test);
        row[0].e_dot = m.e_dot;
        row[0].dtwd = m.dtwd;
        row[0].dtwd_per_sample = m.dtwd_per_sample;
        row[0].converged = m.converged_fraction;
      }
    }
    // 2 and 4 batches.
    const std::array<const std::vector<std::vector<int>>*, 2> schedules{&two, &four};
    for (int s = 0; s < 2; ++s) {
      std::vector<double> secs;
      const LearnerState st = LearnInBatches(all, *schedules[static_cast<size_t>(s)], c,
                                             &row[s + 1].ok, &secs, nullptr);
      for (double v : secs) row[s + 1].seconds += v;
      if (row[s + 1].ok) {
        row[s + 1].k = st.size();
        const Metrics m = Test(st.model.params, test);
        row[s + 1].e_dot = m.e_dot;
        row[s + 1].dtwd = m.dtwd;
        row[s + 1].dtwd_per_sample = m.dtwd_per_sample;
        row[s + 1].converged = m.converged_fraction;
      }
    }
    std::array<int, 3> converged{};
    for (size_t s = 0; s < row.size(); ++s) {
      all_good = all_good && row[s].ok && row[s].converged == 1.0;
      converged[s] = static_cast<int>(std::lround(3.0 * row[s].converged));
    }
    std::printf("| %s | %d | %.4f | %.0f | %d | %.4f | %.0f | %d | %.4f | %.0f | %d/%d/%d |\n",
                motion.c_str(), row[0].k, row[0].e_dot, row[0].dtwd, row[1].k, row[1].e_dot,
                row[1].dtwd, row[2].k, row[2].e_dot, row[2].dtwd, converged[0], converged[1],
                converged[2]);
    std::fflush(stdout);
    const std::array<const char*, 3> names{"refit", "batches2", "batches4"};
    for (int s = 0; s < 3; ++s) {
      out[motion][names[static_cast<size_t>(s)]] = {{"K", row[s].k},
                                                    {"ok", row[s].ok},
                                                    {"e_dot", row[s].e_dot},
                                                    {"dtwd", row[s].dtwd},
                                                    {"dtwd_per_sample", row[s].dtwd_per_sample},
                                                    {"converged", row[s].converged},
                                                    {"seconds", row[s].seconds}};
      mean[s].k += row[s].k;
      mean[s].e_dot += row[s].e_dot;
      mean[s].dtwd += row[s].dtwd;
      mean[s].seconds += row[s].seconds;
    }

    // History growing to 7 batches of one demo: update time vs refit time.
    // Times are the minimum over `repeats` runs (the machine is shared); results are identical.
    bool ok = true;
    std::vector<double> secs;
    std::vector<int> ks;
    for (int rep = 0; rep < repeats; ++rep) {
      bool ok_rep = false;
      std::vector<double> secs_rep;
      std::vector<int> ks_rep;
      LearnInBatches(all, seven, c, &ok_rep, &secs_rep, &ks_rep);
      ok = ok && ok_rep;
      if (rep == 0) {
        secs = secs_rep;
        ks = ks_rep;
      }
      for (size_t b = 0; b < secs.size() && b < secs_rep.size(); ++b) {
        secs[b] = std::min(secs[b], secs_rep[b]);
      }
    }
    all_good = all_good && ok;
    nlohmann::json hist = nlohmann::json::array();
    for (int b = 0; b < static_cast<int>(secs.size()); ++b) {
      std::vector<int> ids;
      for (int d = 0; d <= b; ++d) ids.push_back(d);
      FitResult fit;
      double refit = 1e300;
      for (int rep = 0; rep < repeats; ++rep) {
        const auto t0 = Clock::now();
        fit = FitModel(all.Select(ids), c.fit);
        refit = std::min(refit, Since(t0));
      }
      t_update[static_cast<size_t>(b)] += secs[static_cast<size_t>(b)];
      t_refit[static_cast<size_t>(b)] += refit;
      k_inc[static_cast<size_t>(b)] += ks[static_cast<size_t>(b)];
      k_refit[static_cast<size_t>(b)] += fit.parameters.size();
      hist.push_back({{"batches", b + 1},
                      {"K_incremental", ks[static_cast<size_t>(b)]},
                      {"K_refit", fit.parameters.size()},
                      {"seconds_update", secs[static_cast<size_t>(b)]},
                      {"seconds_refit", refit}});
    }
    out[motion]["history"] = hist;
  }
  const double n = static_cast<double>(motions.size());
  std::printf("| **mean** | %.1f | %.4f | %.0f | %.1f | %.4f | %.0f | %.1f | %.4f | %.0f | |\n",
              mean[0].k / n, mean[0].e_dot / n, mean[0].dtwd / n, mean[1].k / n, mean[1].e_dot / n,
              mean[1].dtwd / n, mean[2].k / n, mean[2].e_dot / n, mean[2].dtwd / n);
  std::printf(
      "\nMean learning time per motion: refit on 4 demos %.3f s; 2 batches %.3f s in "
      "all; 4 batches %.3f s in all.\n",
      mean[0].seconds / n, mean[1].seconds / n, mean[2].seconds / n);

  std::printf(
      "\n### Update time vs refit time as the history grows (one demo per batch, mean "
      "over %zu motions, each time the minimum of %d runs)\n\n",
      motions.size(), repeats);
  std::printf(
      "| batches seen | K incremental | K refit | update of the last batch [s] | refit "
      "on all demos seen [s] | refit / update |\n");
  std::printf("|---|---|---|---|---|---|\n");
  nlohmann::json history = nlohmann::json::array();
  for (int b = 0; b < kMaxBatches; ++b) {
    const auto sb = static_cast<size_t>(b);
    std::printf("| %d%s | %.1f | %.1f | %.3f | %.3f | %.1f |\n", b + 1,
                b == 0 ? " (initial fit)" : "", k_inc[sb] / n, k_refit[sb] / n, t_update[sb] / n,
                t_refit[sb] / n, t_refit[sb] / std::max(t_update[sb], 1e-12));
    history.push_back({{"batches", b + 1},
                       {"K_incremental", k_inc[sb] / n},
                       {"K_refit", k_refit[sb] / n},
                       {"seconds_update", t_update[sb] / n},
                       {"seconds_refit", t_refit[sb] / n}});
  }
  out["mean_history"] = history;
  if (!json_path.empty()) std::ofstream(json_path) << out.dump(1) << "\n";
  std::printf("\n%s\n", all_good ? "every update stable, all test reproductions converged"
                                 : "SOME UPDATE FAILED OR SOME REPRODUCTION DID NOT CONVERGE");
  return all_good ? 0 : 1;
}
