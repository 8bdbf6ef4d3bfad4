// daemon_bench: end-to-end latency and ingest throughput of attractord over loopback DDS.
//
// Starts attractord as a separate process (its own store in a temporary folder) and plays robot
// and controller from this process:
//  - latency: per round a new skill; a first batch (PC-GMM + O1 fit) and then a second batch
//    (incremental update). For each: publication -> acknowledgement, publication -> model at a
//    subscriber, and the daemon's own split (validate, persist, queued, learn, store, publish)
//    from its STATUS reply.
//  - throughput: N small batches written back to back to one skill; batches acknowledged per
//    second (learning of them runs afterwards on the worker and is not timed here).
//  - sustained load: --publishers robots publishing --rate batches/s each into one skill for
//    --sustain-s seconds (paced by this process): ingest rate, acknowledgement latency p50 / p99,
//    the queue depth sampled every 5 s, and how many versions learned the backlog (a backlog is
//    learned as one update), then the time until the queue is empty.
//  - --controllers N (default 10) more participants, each with a model reader (controllers):
//    batch -> model at every one of them (delivery_ms: the slowest of the N, per batch).
//  - --secure: the same under DDS Security (identities made in the temporary folder with
//    deploy/security/make-identities.sh: the daemon, and one "bench" identity for this process),
//    for the cost of authentication, access control and encryption.
//  - compactness: --compact-batches one-demo batches of --compact-data (its demos in turn) into
//    one skill, then a refit (O1) on all of them: K after every version and the refit's K.
//  - --fleet: instead of the above, daemons sharing a PostgreSQL store (bench/fleet.hpp):
//    learning throughput over --skills new skills with each count of --daemons (1,2,3), and the
//    takeover time distribution over --takeovers kill -9 rounds.
// Data: a LASA motion from ATTRACTOR_DATASETS (default ../shared/datasets) or --data.
#include <CLI/CLI.hpp>
#include <algorithm>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <map>
#include <nlohmann/json.hpp>
#include <numeric>
#include <thread>

#include "daemon_peer.hpp"
#include "fleet.hpp"

namespace {

using namespace attractor;
using namespace attractor::testing;
using json = nlohmann::json;

double Ms(Clock::duration d) { return std::chrono::duration<double, std::milli>(d).count(); }

struct Stats {
  std::vector<double> values;
  double Median() const {
    if (values.empty()) return 0;
    std::vector<double> v = values;
    std::sort(v.begin(), v.end());
    return v[v.size() / 2];
  }
  double Min() const {
    return values.empty() ? 0 : *std::min_element(values.begin(), values.end());
  }
  double Max() const {
    return values.empty() ? 0 : *std::max_element(values.begin(), values.end());
  }
};

std::string DefaultData(const char* motion = "Angle") {
  const char* env = std::getenv("ATTRACTOR_DATASETS");
  const std::string root = env != nullptr && *env != '\0' ? env : ATTRACTOR_DEFAULT_DATASETS;
  return root + "/lasa/" + motion + ".csv";
}

}  // namespace

// The demonstrations resampled to `total` samples in all (each demo the same share), positions and
// velocities linearly interpolated in time: the same motion at a higher sampling rate.
core::Demonstrations Densified(const core::Demonstrations& demos, std::int64_t total) {
  std::vector<core::Trajectory> out;
  const std::int64_t per = std::max<std::int64_t>(2, total / demos.size());
  for (const core::Trajectory& t : demos.trajectories()) {
    core::Trajectory d;
    d.id = t.id;
    const Eigen::Index n = t.time.size();
    d.time = Eigen::VectorXd::LinSpaced(per, t.time(0), t.time(n - 1));
    d.position.resize(t.position.rows(), per);
    d.velocity.resize(t.velocity.rows(), per);
    Eigen::Index j = 0;
    for (Eigen::Index i = 0; i < per; ++i) {
      const double s = d.time(i);
      while (j + 2 < n && t.time(j + 1) < s) ++j;
      const double a = std::clamp((s - t.time(j)) / (t.time(j + 1) - t.time(j)), 0.0, 1.0);
      d.position.col(i) = (1.0 - a) * t.position.col(j) + a * t.position.col(j + 1);
      d.velocity.col(i) = (1.0 - a) * t.velocity.col(j) + a * t.velocity.col(j + 1);
    }
    out.push_back(std::move(d));
  }
  return core::Demonstrations(std::move(out));
}

