// The programs end to end: attractord, attractor_robot, attractorctl and attractor_controller,
// each a process of its own, on a loopback DDS domain of this test's own
// (tests/support/dds_env.hpp). The data is generated here (MakeMotion) and written as CSV files
// into a temporary folder. Nothing sleeps: the test waits for processes to exit, each with a
// timeout generous enough for a loaded 2-core machine; the test process itself never touches DDS.
#include <fcntl.h>
#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <poll.h>
#include <spawn.h>
#include <sys/syscall.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <csignal>
#include <filesystem>
#include <fstream>
#include <map>
#include <memory>
#include <nlohmann/json.hpp>
#include <optional>
#include <regex>
#include <sstream>
#include <string>
#include <vector>

#include "daemon_peer.hpp"
#include "json_schema.hpp"

namespace attractor::testing {
namespace {

using nlohmann::json;
using ::testing::HasSubstr;
using ::testing::Not;

/// Longest wait for one program run (its own --timeout / --wait options are shorter).
constexpr std::chrono::seconds kRunTimeout(180);
/// What the test gives the programs as their --timeout / --wait [s].
constexpr const char* kDaemonTimeoutS = "90";
/// Exit code of a run that did not end within kRunTimeout (it was killed).
constexpr int kTimedOut = -1000;

std::string ReadAll(const std::string& path) {
  std::ifstream in(path);
  std::stringstream s;
  s << in.rdbuf();
  return s.str();
}

/// What a finished run left: its exit code (-signal after a signal, kTimedOut), stdout, stderr.
struct Outcome {
  std::string command;
  int code = kTimedOut;
  std::string out;
  std::string err;

  /// stdout's non-empty lines as JSON objects; a line that is not JSON becomes
  /// {"unparsed": line}, so that the assertions on its keys fail and show it.
  std::vector<json> Lines() const {
    std::vector<json> lines;
    std::istringstream in(out);
    for (std::string line; std::getline(in, line);) {
      if (line.empty()) continue;
      json j = json::parse(line, nullptr, /*allow_exceptions=*/false);
      lines.push_back(j.is_discarded() ? json{{"unparsed", line}} : std::move(j));
    }
    return lines;
  }
  /// For failure messages.
  std::string Describe() const {
    return "\n$ " + command + "\nexit code " + std::to_string(code) + "\n--- stdout ---\n" + out +
           "--- stderr ---\n" + err;
  }
};

/// A child process with stdout and stderr in files of their own (attractorctl writes results to
/// stdout, errors to stderr, and the tests check which is which).
class Child {
 public:
  Child(const std::string& program, const std::vector<std::string>& args, std::string out_path,
        std::string err_path)
      : out_path_(std::move(out_path)), err_path_(std::move(err_path)) {
    command_ = program;
    std::vector<std::string> argv_s{program};
    for (const std::string& a : args) {
      argv_s.push_back(a);
      command_ += " " + a;
    }
    std::vector<char*> argv;
    argv.reserve(argv_s.size() + 1);
    for (std::string& a : argv_s) argv.push_back(a.data());
    argv.push_back(nullptr);
    posix_spawn_file_actions_t actions;
    posix_spawn_file_actions_init(&actions);
    posix_spawn_file_actions_addopen(&actions, 1, out_path_.c_str(), O_WRONLY | O_CREAT | O_TRUNC,
                                     0644);
    posix_spawn_file_actions_addopen(&actions, 2, err_path_.c_str(), O_WRONLY | O_CREAT | O_TRUNC,
                                     0644);
    const int rc = posix_spawn(&pid_, program.c_str(), &actions, nullptr, argv.data(), environ);
    posix_spawn_file_actions_destroy(&actions);
    if (rc != 0) throw std::runtime_error("posix_spawn " + program + ": " + std::to_string(rc));
    pidfd_ = static_cast<int>(syscall(SYS_pidfd_open, pid_, 0));
    if (pidfd_ < 0) throw std::runtime_error("pidfd_open failed");
  }
  Child(const Child&) = delete;
  Child& operator=(const Child&) = delete;
  ~Child() {
    if (!status_) {
      kill(pid_, SIGKILL);
      Wait(std::chrono::seconds(30));
    }
    close(pidfd_);
  }

  /// True while the process runs (it has not exited yet).
  bool Running() { return !Wait(std::chrono::milliseconds(0)).has_value(); }

  /// Waits for the exit (killed after `timeout`) and returns what the run left.
  Outcome Finish(std::chrono::milliseconds timeout = kRunTimeout) {
    Outcome o;
    o.command = command_;
    if (const auto status = Wait(timeout)) {
      o.code = WIFEXITED(*status) ? WEXITSTATUS(*status) : -WTERMSIG(*status);
    } else {
      kill(pid_, SIGKILL);
      Wait(std::chrono::seconds(30));
      o.code = kTimedOut;
    }
    o.out = ReadAll(out_path_);
    o.err = ReadAll(err_path_);
    return o;
  }

 private:
  std::optional<int> Wait(std::chrono::milliseconds timeout) {
    if (status_) return status_;
    pollfd fd{pidfd_, POLLIN, 0};
    if (poll(&fd, 1, static_cast<int>(timeout.count())) <= 0) return std::nullopt;
    int status = 0;
    if (waitpid(pid_, &status, 0) == pid_) status_ = status;
    return status_;
  }

  std::string command_;
  std::string out_path_;
  std::string err_path_;
  pid_t pid_ = -1;
  int pidfd_ = -1;
  std::optional<int> status_;
};

bool Contains(const std::vector<std::string>& args, const std::string& flag) {
  return std::find(args.begin(), args.end(), flag) != args.end();
}

/// Times as the daemon and attractorctl write them: RFC 3339 UTC with milliseconds.
bool IsRfc3339(const json& value) {
  static const std::regex kTime(R"(\d{4}-\d{2}-\d{2}T\d{2}:\d{2}:\d{2}\.\d{3}Z)");
  return value.is_string() && std::regex_match(value.get<std::string>(), kTime);
}

/// No missing keys (what MissingKeys returns for a complete object).
const std::vector<std::string> kNone;

/// The names in `keys` that `object` lacks (empty: it has them all).
std::vector<std::string> MissingKeys(const json& object, const std::vector<std::string>& keys) {
  std::vector<std::string> missing;
  for (const std::string& k : keys) {
    if (!object.is_object() || !object.contains(k)) missing.push_back(k);
  }
  return missing;
}

/// The same demonstrations lifted to 3-D (z = 1, vz = 0), as a CSV demo,t,x,y,z,vx,vy,vz.
void WriteCsv3(const core::Demonstrations& demos, const std::string& path) {
  std::ofstream out(path);
  out.precision(17);
  out << "demo,t,x,y,z,vx,vy,vz\n";
  for (const core::Trajectory& t : demos.trajectories()) {
    for (int i = 0; i < t.size(); ++i) {
      out << t.id << "," << t.time(i) << "," << t.position(0, i) << "," << t.position(1, i) << ",1,"
          << t.velocity(0, i) << "," << t.velocity(1, i) << ",0\n";
    }
  }
}

// One daemon per test (started by the test: some start programs before it), CSV files of
// generated motions, and helpers that run each program on the test's domain.
class CliTest : public ::testing::Test {
 protected:
  void SetUp() override {
    UseLoopbackConfig();  // inherited by every child process
    domain_ = UniqueTestDomain();
    dir_ = MakeTempDir("cli");
    std::filesystem::create_directories(dir_ + "/data");
    WriteCsv(MakeMotion(3, 1), Path("first.csv"));       // demos 0, 1, 2
    WriteCsv(MakeMotion(2, 2, 10), Path("second.csv"));  // demos 10, 11
    WriteCsv(MakeMotion(5, 3), Path("five.csv"));        // demos 0..4
    WriteCsv3(MakeMotion(2, 4), Path("three_d.csv"));    // M = 3
  }
  void TearDown() override {
    if (daemon_) {
      if (HasFailure()) {
        std::fprintf(stderr, "---- attractord log ----\n%s\n", daemon_->Log().c_str());
      }
      daemon_->Terminate();
    }
    std::filesystem::remove_all(dir_);
  }

  std::string Path(const std::string& name) const { return dir_ + "/" + name; }
  std::string Domain() const { return std::to_string(domain_); }

  /// Starts attractord on the test's domain and waits until it answers.
  void StartDaemon(std::vector<std::string> extra = {}) {
    daemon_ = std::make_unique<DaemonProcess>(dir_ + "/data", domain_,
                                              "cli" + std::to_string(getpid()), std::move(extra));
    daemon_->Start();
    ASSERT_NO_FATAL_FAILURE(WaitUntilServing());
  }
  /// Starts attractord again on the same --data-dir (after Kill9).
  void RestartDaemon() {
    daemon_->Start();
    ASSERT_NO_FATAL_FAILURE(WaitUntilServing());
  }
  /// `attractorctl status` until the reply comes from this run of the daemon.
  void WaitUntilServing() {
    const Outcome r = Ctl({"--json", "--timeout", kDaemonTimeoutS, "status"});
    ASSERT_EQ(r.code, 0) << r.Describe() << daemon_->Log();
    const std::vector<json> lines = r.Lines();
    ASSERT_EQ(lines.size(), 1u) << r.Describe();
    ASSERT_EQ(lines[0].value("daemon_id", ""), daemon_->current_id()) << r.Describe();
  }

