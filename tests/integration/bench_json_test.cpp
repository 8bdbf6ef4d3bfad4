// The evaluation and benchmark programs' --json documents follow their definitions in
// schema/attractor-bench.v1.schema.json (issue 14.7: one schema, validated for every JSON
// output), and the check catches a document without a property its definition requires. Each
// program runs in a small configuration of its own (one motion, one seed, one round), on the
// shared datasets (skipped, with the reason, when they are absent).
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "daemon_peer.hpp"
#include "datasets.hpp"
#include "json_schema.hpp"
#include "postgres_server.hpp"
#include "process.hpp"

namespace attractor::testing {
namespace {

using nlohmann::json;

class BenchJsonTest : public ::testing::Test {
 protected:
  void SetUp() override { dir_ = MakeTempDir("bench-json"); }
  void TearDown() override { std::filesystem::remove_all(dir_); }

  // Runs `program` with `args` (ATTRACTOR_DATASETS as this test has it) and returns its --json
  // document: the file `json_file` when given, else stdout. `verdict`: the exit code is the
  // program's verdict on what it measured (cluster_eval's checks, which a one-set run need not
  // pass), not a failure to run.
  json Run(const std::string& program, const std::vector<std::string>& args,
           const std::string& json_file = "", bool verdict = false) {
    const auto [rc, log] = RunProgram(program, args, dir_ + "/run.log", std::chrono::minutes(5));
    if (verdict) {
      EXPECT_TRUE(rc == 0 || rc == 1) << program << "\n" << log;
    } else {
      EXPECT_EQ(rc, 0) << program << "\n" << log;
    }
    if (!json_file.empty()) {
      std::ifstream in(json_file);
      return json::parse(in, nullptr, false);
    }
    // stdout and stderr share the log: the document is the text from the first '{' line on.
    const std::size_t start =
        log.find("\n{") == std::string::npos ? log.find('{') : log.find("\n{");
    return start == std::string::npos ? json() : json::parse(log.substr(start), nullptr, false);
  }

  std::string dir_;
};

TEST_F(BenchJsonTest, EveryBenchJsonOutputFollowsTheBenchSchema) {
#ifdef ATTRACTOR_NO_BENCHMARKS
  GTEST_SKIP() << "the benchmark programs are not built (ATTRACTOR_BUILD_BENCHMARKS=OFF)";
#else
  ATTRACTOR_REQUIRE_DATASET(angle, "lasa/Angle.csv");
  SchemaCheck check(dir_, "attractor-bench.v1.schema.json");
  const json lasa = Run(ATTRACTOR_LASA_EVAL_PATH,
                        {"--motions", "Angle", "--json", dir_ + "/l.json"}, dir_ + "/l.json");
  EXPECT_EQ(lasa["pcgmm-o1"]["Angle"]["test"].contains("e_dot"), true) << lasa.dump();
  check.Add("lasa_eval", lasa, "lasa_eval --motions Angle");
  check.Add(
      "incremental_eval",
      Run(ATTRACTOR_INCREMENTAL_EVAL_PATH,
          {"--motions", "Angle", "--repeats", "1", "--json", dir_ + "/i.json"}, dir_ + "/i.json"),
      "incremental_eval --motions Angle");
  check.Add("incremental_eval_long",
            Run(ATTRACTOR_INCREMENTAL_EVAL_PATH,
                {"--motions", "Angle", "--long", "12", "--every", "6", "--json", dir_ + "/il.json"},
                dir_ + "/il.json", /*verdict=*/true),
            "incremental_eval --long 12 --every 6 --motions Angle");
  check.Add(
      "cluster_eval",
      Run(ATTRACTOR_CLUSTER_EVAL_PATH,
          {"--seeds", "2", "--sets", "lasa/Angle", "--json", dir_ + "/c.json"}, dir_ + "/c.json",
          /*verdict=*/true),
      "cluster_eval --seeds 2 --sets lasa/Angle");
  check.Add("resemblance_eval",
            Run(ATTRACTOR_RESEMBLANCE_EVAL_PATH, {"--json", dir_ + "/r.json"}, dir_ + "/r.json"),
            "resemblance_eval");
  check.Add("daemon_bench",
            Run(ATTRACTOR_DAEMON_BENCH_PATH,
                {"--data", angle, "--rounds", "1", "--throughput-batches", "2", "--sustain-s", "0",
                 "--controllers", "0", "--compact-batches", "0", "--json"}),
            "daemon_bench --rounds 1");
  check.Add("retention_bench",
            Run(ATTRACTOR_RETENTION_BENCH_PATH,
                {"--hours", "0.02", "--robots", "2", "--every-versions", "10", "--keep-versions",
                 "5", "--keep-batches", "10", "--reservoir-batches", "10", "--min-batch-age-s",
                 "10", "--json", dir_ + "/rb.json"},
                dir_ + "/rb.json", /*verdict=*/true),
            "retention_bench --hours 0.02 --robots 2");
  {
    // The bar: a store above --bound-mb fails the run.
    const auto [rc, log] = RunProgram(ATTRACTOR_RETENTION_BENCH_PATH,
                                      {"--hours", "0.01", "--robots", "1", "--bound-mb", "0.01"},
                                      dir_ + "/rb_bar.log", std::chrono::minutes(2));
    EXPECT_EQ(rc, 1) << log;
    EXPECT_NE(log.find("bar 0 MB: MISSED"), std::string::npos) << log;
  }
  PostgresServer& server = PostgresServer::Get();
  if (!server.available() && PostgresServer::required()) FAIL() << server.why();
  if (server.available()) {
    check.Add("daemon_bench_fleet",
              Run(ATTRACTOR_DAEMON_BENCH_PATH, {"--fleet", "--data", angle, "--daemons", "1",
                                                "--skills", "1", "--takeovers", "1", "--json"}),
              "daemon_bench --fleet --daemons 1");
  } else {
    std::printf("SKIPPED daemon_bench --fleet: %s\n", server.why().c_str());
  }
  check.Run();
#endif
}

}  // namespace
}  // namespace attractor::testing