// The daemon's peak resident memory so far (VmHWM), bytes; 0 when unknown.
double PeakRss(pid_t pid) {
  std::ifstream in("/proc/" + std::to_string(pid) + "/status");
  std::string line;
  while (std::getline(in, line)) {
    if (line.rfind("VmHWM:", 0) == 0) return std::stod(line.substr(6)) * 1024.0;
  }
  return 0.0;
}

int main(int argc, char** argv) {
  CLI::App app{"daemon_bench: attractord latency (batch -> ack -> model) and ingest throughput"};
  std::string data = DefaultData();
  int rounds = 5;
  int throughput_batches = 200;
  int domain = 0;
  bool as_json = false;
  std::string compact_data = DefaultData("CShape");
  int compact_batches = 10;
  app.add_option("--data", data, "CSV of demonstrations (LASA layout)");
  app.add_option("--rounds", rounds, "Latency rounds (one new skill each)")
      ->check(CLI::Range(1, 100));
  app.add_option("--throughput-batches", throughput_batches, "Small batches for the throughput run")
      ->check(CLI::Range(1, 100000));
  app.add_option("--domain", domain, "DDS domain id (default: a free one)");
  app.add_option("--compact-data", compact_data, "CSV for the compactness run (LASA layout)");
  app.add_option("--compact-batches", compact_batches,
                 "One-demo batches of the compactness run (0 = skip it)")
      ->check(CLI::Range(0, 1000));
  int publishers = 10;
  double rate_per_publisher = 10.0;
  double sustain_s = 30.0;
  app.add_option("--publishers", publishers, "Sustained run: robots publishing into one skill")
      ->check(CLI::Range(1, 1000))
      ->capture_default_str();
  app.add_option("--rate", rate_per_publisher, "Sustained run: batches per second per robot")
      ->check(CLI::PositiveNumber)
      ->capture_default_str();
  app.add_option("--sustain-s", sustain_s, "Sustained run: seconds of load (0 = skip it)")
      ->check(CLI::NonNegativeNumber)
      ->capture_default_str();
  int controllers = 10;
  bool secure = false;
  app.add_option("--controllers", controllers, "Controllers (participants) reading the models")
      ->check(CLI::Range(0, 100))
      ->capture_default_str();
  std::int64_t big_samples = 0;
  app.add_option("--big-samples", big_samples,
                 "Big-batch run: a first fit and an update each from one batch of this many "
                 "samples (the data's demos resampled; 0 = skip it)")
      ->check(CLI::Range(std::int64_t{0}, std::int64_t{5'000'000}));
  app.add_flag("--secure", secure, "Run secured (DDS Security), as a deployment does");
  app.add_flag("--json", as_json, "Print one JSON object");
  bench::FleetOptions fleet_options;
  bool fleet_run = false;
  app.add_flag("--fleet", fleet_run,
               "Daemons sharing a PostgreSQL store: throughput per daemon count, takeover times");
  app.add_option("--skills", fleet_options.skills,
                 "--fleet: new skills of the throughput run (the bench keeps 16 batch writers)")
      ->check(CLI::Range(1, 16))
      ->capture_default_str();
  app.add_option("--daemons", fleet_options.daemons, "--fleet: daemon counts, e.g. 1,2,3")
      ->capture_default_str();
  app.add_option("--takeovers", fleet_options.takeovers, "--fleet: kill -9 rounds (0 = skip)")
      ->check(CLI::Range(0, 1000))
      ->capture_default_str();
  app.add_option("--lease-s", fleet_options.lease_s, "--fleet: the daemons' lease_s")
      ->check(CLI::Range(0.5, 600.0))
      ->capture_default_str();
  CLI11_PARSE(app, argc, argv);
  if (fleet_run) {
    fleet_options.data = data;
    fleet_options.json = as_json;
    return bench::RunFleet(fleet_options);
  }

  if (!std::filesystem::exists(data)) {
    std::fprintf(stderr, "daemon_bench: SKIPPED: dataset %s not found (set ATTRACTOR_DATASETS)\n",
                 data.c_str());
    return 0;
  }
  if (std::getenv("CYCLONEDDS_URI") == nullptr) UseLoopbackConfig();
  const dds_domainid_t dom = domain > 0 ? domain : UniqueTestDomain();
  const core::Demonstrations demos = core::LoadCsv(data);
  if (demos.size() < 2) {
    std::fprintf(stderr, "daemon_bench: %s needs >= 2 demonstrations\n", data.c_str());
    return 2;
  }
  const std::string dir = MakeTempDir("bench");
  std::vector<std::string> daemon_args = {"--log-level", "warn"};
  if (secure) {
    const std::string make = std::string(ATTRACTOR_MAKE_IDENTITIES) + " " + dir +
                             "/ids --daemon bench-daemon --bench bench-peer >" + dir +
                             "/make.log 2>&1";
    if (std::system(make.c_str()) != 0) {
      std::fprintf(stderr, "daemon_bench: make-identities.sh failed (see %s/make.log)\n",
                   dir.c_str());
      return 1;
    }
    daemon_args.insert(daemon_args.end(), {"--identity", dir + "/ids/bench-daemon"});
    const std::string uri = "file://" + dir + "/ids/bench-peer/cyclonedds.xml";
    setenv("CYCLONEDDS_URI", uri.c_str(), 1);
  }
  DaemonProcess daemon(dir + "/store", dom, "bench", daemon_args);
  std::filesystem::create_directories(dir + "/store");
  daemon.Start();
  Peer peer(dom);
  // The controllers: participants of their own, each with a reader of every skill's models.
  struct Controller {
    dds::Participant participant;
    dds::Topic<attractor_msg_Model> topic;
    dds::Reader<attractor_msg_Model> reader;
    explicit Controller(dds_domainid_t d)
        : participant(d),
          topic(participant),
          reader(
              participant, topic,
              dds::WithPartition(dds::ModelQos(), std::string(dds::kModelPartitionPrefix) + "*")) {}
  };
  std::vector<std::unique_ptr<Controller>> fleet;
  for (int c = 0; c < controllers; ++c) fleet.push_back(std::make_unique<Controller>(dom));
  if (!peer.WaitForDaemon(daemon.current_id())) {
    std::fprintf(stderr, "daemon_bench: attractord did not come up:\n%s\n", daemon.Log().c_str());
    return 1;
  }
  auto models = peer.NewModelReader();

  // ---- Latency ----
  std::map<std::string, Stats> fit, update;
  const int d0 = demos.ids()[0];
  const int d1 = demos.ids()[1];
  for (int r = 0; r < rounds; ++r) {
    const std::string skill = "bench-" + std::to_string(r);
    for (int step = 0; step < 2; ++step) {
      const std::vector<int> pick = {step == 0 ? d0 : d1};
      auto msg = WireBatch(skill, demos.Select(pick), static_cast<std::uint64_t>(step + 1));
      const auto t0 = Clock::now();
      const auto ack = peer.Submit(msg.get(), std::chrono::seconds(60));
      const auto t_ack = Clock::now();
      if (!ack || ack->status != attractor_msg_BATCH_STATUS_ACCEPTED) {
        std::fprintf(stderr, "daemon_bench: batch not accepted: %s\n",
                     ack ? ack->reason.c_str() : "timeout");
        return 1;
      }
      const auto model =
          WaitForModel(peer.participant(), *models, skill, static_cast<std::uint64_t>(step + 1),
                       std::chrono::seconds(120));
      const auto t_model = Clock::now();
      if (!model) {
        std::fprintf(stderr, "daemon_bench: no model v%d for %s:\n%s\n", step + 1, skill.c_str(),
                     daemon.Log().c_str());
        return 1;
      }
      auto& s = step == 0 ? fit : update;
      // Every controller has it (or gets it): the slowest one's arrival.
      Clock::time_point t_all = t_model;
      for (const auto& c : fleet) {
        if (!WaitForModel(c->participant, c->reader, skill, static_cast<std::uint64_t>(step + 1),
                          std::chrono::seconds(60))) {
          std::fprintf(stderr, "daemon_bench: a controller did not get %s v%d\n", skill.c_str(),
                       step + 1);
          return 1;
        }
        t_all = std::max(t_all, Clock::now());
      }
      if (!fleet.empty()) s["delivery_ms"].values.push_back(Ms(t_all - t0));
      s["ack_ms"].values.push_back(Ms(t_ack - t0));
      s["model_ms"].values.push_back(Ms(t_model - t0));
      s["K"].values.push_back(model->params.size());
    }
  }
  const auto status = peer.Admin(attractor_msg_ADMIN_VERB_STATUS);
  if (!status) {
    std::fprintf(stderr, "daemon_bench: no STATUS reply\n");
    return 1;
  }
  for (const auto& t : status->payload["recent"]) {
    auto& s = t["version"] == 1 ? fit : update;
    for (const char* key : {"receive_s", "validate_s", "persist_s", "queued_s", "read_s", "learn_s",
                            "metrics_s", "store_s", "publish_s", "other_s", "total_s"}) {
      s[std::string(key).substr(0, std::string(key).size() - 2) + "_ms"].values.push_back(
          t[key].get<double>() * 1e3);
    }
  }

  // ---- Throughput ----
  std::vector<dds::Message<attractor_msg_DemonstrationBatch>> small;
  const core::Demonstrations tiny = demos.Select(std::vector<int>{d0}).Subsample(33);
  for (int i = 0; i < throughput_batches; ++i) {
    small.push_back(
        WireBatch("bench-throughput", tiny, static_cast<std::uint64_t>(i + 1), "robot-tput"));
  }
  const auto t0 = Clock::now();
  for (const auto& m : small) peer.Write(m.get());
  int acked = 0;
  int accepted = 0;
  const auto deadline = Clock::now() + std::chrono::seconds(300);
  while (acked < throughput_batches && Clock::now() < deadline) {
    for (const auto& [seq, a] : peer.TakeAcks(deadline - Clock::now())) {
      ++acked;
      accepted += a.status == attractor_msg_BATCH_STATUS_ACCEPTED;
    }
  }
  const double seconds = std::chrono::duration<double>(Clock::now() - t0).count();

  // ---- Sustained load from several robots into one skill ----
  json sustained;
  if (sustain_s > 0) {
    const std::string skill = "bench-sustained";
    const core::Demonstrations one = demos.Select(std::vector<int>{d0}).Subsample(10);
    // The first batch makes the model; the load is updates.
    auto first = WireBatch(skill, one, 1, "pub-0");
    if (!peer.Submit(first.get(), std::chrono::seconds(60)) ||
        !WaitForModel(peer.participant(), *models, skill, 1, std::chrono::seconds(120))) {
      std::fprintf(stderr, "daemon_bench: sustained run: no first model\n");
      return 1;
    }
    const double total_rate = publishers * rate_per_publisher;
    const auto n_batches = static_cast<std::uint64_t>(total_rate * sustain_s);
    std::vector<dds::Message<attractor_msg_DemonstrationBatch>> load;
    for (std::uint64_t i = 0; i < n_batches; ++i) {
      load.push_back(WireBatch(skill, one, i + 2, "pub-" + std::to_string(i % publishers)));
    }
    std::vector<Clock::time_point> sent(n_batches);
    const auto start = Clock::now();
    std::thread writer([&] {
      for (std::uint64_t i = 0; i < n_batches; ++i) {
        const auto due = start + std::chrono::duration_cast<Clock::duration>(
                                     std::chrono::duration<double>(i / total_rate));
        std::this_thread::sleep_until(due);  // pacing the load, not synchronisation
        sent[i] = Clock::now();
        peer.Write(load[i].get());
      }
    });
    Stats latency;
    std::vector<double> depth;
    std::uint64_t acked_load = 0;
    auto next_status = start + std::chrono::seconds(5);
    const auto load_deadline = start + std::chrono::duration_cast<Clock::duration>(
                                           std::chrono::duration<double>(sustain_s + 60.0));
    while (acked_load < n_batches && Clock::now() < load_deadline) {
      for (const auto& [seq, a] : peer.TakeAcks(std::chrono::milliseconds(200))) {
        if (seq < 2 || seq >= n_batches + 2) continue;
        ++acked_load;
        latency.values.push_back(Ms(Clock::now() - sent[seq - 2]));
      }
      if (Clock::now() >= next_status) {
        if (auto st = peer.Admin(attractor_msg_ADMIN_VERB_STATUS)) {
          depth.push_back(st->payload.value("queue_depth", 0));
        }
        next_status += std::chrono::seconds(5);
      }
    }
    writer.join();
    const double load_s = std::chrono::duration<double>(Clock::now() - start).count();
    // Drain: until the queue is empty.
    double drain_s = 0;
    int versions = 0;
    for (;;) {
      const auto st = peer.Admin(attractor_msg_ADMIN_VERB_STATUS);
      if (st && st->payload.value("queue_depth", 1) == 0) {
        for (const auto& k : st->payload["skills"]) {
          if (k.value("skill", "") == skill) versions = k.value("latest_version", 0);
        }
        break;
      }
      if (drain_s > 300) break;
      peer.TakeAcks(std::chrono::milliseconds(500));  // waits, and keeps the reader empty
      drain_s = std::chrono::duration<double>(Clock::now() - start).count() - load_s;
    }
    std::sort(latency.values.begin(), latency.values.end());
    const auto pct = [&](double q) {
      return latency.values.empty()
                 ? 0.0
                 : latency.values[static_cast<size_t>(q * (latency.values.size() - 1))];
    };
    sustained = {{"publishers", publishers},
                 {"batches_per_s_offered", total_rate},
                 {"seconds", sustain_s},
                 {"batches", n_batches},
                 {"acked", acked_load},
                 {"ingest_batches_per_s", acked_load / load_s},
                 {"ack_ms_p50", pct(0.5)},
                 {"ack_ms_p99", pct(0.99)},
                 {"queue_depth_every_5s", depth},
                 {"versions", versions},
                 {"batches_per_version",
                  versions > 1 ? static_cast<double>(n_batches) / (versions - 1) : 0.0},
                 {"drain_s", drain_s}};
  }

  // ---- Compactness: one-demo batches, then a refit on all of them ----
  std::vector<int> compact_k;
  int refit_k = 0;
  int compact_consolidations = 0;
  if (compact_batches > 0 && std::filesystem::exists(compact_data)) {
    const core::Demonstrations cdemos = core::LoadCsv(compact_data);
    const std::vector<int> ids = cdemos.ids();
    const std::string skill = "bench-compact";
    for (int b = 0; b < compact_batches; ++b) {
      const std::vector<int> pick = {ids[static_cast<size_t>(b) % ids.size()]};
      auto msg =
          WireBatch(skill, cdemos.Select(pick), static_cast<std::uint64_t>(b + 1), "robot-compact");
      const auto ack = peer.Submit(msg.get(), std::chrono::seconds(60));
      if (!ack || ack->status != attractor_msg_BATCH_STATUS_ACCEPTED) {
        std::fprintf(stderr, "daemon_bench: compact batch %d not accepted: %s\n", b + 1,
                     ack ? ack->reason.c_str() : "timeout");
        return 1;
      }
      // The batch's version from its follow-up (a consolidation may follow an update).
      const auto learned = peer.WaitForFollowUp(7, static_cast<std::uint64_t>(b + 1));
      const auto model = learned ? WaitForModel(peer.participant(), *models, skill,
                                                learned->model_version, std::chrono::seconds(120))
                                 : std::nullopt;
      if (!model) {
        std::fprintf(stderr, "daemon_bench: no compact model for batch %d\n", b + 1);
        return 1;
      }
      compact_k.push_back(model->params.size());
    }
    // The refit runs after everything the batches started: the version before it is the
    // chain's newest (an update, or the consolidation that followed one).
    const auto refit = peer.Admin(attractor_msg_ADMIN_VERB_REFIT, skill, 0, "O1");
    const auto refit_version = refit && refit->payload.contains("version")
                                   ? refit->payload["version"].get<std::uint64_t>()
                                   : 0;
    const auto refit_model = refit_version > 1
                                 ? WaitForModel(peer.participant(), *models, skill, refit_version,
                                                std::chrono::seconds(120))
                                 : std::nullopt;
    const auto listed = peer.Admin(attractor_msg_ADMIN_VERB_LIST_VERSIONS, skill);
    if (!refit_model || !listed || !listed->payload.contains("versions")) {
      std::fprintf(stderr, "daemon_bench: no refit model\n");
      return 1;
    }
    refit_k = refit_model->params.size();
    const json& versions = listed->payload["versions"];
    compact_k.back() = versions[static_cast<std::size_t>(refit_version - 2)]["K"].get<int>();
    for (const json& v : versions) {
      if (v["parameters"].value("source", "") == "consolidation") ++compact_consolidations;
    }
  }
  // ---- Big batches: a fit, then an update, each from one batch of big_samples samples ----
  json big;
  if (big_samples > 0) {
    const std::string skill = "bench-big";
    const core::Demonstrations dense = Densified(demos, big_samples);
    // Positions, velocities and times, 8 bytes each.
    const double batch_bytes =
        static_cast<double>(dense.total_samples()) * (2.0 * dense.dim() + 1.0) * 8.0;
    const double rss_before = PeakRss(daemon.process().pid());
    json runs = json::array();
    for (std::uint64_t step = 1; step <= 2; ++step) {
      auto msg = WireBatch(skill, dense, step, "robot-big");
      const auto t_sent = Clock::now();
      const auto ack = peer.Submit(msg.get(), std::chrono::seconds(300));
      const auto t_ack = Clock::now();
      if (!ack || ack->status != attractor_msg_BATCH_STATUS_ACCEPTED) {
        std::fprintf(stderr, "daemon_bench: big batch not accepted: %s\n",
                     ack ? ack->reason.c_str() : "timeout");
        return 1;
      }
      const auto model =
          WaitForModel(peer.participant(), *models, skill, step, std::chrono::seconds(600));
      const auto t_model = Clock::now();
      if (!model) {
        std::fprintf(stderr, "daemon_bench: no big model v%d:\n%s\n", static_cast<int>(step),
                     daemon.Log().c_str());
        return 1;
      }
      json run = {{"step", step == 1 ? "fit" : "update"},
                  {"ack_s", Ms(t_ack - t_sent) / 1e3},
                  {"model_s", Ms(t_model - t_sent) / 1e3},
                  {"K", model->params.size()}};
      if (const auto st = peer.Admin(attractor_msg_ADMIN_VERB_STATUS)) {
        for (const auto& t : st->payload["recent"]) {
          if (t.value("skill", "") == skill && t.value("version", 0) == static_cast<int>(step)) {
            run["daemon"] = t;
          }
        }
      }
      runs.push_back(run);
    }
    const double rss_after = PeakRss(daemon.process().pid());
    big = {{"samples", dense.total_samples()},
           {"demos", dense.size()},
           {"batch_mb", batch_bytes / 1e6},
           {"daemon_peak_rss_mb_before", rss_before / 1e6},
           {"daemon_peak_rss_mb_after", rss_after / 1e6},
           {"peak_rss_growth_over_batch", (rss_after - rss_before) / batch_bytes},
           {"runs", runs}};
  }
  daemon.Terminate();
  std::filesystem::remove_all(dir);

  const double rate = acked / seconds;
  if (as_json) {
    json j;
    for (auto* which : {&fit, &update}) {
      json part;
      for (const auto& [key, s] : *which)
        part[key] = {{"median", s.Median()}, {"min", s.Min()}, {"max", s.Max()}};
      j[which == &fit ? "first_fit" : "update"] = part;
    }
    j["throughput"] = {{"batches", throughput_batches},
                       {"acked", acked},
                       {"accepted", accepted},
                       {"samples_per_batch", tiny.total_samples()},
                       {"seconds", seconds},
                       {"batches_per_s", rate}};
    j["data"] = data;
    j["rounds"] = rounds;
    j["secure"] = secure;
    j["controllers"] = controllers;
    j["compact"] = {{"data", compact_data}, {"K_per_version", compact_k}, {"K_refit", refit_k}};
    j["sustained"] = sustained;
    if (!big.is_null()) j["big_batch"] = big;
    std::printf("%s\n", j.dump(2).c_str());
  } else {
    std::printf("daemon_bench: %s, %d rounds, %s, %d controllers (median [min, max], ms)\n",
                data.c_str(), rounds, secure ? "secured (DDS Security)" : "plain profile",
                controllers);
    for (auto* which : {&fit, &update}) {
      std::printf("  %s\n", which == &fit ? "first batch (fit)" : "second batch (update)");
      for (const char* key : {"ack_ms", "model_ms", "delivery_ms", "receive_ms", "validate_ms",
                              "persist_ms", "queued_ms", "read_ms", "learn_ms", "metrics_ms",
                              "store_ms", "publish_ms", "other_ms", "total_ms", "K"}) {
        const Stats& s = (*which)[key];
        std::printf("    %-12s %10.3f [%.3f, %.3f]\n", key, s.Median(), s.Min(), s.Max());
      }
    }
    std::printf(
        "  throughput: %d/%d batches acknowledged (%d accepted) of %d samples in %.3f s: "
        "%.0f batches/s\n",
        acked, throughput_batches, accepted, tiny.total_samples(), seconds, rate);
    if (!sustained.is_null()) {
      std::printf(
          "  sustained: %d robots x %.0f batches/s for %.0f s: %.1f batches/s acknowledged, ack "
          "p50 %.1f ms, p99 %.1f ms; queue depth every 5 s: %s; %d versions (%.1f batches per "
          "version), queue empty %.1f s after the load\n",
          publishers, rate_per_publisher, sustain_s,
          sustained["ingest_batches_per_s"].get<double>(), sustained["ack_ms_p50"].get<double>(),
          sustained["ack_ms_p99"].get<double>(), sustained["queue_depth_every_5s"].dump().c_str(),
          sustained["versions"].get<int>(), sustained["batches_per_version"].get<double>(),
          sustained["drain_s"].get<double>());
    }
    if (!big.is_null()) {
      std::printf(
          "  big batches: %lld samples in %d demos (%.1f MB); daemon peak RSS %.0f -> %.0f MB "
          "(growth %.2fx the batch)\n",
          static_cast<long long>(big["samples"].get<std::int64_t>()), big["demos"].get<int>(),
          big["batch_mb"].get<double>(), big["daemon_peak_rss_mb_before"].get<double>(),
          big["daemon_peak_rss_mb_after"].get<double>(),
          big["peak_rss_growth_over_batch"].get<double>());
      for (const json& r : big["runs"]) {
        std::printf("    %-6s submit -> ack %.3f s, submit -> model %.3f s, K = %d\n",
                    r["step"].get<std::string>().c_str(), r["ack_s"].get<double>(),
                    r["model_s"].get<double>(), r["K"].get<int>());
        if (r.contains("daemon")) {
          const json& t = r["daemon"];
          std::printf("           daemon:");
          for (const char* key :
               {"receive_s", "validate_s", "persist_s", "queued_s", "read_s", "learn_s",
                "metrics_s", "store_s", "publish_s", "other_s", "total_s"}) {
            std::printf(" %s %.3f", key, t.value(key, 0.0));
          }
          std::printf("\n");
        }
      }
    }
    if (!compact_k.empty()) {
      std::printf("  compactness (%s, one demo per batch): K per version", compact_data.c_str());
      for (int k : compact_k) std::printf(" %d", k);
      std::printf(
          "; refit on all %zu batches K = %d (incremental / refit %.2f; %d consolidation(s))\n",
          compact_k.size(), refit_k, static_cast<double>(compact_k.back()) / std::max(refit_k, 1),
          compact_consolidations);
    }
  }
  return acked == throughput_batches && accepted == throughput_batches ? 0 : 1;
}