  /// Starts `program` with `args` followed by --domain (every program takes it after the rest).
  std::unique_ptr<Child> Spawn(const std::string& program, std::vector<std::string> args) {
    const std::string tag =
        std::filesystem::path(program).filename().string() + "-" + std::to_string(++runs_);
    args.insert(args.end(), {"--domain", Domain()});
    return std::make_unique<Child>(program, args, Path(tag + ".out"), Path(tag + ".err"));
  }
  /// attractorctl with --timeout (unless given) and --domain.
  std::unique_ptr<Child> StartCtl(std::vector<std::string> args) {
    if (!Contains(args, "--timeout")) args.insert(args.end(), {"--timeout", kDaemonTimeoutS});
    return Spawn(ATTRACTORCTL_PATH, std::move(args));
  }
  Outcome Ctl(std::vector<std::string> args) { return StartCtl(std::move(args))->Finish(); }
  Outcome Robot(std::vector<std::string> args) {
    args.insert(args.end(), {"--json", "--timeout", kDaemonTimeoutS});
    return Spawn(ATTRACTOR_ROBOT_PATH, std::move(args))->Finish();
  }
  /// attractor_controller from the first point of demo 0 of first.csv, JSON result.
  std::unique_ptr<Child> StartController(const std::string& skill,
                                         const std::string& min_version = "1") {
    return Spawn(ATTRACTOR_CONTROLLER_PATH,
                 {"--skill", skill, "--data", Path("first.csv"), "--min-version", min_version,
                  "--wait", kDaemonTimeoutS, "--json"});
  }
  /// Runs a controller to its end: it must converge; returns the version it followed.
  std::uint64_t ControllerConverges(const std::string& skill,
                                    const std::string& min_version = "1") {
    const Outcome r = StartController(skill, min_version)->Finish();
    EXPECT_EQ(r.code, 0) << r.Describe();
    const std::vector<json> lines = r.Lines();
    EXPECT_EQ(lines.size(), 1u) << r.Describe();
    if (lines.size() != 1) return 0;
    const json& j = lines[0];
    EXPECT_EQ(j.value("skill", ""), skill) << r.Describe();
    EXPECT_EQ(j.value("converged", false), true) << r.Describe();
    // The controller's default tolerance is the model's: 1 % of its training data's extent
    // (the test motions span about 120 units).
    EXPECT_LT(j.value("final_distance", 1e9), j.value("tolerance", 0.0)) << r.Describe();
    EXPECT_GT(j.value("tolerance", 0.0), 0.5) << r.Describe();
    EXPECT_LT(j.value("tolerance", 1e9), 2.0) << r.Describe();
    return j.value("version", std::uint64_t{0});
  }
  /// `attractorctl --json watch SKILL --count 1`: the version the model topic carries now.
  json WatchOne(const std::string& skill) {
    const Outcome r = Ctl({"--json", "watch", skill, "--count", "1"});
    EXPECT_EQ(r.code, 0) << r.Describe();
    const std::vector<json> lines = r.Lines();
    EXPECT_EQ(lines.size(), 1u) << r.Describe();
    return lines.empty() ? json::object() : lines[0];
  }
  /// `attractorctl --json versions SKILL`: one object per version.
  std::vector<json> Versions(const std::string& skill) {
    const Outcome r = Ctl({"--json", "versions", skill});
    EXPECT_EQ(r.code, 0) << r.Describe();
    return r.Lines();
  }
  /// `attractorctl submit SKILL FILE ARGS...` must be accepted.
  void SubmitAccepted(const std::string& skill, const std::string& file,
                      std::vector<std::string> args = {}) {
    args.insert(args.begin(), {"submit", skill, Path(file)});
    const Outcome r = Ctl(std::move(args));
    ASSERT_EQ(r.code, 0) << r.Describe();
    ASSERT_THAT(r.out, HasSubstr("accepted: batch")) << r.Describe();
  }

