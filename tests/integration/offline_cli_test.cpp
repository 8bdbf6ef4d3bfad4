// attractorctl's offline commands as a user runs them: cluster, fit, update and plot on CSV files
// of generated demonstrations, with the clustering options that all of them share (the names of
// attractord's learning.clustering keys), their JSON output, the clustering file and its plot,
// and the messages of rejected option values.
#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>
#include <string>
#include <vector>

#include "attractor/core/clustering_options.hpp"
#include "daemon_peer.hpp"

namespace attractor::testing {
namespace {

using nlohmann::json;
using ::testing::HasSubstr;

class OfflineCliTest : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = MakeTempDir("offline-cli");
    WriteCsv(MakeMotion(4, 7), dir_ + "/train.csv");
    WriteCsv(MakeMotion(1, 8, 20), dir_ + "/batch.csv");
  }
  void TearDown() override { std::filesystem::remove_all(dir_); }

  // Runs attractorctl; returns the exit code and the log (stdout and stderr).
  std::pair<int, std::string> Ctl(std::vector<std::string> args) {
    return RunProgram(ATTRACTORCTL_PATH, args, dir_ + "/ctl.log");
  }
  // The one JSON line of a --json run.
  static json JsonLine(const std::string& log) {
    std::istringstream in(log);
    for (std::string line; std::getline(in, line);) {
      if (!line.empty() && line.front() == '{') return json::parse(line);
    }
    ADD_FAILURE() << "no JSON line in:\n" << log;
    return json::object();
  }

  std::string dir_;
};

TEST_F(OfflineCliTest, ClusterFitAndUpdateShareTheClusteringOptions) {
  for (const char* verb : {"cluster", "fit", "update"}) {
    const auto [rc, help] = Ctl({verb, "--help"});
    EXPECT_EQ(rc, 0) << help;
    for (const auto& option : core::ClusteringOptionTable()) {
      EXPECT_THAT(help, HasSubstr(core::ClusteringOptionFlag(option.name)))
          << verb << " lacks " << option.name;
    }
    EXPECT_THAT(help, HasSubstr("--seed"));
  }
}

TEST_F(OfflineCliTest, ClusterReportsTheBudgetAndWritesAFileThatPlotDraws) {
  const auto [rc, log] = Ctl({"cluster", "--data", dir_ + "/train.csv", "--json", "--out",
                              dir_ + "/clustering.json", "--relative-spacing", "0.02"});
  ASSERT_EQ(rc, 0) << log;
  const json j = JsonLine(log);
  EXPECT_GE(j["K"].get<int>(), 1);
  EXPECT_EQ(j["budget"]["n_points_input"], 4 * 150);
  EXPECT_LT(j["budget"]["n_points_clustered"].get<int>(), 4 * 150);
  EXPECT_EQ(j["budget"]["n_points_clustered"], j["n_points"]);
  EXPECT_GT(j["budget"]["spacing"].get<double>(), 0.0);
  EXPECT_EQ(j["budget"]["budget_capped"], false);

  std::ifstream in(dir_ + "/clustering.json");
  const json file = json::parse(in);
  EXPECT_EQ(file["format"], "attractor-clustering");
  EXPECT_EQ(file["format_version"], 1);
  EXPECT_EQ(file["K"], j["K"]);
  EXPECT_EQ(file["points"]["label"].size(), 4u * 150u);
  EXPECT_EQ(file["options"]["relative_spacing"], "0.02");
  int clustered = 0;
  for (const auto& c : file["points"]["clustered"]) clustered += c.get<bool>();
  EXPECT_EQ(clustered, j["budget"]["n_points_clustered"].get<int>());
  for (const auto& l : file["points"]["label"]) {
    EXPECT_GE(l.get<int>(), 0);
    EXPECT_LT(l.get<int>(), j["K"].get<int>());
  }

  const auto [prc, plog] =
      Ctl({"plot", "--clustering", dir_ + "/clustering.json", "--out", dir_ + "/c.png"});
  ASSERT_EQ(prc, 0) << plog;
  std::ifstream png(dir_ + "/c.png", std::ios::binary);
  char magic[8] = {};
  png.read(magic, 8);
  EXPECT_EQ(std::string(magic + 1, 3), "PNG");

  // A file that is not a clustering, and plot with neither input, are refused with exit 2.
  { std::ofstream(dir_ + "/not.json") << "{\"format\": \"something else\"}"; }
  const auto [brc, blog] =
      Ctl({"plot", "--clustering", dir_ + "/not.json", "--out", dir_ + "/x.png"});
  EXPECT_EQ(brc, 2);
  EXPECT_THAT(blog, HasSubstr("format: must be \"attractor-clustering\""));
  const auto [nrc, nlog] = Ctl({"plot", "--out", dir_ + "/x.png"});
  EXPECT_EQ(nrc, 2);
  EXPECT_THAT(nlog, HasSubstr("give --model MODEL.pb (a model) or --clustering FILE.json"));
}

