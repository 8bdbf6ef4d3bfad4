// retention_bench: the soak benchmark of retention (issue 34). It runs the store the way a daemon
// under a steady stream of robots does, on a simulated clock: every simulated second the
// robots' batches (real encoded demonstrations of --samples samples each) are stored in one group
// and learned into one version (a real fitted model and learner state as payload, one
// consolidation, learned from scratch with every stored batch as its lineage, every
// --consolidate-every versions), and the retention policy (the daemon's defaults unless told)
// runs every --every-versions versions, as the daemon's background run does. Each simulated hour
// it reports the store's size on disk (file and log, or the database) and its rows; at the end it
// extrapolates the size after --month-days days from the rows the policy keeps, and fails (exit
// 1) when the worst size seen or the extrapolation is above --bound-mb.
//
// Runs on a real SQLite file (default) or a PostgreSQL database (--store URI).
#include <CLI/CLI.hpp>
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <memory>
#include <nlohmann/json.hpp>
#include <optional>
#include <random>
#include <string>
#include <vector>

#include "attractor/learning/incremental.hpp"
#include "attractor/learning/pipeline.hpp"
#include "attractor/model/demonstrations.hpp"
#include "attractor/model/model_io.hpp"
#include "attractor/server/store.hpp"

namespace {

using attractor::server::NewBatch;
using attractor::server::NewModelVersion;
using attractor::server::RetentionPolicy;
using attractor::server::RetentionReport;
using attractor::server::Store;
using json = nlohmann::json;
namespace fs = std::filesystem;

struct Options {
  int robots = 10;
  double hours = 6.0;
  int samples = 1000;
  std::int64_t every_versions = 50;
  int consolidate_every = 25;
  double month_days = 30.0;
  double bound_mb = 1024.0;
  std::string store;  // "" = a SQLite file in a temporary folder
  std::string json_path;
  std::int64_t rows_per_run = 200;  // the daemon's (server/src/retention.hpp: kRowsPerRun)
  RetentionPolicy policy;
};

// What the store takes: the SQLite file and its log, or the database.
std::int64_t DiskBytes(const Store& store) {
  if (store.path().empty()) return store.SizeBytes();
  std::int64_t bytes = 0;
  for (const char* suffix : {"", "-wal", "-shm"}) {
    std::error_code ec;
    const auto size = fs::file_size(store.path().string() + suffix, ec);
    if (!ec) bytes += static_cast<std::int64_t>(size);
  }
  return bytes;
}

// n demonstrations of a 2-D reaching motion to the origin, T samples over 3 s, seeded.
attractor::core::Demonstrations Motion(int n, std::uint32_t seed, int samples = 150) {
  std::mt19937 rng(seed);
  std::normal_distribution<double> jitter(0.0, 4.0);
  std::vector<attractor::core::Trajectory> out;
  for (int d = 0; d < n; ++d) {
    const Eigen::Vector2d start(-100.0 + jitter(rng), 40.0 + jitter(rng));
    const double bulge = 25.0 + jitter(rng);
    attractor::core::Trajectory t;
    t.id = d;
    t.time = Eigen::VectorXd::LinSpaced(samples, 0.0, 3.0);
    t.position.resize(2, samples);
    for (int i = 0; i < samples; ++i) {
      const double s = 1.0 - std::pow(1.0 - static_cast<double>(i) / (samples - 1), 2.0);
      t.position.col(i) = ((1.0 - s) * start) + Eigen::Vector2d(0.0, -bulge * std::sin(M_PI * s));
    }
    t.velocity = attractor::core::DeriveVelocities(t.position, t.time);
    out.push_back(std::move(t));
  }
  return attractor::core::Demonstrations(std::move(out));
}

// The encoded batch of one demonstration of `samples` samples, as a robot sends it.
[[gnu::noinline]] std::string BatchPayload(int samples) {
  std::unique_ptr<attractor::core::DemonstrationBatch> batch(
      new attractor::core::DemonstrationBatch{std::string("soak"), {}, Motion(1, 7, samples)});
  batch->id.robot = "robot";
  return attractor::core::SerializeDemonstrations(*batch);
}

}  // namespace

