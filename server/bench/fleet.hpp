#pragma once
// daemon_bench --fleet: several attractord sharing one PostgreSQL store, over loopback DDS, with
// a real server started in a temporary folder (tests/support/postgres_server.sh).
//  - learning throughput: for each daemon count in --daemons (default 1,2,3), a fresh database,
//    that many daemons (one learning worker each, the default), and --skills new skills whose
//    first batch (3 demonstrations: a PC-GMM + O1 fit each) is written at once: the time until
//    every skill's v1 arrived at a model reader, versions per second, and how the skills were
//    divided.
//  - takeover: two daemons, one skill; --takeovers rounds of kill -9 of its owner: the time from
//    the kill until the survivor's republished model arrives (the survivor holds the lease and
//    serves the skill), with --lease-s (default 2); the killed daemon is restarted as a standby.
// Data: a LASA motion from ATTRACTOR_DATASETS (default ../shared/datasets) or --data.
#include <algorithm>
#include <cstdio>
#include <filesystem>
#include <map>
#include <nlohmann/json.hpp>
#include <set>
#include <sstream>

#include "attractor/server/store.hpp"
#include "daemon_peer.hpp"
#include "postgres_server.hpp"

namespace attractor::bench {

using namespace attractor::testing;

struct FleetOptions {
  std::string data;
  int skills = 12;
  std::string daemons = "1,2,3";
  int takeovers = 10;
  double lease_s = 2.0;
  bool json = false;
};

inline double Seconds(Clock::duration d) { return std::chrono::duration<double>(d).count(); }

inline std::vector<int> ParseList(const std::string& text) {
  std::vector<int> out;
  std::stringstream in(text);
  for (std::string item; std::getline(in, item, ',');) out.push_back(std::stoi(item));
  return out;
}

inline double Percentile(std::vector<double> v, double p) {
  if (v.empty()) return 0;
  std::sort(v.begin(), v.end());
  const auto i = static_cast<std::size_t>(p * static_cast<double>(v.size() - 1) + 0.5);
  return v[std::min(i, v.size() - 1)];
}

struct Fleet {
  std::string uri;
  std::vector<std::unique_ptr<DaemonProcess>> daemons;
  std::vector<std::string> dirs;
  ~Fleet() {
    for (auto& d : daemons) d->Terminate();
    for (const auto& dir : dirs) std::filesystem::remove_all(dir);
  }
  DaemonProcess& Add(dds_domainid_t domain, const std::string& name, double lease_s) {
    dirs.push_back(MakeTempDir("fleet-bench-" + name));
    daemons.push_back(std::make_unique<DaemonProcess>(
        dirs.back(), domain, name,
        std::vector<std::string>{"--store", uri, "--lease-s", std::to_string(lease_s),
                                 "--log-level", "warn"}));
    daemons.back()->Start();
    return *daemons.back();
  }
};

/// Runs the fleet measurements; the exit code of daemon_bench.
inline int RunFleet(const FleetOptions& options) {
  using json = nlohmann::json;
  const std::string& data = options.data;
  const int skills = options.skills;
  const std::string& daemon_counts = options.daemons;
  const int takeovers = options.takeovers;
  const double lease_s = options.lease_s;
  const bool as_json = options.json;
  if (!std::filesystem::exists(data)) {
    std::fprintf(stderr,
                 "daemon_bench --fleet: SKIPPED: dataset %s not found (set ATTRACTOR_DATASETS)\n",
                 data.c_str());
    return 0;
  }
  PostgresServer& server = PostgresServer::Get();
  if (!server.available()) {
    std::fprintf(stderr, "daemon_bench --fleet: %s\n", server.why().c_str());
    return 1;
  }
  if (std::getenv("CYCLONEDDS_URI") == nullptr) UseLoopbackConfig();
  const dds_domainid_t domain = UniqueTestDomain();
  const core::Demonstrations demos = core::LoadCsv(data);
  Peer peer(domain);
  json out;

  // ---- Learning throughput over many skills ----
  for (const int n : ParseList(daemon_counts)) {
    Fleet fleet;
    fleet.uri = server.NewDatabase("fleet_bench_" + std::to_string(n));
    for (int i = 0; i < n; ++i) {
      DaemonProcess& d =
          fleet.Add(domain, "bench-" + std::to_string(n) + "-" + std::to_string(i), lease_s);
      if (!peer.WaitForDaemon(d.current_id())) {
        std::fprintf(stderr, "daemon_bench --fleet: a daemon did not come up:\n%s\n",
                     d.Log().c_str());
        return 1;
      }
    }
    peer.SetBatchReaders(static_cast<std::uint32_t>(n));  // every daemon reads every batch
    auto models = peer.NewModelReader();
    std::vector<dds::Message<attractor_msg_DemonstrationBatch>> batches;
    for (int s = 0; s < skills; ++s) {
      // Three demonstrations per first batch (a fit of 3 x 1000 samples), rotating.
      std::vector<int> pick;
      for (std::size_t k = 0; k < 3; ++k) {
        pick.push_back(demos.ids()[(static_cast<std::size_t>(s) + k) % demos.ids().size()]);
      }
      batches.push_back(
          WireBatch("skill-" + std::to_string(s), demos.Select(pick), 1, "robot-bench"));
    }
    const auto t0 = Clock::now();
    for (const auto& b : batches) peer.Write(b.get());
    std::set<std::string> pending;
    for (int s = 0; s < skills; ++s) pending.insert("skill-" + std::to_string(s));
    const auto deadline = Clock::now() + std::chrono::seconds(600);
    auto last_write = Clock::now();
    while (!pending.empty() && Clock::now() < deadline) {
      dds::WaitForData(peer.participant(), *models, std::chrono::seconds(1));
      for (const auto& m : models->Take(64)) {
        if (m.valid_data() && m.data().version == 1)
          pending.erase(std::string(dds::View(m.data().skill)));
      }
      peer.TakeAcks(std::chrono::milliseconds(0));
      if (Clock::now() - last_write > std::chrono::seconds(5)) {
        // A batch written before its skill's owner took it is re-sent, as a robot's outbox does.
        for (const auto& b : batches) {
          if (pending.count(std::string(dds::View(b->skill))) != 0) peer.Write(b.get());
        }
        last_write = Clock::now();
      }
    }
    const double elapsed = Seconds(Clock::now() - t0);
    if (!pending.empty()) {
      std::fprintf(stderr, "daemon_bench --fleet: %zu skills without a model after 600 s\n",
                   pending.size());
      return 1;
    }
    std::map<std::string, int> division;
    for (const server::Lease& l : server::Store::Connect(fleet.uri).ListLeases()) {
      if (!l.skill.empty()) ++division[l.owner];
    }
    json row;
    row["daemons"] = n;
    row["skills"] = skills;
    row["seconds"] = elapsed;
    row["versions_per_s"] = skills / elapsed;
    row["skills_per_daemon"] = division;
    out["throughput"].push_back(row);
  }

  // ---- Takeover ----
  std::vector<double> times;
  if (takeovers > 0) {
    Fleet fleet;
    fleet.uri = server.NewDatabase("fleet_bench_takeover");
    for (const char* name : {"take-a", "take-b"}) {
      DaemonProcess& d = fleet.Add(domain, name, lease_s);
      if (!peer.WaitForDaemon(d.current_id())) return 1;
    }
    peer.SetBatchReaders(2);
    auto first = WireBatch("take", demos.Select(std::vector<int>{demos.ids()[0]}), 1, "robot-t");
    auto models = peer.NewModelReader();
    if (!peer.Submit(first.get(), std::chrono::seconds(120)) ||
        !WaitForModel(peer.participant(), *models, "take", 1, std::chrono::seconds(120))) {
      std::fprintf(stderr, "daemon_bench --fleet: no first model of the takeover skill\n");
      return 1;
    }
    for (int r = 0; r < takeovers; ++r) {
      std::string owner;
      for (const server::Lease& l : server::Store::Connect(fleet.uri).ListLeases()) {
        if (l.skill == "take") owner = l.owner;
      }
      auto victim = std::find_if(fleet.daemons.begin(), fleet.daemons.end(),
                                 [&](const auto& d) { return d->current_id() == owner; });
      if (victim == fleet.daemons.end()) {
        std::fprintf(stderr, "daemon_bench --fleet: owner %s is not one of the daemons\n",
                     owner.c_str());
        return 1;
      }
      models->Take(64);
      const auto killed = Clock::now();
      (*victim)->Kill9();
      if (!WaitForModel(peer.participant(), *models, "take", 1, std::chrono::seconds(120))) {
        std::fprintf(stderr, "daemon_bench --fleet: no takeover in round %d\n", r);
        return 1;
      }
      times.push_back(Seconds(Clock::now() - killed));
      (*victim)->Start();
      if (!peer.WaitForDaemon((*victim)->current_id())) return 1;
    }
    out["takeover_s"] = times;
    out["takeover_p50_s"] = Percentile(times, 0.5);
    out["takeover_max_s"] = Percentile(times, 1.0);
  }
  out["lease_s"] = lease_s;
  if (as_json) {
    std::printf("%s\n", out.dump(2).c_str());
    return 0;
  }
  std::printf("daemon_bench --fleet: %s, lease_s %.1f\n", data.c_str(), lease_s);
  for (const auto& row : out["throughput"]) {
    std::printf("  %d daemon(s): %d first fits in %.2f s = %.2f versions/s; skills per daemon %s\n",
                row["daemons"].get<int>(), row["skills"].get<int>(), row["seconds"].get<double>(),
                row["versions_per_s"].get<double>(), row["skills_per_daemon"].dump().c_str());
  }
  if (!times.empty()) {
    std::printf("  takeover after kill -9 of the owner (%zu rounds): median %.2f s, max %.2f s\n",
                times.size(), Percentile(times, 0.5), Percentile(times, 1.0));
  }
  return 0;
}

}  // namespace attractor::bench
