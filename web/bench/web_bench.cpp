// web_bench: how fast attractor-web serves its two heavy pages, over real HTTP on loopback.
//
//   web_bench [--repeats N] [--datasets DIR]
//
// 1. A skill page with 1,000 versions and 1,000 batches (GET /skills/S), bar: worst < 300 ms.
// 2. A version's figure (GET /skills/S/versions/V/figure.svg) of a model fitted here (PC-GMM +
//    O1 through Ipopt) on LASA CShape with the demonstrations of its 7 batches (one demo each)
//    and their reproductions, drawn cold each time (a new version number: no cache), bar:
//    worst < 200 ms.
// The console answers from an admin function that returns the daemon's documents as the daemon
// sends them (JSON text in payload_json, model and batch files as bytes): what is timed is the
// console (parsing, rendering, plotting, HTTP); the DDS exchange itself is daemon_bench's.
// Exit status 1 when a worst case misses its bar; the LASA part is skipped, with a message,
// when the data set folder is absent.
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <nlohmann/json.hpp>
#include <string>
#include <thread>
#include <vector>

#include "attractor/learning/pipeline.hpp"
#include "attractor/model/demonstrations.hpp"
#include "attractor/model/model_io.hpp"
#include "attractor/web/console.hpp"

// Last: <httplib.h> brings <resolv.h>, whose macro _res breaks Eigen headers included after it.
#include <httplib.h>

namespace {

using attractor::client::AdminCall;
using attractor::client::AdminResult;
using attractor::client::AdminVerb;
using nlohmann::json;

constexpr int kVersions = 1000;
constexpr int kBatches = 1000;
constexpr const char* kSkill = "reach";

json VersionRecord(int v) {
  json metrics = {{"converged_fraction", 1.0}, {"dtwd", 2400.0 + v},
                  {"e_dot", 0.02 + v * 1e-5},  {"extent", 63.6},
                  {"fit_time_s", 0.013},       {"max_final_distance", 0.6},
                  {"n_points", 574},           {"rmse", 10.8},
                  {"tolerance", 0.636},        {"warnings", json::array()}};
  json options = {{"align_endpoints", true},
                  {"clustering",
                   {{"data_budget", {{"max_points", 4000}, {"relative_spacing", 0.015}}},
                    {"method", "pcgmm"},
                    {"pcgmm", {{"alpha", 2.0}, {"sweeps", 50}}},
                    {"seed", 1}}},
                  {"merge", {{"consolidate", true}, {"tau", 1.0}}},
                  {"optimize", {{"max_iterations", 1000}, {"variant", "o1"}}}};
  return json{
      {"skill", kSkill},
      {"version", v},
      {"parent_version", v - 1},
      {"K", 5 + v % 4},
      {"stable", true},
      {"status", "ok"},
      {"failure_reason", ""},
      {"created_at", "2026-12-22T03:33:00.255Z"},
      {"active", v == kVersions},
      {"variant", "o1"},
      {"e_dot", 0.02 + v * 1e-5},
      {"tags", v % 50 == 0 ? json::array({"tested-on-r2"}) : json::array()},
      {"note", v % 100 == 0 ? "checked on the bench\nsecond line" : ""},
      {"review", ""},
      {"review_reason", ""},
      {"metrics", metrics},
      {"parameters", {{"source", "update"}, {"variant", "o1"}, {"seed", 1}, {"options", options}}}};
}

json BatchRecord(int b) {
  return json{{"batch_id", b},
              {"robot", "robot-" + std::to_string(b % 7)},
              {"epoch", 1797910379806489709LL},
              {"sequence", b},
              {"received_at", "2026-12-22T03:33:00.230Z"},
              {"demos", 3},
              {"samples", 3000},
              {"status", b % 97 == 0 ? "excluded" : "learned"},
              {"reason", ""},
              {"version", std::min(b, kVersions)},
              {"resemblance", {{"e_dot", 0.05}, {"outside_fraction", 0.02}, {"extent_ratio", 1.0}}},
              {"warnings", json::array()}};
}

struct Stats {
  double best = 0, median = 0, worst = 0;
};

Stats Summarise(std::vector<double> ms) {
  std::sort(ms.begin(), ms.end());
  return Stats{ms.front(), ms[ms.size() / 2], ms.back()};
}

}  // namespace