int main(int argc, char** argv) {
  Options o;
  CLI::App app{
      "retention_bench: the store's size under a steady stream of batches, with the "
      "retention policy, on a simulated clock; extrapolated to a month"};
  app.add_option("--robots", o.robots, "Robots, one batch a second each (one skill)")
      ->check(CLI::Range(1, 1000));
  app.add_option("--hours", o.hours, "Simulated hours")->check(CLI::Range(0.01, 10000.0));
  app.add_option("--samples", o.samples, "Samples per batch (one 2-D demonstration)")
      ->check(CLI::Range(10, 1000000));
  app.add_option("--every-versions", o.every_versions, "retention.every_versions")
      ->check(CLI::Range(1, 1000000));
  app.add_option("--consolidate-every", o.consolidate_every,
                 "A consolidation every this many versions")
      ->check(CLI::Range(1, 1000000));
  app.add_option("--keep-versions", o.policy.keep_versions, "retention.keep_versions");
  app.add_option("--keep-batches", o.policy.keep_batches, "retention.keep_batches");
  app.add_option("--reservoir-batches", o.policy.reservoir_batches, "retention.reservoir_batches");
  app.add_option("--min-batch-age-s", o.policy.min_batch_age_s, "retention.min_batch_age_s");
  app.add_option("--month-days", o.month_days, "The extrapolation's horizon [days]");
  app.add_option("--bound-mb", o.bound_mb,
                 "Fail above this size [MB], seen or extrapolated (0 = no bar)");
  app.add_option("--store", o.store, "A postgresql:// URI (default: a SQLite file)");
  app.add_option("--json", o.json_path, "Write the results as JSON to this file");
  app.add_option("--rows-per-run", o.rows_per_run,
                 "Removals per transaction, as the daemon's runs (0 = one transaction)")
      ->check(CLI::Range(std::int64_t{0}, std::int64_t{1'000'000'000}));
  CLI11_PARSE(app, argc, argv);
  try {
    o.policy.Validate();
  } catch (const std::exception& e) {
    std::fprintf(stderr, "retention_bench: %s\n", e.what());
    return 2;
  }

  // The payloads: a real batch of one demonstration, a real fitted model and its learner state.
  const std::string batch_payload = BatchPayload(o.samples);
  const attractor::core::Demonstrations fit_demos = Motion(4, 3);
  const attractor::core::FitOptions fit_options;
  const attractor::core::FitResult fit = attractor::core::FitModel(fit_demos, fit_options);
  const attractor::core::LearnerState state = attractor::core::StartLearner(fit, fit_options);
  const std::string model_payload = attractor::core::SerializeModel(state.model);
  const std::string state_payload = attractor::core::SerializeLearnerState(state);
  const std::string metrics(900, ' ');  // the size of a version's parameters and metrics JSON

  fs::path dir;
  std::optional<Store> store;
  if (o.store.empty()) {
    dir = fs::temp_directory_path() / ("retention_bench_" + std::to_string(::getpid()));
    fs::remove_all(dir);
    store.emplace(Store::Open(dir / "soak.db"));
  } else {
    store.emplace(Store::Connect(o.store));
  }
  std::printf(
      "retention_bench: %d robots x 1 batch/s, %d samples (%zu bytes) per batch, version "
      "%zu + %zu bytes; policy: keep %lld versions, hourly %lld h, daily %lld d, %lld "
      "batches, younger than %lld s, reservoir %lld; every %lld versions\n",
      o.robots, o.samples, batch_payload.size(), model_payload.size(), state_payload.size(),
      static_cast<long long>(o.policy.keep_versions), static_cast<long long>(o.policy.hourly_hours),
      static_cast<long long>(o.policy.daily_days), static_cast<long long>(o.policy.keep_batches),
      static_cast<long long>(o.policy.min_batch_age_s),
      static_cast<long long>(o.policy.reservoir_batches), static_cast<long long>(o.every_versions));
  std::printf("%6s %10s %9s %9s %10s %10s %9s\n", "HOUR", "BATCHES", "KEPT", "VERSIONS", "STORE_MB",
              "RETAIN_MS", "REAL_S");

  constexpr std::int64_t kStart = 1'796'083'200'000;  // the simulated clock's start [Unix ms]
  const auto seconds = static_cast<std::int64_t>(o.hours * 3600.0);
  const auto real_start = std::chrono::steady_clock::now();
  std::optional<std::int64_t> parent;
  std::int64_t sent = 0;
  std::int64_t versions = 0;
  std::int64_t worst_bytes = 0;
  double worst_retain_ms = 0.0;
  double worst_hold_ms = 0.0;  // the longest transaction (and its space given back)
  double retain_ms_total = 0.0;
  std::int64_t retain_runs = 0;
  json hours = json::array();
  for (std::int64_t s = 1; s <= seconds; ++s) {
    const std::int64_t now = kStart + (s * 1000);
    std::vector<NewBatch> group;
    for (int r = 0; r < o.robots; ++r) {
      NewBatch b;
      b.skill = "soak";
      b.key.robot = "robot-" + std::to_string(r);
      b.key.sequence = s;
      b.payload = batch_payload;
      b.demos = 1;
      b.samples = o.samples;
      b.received_at_ms = now;
      group.push_back(std::move(b));
    }
    std::vector<std::int64_t> ids;
    for (const auto& result : store->InsertBatches(group)) ids.push_back(result.batch_id);
    sent += o.robots;
    NewModelVersion v;
    v.parent_version = parent;
    v.k = state.model.params.size();
    v.stable = true;
    v.payload = model_payload;
    v.learner_state = state_payload;
    v.learned_batches = ids;
    v.created_at_ms = now;
    v.parameters = metrics;
    if ((versions + 1) % o.consolidate_every == 0) {
      // A consolidation: learned from scratch, its lineage every learned batch still stored.
      std::vector<std::int64_t> lineage;
      for (const auto& b : store->BatchSummaries("soak")) {
        if (b.status == attractor::server::BatchStatus::kLearned) lineage.push_back(b.id);
      }
      lineage.insert(lineage.end(), ids.begin(), ids.end());
      v.lineage = lineage;
    }
    parent = store->AddModelVersion("soak", v).info.version;
    ++versions;
    if (versions % o.every_versions == 0) {
      // As the daemon: transactions of at most rows_per_run removals, each giving its space
      // back; the longest one is the longest wait of a batch's insert behind retention.
      const auto t0 = std::chrono::steady_clock::now();
      for (;;) {
        const auto c0 = std::chrono::steady_clock::now();
        const RetentionReport report =
            store->ApplyRetention("soak", o.policy, false, now, o.rows_per_run);
        if (report.removed()) store->ReturnSpace();
        worst_hold_ms = std::max(worst_hold_ms, std::chrono::duration<double, std::milli>(
                                                    std::chrono::steady_clock::now() - c0)
                                                    .count());
        if (!report.more || !report.removed()) break;
      }
      const double ms =
          std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
      worst_retain_ms = std::max(worst_retain_ms, ms);
      retain_ms_total += ms;
      ++retain_runs;
    }
    const std::int64_t bytes = DiskBytes(*store);
    worst_bytes = std::max(worst_bytes, bytes);
    if (s % 3600 == 0 || s == seconds) {
      const attractor::server::StoreCounts c = store->Counts("soak");
      const std::int64_t kept = c.batches_queued + c.batches_learned + c.batches_failed +
                                c.batches_held + c.batches_excluded;
      const double real_s =
          std::chrono::duration<double>(std::chrono::steady_clock::now() - real_start).count();
      const double hour = static_cast<double>(s) / 3600.0;
      const std::int64_t versions_now = c.versions_ok + c.versions_failed;
      std::printf("%6.2f %10lld %9lld %9lld %10.1f %10.1f %9.1f\n", hour,
                  static_cast<long long>(sent), static_cast<long long>(kept),
                  static_cast<long long>(versions_now), static_cast<double>(bytes) / 1e6,
                  worst_retain_ms, real_s);
      std::fflush(stdout);
      hours.push_back(json{{"hour", hour},
                           {"batches_sent", sent},
                           {"batches_kept", kept},
                           {"versions_kept", versions_now},
                           {"store_bytes", bytes}});
    }
  }

  // A month: the policy keeps, whatever the run's length, at most keep_batches (or the young
  // window's batches) + reservoir_batches batches, and keep_versions + one an hour for
  // hourly_hours + one a day for daily_days versions (and what operators tag). The bytes per
  // kept row are this run's (the store at its end over its rows).
  const attractor::server::StoreCounts end = store->Counts("soak");
  const double kept_batches = static_cast<double>(end.batches_learned + end.batches_queued);
  const double kept_versions = static_cast<double>(end.versions_ok + end.versions_failed);
  const double end_bytes = static_cast<double>(DiskBytes(*store));
  const double young =
      static_cast<double>(o.robots) * static_cast<double>(o.policy.min_batch_age_s);
  const double month_batches = std::max(static_cast<double>(o.policy.keep_batches), young) +
                               static_cast<double>(o.policy.reservoir_batches);
  const double month_versions =
      static_cast<double>(o.policy.keep_versions + o.policy.hourly_hours) +
      std::min(o.month_days, static_cast<double>(o.policy.daily_days));
  const double per_batch =
      static_cast<double>(batch_payload.size()) + 200.0;  // payload and the row's fields
  const double per_version = static_cast<double>(model_payload.size() + state_payload.size()) +
                             1200.0 +
                             // a consolidation's lineage rows (about 40 bytes each)
                             40.0 * month_batches / static_cast<double>(o.consolidate_every);
  // The fixed part: what the end store holds beyond its rows (pages, indexes, free space).
  const double overhead =
      std::max(0.0, end_bytes - (kept_batches * per_batch) - (kept_versions * per_version));
  const double month_bytes =
      overhead + (month_batches * per_batch) + (month_versions * per_version);
  const double bound = o.bound_mb * 1e6;
  const bool ok =
      o.bound_mb <= 0.0 || (static_cast<double>(worst_bytes) <= bound && month_bytes <= bound);
  std::printf(
      "sent %lld batches (%.1f GB of payload) in %.1f simulated h; the store peaked at %.1f MB "
      "and ends at %.1f MB with %.0f batches and %.0f versions; retention ran %lld times, "
      "%.1f ms on average, worst %.1f ms, its longest transaction %.1f ms\n",
      static_cast<long long>(sent),
      static_cast<double>(sent) * static_cast<double>(batch_payload.size()) / 1e9, o.hours,
      static_cast<double>(worst_bytes) / 1e6, end_bytes / 1e6, kept_batches, kept_versions,
      static_cast<long long>(retain_runs),
      retain_runs > 0 ? retain_ms_total / static_cast<double>(retain_runs) : 0.0, worst_retain_ms,
      worst_hold_ms);
  std::printf(
      "after %.0f days: %.0f batches and %.0f versions kept, about %.1f MB (without retention: "
      "%.1f GB); bar %.0f MB: %s\n",
      o.month_days, month_batches, month_versions, month_bytes / 1e6,
      o.month_days * 86400.0 * ((static_cast<double>(o.robots) * per_batch) + per_version) / 1e9,
      o.bound_mb, ok ? "met" : "MISSED");
  if (!o.json_path.empty()) {
    std::ofstream out(o.json_path);
    out << json{{"robots", o.robots},
                {"hours", o.hours},
                {"samples", o.samples},
                {"batch_bytes", batch_payload.size()},
                {"version_bytes", model_payload.size() + state_payload.size()},
                {"policy",
                 {{"keep_versions", o.policy.keep_versions},
                  {"hourly_hours", o.policy.hourly_hours},
                  {"daily_days", o.policy.daily_days},
                  {"keep_batches", o.policy.keep_batches},
                  {"min_batch_age_s", o.policy.min_batch_age_s},
                  {"reservoir_batches", o.policy.reservoir_batches},
                  {"every_versions", o.every_versions}}},
                {"by_hour", hours},
                {"batches_sent", sent},
                {"worst_store_bytes", worst_bytes},
                {"end_store_bytes", end_bytes},
                {"retention_runs", retain_runs},
                {"retention_worst_ms", worst_retain_ms},
                {"retention_worst_transaction_ms", worst_hold_ms},
                {"rows_per_run", o.rows_per_run},
                {"month_days", o.month_days},
                {"month_store_bytes", month_bytes},
                {"bound_bytes", bound},
                {"ok", ok}}
               .dump(2)
        << "\n";
  }
  store.reset();
  if (!dir.empty()) fs::remove_all(dir);
  return ok ? 0 : 1;
}
