// attractorctl's offline commands as a user runs them: cluster, fit, update and plot on CSV files
// of generated demonstrations, with the clustering options that all of them share (the names of
// attractord's learning.clustering keys), their JSON output, the clustering file and its plot,
// and the messages of rejected option values.
#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <iterator>
#include <nlohmann/json.hpp>
#include <regex>
#include <sstream>
#include <string>
#include <vector>

#include "attractor/learning/clustering_options.hpp"
#include "attractor/learning/metrics.hpp"
#include "bag_writer.hpp"
#include "daemon_peer.hpp"
#include "json_schema.hpp"

namespace attractor::testing {
namespace {

using nlohmann::json;
using ::testing::HasSubstr;
using ::testing::Not;

std::string ReadFile(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  return {std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>()};
}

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
  EXPECT_EQ(file["format_version"], 2);
  EXPECT_EQ(file["K"], j["K"]);
  // The mixture in the model file's form, the same in --json and in the file.
  ASSERT_EQ(file["mixture"]["components"].size(), j["K"].get<size_t>());
  EXPECT_EQ(file["mixture"], j["mixture"]);
  EXPECT_EQ(file["mixture"]["components"][0]["covariance"]["rows"], 2);
  EXPECT_EQ(file["mixture"]["components"][0]["covariance"]["data"].size(), 4u);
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