int main(int argc, char** argv) {
  int repeats = 20;
  std::string datasets =
      std::getenv("ATTRACTOR_DATASETS") ? std::getenv("ATTRACTOR_DATASETS") : "../shared/datasets";
  for (int i = 1; i + 1 < argc; i += 2) {
    const std::string flag = argv[i];
    if (flag == "--repeats") {
      repeats = std::max(3, std::atoi(argv[i + 1]));
    } else if (flag == "--datasets") {
      datasets = argv[i + 1];
    } else {
      std::fprintf(stderr, "web_bench: unknown flag %s (--repeats N, --datasets DIR)\n", argv[i]);
      return 2;
    }
  }

  // The daemon's documents.
  json versions = json::array();
  for (int v = 1; v <= kVersions; ++v) versions.push_back(VersionRecord(v));
  json batches = json::array();
  for (int b = 1; b <= kBatches; ++b) batches.push_back(BatchRecord(b));
  const std::string versions_text = json{{"skill", kSkill}, {"versions", versions}}.dump();
  const std::string batches_text = json{{"skill", kSkill}, {"batches", batches}}.dump();
  const std::string skills_text =
      json{{"skills", json::array({json{{"skill", kSkill},
                                        {"active_version", kVersions},
                                        {"latest_version", kVersions},
                                        {"pinned", false},
                                        {"created_at", "2026-12-22T03:33:00.230Z"},
                                        {"batches", kBatches},
                                        {"queue_depth", 0},
                                        {"quarantined", ""}}})}}
          .dump();

  // The figure's model and batches: a real fit on LASA CShape.
  std::string model_bytes;
  std::vector<std::string> batch_bytes;
  const std::filesystem::path cshape = std::filesystem::path(datasets) / "lasa" / "CShape.csv";
  const bool have_lasa = std::filesystem::exists(cshape);
  if (have_lasa) {
    const attractor::core::Demonstrations demos = attractor::core::LoadCsv(cshape.string());
    attractor::core::FitOptions options;
    const attractor::core::FitResult fit = attractor::core::FitModel(demos, options);
    model_bytes = attractor::core::SerializeModel(attractor::core::ModelFileFromFit(fit, options));
    for (const attractor::core::Trajectory& t : demos.trajectories()) {
      attractor::core::DemonstrationBatch b;
      b.skill = kSkill;
      b.demonstrations = attractor::core::Demonstrations({t});
      batch_bytes.push_back(attractor::core::SerializeDemonstrations(b));
    }
  } else {
    std::printf("web_bench: SKIPPED the figure: %s not found (set ATTRACTOR_DATASETS)\n",
                cshape.c_str());
  }

  const auto admin = [&](const AdminCall& call) {
    AdminResult r;
    r.replied = true;
    r.status = attractor::client::AdminStatus::kOk;
    switch (call.verb) {
      case AdminVerb::kListSkills:
        r.payload_json = skills_text;
        break;
      case AdminVerb::kListVersions:
        r.payload_json = versions_text;
        break;
      case AdminVerb::kListBatches:
        r.payload_json = batches_text;
        break;
      case AdminVerb::kShow:
      case AdminVerb::kExport: {
        json v = VersionRecord(static_cast<int>(call.version));
        json lineage = json::array();
        for (std::size_t i = 1; i <= batch_bytes.size(); ++i) lineage.push_back(i);
        v["lineage"] = lineage;
        v["dim"] = 2;
        r.payload_json = v.dump();
        if (call.verb == AdminVerb::kExport) r.payload = model_bytes;
        break;
      }
      case AdminVerb::kExportBatch:
        r.payload = batch_bytes.at(std::stoul(call.payload) - 1);
        r.payload_json = BatchRecord(std::stoi(call.payload)).dump();
        break;
      default:
        r.payload_json = "{}";
    }
    return r;
  };

  attractor::web::Console console(admin, attractor::web::ConsoleOptions{});
  httplib::Server server;
  console.Mount(server);
  const int port = server.bind_to_any_port("127.0.0.1");
  // Bound already: connections wait in the backlog until the accept loop runs.
  std::thread serving([&server] { server.listen_after_bind(); });
  httplib::Client client("127.0.0.1", port);
  client.set_read_timeout(60);

  const auto time_get = [&client](const std::string& path, std::size_t* bytes) {
    const auto start = std::chrono::steady_clock::now();
    const httplib::Result res = client.Get(path);
    const double ms =
        std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - start).count();
    if (!res || res->status != 200) {
      std::fprintf(stderr, "web_bench: GET %s failed (%d)\n", path.c_str(), res ? res->status : -1);
      std::exit(1);
    }
    *bytes = res->body.size();
    return ms;
  };

  bool ok = true;
  std::printf("web_bench: %d requests each, over HTTP on loopback\n", repeats);
  std::printf("%-44s %9s %9s %9s %9s %10s  %s\n", "page", "best ms", "median", "worst", "bar",
              "bytes", "verdict");
  {
    std::vector<double> ms;
    std::size_t bytes = 0;
    for (int i = 0; i < repeats; ++i) ms.push_back(time_get("/skills/reach", &bytes));
    const Stats s = Summarise(ms);
    const bool pass = s.worst < 300.0;
    ok = ok && pass;
    std::printf("%-44s %9.1f %9.1f %9.1f %9s %10zu  %s\n",
                "skill page, 1,000 versions + 1,000 batches", s.best, s.median, s.worst, "300",
                bytes, pass ? "ok" : "MISSED");
  }
  if (have_lasa) {
    std::vector<double> ms;
    std::size_t bytes = 0;
    for (int i = 0; i < repeats; ++i) {
      ms.push_back(
          time_get("/skills/reach/versions/" + std::to_string(i + 1) + "/figure.svg", &bytes));
    }
    const Stats s = Summarise(ms);
    const bool pass = s.worst < 200.0;
    ok = ok && pass;
    std::printf("%-44s %9.1f %9.1f %9.1f %9s %10zu  %s\n", "version figure (CShape, 7 demos), cold",
                s.best, s.median, s.worst, "200", bytes, pass ? "ok" : "MISSED");
  }
  server.stop();
  serving.join();
  return ok ? 0 : 1;
}