  dds_domainid_t domain_ = 0;
  std::string dir_;
  std::unique_ptr<DaemonProcess> daemon_;
  int runs_ = 0;
};

// 1. A robot streams two batches; a watcher started before prints v1 then v2; versions lists them.
TEST_F(CliTest, RobotBatchesBecomeVersionsThatWatchPrints) {
  // The watcher runs before the daemon exists, so it is matched long before the first model.
  auto watch = StartCtl({"--json", "--timeout", "150", "watch", "reach", "--count", "2"});
  // One version per batch: two batches queued together would otherwise make one version.
  {
    std::ofstream config(Path("one-batch.yaml"));
    config << "learning:\n  max_batches_per_version: 1\n";
  }
  ASSERT_NO_FATAL_FAILURE(StartDaemon({"--config", Path("one-batch.yaml")}));

  const Outcome robot = Robot({"--skill", "reach", "--data", Path("five.csv"), "--batches",
                               "0,1,2;3,4", "--robot", "arm-1"});
  ASSERT_EQ(robot.code, 0) << robot.Describe();
  const std::vector<json> acks = robot.Lines();
  ASSERT_EQ(acks.size(), 2u) << robot.Describe();
  for (std::size_t i = 0; i < acks.size(); ++i) {
    SCOPED_TRACE("batch " + std::to_string(i));
    EXPECT_EQ(acks[i].value("status", ""), "accepted") << robot.Describe();
    EXPECT_EQ(acks[i].value("skill", ""), "reach");
    EXPECT_EQ(acks[i].value("robot", ""), "arm-1");
    EXPECT_EQ(acks[i].value("sequence", 0), static_cast<int>(i) + 1);
    EXPECT_EQ(acks[i].value("reason", "?"), "");
  }
  EXPECT_EQ(acks[0]["epoch"], acks[1]["epoch"]);

  const Outcome watched = watch->Finish();
  ASSERT_EQ(watched.code, 0) << watched.Describe();
  const std::vector<json> models = watched.Lines();
  ASSERT_EQ(models.size(), 2u) << watched.Describe();
  for (std::size_t i = 0; i < models.size(); ++i) {
    SCOPED_TRACE("watched version " + std::to_string(i + 1));
    const json& m = models[i];
    EXPECT_EQ(MissingKeys(m, {"skill", "version", "parent_version", "K", "stable", "created_at"}),
              kNone);
    EXPECT_EQ(m.value("skill", ""), "reach");
    EXPECT_EQ(m.value("version", 0), static_cast<int>(i) + 1);
    EXPECT_EQ(m.value("parent_version", -1), static_cast<int>(i));
    EXPECT_GE(m.value("K", 0), 1);
    EXPECT_EQ(m.value("stable", false), true);
    EXPECT_TRUE(IsRfc3339(m["created_at"])) << m.dump();
  }
  // The incremental update only adds components.
  EXPECT_GE(models[1].value("K", 0), models[0].value("K", 0));

  const std::vector<json> versions = Versions("reach");
  ASSERT_EQ(versions.size(), 2u);
  for (std::size_t i = 0; i < versions.size(); ++i) {
    SCOPED_TRACE("listed version " + std::to_string(i + 1));
    EXPECT_EQ(versions[i].value("skill", ""), "reach");
    EXPECT_EQ(versions[i]["version"], models[i]["version"]);
    EXPECT_EQ(versions[i]["parent_version"], models[i]["parent_version"]);
    EXPECT_EQ(versions[i]["K"], models[i]["K"]);
    EXPECT_EQ(versions[i]["created_at"], models[i]["created_at"]);  // one creation time
    EXPECT_EQ(versions[i].value("status", ""), "ok");
    EXPECT_EQ(versions[i].value("active", !(i == 1)), i == 1);
  }
}

// 2. submit's exit codes and messages: accepted, duplicate, rejected, bad input, timeout.
TEST_F(CliTest, SubmitExitCodesAndMessages) {
  // No daemon on the domain yet: a short --timeout ends in exit code 4 and says why.
  const auto started = Clock::now();
  const Outcome timeout =
      Ctl({"--json", "--timeout", "2", "submit", "ghost", Path("first.csv"), "--robot", "op-1"});
  EXPECT_EQ(timeout.code, 4) << timeout.Describe();
  EXPECT_LT(Clock::now() - started, std::chrono::seconds(60));
  EXPECT_THAT(timeout.err, HasSubstr("no acknowledgement of batch")) << timeout.Describe();
  EXPECT_THAT(timeout.err, HasSubstr("within 2 s on DDS domain " + Domain()));
  ASSERT_EQ(timeout.Lines().size(), 1u) << timeout.Describe();
  EXPECT_EQ(timeout.Lines()[0].value("status", ""), "timeout");
  EXPECT_GE(timeout.Lines()[0].value("sends", 0), 1);

  ASSERT_NO_FATAL_FAILURE(StartDaemon());
  const Outcome accepted = Ctl({"submit", "reach", Path("first.csv"), "--batch-id", "op-1/5/1"});
  EXPECT_EQ(accepted.code, 0) << accepted.Describe();
  EXPECT_THAT(accepted.out, HasSubstr("accepted: batch")) << accepted.Describe();
  EXPECT_THAT(accepted.out, HasSubstr("(3 demos, 450 samples)")) << accepted.Describe();

  const Outcome duplicate = Ctl({"submit", "reach", Path("first.csv"), "--batch-id", "op-1/5/1"});
  EXPECT_EQ(duplicate.code, 0) << duplicate.Describe();
  EXPECT_THAT(duplicate.out, HasSubstr("duplicate: batch")) << duplicate.Describe();
  EXPECT_THAT(duplicate.out, HasSubstr("was accepted before")) << duplicate.Describe();

  // The same again with --json: the batch id parts and the status.
  const Outcome dup_json =
      Ctl({"--json", "submit", "reach", Path("first.csv"), "--batch-id", "op-1/5/1"});
  EXPECT_EQ(dup_json.code, 0) << dup_json.Describe();
  ASSERT_EQ(dup_json.Lines().size(), 1u) << dup_json.Describe();
  const json d = dup_json.Lines()[0];
  EXPECT_EQ(d.value("status", ""), "duplicate");
  EXPECT_EQ(d.value("robot", ""), "op-1");
  EXPECT_EQ(d.value("epoch", 0), 5);
  EXPECT_EQ(d.value("sequence", 0), 1);
  EXPECT_EQ(d.value("demos", 0), 3);

  // A batch of another dimension than the skill's: rejected, exit code 3, the reason on stderr.
  const Outcome rejected = Ctl({"submit", "reach", Path("three_d.csv"), "--robot", "op-1"});
  EXPECT_EQ(rejected.code, 3) << rejected.Describe();
  EXPECT_THAT(rejected.err, HasSubstr("rejected: dim = 3: skill \"reach\" has dimension 2"))
      << rejected.Describe();
  EXPECT_EQ(rejected.out, "");

  // Bad input never reaches the daemon: exit code 2.
  const Outcome missing = Ctl({"submit", "reach", Path("missing.csv")});
  EXPECT_EQ(missing.code, 2) << missing.Describe();
  EXPECT_THAT(missing.err, HasSubstr("missing.csv")) << missing.Describe();
  const Outcome bad_id = Ctl({"submit", "reach", Path("first.csv"), "--batch-id", "op-1/x/1"});
  EXPECT_EQ(bad_id.code, 2) << bad_id.Describe();
  EXPECT_THAT(bad_id.err, HasSubstr("--batch-id = \"op-1/x/1\" (the epoch)")) << bad_id.Describe();

  // One version from the accepted batch; the duplicates and the rejected batch made none, and
  // the batch sent while no daemon ran left nothing behind.
  EXPECT_EQ(WatchOne("reach").value("version", 0), 1);
  const std::vector<json> versions = Versions("reach");
  ASSERT_EQ(versions.size(), 1u);
  EXPECT_EQ(versions[0].value("version", 0), 1);
  const Outcome skills = Ctl({"--json", "skills"});
  ASSERT_EQ(skills.code, 0) << skills.Describe();
  ASSERT_EQ(skills.Lines().size(), 1u) << skills.Describe();
  EXPECT_EQ(skills.Lines()[0].value("skill", ""), "reach");
  const Outcome status = Ctl({"--json", "status"});
  ASSERT_EQ(status.code, 0) << status.Describe();
  ASSERT_EQ(status.Lines().size(), 1u) << status.Describe();
  EXPECT_EQ(status.Lines()[0].value("batches_accepted", -1), 1);
  EXPECT_EQ(status.Lines()[0].value("batches_duplicate", -1), 2);
  // Rejections are not stored: a re-send of the rejected batch (its acknowledgement late on a
  // loaded machine) is validated and rejected again, and counted again.
  EXPECT_GE(status.Lines()[0].value("batches_rejected", -1), 1);
}

// 2b. --batch-id as operators write it: the same id from a new process is the same batch (a
// duplicate), other content under it is refused, and a number is an id too.
TEST_F(CliTest, SubmitRetriedWithTheSameBatchIdIsTheSameBatch) {
  ASSERT_NO_FATAL_FAILURE(StartDaemon());
  const std::vector<std::string> b45 = {"--json",  "submit", "reach",      Path("first.csv"),
                                        "--robot", "r1",     "--batch-id", "b45"};
  const Outcome first = Ctl(b45);
  ASSERT_EQ(first.code, 0) << first.Describe();
  ASSERT_EQ(first.Lines().size(), 1u) << first.Describe();
  EXPECT_EQ(first.Lines()[0].value("status", ""), "accepted");
  EXPECT_EQ(first.Lines()[0].value("batch_id", ""), "b45");
  const Outcome again = Ctl(b45);  // a new process: a new publisher, the same id
  ASSERT_EQ(again.code, 0) << again.Describe();
  ASSERT_EQ(again.Lines().size(), 1u) << again.Describe();
  EXPECT_EQ(again.Lines()[0].value("status", ""), "duplicate");
  EXPECT_EQ(again.Lines()[0].value("epoch", std::uint64_t{0}),
            first.Lines()[0].value("epoch", std::uint64_t{1}));

  const Outcome other = Ctl(
      {"submit", "reach", Path("first.csv"), "--demos", "0", "--robot", "r1", "--batch-id", "b45"});
  EXPECT_EQ(other.code, 3) << other.Describe();
  EXPECT_THAT(other.err, HasSubstr("already stored with other content")) << other.Describe();
  EXPECT_THAT(other.err, HasSubstr("--batch-id b45")) << other.Describe();

  const Outcome seven =
      Ctl({"submit", "reach", Path("second.csv"), "--robot", "r1", "--batch-id", "7"});
  EXPECT_EQ(seven.code, 0) << seven.Describe();
  EXPECT_THAT(seven.out, HasSubstr("accepted: batch reach r1/0/7")) << seven.Describe();
  const Outcome seven_again =
      Ctl({"submit", "reach", Path("second.csv"), "--robot", "r1", "--batch-id", "7"});
  EXPECT_EQ(seven_again.code, 0) << seven_again.Describe();
  EXPECT_THAT(seven_again.out, HasSubstr("duplicate: batch reach r1/0/7"))
      << seven_again.Describe();

  for (const std::string& bad :
       std::vector<std::string>{"b 45", "b/45", std::string(65, 'b'), ""}) {
    const Outcome refused = Ctl({"submit", "reach", Path("first.csv"), "--batch-id", bad});
    EXPECT_EQ(refused.code, 2) << refused.Describe();
    EXPECT_THAT(refused.err, HasSubstr("--batch-id = \"" + bad + "\"")) << refused.Describe();
  }
  // An empty id is not "no id" (a new batch each run): it is refused, saying so.
  EXPECT_THAT(Ctl({"submit", "reach", Path("first.csv"), "--batch-id", ""}).err,
              HasSubstr("is empty; give TEXT (e.g. b45)"));
  // A huge one is shown cut, with its length.
  const Outcome huge =
      Ctl({"submit", "reach", Path("first.csv"), "--batch-id", std::string(300, 'x')});
  EXPECT_EQ(huge.code, 2) << huge.Describe();
  EXPECT_THAT(huge.err, HasSubstr("--batch-id = \"" + std::string(64, 'x') +
                                  "...\" (300 characters): must be 1..64 characters"));
  EXPECT_THAT(huge.err, Not(HasSubstr(std::string(65, 'x'))));
  // Two batches learned (b45 and 7), whatever the re-sends.
  EXPECT_EQ(ControllerConverges("reach", "2"), 2u);  // waits for v2
  EXPECT_EQ(Versions("reach").size(), 2u);
}

// 3. A controller started before the daemon waits for the model and converges; one started
// after the model exists converges at once on the current version.
TEST_F(CliTest, ControllersBeforeTheDaemonAndAfterTheModelConverge) {
  auto early = StartController("reach");
  ASSERT_TRUE(early->Running()) << early->Finish().Describe();

  ASSERT_NO_FATAL_FAILURE(StartDaemon());
  EXPECT_TRUE(early->Running()) << "the controller must wait for a model";
  ASSERT_NO_FATAL_FAILURE(SubmitAccepted("reach", "first.csv"));

  const Outcome r = early->Finish();
  ASSERT_EQ(r.code, 0) << r.Describe();
  ASSERT_EQ(r.Lines().size(), 1u) << r.Describe();
  const json e = r.Lines()[0];
  EXPECT_EQ(e.value("converged", false), true);
  EXPECT_EQ(e.value("version", 0), 1);
  EXPECT_EQ(e["versions_seen"], json::array({1}));
  EXPECT_LT(e.value("final_distance", 1e9), e.value("tolerance", 0.0));
  EXPECT_GT(e.value("steps", 0), 0);

  // After the model exists (v1, and v2 once the second batch is learned).
  EXPECT_EQ(ControllerConverges("reach"), 1u);
  ASSERT_NO_FATAL_FAILURE(SubmitAccepted("reach", "second.csv"));
  EXPECT_EQ(ControllerConverges("reach", "2"), 2u);
  EXPECT_EQ(ControllerConverges("reach"), 2u);  // the current version, at once

  // A skill nobody taught: the controller gives up after --wait with exit code 4.
  const Outcome none = Spawn(ATTRACTOR_CONTROLLER_PATH,
                             {"--skill", "nothing", "--start", "1,2", "--wait", "1", "--json"})
                           ->Finish();
  EXPECT_EQ(none.code, 4) << none.Describe();
  EXPECT_THAT(none.err, HasSubstr("no model of skill nothing with version >= 1 within 1 s"));
}

// 4. pin / rollback / unpin change what a new controller and a new watcher receive.
// plot SKILL draws a stored version with the demonstrations of its batches, as plot --model
// draws a file; an unknown version is the daemon's not_found.
TEST_F(CliTest, PlotDrawsAStoredVersion) {
  ASSERT_NO_FATAL_FAILURE(StartDaemon());
  ASSERT_NO_FATAL_FAILURE(SubmitAccepted("reach", "first.csv"));
  ASSERT_NO_FATAL_FAILURE(SubmitAccepted("reach", "second.csv"));
  ASSERT_EQ(ControllerConverges("reach", "2"), 2u);
  const Outcome drawn = Ctl({"plot", "reach", "--out", Path("reach.png")});
  ASSERT_EQ(drawn.code, 0) << drawn.Describe();
  EXPECT_THAT(drawn.out, HasSubstr("plot written to"));
  EXPECT_GT(std::filesystem::file_size(Path("reach.png")), 10000u);
  const Outcome v1 = Ctl({"plot", "reach", "--version", "1", "--out", Path("v1.svg")});
  ASSERT_EQ(v1.code, 0) << v1.Describe();
  EXPECT_GT(std::filesystem::file_size(Path("v1.svg")), 10000u);
  const Outcome missing = Ctl({"plot", "reach", "--version", "9", "--out", Path("x.png")});
  EXPECT_EQ(missing.code, 3) << missing.Describe();
  EXPECT_THAT(missing.err, HasSubstr("version = 9"));
  const Outcome nothing = Ctl({"plot", "--out", Path("x.png")});
  EXPECT_EQ(nothing.code, 2) << nothing.Describe();
  EXPECT_THAT(nothing.err, HasSubstr("or SKILL (a version the daemon stores)"));
}

TEST_F(CliTest, PinRollbackAndUnpinChangeWhatIsPublished) {
  ASSERT_NO_FATAL_FAILURE(StartDaemon());
  ASSERT_NO_FATAL_FAILURE(SubmitAccepted("reach", "first.csv"));
  ASSERT_NO_FATAL_FAILURE(SubmitAccepted("reach", "second.csv"));
  ASSERT_EQ(ControllerConverges("reach", "2"), 2u);  // waits for v2

  const Outcome rolled = Ctl({"--json", "rollback", "reach"});
  ASSERT_EQ(rolled.code, 0) << rolled.Describe();
  ASSERT_EQ(rolled.Lines().size(), 1u) << rolled.Describe();
  EXPECT_EQ(rolled.Lines()[0], (json{{"skill", "reach"}, {"active_version", 1}, {"pinned", true}}));
  EXPECT_EQ(WatchOne("reach").value("version", 0), 1);
  EXPECT_EQ(ControllerConverges("reach"), 1u);

  const Outcome pinned = Ctl({"pin", "reach", "2"});
  ASSERT_EQ(pinned.code, 0) << pinned.Describe();
  EXPECT_THAT(pinned.out, HasSubstr("reach: active version 2 (pinned)"));
  EXPECT_EQ(WatchOne("reach").value("version", 0), 2);
  EXPECT_EQ(ControllerConverges("reach"), 2u);

  ASSERT_EQ(Ctl({"pin", "reach", "1"}).code, 0);
  EXPECT_EQ(WatchOne("reach").value("version", 0), 1);
  const Outcome unpinned = Ctl({"--json", "unpin", "reach"});
  ASSERT_EQ(unpinned.code, 0) << unpinned.Describe();
  ASSERT_EQ(unpinned.Lines().size(), 1u) << unpinned.Describe();
  EXPECT_EQ(unpinned.Lines()[0],
            (json{{"skill", "reach"}, {"active_version", 2}, {"pinned", false}}));
  EXPECT_EQ(WatchOne("reach").value("version", 0), 2);
  EXPECT_EQ(ControllerConverges("reach"), 2u);
  const std::vector<json> versions = Versions("reach");
  ASSERT_EQ(versions.size(), 2u);
  EXPECT_EQ(versions[0].value("active", true), false);
  EXPECT_EQ(versions[1].value("active", false), true);

  // Errors: exit code 3 with the daemon's message on stderr, nothing on stdout.
  const Outcome missing = Ctl({"pin", "reach", "9"});
  EXPECT_EQ(missing.code, 3) << missing.Describe();
  EXPECT_THAT(missing.err,
              HasSubstr("pin: not_found: version = 9: skill \"reach\" has no such version"))
      << missing.Describe();
  EXPECT_EQ(missing.out, "");
  const Outcome unknown = Ctl({"rollback", "nope"});
  EXPECT_EQ(unknown.code, 3) << unknown.Describe();
  EXPECT_THAT(unknown.err, HasSubstr("rollback: not_found: skill = \"nope\": no such skill"))
      << unknown.Describe();
  ASSERT_EQ(Ctl({"pin", "reach", "1"}).code, 0);
  const Outcome nothing_before = Ctl({"rollback", "reach"});
  EXPECT_EQ(nothing_before.code, 3) << nothing_before.Describe();
  EXPECT_THAT(nothing_before.err, HasSubstr("rollback: failed_precondition:"))
      << nothing_before.Describe();
  const Outcome zero = Ctl({"pin", "reach", "0"});  // refused before asking the daemon
  EXPECT_EQ(zero.code, 2) << zero.Describe();
  EXPECT_EQ(WatchOne("reach").value("version", 0), 1);  // the failed requests changed nothing
}

// 5. status and skills carry the documented keys (idl/attractor.idl, after AdminVerb).
TEST_F(CliTest, StatusAndSkillsCarryTheDocumentedKeys) {
  ASSERT_NO_FATAL_FAILURE(StartDaemon());
  ASSERT_NO_FATAL_FAILURE(SubmitAccepted("reach", "first.csv", {"--batch-id", "op-1/5/1"}));
  ASSERT_EQ(Ctl({"submit", "reach", Path("first.csv"), "--batch-id", "op-1/5/1"}).code, 0);
  ASSERT_EQ(Ctl({"submit", "reach", Path("three_d.csv")}).code, 3);
  ASSERT_EQ(WatchOne("reach").value("version", 0), 1);
  // The daemon accounts a learned batch (queue depth, recent timings, models published) just
  // after publishing its model, so a status asked for at once may predate it. A skill's worker
  // runs admin jobs after its queued batches: the refit's reply (v2) means batch 1 is accounted.
  const Outcome refit = Ctl({"--json", "refit", "reach", "--variant", "o1"});
  ASSERT_EQ(refit.code, 0) << refit.Describe();
  ASSERT_EQ(refit.Lines().size(), 1u) << refit.Describe();
  ASSERT_EQ(refit.Lines()[0].value("version", 0), 2) << refit.Describe();

  const Outcome status = Ctl({"--json", "status"});
  ASSERT_EQ(status.code, 0) << status.Describe();
  ASSERT_EQ(status.Lines().size(), 1u) << status.Describe();
  const json s = status.Lines()[0];
  EXPECT_EQ(
      MissingKeys(s, {"daemon_id", "started_at", "uptime_s", "queue_depth", "batches_accepted",
                      "batches_duplicate", "batches_rejected", "models_published", "models_failed",
                      "admin_requests", "last_error", "skills", "recent", "batches_unavailable",
                      "condition", "condition_since"}),
      kNone)
      << s.dump();
  EXPECT_EQ(s.value("daemon_id", ""), daemon_->current_id());
  EXPECT_TRUE(IsRfc3339(s["started_at"])) << s.dump();
  EXPECT_GT(s.value("uptime_s", 0.0), 0.0);
  EXPECT_EQ(s.value("queue_depth", -1), 0);
  EXPECT_EQ(s.value("batches_accepted", -1), 1);
  EXPECT_EQ(s.value("batches_duplicate", -1), 1);
  EXPECT_EQ(s.value("batches_rejected", -1), 1);
  EXPECT_EQ(s.value("models_published", -1), 2);  // v1, then v2 (the refit)
  EXPECT_EQ(s.value("models_failed", -1), 0);
  EXPECT_GE(s.value("admin_requests", -1), 3);  // the first status, the refit, this one
  EXPECT_TRUE(s["last_error"].is_string());
  ASSERT_TRUE(s["skills"].is_array());
  ASSERT_EQ(s["skills"].size(), 1u) << s.dump();
  const json& k = s["skills"][0];
  EXPECT_EQ(MissingKeys(k, {"skill", "active_version", "latest_version", "pinned", "queue_depth",
                            "batches_accepted", "batches_duplicate", "batches_rejected",
                            "models_failed", "quarantined", "learning", "pending_review"}),
            kNone)
      << k.dump();
  EXPECT_EQ(k, (json{{"skill", "reach"},
                     {"active_version", 2},
                     {"latest_version", 2},
                     {"pinned", false},
                     {"queue_depth", 0},
                     {"batches_accepted", 1},
                     {"batches_duplicate", 1},
                     {"batches_rejected", 1},
                     {"models_failed", 0},
                     {"quarantined", ""},
                     {"learning", false},
                     {"consolidations", 0},
                     {"consolidations_failed", 0},
                     {"last_consolidation", ""},
                     {"pending_review", 0},
                     {"stored", {{"batches", 1}, {"versions", 2}}},
                     {"retention",
                      {{"thinned_versions", 0},
                       {"thinned_batches", 0},
                       {"would_remove_versions", 0},
                       {"would_remove_batches", 0},
                       {"would_free_bytes", 0},
                       {"last", ""}}}}));
  EXPECT_GT(s.value("store_bytes", 0), 0);
  EXPECT_EQ(s["retention"], (json{{"every_versions", 50},
                                  {"keep_versions", 100},
                                  {"hourly_hours", 48},
                                  {"daily_days", 365},
                                  {"keep_batches", 1000},
                                  {"min_batch_age_s", 600},
                                  {"reservoir_batches", 1000}}));
  EXPECT_EQ(s["consolidation"], (json{{"every_updates", 25},
                                      {"max_k_ratio", 1.2},
                                      {"max_e_dot_ratio", 1.2},
                                      {"min_updates", 3},
                                      {"max_samples", 500000}}));
  ASSERT_TRUE(s["recent"].is_array());
  ASSERT_EQ(s["recent"].size(), 1u) << s.dump();  // learned batches only, not the refit
  const json& t = s["recent"][0];
  EXPECT_EQ(MissingKeys(t, {"skill", "version", "batch", "batches", "receive_s", "validate_s",
                            "persist_s", "queued_s", "read_s", "learn_s", "metrics_s", "store_s",
                            "publish_s", "other_s", "total_s"}),
            kNone)
      << t.dump();
  // The split adds up to the whole way, written by the robot to published (its duplicate,
  // re-sent, did not erase the original's timing).
  double parts = 0.0;
  for (const char* key : {"receive_s", "validate_s", "persist_s", "queued_s", "read_s", "learn_s",
                          "metrics_s", "store_s", "publish_s", "other_s"}) {
    EXPECT_GE(t.value(key, -1.0), 0.0) << key;
    parts += t.value(key, 0.0);
  }
  EXPECT_GT(t.value("total_s", 0.0), 0.0) << t.dump();
  // (Exactly, but for learning that starts a moment before the ack is recorded: that overlap
  // of persist and read is counted in both.)
  EXPECT_NEAR(parts, t.value("total_s", 0.0), 0.005 + 0.05 * t.value("total_s", 0.0)) << t.dump();
  EXPECT_EQ(t.value("skill", ""), "reach");
  EXPECT_EQ(t.value("version", 0), 1);
  EXPECT_THAT(t.value("batch", ""), HasSubstr("op-1/5/1"));
  EXPECT_GT(t.value("learn_s", 0.0), 0.0);

  // The human-readable form says the same.
  const Outcome text = Ctl({"status"});
  ASSERT_EQ(text.code, 0) << text.Describe();
  EXPECT_THAT(text.out, HasSubstr("daemon " + daemon_->current_id() + ": up "));
  EXPECT_THAT(text.out, HasSubstr("batches: 1 accepted, 1 duplicate, 1 rejected"));
  EXPECT_THAT(text.out, HasSubstr("reach"));
  // The plain profile is a warning, the client's own and the daemon's.
  EXPECT_THAT(text.out, HasSubstr("warning: the daemon runs the plain DDS profile"));
  EXPECT_THAT(text.err, HasSubstr("attractorctl: warning: DDS profile: plain (no authentication, "
                                  "no encryption; --verbose says more)\n"));
  // One short line: not the configuration's path.
  EXPECT_THAT(text.err, ::testing::Not(HasSubstr("CYCLONEDDS_URI")));

  const Outcome skills = Ctl({"--json", "skills"});
  ASSERT_EQ(skills.code, 0) << skills.Describe();
  ASSERT_EQ(skills.Lines().size(), 1u) << skills.Describe();
  const json sk = skills.Lines()[0];
  EXPECT_EQ(MissingKeys(sk, {"skill", "active_version", "latest_version", "pinned", "created_at",
                             "batches", "queue_depth", "quarantined"}),
            kNone)
      << sk.dump();
  EXPECT_EQ(sk.value("skill", ""), "reach");
  EXPECT_EQ(sk.value("active_version", 0), 2);
  EXPECT_EQ(sk.value("latest_version", 0), 2);
  EXPECT_EQ(sk.value("pinned", true), false);
  EXPECT_EQ(sk.value("batches", 0), 1);  // the duplicate and the rejected batch are not stored
  EXPECT_EQ(sk.value("queue_depth", -1), 0);
  EXPECT_TRUE(IsRfc3339(sk["created_at"])) << sk.dump();
}

// 6. kill -9 right after submit returned 0; the restarted daemon has the batch and its model.
TEST_F(CliTest, KillNineAfterSubmitThenRestartKeepsTheBatch) {
  ASSERT_NO_FATAL_FAILURE(StartDaemon());
  ASSERT_NO_FATAL_FAILURE(SubmitAccepted("reach", "first.csv", {"--batch-id", "arm-1/3/1"}));
  daemon_->Kill9();

  ASSERT_NO_FATAL_FAILURE(RestartDaemon());
  const json v = WatchOne("reach");
  EXPECT_EQ(v.value("version", 0), 1);
  EXPECT_EQ(v.value("parent_version", -1), 0);
  std::vector<json> versions = Versions("reach");
  ASSERT_EQ(versions.size(), 1u);
  EXPECT_EQ(versions[0].value("version", 0), 1);
  EXPECT_EQ(versions[0]["created_at"], v["created_at"]);

  // The batch re-sent is a duplicate of the stored one and makes no version.
  const Outcome again = Ctl({"submit", "reach", Path("first.csv"), "--batch-id", "arm-1/3/1"});
  EXPECT_EQ(again.code, 0) << again.Describe();
  EXPECT_THAT(again.out, HasSubstr("duplicate: batch")) << again.Describe();
  versions = Versions("reach");
  EXPECT_EQ(versions.size(), 1u);
}

// 7. export (.pb, .json) and show --model; import as a new skill; refit --variant o3.
TEST_F(CliTest, ExportShowImportAndRefit) {
  ASSERT_NO_FATAL_FAILURE(StartDaemon());
  ASSERT_NO_FATAL_FAILURE(SubmitAccepted("reach", "first.csv"));
  const json v1 = WatchOne("reach");
  ASSERT_EQ(v1.value("version", 0), 1);
  EXPECT_EQ(v1.value("lyapunov", ""), "qlf");  // the daemon's default variant is O1

  const Outcome pb = Ctl({"--json", "export", "reach", "--version", "1", "--out", Path("v1.pb")});
  ASSERT_EQ(pb.code, 0) << pb.Describe();
  ASSERT_EQ(pb.Lines().size(), 1u) << pb.Describe();
  EXPECT_EQ(pb.Lines()[0].value("version", 0), 1);
  EXPECT_EQ(pb.Lines()[0].value("out", ""), Path("v1.pb"));
  EXPECT_EQ(pb.Lines()[0].value("bytes", std::uintmax_t{0}),
            std::filesystem::file_size(Path("v1.pb")));
  const Outcome js = Ctl({"export", "reach", "--out", Path("v1.json")});  // the active one
  ASSERT_EQ(js.code, 0) << js.Describe();
  EXPECT_THAT(js.out, HasSubstr("written to " + Path("v1.json")));
  const Outcome bad_ext = Ctl({"export", "reach", "--out", Path("v1.txt")});
  EXPECT_EQ(bad_ext.code, 2) << bad_ext.Describe();

  // show --model reads both back (offline, no daemon involved); they hold the same model.
  const Outcome show_pb = Ctl({"show", "--model", Path("v1.pb"), "--json"});
  ASSERT_EQ(show_pb.code, 0) << show_pb.Describe();
  ASSERT_EQ(show_pb.Lines().size(), 1u) << show_pb.Describe();
  // The model file's schema (schema/attractor-model.v1.schema.json) and `derived`.
  const json m = show_pb.Lines()[0];
  EXPECT_EQ(m.value("skill", ""), "reach");
  EXPECT_EQ(m.value("version", ""), "1");  // Protobuf JSON writes 64-bit integers as strings
  EXPECT_EQ(m.value("parent_version", ""), "0");
  EXPECT_EQ(m["derived"]["K"], v1["K"]);
  EXPECT_EQ(m["derived"]["M"], 2);
  EXPECT_EQ(m.value("lyapunov", ""), "LYAPUNOV_TYPE_QLF");
  EXPECT_EQ(m["provenance"]["variant"], "STABILITY_VARIANT_O1");
  EXPECT_EQ(m["derived"]["stable"], true);
  const Outcome show_json = Ctl({"--json", "show", "--model", Path("v1.json")});
  ASSERT_EQ(show_json.code, 0) << show_json.Describe();
  ASSERT_EQ(show_json.Lines().size(), 1u) << show_json.Describe();
  EXPECT_EQ(show_json.Lines()[0], m);  // the JSON file round-trips every value

  // import into a new skill: version 1 of "copy", published, with the same parameters.
  const Outcome imported = Ctl({"--json", "import", "copy", Path("v1.pb")});
  ASSERT_EQ(imported.code, 0) << imported.Describe();
  ASSERT_EQ(imported.Lines().size(), 1u) << imported.Describe();
  const json c = imported.Lines()[0];
  EXPECT_EQ(c.value("skill", ""), "copy");
  EXPECT_EQ(c.value("version", 0), 1);
  EXPECT_EQ(c.value("parent_version", -1), 0);
  EXPECT_EQ(c.value("status", ""), "ok");
  EXPECT_EQ(c["K"], v1["K"]);
  const json watched_copy = WatchOne("copy");
  EXPECT_EQ(watched_copy.value("version", 0), 1);
  EXPECT_EQ(watched_copy["created_at"], c["created_at"]);  // one creation time per version
  ASSERT_EQ(Ctl({"export", "copy", "--out", Path("copy.pb")}).code, 0);
  const Outcome show_copy = Ctl({"show", "--model", Path("copy.pb"), "--json"});
  ASSERT_EQ(show_copy.code, 0) << show_copy.Describe();
  ASSERT_EQ(show_copy.Lines().size(), 1u) << show_copy.Describe();
  EXPECT_EQ(show_copy.Lines()[0].value("skill", ""), "copy");
  EXPECT_EQ(show_copy.Lines()[0]["a"], m["a"]);
  EXPECT_EQ(show_copy.Lines()[0]["mixture"], m["mixture"]);
  EXPECT_EQ(show_copy.Lines()[0]["attractor"], m["attractor"]);
  EXPECT_EQ(ControllerConverges("copy"), 1u);
  const Outcome skills = Ctl({"--json", "skills"});
  ASSERT_EQ(skills.code, 0) << skills.Describe();
  ASSERT_EQ(skills.Lines().size(), 2u) << skills.Describe();
  EXPECT_EQ(skills.Lines()[0].value("skill", ""), "copy");
  EXPECT_EQ(skills.Lines()[1].value("skill", ""), "reach");

  // refit with O3: a new version with a P-QLF, active and published.
  const Outcome refit = Ctl({"--json", "--timeout", "150", "refit", "reach", "--variant", "o3"});
  ASSERT_EQ(refit.code, 0) << refit.Describe();
  ASSERT_EQ(refit.Lines().size(), 1u) << refit.Describe();
  EXPECT_EQ(refit.Lines()[0].value("version", 0), 2);
  EXPECT_EQ(refit.Lines()[0].value("parent_version", -1), 1);
  EXPECT_EQ(refit.Lines()[0].value("stable", false), true);
  const Outcome shown = Ctl({"show", "reach", "--json"});
  ASSERT_EQ(shown.code, 0) << shown.Describe();
  ASSERT_EQ(shown.Lines().size(), 1u) << shown.Describe();
  const json s2 = shown.Lines()[0];
  EXPECT_EQ(s2.value("version", 0), 2);
  EXPECT_EQ(s2.value("lyapunov", ""), "pqlf");
  EXPECT_EQ(s2.value("variant", ""), "o3");
  EXPECT_EQ(s2.value("active", false), true);
  // Clustered and fitted points named apart: the data budget clusters fewer than are fitted.
  ASSERT_TRUE(s2.contains("n_points_fitted") && s2["n_points_fitted"].is_number()) << s2.dump();
  const int clustered = s2.value("n_points_clustered", 0);
  const int fitted = s2["n_points_fitted"].get<int>();
  EXPECT_EQ(clustered, s2.value("n_points", -1));
  EXPECT_GT(clustered, 0);
  EXPECT_GT(fitted, clustered);
  EXPECT_EQ(s2["metrics"].value("n_points_fitted", 0), fitted);
  EXPECT_GT(s2["metrics"].value("dtwd_per_sample", 0.0), 0.0);
  const Outcome text = Ctl({"show", "reach"});
  ASSERT_EQ(text.code, 0) << text.Describe();
  EXPECT_THAT(text.out, HasSubstr("points: " + std::to_string(clustered) + " clustered, " +
                                  std::to_string(fitted) + " fitted; metrics {"));
  const Outcome shown1 = Ctl({"show", "reach", "--version", "1", "--json"});
  ASSERT_EQ(shown1.code, 0) << shown1.Describe();
  ASSERT_EQ(shown1.Lines().size(), 1u) << shown1.Describe();
  EXPECT_EQ(shown1.Lines()[0].value("lyapunov", ""), "qlf");
  EXPECT_EQ(shown1.Lines()[0].value("active", true), false);
  const json w2 = WatchOne("reach");
  EXPECT_EQ(w2.value("version", 0), 2);
  EXPECT_EQ(w2.value("lyapunov", ""), "pqlf");
  EXPECT_EQ(ControllerConverges("reach"), 2u);

  const Outcome no_version = Ctl({"show", "reach", "--version", "7"});
  EXPECT_EQ(no_version.code, 3) << no_version.Describe();
  EXPECT_THAT(no_version.err, HasSubstr("version = 7: skill \"reach\" has no such version"));
}

// The registry: every version records what it was learned with and how it scored; operators tag
// and note versions, compare two, and evaluate a stored one on held-out data.
TEST_F(CliTest, TheRegistryRecordsParametersTagsNotesAndEvaluatesStoredVersions) {
  ASSERT_NO_FATAL_FAILURE(StartDaemon());
  ASSERT_NO_FATAL_FAILURE(SubmitAccepted("reach", "first.csv"));
  ASSERT_EQ(WatchOne("reach").value("version", 0), 1);  // v1 is learned before the next batch
  ASSERT_NO_FATAL_FAILURE(SubmitAccepted("reach", "second.csv"));
  ASSERT_EQ(ControllerConverges("reach", "2"), 2u);

  std::vector<json> versions = Versions("reach");
  ASSERT_EQ(versions.size(), 2u);
  for (const json& v : versions) {
    EXPECT_EQ(v.value("variant", ""), "o1") << v.dump();  // the daemon's default
    EXPECT_TRUE(v["e_dot"].is_number()) << v.dump();
    EXPECT_EQ(v["e_dot"], v["metrics"]["e_dot"]) << v.dump();
    EXPECT_EQ(v["parameters"]["options"]["clustering"]["method"], "pcgmm") << v.dump();
    EXPECT_TRUE(v["parameters"]["options"]["clustering"]["data_budget"].contains("max_points"));
    EXPECT_TRUE(v["tags"].is_array() && v["tags"].empty()) << v.dump();
    EXPECT_EQ(v.value("note", "?"), "");
  }
  EXPECT_EQ(versions[0]["parameters"]["source"], "fit");
  EXPECT_EQ(versions[1]["parameters"]["source"], "update");
  EXPECT_TRUE(versions[1]["parameters"]["options"].contains("merge"));

  // Tags and notes: stored, listed, shown; a tag twice is one tag.
  const Outcome tagged = Ctl({"tag", "reach", "1", "production"});
  ASSERT_EQ(tagged.code, 0) << tagged.Describe();
  EXPECT_THAT(tagged.out, HasSubstr("reach v1 tagged \"production\""));
  const Outcome again = Ctl({"tag", "reach", "1", "production"});
  ASSERT_EQ(again.code, 0) << again.Describe();
  EXPECT_THAT(again.out, HasSubstr("already had tag \"production\""));
  ASSERT_EQ(Ctl({"tag", "reach", "1", "checked on r2"}).code, 0);
  ASSERT_EQ(Ctl({"tag", "reach", "2", "candidate"}).code, 0);
  const Outcome noted = Ctl({"--json", "note", "reach", "1", "reviewed by A.\nkeep"});
  ASSERT_EQ(noted.code, 0) << noted.Describe();
  ASSERT_EQ(noted.Lines().size(), 1u) << noted.Describe();
  EXPECT_EQ(noted.Lines()[0].value("note", ""), "reviewed by A.\nkeep");
  versions = Versions("reach");
  ASSERT_EQ(versions.size(), 2u);
  EXPECT_EQ(versions[0]["tags"], json({"checked on r2", "production"}));
  EXPECT_EQ(versions[1]["tags"], json({"candidate"}));
  const Outcome table = Ctl({"versions", "reach"});
  ASSERT_EQ(table.code, 0) << table.Describe();
  EXPECT_THAT(table.out, HasSubstr("VARIANT"));
  EXPECT_THAT(table.out, HasSubstr("E_DOT"));
  EXPECT_THAT(table.out, HasSubstr("checked on r2, production; reviewed by A."));
  // Marks (active, pinned, candidate) in their own column, the tags beside them.
  EXPECT_THAT(table.out, HasSubstr("MARKS"));
  EXPECT_THAT(table.out, ::testing::ContainsRegex("active +candidate"));
  const Outcome shown = Ctl({"show", "reach", "--version", "1"});
  ASSERT_EQ(shown.code, 0) << shown.Describe();
  EXPECT_THAT(shown.out, HasSubstr("tags checked on r2, production"));
  EXPECT_THAT(shown.out, HasSubstr("note reviewed by A.\nkeep"));
  EXPECT_THAT(shown.out, HasSubstr("learned by fit with"));
  // Every record follows the registry's JSON Schema (schema/attractor-version.v1.schema.json).
  {
    const Outcome listed = Ctl({"--json", "versions", "reach"});
    const Outcome show_json = Ctl({"--json", "show", "reach", "--version", "1"});
    ASSERT_EQ(listed.code, 0) << listed.Describe();
    ASSERT_EQ(show_json.code, 0) << show_json.Describe();
    std::ofstream(Path("versions.jsonl")) << listed.out;
    std::ofstream(Path("show.json")) << show_json.out;
    json broken = versions[0];
    broken["created_at"] = 1700000000000;  // milliseconds, not RFC 3339: caught
    std::ofstream(Path("broken.json")) << broken.dump();
    const std::string schema =
        std::string(ATTRACTOR_SOURCE_DIR) + "/schema/attractor-version.v1.schema.json";
    const std::string validator =
        std::string(ATTRACTOR_SOURCE_DIR) + "/tests/support/validate_json.py";
    for (const char* file : {"versions.jsonl", "show.json"}) {
      const auto [rc, log] =
          RunProgram("/usr/bin/python3", {validator, schema, Path(file)}, Path("validate.log"));
      EXPECT_EQ(rc, 0) << file << "\n" << log;
    }
    const auto [rc, log] =
        RunProgram("/usr/bin/python3", {validator, schema, Path("broken.json")}, Path("v.log"));
    EXPECT_EQ(rc, 1) << log;
    EXPECT_THAT(log, HasSubstr("created_at"));
  }
  const Outcome removed = Ctl({"tag", "reach", "2", "candidate", "--remove"});
  ASSERT_EQ(removed.code, 0) << removed.Describe();
  const Outcome gone = Ctl({"tag", "reach", "2", "candidate", "--remove"});
  EXPECT_EQ(gone.code, 3) << gone.Describe();
  EXPECT_THAT(gone.err, HasSubstr("tag \"candidate\": reach v2 has no such tag"));
  ASSERT_EQ(Ctl({"note", "reach", "1", ""}).code, 0);
  EXPECT_EQ(Versions("reach")[0].value("note", "?"), "");

  // Refusals name what was typed, and change nothing.
  const Outcome no_version = Ctl({"tag", "reach", "9", "x"});
  EXPECT_EQ(no_version.code, 3) << no_version.Describe();
  EXPECT_THAT(no_version.err, HasSubstr("version = 9: skill \"reach\" has no such version"));
  const Outcome no_skill = Ctl({"tag", "ghost", "1", "x"});
  EXPECT_EQ(no_skill.code, 3) << no_skill.Describe();
  EXPECT_THAT(no_skill.err, HasSubstr("skill = \"ghost\": no such skill"));
  const Outcome empty = Ctl({"tag", "reach", "1", ""});
  EXPECT_EQ(empty.code, 3) << empty.Describe();
  EXPECT_THAT(empty.err, HasSubstr("tag = '': must be 1 to 64 bytes of printable text"));
  const Outcome long_tag = Ctl({"tag", "reach", "1", std::string(65, 't')});
  EXPECT_EQ(long_tag.code, 3) << long_tag.Describe();
  const Outcome zero = Ctl({"tag", "reach", "0", "x"});
  EXPECT_EQ(zero.code, 2) << zero.Describe();
  EXPECT_EQ(Versions("reach")[0]["tags"], json({"checked on r2", "production"}));

  // diff: K, the metrics and the parameters that differ (v1 a fit, v2 an update of it).
  const Outcome diff = Ctl({"--json", "diff", "reach", "1", "2"});
  ASSERT_EQ(diff.code, 0) << diff.Describe();
  ASSERT_EQ(diff.Lines().size(), 1u) << diff.Describe();
  const json d = diff.Lines()[0];
  EXPECT_EQ(d.value("a", 0), 1);
  EXPECT_EQ(d.value("b", 0), 2);
  std::map<std::string, json> rows;
  for (const json& r : d["fields"]) rows[r.value("field", "")] = r;
  ASSERT_TRUE(rows.count("K") && rows.count("metrics.e_dot") && rows.count("parameters.source"))
      << d.dump();
  EXPECT_EQ(rows["parameters.source"]["a"], "fit");
  EXPECT_EQ(rows["parameters.source"]["b"], "update");
  EXPECT_EQ(rows["parameters.source"]["same"], false);
  EXPECT_EQ(rows["parameters.variant"]["same"], true);
  EXPECT_EQ(rows["K"]["a"], versions[0]["K"]);
  EXPECT_EQ(rows["K"]["b"], versions[1]["K"]);
  EXPECT_EQ(rows["tags"]["a"], json({"checked on r2", "production"}));
  EXPECT_FALSE(rows.count("created_at")) << "when, not what: not compared";
  EXPECT_GE(d.value("changed", 0), 2);  // the source, the tags (and the metrics, in general)
  const Outcome diff_text = Ctl({"diff", "reach", "1", "2"});
  ASSERT_EQ(diff_text.code, 0) << diff_text.Describe();
  EXPECT_THAT(diff_text.out, HasSubstr("* parameters.source"));
  EXPECT_THAT(diff_text.out, HasSubstr("metrics.e_dot"));
  EXPECT_THAT(diff_text.out, Not(HasSubstr("parameters.variant"))) << "unchanged options hidden";
  const Outcome diff_missing = Ctl({"diff", "reach", "1", "7"});
  EXPECT_EQ(diff_missing.code, 3) << diff_missing.Describe();
  EXPECT_THAT(diff_missing.err, HasSubstr("version = 7: skill \"reach\" has no such version"));

  // eval SKILL --version V: the stored version on held-out data, as the same model from a file.
  const Outcome stored =
      Ctl({"--json", "eval", "reach", "--version", "1", "--data", Path("five.csv")});
  ASSERT_EQ(stored.code, 0) << stored.Describe();
  ASSERT_EQ(stored.Lines().size(), 1u) << stored.Describe();
  ASSERT_EQ(Ctl({"export", "reach", "--version", "1", "--out", Path("v1.pb")}).code, 0);
  const Outcome file =
      Ctl({"--json", "eval", "--model", Path("v1.pb"), "--data", Path("five.csv")});
  ASSERT_EQ(file.code, 0) << file.Describe();
  ASSERT_EQ(file.Lines().size(), 1u) << file.Describe();
  const json es = stored.Lines()[0];
  const json ef = file.Lines()[0];
  EXPECT_EQ(es.value("model", ""), "reach v1");
  EXPECT_EQ(es.value("skill", ""), "reach");
  EXPECT_EQ(es.value("version", 0), 1);
  EXPECT_EQ(es["K"], versions[0]["K"]);
  EXPECT_EQ(es["dtwd"], ef["dtwd"]);
  EXPECT_EQ(es["e_dot"], ef["e_dot"]);
  EXPECT_EQ(es["converged_fraction"], ef["converged_fraction"]);
  const Outcome active = Ctl({"eval", "reach", "--data", Path("five.csv")});
  ASSERT_EQ(active.code, 0) << active.Describe();
  EXPECT_THAT(active.out, HasSubstr("DTWD"));
  const Outcome eval_missing = Ctl({"eval", "reach", "--version", "9", "--data", Path("five.csv")});
  EXPECT_EQ(eval_missing.code, 3) << eval_missing.Describe();
  EXPECT_THAT(eval_missing.err, HasSubstr("version = 9"));
  const Outcome eval_dim = Ctl({"eval", "reach", "--data", Path("three_d.csv")});
  EXPECT_EQ(eval_dim.code, 2) << eval_dim.Describe();
  EXPECT_THAT(eval_dim.err, HasSubstr("--data"));
  const Outcome both = Ctl({"eval", "reach", "--model", Path("v1.pb"), "--data", Path("five.csv")});
  EXPECT_EQ(both.code, 2) << both.Describe();
  const Outcome neither = Ctl({"eval", "--data", Path("five.csv")});
  EXPECT_EQ(neither.code, 2) << neither.Describe();
  EXPECT_THAT(neither.err, HasSubstr("give --model FILE (a model file) or SKILL"));
}

// One schema (issue 14.7): every JSON output of the daemon's verbs, of the robot and of the
// controller follows its definition in schema/attractor-cli.v1.schema.json (version records
// attractor-version.v1.schema.json); the check catches a document without a required property.
// Supervision: a batch of another motion, or in other units, is held in a candidate that is
// stored but not active nor published (the controllers' latched model stays the old one) until
// approved; rejected, its batch is excluded; exclude and include learn a version without and
// with batches, refit never brings an excluded one back; batches lists every batch in order; a
// kill -9 between a hold and its approval loses nothing, and the batch that waited behind the
// candidate is learned once it is approved.
TEST_F(CliTest, SupervisionHoldsWhatLooksWrongAndTakesBatchesOut) {
  StartDaemon();
  Peer peer(domain_);
  // The version a controller that joins now receives (the latched sample).
  const auto latched = [&](const std::string& skill) -> std::uint64_t {
    const auto reader = peer.NewModelReader();
    const auto deadline = Clock::now() + 30s;
    while (Clock::now() < deadline) {
      dds::WaitForData(peer.participant(), *reader, deadline - Clock::now());
      for (const auto& s : reader->Take(16)) {
        if (s.valid_data() && dds::View(s.data().skill) == skill) return s.data().version;
      }
    }
    return 0;
  };
  const auto submit_wait = [&](const std::string& file) {
    return Ctl({"--json", "submit", "reach", Path(file), "--wait"});
  };
  const auto outcome = [](const Outcome& r) {
    const std::vector<json> lines = r.Lines();
    return lines.size() == 1 ? lines[0].value("outcome", json::object()) : json::object();
  };
  const Outcome first = submit_wait("first.csv");
  ASSERT_EQ(first.code, 0) << first.Describe();
  EXPECT_EQ(outcome(first).value("status", ""), "learned");
  EXPECT_EQ(outcome(first).value("version", 0), 1);
  EXPECT_TRUE(outcome(first).value("active", false));

  // Another motion: held in candidate v2, exit 6; v1 stays active and published.
  WriteCsv(MakeOtherMotion(), Path("other.csv"));
  const Outcome other = Ctl({"submit", "reach", Path("other.csv"), "--wait"});
  EXPECT_EQ(other.code, 6) << other.Describe();
  EXPECT_THAT(other.out, HasSubstr("held for review in reach v2, not active"));
  EXPECT_THAT(other.out, HasSubstr("[batch_unlike_model]"));
  EXPECT_EQ(latched("reach"), 1u) << "a controller keeps following v1";
  const Outcome listed = Ctl({"versions", "reach"});
  EXPECT_THAT(listed.out, HasSubstr("CANDIDATE: held for review")) << listed.Describe();
  const Outcome status = Ctl({"status"});
  EXPECT_THAT(status.out, HasSubstr("REVIEW: reach v2 is a candidate held for review"));
  const Outcome pin = Ctl({"pin", "reach", "2"});
  EXPECT_EQ(pin.code, 3) << pin.Describe();
  EXPECT_THAT(pin.err, HasSubstr("is a candidate awaiting review: approve it"));
  const Outcome refit_now = Ctl({"refit", "reach"});
  EXPECT_EQ(refit_now.code, 3) << refit_now.Describe();
  EXPECT_THAT(refit_now.err, HasSubstr("approve or reject it first"));

  const Outcome approved = Ctl({"approve", "reach", "2"});
  ASSERT_EQ(approved.code, 0) << approved.Describe();
  EXPECT_THAT(approved.out, HasSubstr("reach v2 approved (activated)"));
  auto models = peer.NewModelReader();
  ASSERT_TRUE(WaitForModel(peer.participant(), *models, "reach", 2).has_value());

  // The same motion in metres (x 1/1000) into this skill: held, the reason names both extents.
  std::vector<core::Trajectory> metres = MakeMotion(2, 7, 20).trajectories();
  for (core::Trajectory& t : metres) {
    t.position /= 1000.0;
    t.velocity /= 1000.0;
  }
  WriteCsv(core::Demonstrations(metres), Path("metres.csv"));
  const Outcome units = Ctl({"submit", "reach", Path("metres.csv"), "--wait"});
  EXPECT_EQ(units.code, 6) << units.Describe();
  EXPECT_THAT(units.out, HasSubstr("held for review in reach v3"));
  EXPECT_THAT(units.out, HasSubstr("is it in other units"));
  EXPECT_THAT(units.out, HasSubstr("[batch_other_units]"));
  const Outcome rejected = Ctl({"reject", "reach", "3"});
  ASSERT_EQ(rejected.code, 0) << rejected.Describe();
  EXPECT_EQ(latched("reach"), 2u);

  // Exclude the other motion's batch (id 2): a version without it; refit does not bring it
  // back; include does.
  const auto lineage = [&](const std::string& version) {
    const Outcome r = Ctl({"--json", "show", "reach", "--version", version});
    EXPECT_EQ(r.code, 0) << r.Describe();
    const std::vector<json> lines = r.Lines();
    return lines.size() == 1 ? lines[0].value("lineage", json::array()) : json::array();
  };
  EXPECT_EQ(lineage("2"), json::array({1, 2}));
  const Outcome excluded = Ctl({"exclude", "reach", "2"});
  ASSERT_EQ(excluded.code, 0) << excluded.Describe();
  EXPECT_THAT(excluded.out, HasSubstr("batch(es) 2 excluded; reach v4 learned"));
  EXPECT_EQ(lineage("4"), json::array({1}));
  ASSERT_EQ(Ctl({"refit", "reach"}).code, 0);
  EXPECT_EQ(lineage("5"), json::array({1})) << "refit never uses an excluded batch";
  const Outcome diff = Ctl({"diff", "reach", "2", "5"});
  EXPECT_THAT(diff.out, HasSubstr("batches only in v2: 2; only in v5: none")) << diff.Describe();
  const Outcome included = Ctl({"include", "reach", "2"});
  ASSERT_EQ(included.code, 0) << included.Describe();
  EXPECT_EQ(lineage("6"), json::array({1, 2}));
  EXPECT_EQ(latched("reach"), 6u);

  // kill -9 between a hold and its approval: the candidate, its batch and a batch that waits
  // behind it survive; approving learns the waiting one.
  std::vector<core::Trajectory> metres2 = MakeMotion(1, 9, 30).trajectories();
  metres2[0].position /= 1000.0;
  metres2[0].velocity /= 1000.0;
  WriteCsv(core::Demonstrations(metres2), Path("metres2.csv"));
  const Outcome held = Ctl({"submit", "reach", Path("metres2.csv"), "--wait"});
  ASSERT_EQ(held.code, 6) << held.Describe();
  EXPECT_THAT(held.out, HasSubstr("reach v7"));
  daemon_->Kill9();
  RestartDaemon();
  EXPECT_THAT(Ctl({"status"}).out, HasSubstr("REVIEW: reach v7"));
  auto waiting = StartCtl({"--json", "submit", "reach", Path("second.csv"), "--wait"});
  // Stored before approval: it waits in the skill's queue behind v7.
  const auto stored_behind = [&] {
    const Outcome r = Ctl({"--json", "batches", "reach"});
    return r.Lines().size() == 5u && r.Lines().back().value("status", "") == "queued";
  };
  const auto until = Clock::now() + 60s;
  while (!stored_behind() && Clock::now() < until) {
  }
  ASSERT_TRUE(stored_behind());
  ASSERT_EQ(Ctl({"approve", "reach", "7"}).code, 0);
  const Outcome learned_after = waiting->Finish();
  EXPECT_EQ(learned_after.code, 0) << learned_after.Describe();
  EXPECT_EQ(outcome(learned_after).value("version", 0), 8) << learned_after.Describe();

  // Every batch, in order, with what became of it.
  const Outcome batches = Ctl({"--json", "batches", "reach"});
  ASSERT_EQ(batches.code, 0) << batches.Describe();
  const std::vector<json> rows = batches.Lines();
  ASSERT_EQ(rows.size(), 5u) << batches.Describe();
  const std::vector<std::string> statuses = {"learned", "learned", "excluded", "learned",
                                             "learned"};
  for (std::size_t i = 0; i < rows.size(); ++i) {
    EXPECT_EQ(rows[i].value("batch_id", 0), static_cast<int>(i + 1)) << rows[i].dump();
    EXPECT_EQ(rows[i].value("status", ""), statuses[i]) << rows[i].dump();
  }
  EXPECT_THAT(rows[2].value("reason", ""), HasSubstr("was rejected"));
  EXPECT_EQ(rows[1]["resemblance"].value("unlike", false), true) << rows[1].dump();
  EXPECT_EQ(rows[2]["resemblance"].value("other_units", false), true) << rows[2].dump();
  EXPECT_EQ(rows[0]["resemblance"], nullptr) << "a skill's first batch meets no model";
}

// gc: what the retention policy would remove (--dry-run), then removes it; status and show say
// so; refusals name what is wrong.
TEST_F(CliTest, GcThinsWhatTheRetentionPolicyLetsGo) {
  {
    std::ofstream config(Path("retention.yaml"));
    config << "learning:\n  consolidation_every_updates: 0\n  consolidation_max_k_ratio: 0\n"
              "  consolidation_max_e_dot_ratio: 0\n"
              "retention:\n  every_versions: 0\n  keep_versions: 1\n  hourly_hours: 0\n"
              "  daily_days: 0\n  keep_batches: 1\n  min_batch_age_s: 0\n"
              "  reservoir_batches: 0\n";
  }
  ASSERT_NO_FATAL_FAILURE(StartDaemon({"--config", Path("retention.yaml")}));
  ASSERT_NO_FATAL_FAILURE(SubmitAccepted("reach", "first.csv"));
  ASSERT_NO_FATAL_FAILURE(SubmitAccepted("reach", "second.csv"));
  ASSERT_EQ(ControllerConverges("reach", "2"), 2u);  // waits for v2

  const Outcome dry = Ctl({"gc", "reach", "--dry-run"});
  ASSERT_EQ(dry.code, 0) << dry.Describe();
  EXPECT_THAT(dry.out, HasSubstr("reach: would remove 1 version(s) (v1) and 1 batch(es), "));
  EXPECT_THAT(dry.out, HasSubstr("; 1 version(s) and 1 batch(es) kept"));
  const Outcome status = Ctl({"status"});
  ASSERT_EQ(status.code, 0) << status.Describe();
  EXPECT_THAT(status.out, HasSubstr("retention: every 0 versions (0 = only attractorctl gc), "
                                    "keep the newest 1 versions"));
  EXPECT_THAT(status.out, HasSubstr("reach: retention removed 0 version(s) and 0 batch(es) so "
                                    "far; would remove 1 and 1 now"));
  const Outcome all = Ctl({"gc", "--all"});
  ASSERT_EQ(all.code, 0) << all.Describe();
  EXPECT_THAT(all.out, HasSubstr("reach: removed 1 version(s) (v1) and 1 batch(es)"));
  ASSERT_EQ(Versions("reach").size(), 1u);
  const Outcome listed = Ctl({"versions", "reach"});
  ASSERT_EQ(listed.code, 0) << listed.Describe();
  EXPECT_THAT(listed.out, HasSubstr("(v1-v1: 1 version(s) removed by retention)"));
  const Outcome shown = Ctl({"show", "reach"});
  ASSERT_EQ(shown.code, 0) << shown.Describe();
  EXPECT_THAT(shown.out, HasSubstr("(and 1 removed by retention)"));
  EXPECT_EQ(ControllerConverges("reach"), 2u) << "the active model is untouched";

  const Outcome neither = Ctl({"gc"});
  EXPECT_EQ(neither.code, 2) << neither.Describe();
  EXPECT_THAT(neither.err, HasSubstr("attractorctl gc: name a SKILL or give --all (not both)"));
  const Outcome both = Ctl({"gc", "reach", "--all"});
  EXPECT_EQ(both.code, 2) << both.Describe();
  const Outcome unknown = Ctl({"gc", "nope"});
  EXPECT_EQ(unknown.code, 3) << unknown.Describe();
  EXPECT_THAT(unknown.err, HasSubstr("gc: not_found: skill = \"nope\": no such skill"));
  EXPECT_EQ(unknown.out, "");
}

TEST_F(CliTest, EveryDaemonJsonOutputFollowsTheCliSchema) {
  {
    std::ofstream config(Path("one-batch.yaml"));
    config << "learning:\n  max_batches_per_version: 1\n";
  }
  ASSERT_NO_FATAL_FAILURE(StartDaemon({"--config", Path("one-batch.yaml")}));
  SchemaCheck check(dir_);
  // Each run's stdout lines, every one under `definition`; returns them.
  const auto add = [&check](const std::string& definition, const Outcome& r) {
    std::vector<json> lines = r.Lines();
    EXPECT_FALSE(lines.empty()) << r.Describe();
    for (const json& j : lines) check.Add(definition, j, r.command);
    return lines;
  };
  const auto ctl = [&](const std::string& definition, std::vector<std::string> args,
                       int expected_rc = 0) {
    args.insert(args.begin(), "--json");
    const Outcome r = Ctl(std::move(args));
    EXPECT_EQ(r.code, expected_rc) << r.Describe();
    return add(definition, r);
  };
  const Outcome robot =
      Robot({"--skill", "reach", "--data", Path("five.csv"), "--batches", "0,1,2;3,4"});
  ASSERT_EQ(robot.code, 0) << robot.Describe();
  add("robot", robot);
  // Both batches learned (one version each): a controller waits for v2.
  add("controller", StartController("reach", "2")->Finish());
  const Outcome watched = Ctl({"--json", "watch", "reach", "--count", "1"});
  ASSERT_EQ(watched.code, 0) << watched.Describe();
  add("watch", watched);
  ASSERT_EQ(Versions("reach").size(), 2u);
  // A batch of another motion is held for review in candidate v3 (submit --wait: exit 6), and
  // learned once approved; the version's metrics say what it is.
  WriteCsv(MakeOtherMotion(), Path("other.csv"));
  const std::vector<json> held = ctl("submit", {"submit", "reach", Path("other.csv"), "--wait"}, 6);
  ASSERT_EQ(held.size(), 1u);
  EXPECT_EQ(held[0]["outcome"].value("status", ""), "held") << held[0].dump();
  ctl("batch", {"batches", "reach"});
  ctl("version", {"approve", "reach", "3"});
  add("controller", StartController("reach", "3")->Finish());
  const std::vector<json> learned = ctl("version", {"versions", "reach"});
  ASSERT_EQ(learned.size(), 3u);
  bool warned = false;
  for (const json& w : learned[2]["metrics"].value("warnings", json::array())) {
    warned |= w.value("code", "") == "batch_unlike_model";
  }
  EXPECT_TRUE(warned) << learned[2].dump();
  const Outcome shown = Ctl({"show", "reach", "--version", "3"});
  ASSERT_EQ(shown.code, 0) << shown.Describe();
  EXPECT_THAT(shown.out, HasSubstr("[batch_unlike_model]")) << shown.Describe();
  EXPECT_FALSE(
      learned[1]["metrics"].value("warnings", json::array()).dump().find("batch_unlike_model") !=
      std::string::npos)
      << learned[1].dump();
  ctl("submit", {"submit", "reach", Path("first.csv"), "--batch-id", "b45"});
  ctl("submit", {"submit", "reach", Path("first.csv"), "--batch-id", "b45"});      // duplicate
  ctl("submit", {"submit", "reach", Path("second.csv"), "--batch-id", "b45"}, 3);  // other content
  ctl("status", {"status"});
  ctl("skill_line", {"skills"});
  ctl("version", {"versions", "reach"});
  ctl("version", {"show", "reach"});
  ctl("version", {"show", "reach", "--version", "1"});
  ctl("diff", {"diff", "reach", "1", "2"});
  ctl("version", {"tag", "reach", "1", "production"});
  ctl("version", {"tag", "reach", "1", "production", "--remove"});
  ctl("version", {"note", "reach", "2", "checked"});
  ctl("alias", {"pin", "reach", "1"});
  ctl("alias", {"unpin", "reach"});
  ctl("alias", {"rollback", "reach"});
  ctl("export", {"export", "reach", "--version", "1", "--out", Path("v1.json")});
  ctl("version", {"import", "reach", Path("v1.json")});
  ctl("version", {"refit", "reach"});
  ctl("version", {"exclude", "reach", "3"});
  ctl("version", {"include", "reach", "3"});
  ctl("batch", {"batches", "reach"});
  ctl("eval", {"eval", "reach", "--version", "2", "--data", Path("five.csv")});
  add("controller", StartController("reach")->Finish());
  const Outcome no_model = Spawn(ATTRACTOR_CONTROLLER_PATH, {"--skill", "nothing", "--start", "1,2",
                                                             "--wait", "0.2", "--json"})
                               ->Finish();
  EXPECT_NE(no_model.code, 0) << no_model.Describe();
  add("controller", no_model);
  ctl("status", {"status"});  // now with recent work and a pinned skill
  ctl("gc", {"gc", "reach", "--dry-run"});
  ctl("gc", {"gc", "--all"});
  ctl("alias", {"delete", "reach", "--yes"});
  ctl("status", {"status"});  // no skills
  check.Run();
}

}  // namespace
}  // namespace attractor::testing