  // A file of format 1 (priors, means, covariances as lists of rows) is read too, to the same
  // figure.
  json v1 = file;
  v1["format_version"] = 1;
  v1.erase("mixture");
  v1["priors"] = json::array();
  v1["means"] = json::array();
  v1["covariances"] = json::array();
  for (const json& c : file["mixture"]["components"]) {
    v1["priors"].push_back(c["prior"]);
    v1["means"].push_back(c["mean"]["data"]);
    const json& d = c["covariance"]["data"];
    v1["covariances"].push_back(
        json::array({json::array({d[0], d[1]}), json::array({d[2], d[3]})}));
  }
  { std::ofstream(dir_ + "/v1.json") << v1.dump(); }
  const auto [v1rc, v1log] =
      Ctl({"plot", "--clustering", dir_ + "/v1.json", "--out", dir_ + "/c1.png"});
  ASSERT_EQ(v1rc, 0) << v1log;
  EXPECT_EQ(ReadFile(dir_ + "/c1.png"), ReadFile(dir_ + "/c.png"));
  // A covariance of the wrong size is refused, naming the field.
  json bad = file;
  bad["mixture"]["components"][1]["covariance"]["rows"] = 3;
  { std::ofstream(dir_ + "/badcov.json") << bad.dump(); }
  const auto [bcrc, bclog] =
      Ctl({"plot", "--clustering", dir_ + "/badcov.json", "--out", dir_ + "/x.png"});
  EXPECT_EQ(bcrc, 2);
  EXPECT_THAT(bclog, HasSubstr("mixture.components[1].covariance: must be 2 x 2 (rows 3, cols 2)"));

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

// Every program's --help ends with its exit codes, a refusal (credentials, permissions) being 3
// everywhere (the README's table).
TEST_F(OfflineCliTest, EveryProgramsHelpEndsWithItsExitCodes) {
  for (const std::string program : {ATTRACTORCTL_PATH, ATTRACTORD_PATH, ATTRACTOR_ROBOT_PATH,
                                    ATTRACTOR_CONTROLLER_PATH, ATTRACTOR_ROS2_BRIDGE_PATH}) {
    const auto [rc, log] = RunProgram(program, {"--help"}, dir_ + "/help.log");
    EXPECT_EQ(rc, 0) << program << ": " << log;
    EXPECT_THAT(log, HasSubstr("Exit codes: 0 ")) << program;
    EXPECT_THAT(log, HasSubstr(" 3 ")) << program;
    EXPECT_THAT(log, HasSubstr("credentials refused")) << program;
  }
}

// The text output in words and counts people read: the optimizer's status explained, the
// per-sample DTWD beside the raw one, "1 demo" (not "1 demos").
TEST_F(OfflineCliTest, TextOutputSaysWhatTheNumbersMean) {
  const auto [frc, flog] =
      Ctl({"fit", "--data", dir_ + "/train.csv", "--variant", "o1", "--out", dir_ + "/m.pb"});
  ASSERT_EQ(frc, 0) << flog;
  EXPECT_THAT(flog, ::testing::ContainsRegex("optimization \\(o1\\): [A-Za-z_]+ \\(converged: "));
  EXPECT_THAT(flog,
              ::testing::ContainsRegex(
                  R"(train: RMSE [^,]+, e_dot [^,]+, DTWD [0-9.e+]+ \([0-9.e+-]+ per sample\))"));
  const auto [urc, ulog] = Ctl({"update", "--model", dir_ + "/m.pb", "--data", dir_ + "/batch.csv",
                                "--out", dir_ + "/m2.pb"});  // batch.csv has one demo
  ASSERT_EQ(urc, 0) << ulog;
  EXPECT_THAT(ulog, HasSubstr(" points of 1 demo ("));
  EXPECT_THAT(ulog, ::testing::Not(HasSubstr("1 demos")));
  const auto [erc, elog] =
      Ctl({"eval", "--model", dir_ + "/m2.pb", "--data", dir_ + "/train.csv", "--json"});
  ASSERT_EQ(erc, 0) << elog;
  const json e = JsonLine(elog);
  EXPECT_GT(e["dtwd_per_sample"].get<double>(), 0.0);
  EXPECT_LT(e["dtwd_per_sample"].get<double>(), e["dtwd"].get<double>());
  // The fitted points add up along the lineage: the fit's plus the batch's.
  const auto [src, slog] = Ctl({"show", "--model", dir_ + "/m2.pb", "--json"});
  ASSERT_EQ(src, 0) << slog;
  const json shown = JsonLine(slog);
  // (uint64 is a string in protobuf's JSON mapping)
  EXPECT_GT(std::stoull(shown["provenance"].value("n_points_fitted", "0")),
            std::stoull(shown["provenance"].value("n_points", "0")))
      << slog;
}

// The demonstrations of `demos` in another unit (positions and velocities times `scale`), with
// the columns in the order `header` names them (any order of demo,t,x,y,vx,vy).
void WriteScaledCsv(const core::Demonstrations& demos, const std::string& path, double scale,
                    const std::vector<std::string>& header) {
  std::ofstream out(path);
  out.precision(17);
  for (size_t c = 0; c < header.size(); ++c) out << (c ? "," : "") << header[c];
  out << "\n";
  for (const core::Trajectory& t : demos.trajectories()) {
    for (int i = 0; i < t.size(); ++i) {
      for (size_t c = 0; c < header.size(); ++c) {
        const std::string& h = header[c];
        if (c) out << ",";
        if (h == "demo") out << t.id;
        if (h == "t") out << t.time(i);
        if (h == "x" || h == "px") out << scale * t.position(0, i);
        if (h == "y" || h == "py") out << scale * t.position(1, i);
        if (h == "vx") out << scale * t.velocity(0, i);
        if (h == "vy") out << scale * t.velocity(1, i);
      }
      out << "\n";
    }
  }
}

// 1. The same motion in millimetres and in metres: the same model and verdicts, the distances
// scaled by 1000 (the tolerance is 1 % of the data's extent); --tolerance is absolute.
TEST_F(OfflineCliTest, TheSameMotionInMillimetresAndMetresGetsTheSameVerdicts) {
  const core::Demonstrations demos = MakeMotion(4, 7);
  WriteScaledCsv(demos, dir_ + "/mm.csv", 1.0, {"demo", "t", "x", "y", "vx", "vy"});
  // In metres, and with the velocity columns in another order: matched by name.
  WriteScaledCsv(demos, dir_ + "/m.csv", 1e-3, {"demo", "t", "x", "y", "vy", "vx"});
  json fit[2];
  json eval[2];
  const char* units[2] = {"mm", "m"};
  for (int u = 0; u < 2; ++u) {
    const std::string data = dir_ + "/" + units[u] + ".csv";
    const std::string model = dir_ + "/" + units[u] + ".pb";
    const auto [rc, log] = Ctl({"fit", "--data", data, "--demos", "0-2", "--out", model, "--json"});
    ASSERT_EQ(rc, 0) << log;
    fit[u] = JsonLine(log);
    const auto [erc, elog] =
        Ctl({"eval", "--model", model, "--data", data, "--demos", "3", "--json"});
    ASSERT_EQ(erc, 0) << elog;
    eval[u] = JsonLine(elog);
  }
  EXPECT_EQ(fit[0]["K"], fit[1]["K"]);
  EXPECT_NEAR(fit[1]["train"]["e_dot"].get<double>(), fit[0]["train"]["e_dot"].get<double>(), 1e-6);
  for (const json* j : {&fit[0]["train"], &fit[1]["train"], &eval[0], &eval[1]}) {
    EXPECT_EQ((*j)["converged_fraction"], 1.0) << j->dump();
  }
  for (int u = 0; u < 2; ++u) {
    // A fit's tolerance is 1 % of its data's extent; eval judges with the model's own.
    EXPECT_NEAR(fit[u]["train"]["tolerance"].get<double>(),
                0.01 * fit[u]["train"]["extent"].get<double>(), 1e-12);
    EXPECT_EQ(eval[u]["tolerance"], fit[u]["train"]["tolerance"]) << eval[u].dump();
    EXPECT_EQ(eval[u]["tolerance_source"], "model");
    EXPECT_EQ(eval[u]["judged"], true);
  }
  for (const char* key : {"dtwd", "rmse", "tolerance", "extent", "max_final_distance"}) {
    EXPECT_NEAR(fit[1]["train"][key].get<double>() * 1e3, fit[0]["train"][key].get<double>(),
                1e-4 * fit[0]["train"][key].get<double>())
        << key;
    EXPECT_NEAR(eval[1][key].get<double>() * 1e3, eval[0][key].get<double>(),
                1e-4 * eval[0][key].get<double>())
        << key;
  }
  // eval --reproductions: the reproduced trajectories as a CSV that reads back.
  const auto [prc, plog] = Ctl({"eval", "--model", dir_ + "/mm.pb", "--data", dir_ + "/mm.csv",
                                "--demos", "3", "--reproductions", dir_ + "/rep.csv", "--json"});
  ASSERT_EQ(prc, 0) << plog;
  std::ifstream rep(dir_ + "/rep.csv");
  std::string header;
  std::getline(rep, header);
  EXPECT_EQ(header, "demo,t,x,y,vx,vy");
  const auto [rrc, rlog] =
      Ctl({"eval", "--model", dir_ + "/mm.pb", "--data", dir_ + "/rep.csv", "--json"});
  ASSERT_EQ(rrc, 0) << rlog;
  // The model's own motion (up to the alignment of its end, within the tolerance, onto x*).
  EXPECT_LT(JsonLine(rlog)["e_dot"].get<double>(), 1e-3);
  EXPECT_EQ(JsonLine(rlog)["converged_fraction"], 1.0);

  // An absolute --tolerance of 0.5 is 0.5 m on data in metres: every reproduction "arrives" at
  // its start, which the DTWD shows.
  const auto [trc, tlog] = Ctl({"eval", "--model", dir_ + "/m.pb", "--data", dir_ + "/m.csv",
                                "--demos", "3", "--json", "--tolerance", "0.5"});
  ASSERT_EQ(trc, 0) << tlog;
  const json absolute = JsonLine(tlog);
  EXPECT_EQ(absolute["tolerance"], 0.5);
  EXPECT_GT(absolute["max_final_distance"].get<double>(),
            50.0 * eval[1]["max_final_distance"].get<double>());
  const auto [frc, flog] = Ctl({"fit", "--data", dir_ + "/m.csv", "--out", dir_ + "/t.pb", "--json",
                                "--tolerance", "0.0001"});
  ASSERT_EQ(frc, 0) << flog;
  EXPECT_EQ(JsonLine(flog)["train"]["tolerance"], 0.0001);
  const std::vector<std::vector<std::string>> bad{
      {"fit", "--data", dir_ + "/m.csv", "--out", dir_ + "/x.pb", "--tolerance", "-1"},
      {"eval", "--data", dir_ + "/m.csv", "--model", dir_ + "/m.pb", "--tolerance", "0"}};
  for (const auto& args : bad) {
    const auto [brc, blog] = Ctl(args);
    EXPECT_EQ(brc, 2) << blog;
    EXPECT_THAT(blog, HasSubstr("--tolerance")) << blog;
  }
}

// 2. Columns are matched by name or refused with the layout expected (exit 2), never guessed.
TEST_F(OfflineCliTest, CsvColumnsAreMatchedByNameOrRefused) {
  const core::Demonstrations demos = MakeMotion(3, 7);
  WriteScaledCsv(demos, dir_ + "/pv.csv", 1.0, {"demo", "t", "px", "py", "vx", "vy"});
  const auto [rc, log] =
      Ctl({"fit", "--data", dir_ + "/pv.csv", "--out", dir_ + "/pv.pb", "--json"});
  ASSERT_EQ(rc, 0) << log;
  EXPECT_EQ(JsonLine(log)["M"], 2);
  { std::ofstream(dir_ + "/odd.csv") << "demo,t,x,y,vz,vy\n0,0,1,2,3,4\n0,1,1,2,3,4\n"; }
  const auto [brc, blog] = Ctl({"fit", "--data", dir_ + "/odd.csv", "--out", dir_ + "/o.pb"});
  EXPECT_EQ(brc, 2) << blog;
  EXPECT_THAT(blog, HasSubstr("position column 'x' has no velocity column 'vx'"));
  EXPECT_THAT(blog, HasSubstr("e.g. demo,t,x,y,vx,vy or demo,t,px,py,vx,vy"));
}

// 4. Caps are reported (human output and --json) and fail the fit unless --best-effort.
TEST_F(OfflineCliTest, CapsAreReportedAndFailTheFitUnlessBestEffort) {
  const std::string data = dir_ + "/train.csv";
  const auto [rc, log] =
      Ctl({"fit", "--data", data, "--out", dir_ + "/capped.pb", "--json", "--max-seconds", "1e-9"});
  EXPECT_EQ(rc, 3) << log;
  const json j = JsonLine(log);
  EXPECT_EQ(j["optimizer_status"], "Time_Limit_Exceeded");
  EXPECT_EQ(j["capped"], true);
  EXPECT_EQ(j["out"], nullptr);
  ASSERT_FALSE(j["warnings"].empty()) << j.dump();
  EXPECT_EQ(j["warnings"][0]["code"], "optimizer_time_limit");
  EXPECT_EQ(j["warnings"][0]["cap"], true);
  EXPECT_FALSE(std::filesystem::exists(dir_ + "/capped.pb"));
  EXPECT_THAT(log, HasSubstr("--best-effort"));

  const auto [hrc, hlog] = Ctl({"fit", "--data", data, "--out", dir_ + "/capped.pb",
                                "--max-seconds", "1e-9", "--best-effort"});
  EXPECT_EQ(hrc, 0) << hlog;
  EXPECT_THAT(hlog, HasSubstr("warning: the optimizer reached its time limit"));
  EXPECT_THAT(hlog, HasSubstr("[optimizer_time_limit]"));
  EXPECT_TRUE(std::filesystem::exists(dir_ + "/capped.pb"));

  // EM at its largest K.
  const auto [erc, elog] = Ctl({"fit", "--data", data, "--out", dir_ + "/em.pb", "--json",
                                "--method", "em", "--k-max", "2"});
  EXPECT_EQ(erc, 3) << elog;
  const json em = JsonLine(elog);
  ASSERT_FALSE(em["warnings"].empty()) << em.dump();
  EXPECT_EQ(em["warnings"][0]["code"], "em_k_max");
  // Without caps: no warning, exit 0.
  const auto [orc, olog] = Ctl({"fit", "--data", data, "--out", dir_ + "/ok.pb", "--json"});
  ASSERT_EQ(orc, 0) << olog;
  EXPECT_EQ(JsonLine(olog)["warnings"], json::array());
  EXPECT_EQ(JsonLine(olog)["optimizer_status"], "Solve_Succeeded");
}

// 4. Progress on stderr: lines when stderr is not a terminal (every interval), none with --quiet.
TEST_F(OfflineCliTest, ProgressLinesUnlessQuiet) {
  ASSERT_EQ(setenv("ATTRACTOR_PROGRESS_INTERVAL_S", "0", 1), 0);
  const auto [rc, log] = Ctl({"fit", "--data", dir_ + "/train.csv", "--out", dir_ + "/p.pb"});
  const auto [qrc, qlog] =
      Ctl({"fit", "--data", dir_ + "/train.csv", "--out", dir_ + "/q.pb", "--quiet"});
  ASSERT_EQ(setenv("ATTRACTOR_PROGRESS_INTERVAL_S", "soon", 1), 0);
  const auto [brc, blog] = Ctl({"fit", "--data", dir_ + "/train.csv", "--out", dir_ + "/b.pb"});
  ASSERT_EQ(unsetenv("ATTRACTOR_PROGRESS_INTERVAL_S"), 0);
  ASSERT_EQ(rc, 0) << log;
  EXPECT_THAT(log, HasSubstr("attractorctl fit: clustering "));
  EXPECT_THAT(log, HasSubstr("attractorctl fit: optimization iteration "));
  EXPECT_THAT(log, HasSubstr("attractorctl fit: metrics "));
  ASSERT_EQ(qrc, 0) << qlog;
  EXPECT_THAT(qlog, Not(HasSubstr("attractorctl fit: clustering")));
  EXPECT_EQ(brc, 2) << blog;
  EXPECT_THAT(blog, HasSubstr("ATTRACTOR_PROGRESS_INTERVAL_S = \"soon\""));
}

// 5. Warnings about the data: demonstrations that end apart, or start at x*.
TEST_F(OfflineCliTest, DataThatDoesNotFitOneAttractorIsFlagged) {
  core::Demonstrations demos = MakeMotion(3, 7);
  std::vector<core::Trajectory> moved = demos.trajectories();
  moved[2].position.row(0).array() += 30.0;  // ends 30 units from the others
  WriteCsv(core::Demonstrations(moved), dir_ + "/apart.csv");
  const auto [rc, log] =
      Ctl({"fit", "--data", dir_ + "/apart.csv", "--out", dir_ + "/a.pb", "--json"});
  ASSERT_EQ(rc, 0) << log;  // a warning, not a failure
  bool endpoints = false;
  const json fit = JsonLine(log);
  for (const json& w : fit["warnings"]) endpoints |= w["code"] == "endpoints_differ";
  EXPECT_TRUE(endpoints) << log;

  // A demo that starts at the end point: its reproduction takes no step.
  core::Trajectory still = demos[0];
  still.id = 9;
  for (int i = 0; i < still.size(); ++i) {
    still.position.col(i) = demos[0].position.col(demos[0].size() - 1);
  }
  still.velocity.setZero();
  std::vector<core::Trajectory> with_still = demos.trajectories();
  with_still.push_back(still);
  WriteCsv(core::Demonstrations(with_still), dir_ + "/still.csv");
  const auto [src, slog] = Ctl({"fit", "--data", dir_ + "/still.csv", "--out", dir_ + "/s.pb"});
  ASSERT_EQ(src, 0) << slog;
  EXPECT_THAT(slog, HasSubstr("demo(s) 9 start within the tolerance"));
  EXPECT_THAT(slog, HasSubstr("[starts_at_attractor]"));
}

// 6. One rule for unstable models: only show reads one (and exits 3); every verb that would
// use it refuses it with exit 3.
TEST_F(OfflineCliTest, UnstableModelsAreShownAndRefusedByEveryOtherVerb) {
  const auto [rc, log] = Ctl({"fit", "--data", dir_ + "/train.csv", "--out", dir_ + "/m.json"});
  ASSERT_EQ(rc, 0) << log;
  json model;
  {
    std::ifstream in(dir_ + "/m.json");
    model = json::parse(in);
  }
  // A_0 = +I (b_0 = -A_0 x*): the motion leaves x*.
  const json x = model["attractor"]["data"];
  model["a"][0]["data"] = json::array({1.0, 0.0, 0.0, 1.0});
  model["b"][0]["data"] = json::array({-x[0].get<double>(), -x[1].get<double>()});
  { std::ofstream(dir_ + "/unstable.json") << model.dump(); }

  const auto [src, slog] = Ctl({"show", "--model", dir_ + "/unstable.json"});
  EXPECT_EQ(src, 3) << slog;
  EXPECT_THAT(slog, HasSubstr("NOT STABLE"));
  EXPECT_THAT(slog, HasSubstr("component  0"));  // it is shown
  const std::vector<std::vector<std::string>> uses{
      {"eval", "--model", dir_ + "/unstable.json", "--data", dir_ + "/train.csv"},
      {"plot", "--model", dir_ + "/unstable.json", "--out", dir_ + "/u.png"},
      {"convert", "--in", dir_ + "/unstable.json", "--out", dir_ + "/u.pb"},
      {"update", "--model", dir_ + "/unstable.json", "--data", dir_ + "/batch.csv", "--out",
       dir_ + "/u2.pb"},
  };
  for (const auto& args : uses) {
    const auto [urc, ulog] = Ctl(args);
    EXPECT_EQ(urc, 3) << args[0] << "\n" << ulog;
    EXPECT_THAT(ulog, HasSubstr("the model is NOT STABLE")) << args[0];
    EXPECT_THAT(ulog, HasSubstr("refused")) << args[0];
  }
  EXPECT_FALSE(std::filesystem::exists(dir_ + "/u.pb"));
  EXPECT_FALSE(std::filesystem::exists(dir_ + "/u.png"));
}

// A chain of updates kept offline hears when the daemon's consolidation policy would relearn it:
// after 25 updates since the full fit (here a learner state that says 24, as JSON). --history
// gives the update earlier demonstrations to solve every A_k on.
TEST_F(OfflineCliTest, UpdateSaysWhenTheChainIsDueForAConsolidation) {
  ASSERT_EQ(Ctl({"fit", "--data", dir_ + "/train.csv", "--out", dir_ + "/m.pb"}).first, 0);
  const auto [urc, ulog] = Ctl({"update", "--model", dir_ + "/m.pb", "--data", dir_ + "/batch.csv",
                                "--history", dir_ + "/train.csv", "--out", dir_ + "/m2.pb",
                                "--state-out", dir_ + "/s.json", "--json"});
  ASSERT_EQ(urc, 0) << ulog;
  EXPECT_EQ(JsonLine(ulog)["consolidation_due"], "");  // one update since the fit
  nlohmann::json state;
  std::ifstream(dir_ + "/s.json") >> state;
  state["batches_seen"] = "25";
  std::ofstream(dir_ + "/s24.json") << state.dump();
  const auto [drc, dlog] = Ctl({"update", "--model", dir_ + "/s24.json", "--data",
                                dir_ + "/batch.csv", "--out", dir_ + "/m3.pb"});
  ASSERT_EQ(drc, 0) << dlog;
  EXPECT_THAT(dlog, HasSubstr("consolidation due: 25 updates since the last full fit "
                              "(every_updates 25); fit every demonstration of the chain again"));
  const auto [hrc, hlog] = Ctl({"update", "--model", dir_ + "/m.pb", "--data", dir_ + "/batch.csv",
                                "--history", dir_ + "/missing.csv", "--out", dir_ + "/m4.pb"});
  EXPECT_EQ(hrc, 2) << hlog;
  EXPECT_THAT(hlog, HasSubstr("--history"));
}

// 6. show --model reads learner-state files (what update --state-out writes).
TEST_F(OfflineCliTest, ShowReadsLearnerStateFiles) {
  ASSERT_EQ(Ctl({"fit", "--data", dir_ + "/train.csv", "--out", dir_ + "/m.pb"}).first, 0);
  const auto [urc, ulog] = Ctl({"update", "--model", dir_ + "/m.pb", "--data", dir_ + "/batch.csv",
                                "--out", dir_ + "/m2.pb", "--state-out", dir_ + "/state.pb"});
  ASSERT_EQ(urc, 0) << ulog;
  const auto [src, slog] = Ctl({"show", "--model", dir_ + "/state.pb"});
  EXPECT_EQ(src, 0) << slog;
  EXPECT_THAT(slog, HasSubstr("learner state"));
  EXPECT_THAT(slog, HasSubstr("2 batches seen"));
  const auto [jrc, jlog] = Ctl({"show", "--model", dir_ + "/state.pb", "--json"});
  ASSERT_EQ(jrc, 0) << jlog;
  EXPECT_EQ(JsonLine(jlog)["derived"]["learner_state"], true);
  EXPECT_EQ(JsonLine(jlog)["derived"]["batches_seen"], 2);
  // Neither a model nor a state: the model reader's reason, exit 2.
  { std::ofstream(dir_ + "/junk.pb") << "not a model"; }
  EXPECT_EQ(Ctl({"show", "--model", dir_ + "/junk.pb"}).first, 2);
}

// 9 and 11. Messages name the flag and the file; cluster and fit cluster the same points.
TEST_F(OfflineCliTest, MessagesNameFlagsAndClusterAgreesWithFit) {
  const auto [drc, dlog] =
      Ctl({"fit", "--data", dir_ + "/train.csv", "--demos", "7", "--out", dir_ + "/x.pb"});
  EXPECT_EQ(drc, 2) << dlog;
  EXPECT_THAT(dlog, HasSubstr("--demos: no demo 7 in " + dir_ + "/train.csv (it has 0-3)"));
  const auto [rrc, rlog] =
      Ctl({"fit", "--data", dir_ + "/train.csv", "--demos", "1,1", "--out", dir_ + "/x.pb"});
  EXPECT_EQ(rrc, 2) << rlog;
  EXPECT_THAT(rlog, HasSubstr("--demos: demo 1 is listed twice"));
  // A model of another dimension than the data: the flags, not a function, in the message.
  ASSERT_EQ(Ctl({"fit", "--data", dir_ + "/train.csv", "--out", dir_ + "/m.pb"}).first, 0);
  {
    std::ofstream out(dir_ + "/z.csv");
    out << "demo,t,x,y,z\n0,0,1,2,3\n0,1,0,0,0\n";
  }
  for (const std::string verb : {"eval", "plot"}) {
    std::vector<std::string> args{verb, "--model", dir_ + "/m.pb", "--data", dir_ + "/z.csv"};
    if (verb == "plot") args.insert(args.end(), {"--out", dir_ + "/z.png"});
    const auto [prc, plog] = Ctl(args);
    EXPECT_EQ(prc, 2) << plog;
    EXPECT_THAT(plog, HasSubstr("--data " + dir_ + "/z.csv has dimension 3, the model")) << verb;
    EXPECT_THAT(plog, Not(HasSubstr("AlignEndpoints"))) << verb;
  }

  // The same points and seed: the same K from cluster and fit, even when the demos end apart.
  std::vector<core::Trajectory> moved = MakeMotion(4, 11).trajectories();
  moved[1].position.row(1).array() += 2.0;
  WriteCsv(core::Demonstrations(moved), dir_ + "/ends.csv");
  const auto [crc, clog] = Ctl({"cluster", "--data", dir_ + "/ends.csv", "--json"});
  ASSERT_EQ(crc, 0) << clog;
  const auto [frc, flog] =
      Ctl({"fit", "--data", dir_ + "/ends.csv", "--out", dir_ + "/e.pb", "--json"});
  ASSERT_EQ(frc, 0) << flog;
  EXPECT_EQ(JsonLine(clog)["K"], JsonLine(flog)["K"]);
  EXPECT_EQ(JsonLine(clog)["n_points"], JsonLine(flog)["n_points_clustered"]);
}

// 9. Every verb with bad flags or input: exit 2 and a message in the user's terms, never the name
// of an internal function or struct ("Select:", "PlotOptions.panel_size") or a 300-digit bound.
TEST_F(OfflineCliTest, BadFlagsGetMessagesInTheUsersTerms) {
  ASSERT_EQ(Ctl({"fit", "--data", dir_ + "/train.csv", "--out", dir_ + "/m.pb"}).first, 0);
  {
    std::ofstream out(dir_ + "/z.csv");
    out << "demo,t,x,y,z\n0,0,1,2,3\n0,1,0,0,0\n";
  }
  const std::string data = dir_ + "/train.csv";
  const std::string model = dir_ + "/m.pb";
  const std::vector<std::vector<std::string>> cases{
      {"cluster", "--data", data, "--subsample", "0"},
      {"cluster", "--data", data, "--demos", "9"},
      {"cluster", "--data", dir_ + "/missing.csv"},
      {"fit", "--data", data, "--out", dir_ + "/x.pb", "--eps", "-1"},
      {"fit", "--data", data, "--out", dir_ + "/x.pb", "--demos", "3-1"},
      {"fit", "--data", data, "--out", dir_ + "/x.pb", "--tolerance", "nan"},
      {"fit", "--data", data, "--out", dir_ + "/x.pb", "--max-seconds", "0"},
      {"fit", "--data", data, "--out", dir_ + "/x.txt"},
      {"eval", "--model", model, "--data", dir_ + "/z.csv"},
      {"eval", "--model", model, "--data", data, "--demos", "0,0"},
      {"eval", "--model", dir_ + "/missing.pb", "--data", data},
      {"show", "--model", dir_ + "/missing.pb"},
      {"show"},
      {"convert", "--in", model, "--out", dir_ + "/m.txt"},
      {"plot", "--model", model, "--out", dir_ + "/x.png", "--size", "0"},
      {"plot", "--model", model, "--out", dir_ + "/x.png", "--sigma", "-1"},
      {"plot", "--model", model, "--out", dir_ + "/x.bmp"},
      {"plot", "--model", model, "--data", dir_ + "/z.csv", "--out", dir_ + "/x.png"},
      {"update", "--model", model, "--data", data, "--tau", "0", "--out", dir_ + "/u.pb"},
      {"update", "--model", model, "--data", dir_ + "/z.csv", "--out", dir_ + "/u.pb"},
      {"submit", "a%b", data, "--timeout", "1"},
      {"submit", "reach", data, "--demos", "9", "--timeout", "1"},
      {"submit", "reach", data, "--batch-id", "b 4", "--timeout", "1"},
      {"versions", "a%b", "--timeout", "1"},
      {"pin", "reach", "0", "--timeout", "1"},
      {"watch", "reach", "--count", "-1", "--timeout", "1"},
      {"export", "reach", "--out", dir_ + "/x.txt", "--timeout", "1"},
      {"import", "reach", dir_ + "/missing.pb", "--timeout", "1"},
      {"refit", "reach", "--variant", "o7", "--timeout", "1"},
      {"delete", "reach", "--timeout", "1"},
      {"--timeout", "-3", "status"},
  };
  // CamelCase followed by ':' or a field ("AlignEndpoints: ", "PlotOptions.panel_size").
  const std::regex internal_name(R"(\b[A-Z][a-z]+[A-Z][A-Za-z]*(: |\.[a-z_]))");
  const std::regex function_first(R"(error: [A-Z][A-Za-z]*: )");  // "error: Update: the batch"
  const std::regex long_number(R"([0-9]{30})");
  for (const auto& args : cases) {
    const auto [rc, log] = Ctl(args);
    std::string shown;
    for (const std::string& a : args) shown += a + " ";
    EXPECT_EQ(rc, 2) << shown << "\n" << log;
    EXPECT_FALSE(log.empty()) << shown;
    EXPECT_FALSE(std::regex_search(log, internal_name)) << shown << "\n" << log;
    EXPECT_FALSE(std::regex_search(log, function_first)) << shown << "\n" << log;
    EXPECT_FALSE(std::regex_search(log, long_number)) << shown << "\n" << log;
  }
}

// 7. One JSON schema (schema/attractor-model.v1.schema.json) for the model file and show --json,
// checked by a JSON Schema validator; a document that breaks it is caught.
TEST_F(OfflineCliTest, ModelFilesAndShowJsonFollowOneSchema) {
  const std::string schema =
      std::string(ATTRACTOR_SOURCE_DIR) + "/schema/attractor-model.v1.schema.json";
  const std::string validator =
      std::string(ATTRACTOR_SOURCE_DIR) + "/tests/support/validate_json.py";
  const auto validate = [&](const std::string& file) {
    return RunProgram("/usr/bin/python3", {validator, schema, file}, dir_ + "/validate.log");
  };
  ASSERT_EQ(Ctl({"fit", "--data", dir_ + "/train.csv", "--out", dir_ + "/m.json"}).first, 0);
  ASSERT_EQ(Ctl({"update", "--model", dir_ + "/m.json", "--data", dir_ + "/batch.csv", "--out",
                 dir_ + "/m2.json", "--state-out", dir_ + "/state.pb"})
                .first,
            0);
  const auto [src, slog] = Ctl({"show", "--model", dir_ + "/m.json", "--json"});
  ASSERT_EQ(src, 0) << slog;
  { std::ofstream(dir_ + "/show.json") << JsonLine(slog).dump(); }
  const auto [lrc, llog] = Ctl({"show", "--model", dir_ + "/state.pb", "--json"});
  ASSERT_EQ(lrc, 0) << llog;
  { std::ofstream(dir_ + "/show-state.json") << JsonLine(llog).dump(); }
  for (const char* file : {"m.json", "m2.json", "show.json", "show-state.json"}) {
    const auto [vrc, vlog] = validate(dir_ + "/" + file);
    EXPECT_EQ(vrc, 0) << file << "\n" << vlog;
  }
  // The file and show --json are one document: show adds only `derived`.
  json file_doc;
  {
    std::ifstream in(dir_ + "/m.json");
    file_doc = json::parse(in);
  }
  json shown = JsonLine(slog);
  EXPECT_EQ(shown["derived"]["K"], file_doc["mixture"]["components"].size());
  EXPECT_EQ(shown["derived"]["stable"], true);
  shown.erase("derived");
  EXPECT_EQ(shown, file_doc);
  EXPECT_TRUE(file_doc["created_at"].is_string());  // RFC 3339
  // The validator can fail: a matrix given as nested rows, created_at in milliseconds.
  json broken = file_doc;
  broken["created_at"] = 1700000000000;
  broken["p"] = json::array({json::array({1.0, 0.0}), json::array({0.0, 1.0})});
  { std::ofstream(dir_ + "/broken.json") << broken.dump(); }
  const auto [brc, blog] = validate(dir_ + "/broken.json");
  EXPECT_EQ(brc, 1) << blog;
  EXPECT_THAT(blog, HasSubstr("created_at"));
  EXPECT_THAT(blog, HasSubstr("p:"));
}

// 7. Every JSON output of the offline verbs follows its definition in
// schema/attractor-cli.v1.schema.json (one vocabulary: e_dot, the model file's mixture), and the
// check catches a document without a property it requires.
TEST_F(OfflineCliTest, EveryOfflineJsonOutputFollowsTheCliSchema) {
  SchemaCheck check(dir_);
  const std::string train = dir_ + "/train.csv";
  const std::string batch = dir_ + "/batch.csv";
  const auto run = [&](const std::string& definition, const std::vector<std::string>& args,
                       int expected_rc) {
    std::string shown = "attractorctl";
    for (const std::string& a : args) shown += " " + a;
    const auto [rc, log] = Ctl(args);
    EXPECT_EQ(rc, expected_rc) << shown << "\n" << log;
    json j = JsonLine(log);
    check.Add(definition, j, shown);
    return j;
  };
  const json cluster =
      run("cluster", {"cluster", "--data", train, "--json", "--out", dir_ + "/c.json"}, 0);
  {
    std::ifstream in(dir_ + "/c.json");
    check.Add("clustering_file", json::parse(in), "cluster --out c.json");
  }
  const json fit = run("fit", {"fit", "--data", train, "--out", dir_ + "/m.json", "--json"}, 0);
  EXPECT_EQ(fit["train"]["e_dot"].is_number(), true) << fit.dump();
  EXPECT_FALSE(fit["train"].contains("edot")) << fit.dump();
  // A capped fit: out null, a warning.
  run("fit", {"fit", "--data", train, "--out", dir_ + "/x.json", "--json", "--max-seconds", "1e-9"},
      3);
  run("eval", {"eval", "--model", dir_ + "/m.json", "--data", batch, "--json"}, 0);
  run("eval",
      {"eval", "--model", dir_ + "/m.json", "--data", train, "--demos", "1,2", "--reproductions",
       dir_ + "/rep.csv", "--json"},
      0);
  run("update",
      {"update", "--model", dir_ + "/m.json", "--data", batch, "--out", dir_ + "/m2.json",
       "--state-out", dir_ + "/s.pb", "--json"},
      0);
  run("update",
      {"update", "--model", dir_ + "/s.pb", "--data", batch, "--out", dir_ + "/m3.json", "--json"},
      0);
  // cluster --json and the model file write a mixture the same way.
  std::ifstream in(dir_ + "/m.json");
  const json model = json::parse(in);
  ASSERT_FALSE(cluster["mixture"]["components"].empty());
  for (const char* key : {"prior", "mean", "covariance"}) {
    EXPECT_EQ(cluster["mixture"]["components"][0][key].type(),
              model["mixture"]["components"][0][key].type())
        << key;
  }
  check.Run();
}

// 5. A batch that looks like another motion than the model's is learned with a warning
// (batch_unlike_model, in the human output and in --json with the figures behind it); a batch
// of the model's own motion gets none.
TEST_F(OfflineCliTest, ABatchOfAnotherMotionIsLearnedWithAWarning) {
  ASSERT_EQ(Ctl({"fit", "--data", dir_ + "/train.csv", "--out", dir_ + "/m.json"}).first, 0);
  const auto [orc, olog] = Ctl({"update", "--model", dir_ + "/m.json", "--data",
                                dir_ + "/batch.csv", "--out", dir_ + "/own.json", "--json"});
  ASSERT_EQ(orc, 0) << olog;
  const json own = JsonLine(olog);
  EXPECT_EQ(own["resemblance"]["unlike"], false) << own.dump();
  EXPECT_LT(own["resemblance"]["e_dot"].get<double>(), core::kUnlikeEDotWhenOutside);
  for (const json& w : own["warnings"]) EXPECT_NE(w["code"], "batch_unlike_model");
  WriteCsv(MakeOtherMotion(), dir_ + "/other.csv");  // to the same x*, from elsewhere
  const auto [rc, log] = Ctl({"update", "--model", dir_ + "/m.json", "--data", dir_ + "/other.csv",
                              "--out", dir_ + "/other.json", "--json"});
  ASSERT_EQ(rc, 0) << log;  // learned all the same: a warning, not a refusal
  const json other = JsonLine(log);
  EXPECT_EQ(other["resemblance"]["unlike"], true) << other.dump();
  EXPECT_GT(other["resemblance"]["outside_fraction"].get<double>(), core::kUnlikeOutsideFraction);
  bool warned = false;
  for (const json& w : other["warnings"]) warned |= w["code"] == "batch_unlike_model";
  EXPECT_TRUE(warned) << other.dump();
  EXPECT_TRUE(std::filesystem::exists(dir_ + "/other.json"));
  const auto [hrc, hlog] = Ctl({"update", "--model", dir_ + "/m.json", "--data",
                                dir_ + "/other.csv", "--out", dir_ + "/other2.json"});
  ASSERT_EQ(hrc, 0) << hlog;
  EXPECT_THAT(hlog, HasSubstr("does not look like the motion the model learned"));
  EXPECT_THAT(hlog, HasSubstr("[batch_unlike_model]"));
}

// A ROS 2 bag is data for every verb that reads --data: bag-info lists it, fit learns from it
// (cut into demonstrations at pauses), and the bag's options are refused with a CSV file.
TEST_F(OfflineCliTest, RosBagsAreDataWithTheirOptions) {
  const core::Demonstrations motion = MakeMotion(3, 11);
  std::vector<testing::BagMessage> poses;
  std::vector<testing::BagMessage> two_topics;
  for (const core::Trajectory& t : motion.trajectories()) {
    for (Eigen::Index i = 0; i < t.time.size(); ++i) {
      const double stamp = 1000.0 + 10.0 * t.id + t.time(i);
      const auto ns = static_cast<std::int64_t>(stamp * 1e9);
      const std::string pose = testing::PoseStamped(stamp, "base_link", t.position(0, i),
                                                    t.position(1, i), 0.3 * t.position(0, i));
      poses.push_back({"/ee_pose", "geometry_msgs/msg/PoseStamped", ns, pose});
      two_topics.push_back({"/ee_pose", "geometry_msgs/msg/PoseStamped", ns, pose});
      two_topics.push_back({"/goal", "geometry_msgs/msg/PoseStamped", ns, pose});
    }
  }
  testing::WriteFile(dir_ + "/rec.mcap", testing::McapWriter::Write(poses, "lz4", 100));
  testing::WriteSqliteBag(dir_ + "/two.db3", two_topics);

  auto [rc, log] = Ctl({"bag-info", dir_ + "/rec.mcap"});
  ASSERT_EQ(rc, 0) << log;
  EXPECT_THAT(log, HasSubstr("mcap storage"));
  EXPECT_THAT(log, HasSubstr("/ee_pose"));
  EXPECT_THAT(log, HasSubstr("geometry_msgs/msg/PoseStamped"));
  std::tie(rc, log) = Ctl({"--json", "bag-info", dir_ + "/rec.mcap"});
  ASSERT_EQ(rc, 0) << log;
  EXPECT_EQ(JsonLine(log)["topics"][0]["messages"], 3 * 150);

  std::tie(rc, log) = Ctl({"--json", "fit", "--data", dir_ + "/rec.mcap", "--split-gap", "1",
                           "--out", dir_ + "/bag.pb"});
  ASSERT_EQ(rc, 0) << log;
  const json fit = JsonLine(log);
  EXPECT_EQ(fit["stable"], true);
  EXPECT_EQ(fit["M"], 3);
  EXPECT_EQ(fit["n_demos"], 3) << fit.dump();

  std::tie(rc, log) = Ctl({"fit", "--data", dir_ + "/two.db3", "--out", dir_ + "/x.pb"});
  EXPECT_EQ(rc, 2) << log;
  EXPECT_THAT(log, HasSubstr("2 topics that could be read: name one with --topic"));
  std::tie(rc, log) =
      Ctl({"fit", "--data", dir_ + "/train.csv", "--topic", "/ee_pose", "--out", dir_ + "/x.pb"});
  EXPECT_EQ(rc, 2) << log;
  EXPECT_THAT(log, HasSubstr("--topic: only for a ROS 2 bag"));
}

// fit --plot DIR draws the clustering and the model beside the model file.
TEST_F(OfflineCliTest, FitPlotDrawsTheClusteringAndTheModel) {
  auto [rc, log] = Ctl({"--json", "fit", "--data", dir_ + "/train.csv", "--out", dir_ + "/m.pb",
                        "--plot", dir_ + "/figures"});
  ASSERT_EQ(rc, 0) << log;
  const json j = JsonLine(log);
  ASSERT_EQ(j["figures"].size(), 2u) << j.dump();
  EXPECT_EQ(j["figures"][0], dir_ + "/figures/m-clustering.png");
  EXPECT_EQ(j["figures"][1], dir_ + "/figures/m.png");
  EXPECT_GT(std::filesystem::file_size(dir_ + "/figures/m-clustering.png"), 10000u);
  EXPECT_GT(std::filesystem::file_size(dir_ + "/figures/m.png"), 10000u);
}

// A typo is named with the nearest verb or flag; a clustering file given as a model says what
// it is and which verbs take it.
TEST_F(OfflineCliTest, TyposAndWrongFilesAreSaidInTheUsersTerms) {
  auto [rc, log] =
      Ctl({"fit", "--data", dir_ + "/train.csv", "--demo", "0-3", "--out", dir_ + "/m.pb"});
  EXPECT_EQ(rc, 2) << log;
  EXPECT_THAT(log, HasSubstr("attractorctl fit: unknown option --demo: did you mean --demos?"));
  std::tie(rc, log) = Ctl({"fitt", "--data", dir_ + "/train.csv"});
  EXPECT_EQ(rc, 2) << log;
  EXPECT_THAT(log, HasSubstr("attractorctl: unknown verb 'fitt': did you mean fit?"));
  std::tie(rc, log) = Ctl({"clusterr"});
  EXPECT_THAT(log, HasSubstr("did you mean cluster?"));
  std::tie(rc, log) =
      Ctl({"fit", "--data", dir_ + "/train.csv", "--zzzz", "--out", dir_ + "/m.pb"});
  EXPECT_EQ(rc, 2) << log;
  EXPECT_THAT(log, HasSubstr("unknown option --zzzz (attractorctl fit --help lists them)"));

  std::tie(rc, log) = Ctl({"cluster", "--data", dir_ + "/train.csv", "--out", dir_ + "/c.json"});
  ASSERT_EQ(rc, 0) << log;
  std::tie(rc, log) = Ctl({"eval", "--model", dir_ + "/c.json", "--data", dir_ + "/train.csv"});
  EXPECT_EQ(rc, 2) << log;
  EXPECT_THAT(log, HasSubstr("a clustering file (from attractorctl cluster --out), not an "
                             "attractor.v1.LpvDsModel"));
  EXPECT_THAT(log, HasSubstr("attractorctl plot --clustering FILE"));
}

}  // namespace
}  // namespace attractor::testing