TEST_F(OfflineCliTest, RejectedOptionValuesNameTheFlagTheValueAndTheRule) {
  struct Case {
    std::vector<std::string> flag;
    std::string message;
  };
  const std::vector<Case> cases{
      {{"--relative-spacing", "0.7"}, "--relative-spacing = 0.7: must be in [0, 0.5]"},
      {{"--relative-spacing", "wide"}, "--relative-spacing = \"wide\": must be a number"},
      {{"--max-points", "1"}, "--max-points = 1: must be >= 2"},
      {{"--rule", "mine"}, "--rule = \"mine\": must be paper or reference"},
      {{"--similarity", "fuzzy"}, "--similarity = \"fuzzy\": must be sparse or dense"},
      {{"--neighbors", "-3"}, "--neighbors = -3: must be >= 0"},
      {{"--sweeps", "0"}, "--sweeps = 0: must be >= 1"},
      {{"--method", "kmeans"}, "--method = \"kmeans\": must be one of pcgmm, em, crp"},
  };
  for (const Case& c : cases) {
    for (const char* verb : {"cluster", "fit"}) {
      std::vector<std::string> args{verb, "--data", dir_ + "/train.csv"};
      if (std::string(verb) == "fit") args.insert(args.end(), {"--out", dir_ + "/m.pb"});
      args.insert(args.end(), c.flag.begin(), c.flag.end());
      const auto [rc, log] = Ctl(args);
      EXPECT_EQ(rc, 2) << verb << " " << c.flag[0] << "\n" << log;
      EXPECT_THAT(log, HasSubstr(c.message)) << verb;
    }
  }
}

TEST_F(OfflineCliTest, FitThenUpdateConsolidatesUnlessAskedNot) {
  const auto [frc, flog] = Ctl(
      {"fit", "--data", dir_ + "/train.csv", "--variant", "o1", "--out", dir_ + "/m.pb", "--json"});
  ASSERT_EQ(frc, 0) << flog;
  const json fit = JsonLine(flog);
  EXPECT_EQ(fit["stable"], true);
  EXPECT_LT(fit["n_points_clustered"].get<int>(), fit["n_points"].get<int>());
  EXPECT_EQ(fit["budget"]["n_points_clustered"], fit["n_points_clustered"]);

  const auto [urc, ulog] = Ctl({"update", "--model", dir_ + "/m.pb", "--data", dir_ + "/batch.csv",
                                "--out", dir_ + "/m2.pb", "--json"});
  ASSERT_EQ(urc, 0) << ulog;
  const json up = JsonLine(ulog);
  EXPECT_EQ(up["stable"], true);
  ASSERT_TRUE(up.contains("consolidated"));
  EXPECT_EQ(up["K_after"].get<int>(), up["K_before"].get<int>() +
                                          static_cast<int>(up["added"].size()) -
                                          static_cast<int>(up["consolidated"].size()));
  // The batch is clustered at the model's spacing, recorded by fit.
  EXPECT_DOUBLE_EQ(up["budget"]["spacing"].get<double>(), fit["budget"]["spacing"].get<double>());

  const auto [nrc, nlog] = Ctl({"update", "--model", dir_ + "/m.pb", "--data", dir_ + "/batch.csv",
                                "--out", dir_ + "/m3.pb", "--json", "--no-consolidate"});
  ASSERT_EQ(nrc, 0) << nlog;
  const json plain = JsonLine(nlog);
  EXPECT_TRUE(plain["consolidated"].empty());
  EXPECT_EQ(plain["K_after"].get<int>(),
            plain["K_before"].get<int>() + static_cast<int>(plain["added"].size()));
}

}  // namespace
}  // namespace attractor::testing
