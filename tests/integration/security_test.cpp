// DDS Security over real processes on loopback: identities made by
// deploy/security/make-identities.sh, a secured attractord, and the real clients
// (attractor_robot, attractor_controller, attractorctl) plus security_probe, which makes the raw
// attempts an attacker with a publisher built from idl/attractor.idl would make. Every test
// checks what the daemon stored and published (through an operator's attractorctl), not only
// what the client printed.
#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <cstdlib>
#include <filesystem>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "daemon_peer.hpp"
#include "dds_env.hpp"
#include "process.hpp"

namespace attractor::testing {
namespace {

using nlohmann::json;
using ::testing::HasSubstr;
using ::testing::Not;
namespace fs = std::filesystem;

constexpr int kProbeRefused = 10;
constexpr int kProbeUnmatched = 11;

struct Outcome {
  int code;
  std::string out;
};

class SecurityTest : public ::testing::Test {
 protected:
  // One set of identities, one daemon and one learned skill for the suite (openssl and the
  // first fit take seconds; each test uses its own batch ids and skills).
  static void SetUpTestSuite() {
    dir_ = new std::string(MakeTempDir("security"));
    other_ = new std::string(MakeTempDir("security-other"));
    domain_ = UniqueTestDomain();
    const std::string ids = *dir_ + "/ids";
    ASSERT_EQ(Shell(std::string(ATTRACTOR_MAKE_IDENTITIES) + " " + ids +
                    " --daemon d1 --robot r1:alpha --robot r2:alpha --controller c1:alpha"
                    " --operator op1 --viewer v1 --operator gone >" +
                    *dir_ + "/make.log 2>&1"),
              0)
        << ReadFile(*dir_ + "/make.log");
    // Expired permissions; a revoked identity; another CA's robot of the same name.
    ASSERT_EQ(Shell(std::string(ATTRACTOR_MAKE_IDENTITIES) + " " + ids +
                    " --viewer old --valid-until 2020-01-01T00:00:00 --revoke gone >>" + *dir_ +
                    "/make.log 2>&1"),
              0)
        << ReadFile(*dir_ + "/make.log");
    ASSERT_EQ(Shell(std::string(ATTRACTOR_MAKE_IDENTITIES) + " " + *other_ +
                    "/ids --robot r1:alpha --operator op1 >" + *other_ + "/make.log 2>&1"),
              0)
        << ReadFile(*other_ + "/make.log");
    daemon_ = new DaemonProcess(*dir_ + "/data", domain_, "secured",
                                {"--identity", ids + "/d1", "--log-level", "info"});
    fs::create_directories(*dir_ + "/data");
    daemon_->Start();
    WriteCsv(MakeMotion(3, 11), *dir_ + "/alpha.csv");
    // r1 teaches alpha: version 1 is what controllers may (or may not) read below.
    const Outcome robot =
        Program(ATTRACTOR_ROBOT_PATH,
                {"--identity", Id("r1"), "--skill", "alpha", "--data", *dir_ + "/alpha.csv",
                 "--domain", std::to_string(domain_), "--timeout", "60", "--json"});
    ASSERT_EQ(robot.code, 0) << robot.out << daemon_->Log();
    const Outcome versions = Ctl("op1", {"versions", "alpha", "--json", "--timeout", "120"});
    ASSERT_EQ(versions.code, 0) << versions.out;
  }
  static void TearDownTestSuite() {
    if (daemon_ != nullptr) daemon_->Terminate();
    delete daemon_;
    daemon_ = nullptr;
  }

  static int Shell(const std::string& command) { return std::system(command.c_str()); }
  static std::string ReadFile(const std::string& path) {
    std::ifstream in(path);
    std::stringstream s;
    s << in.rdbuf();
    return s.str();
  }
  static std::string Id(const std::string& name) { return *dir_ + "/ids/" + name; }
  static std::string OtherId(const std::string& name) { return *other_ + "/ids/" + name; }

  static Outcome Program(const std::string& program, const std::vector<std::string>& args) {
    static int n = 0;
    const auto [code, out] =
        RunProgram(program, args, *dir_ + "/run-" + std::to_string(++n) + ".log");
    return {code, out};
  }
  /// attractorctl as identity `name` (a directory of the suite's identities, or a path).
  static Outcome Ctl(const std::string& name, std::vector<std::string> args) {
    const std::string identity = name.find('/') == std::string::npos ? Id(name) : name;
    args.insert(args.begin(), {"--identity", identity, "--domain", std::to_string(domain_)});
    return Program(ATTRACTORCTL_PATH, args);
  }
  /// security_probe under `identity_dir` ("" = the plain profile, no credentials).
  static Outcome Probe(const std::string& identity_dir, std::vector<std::string> args) {
    const std::string uri = identity_dir.empty()
                                ? std::string("file://") + ATTRACTOR_DDS_LOOPBACK_CONFIG
                                : "file://" + identity_dir + "/cyclonedds.xml";
    setenv("CYCLONEDDS_URI", uri.c_str(), 1);
    args.insert(args.begin(), std::to_string(domain_));
    return Program(ATTRACTOR_SECURITY_PROBE_PATH, args);
  }
  /// The daemon's status, asked by the operator.
  static json Status() {
    const Outcome r = Ctl("op1", {"status", "--json"});
    EXPECT_EQ(r.code, 0) << r.out;
    std::istringstream lines(r.out);
    for (std::string line; std::getline(lines, line);) {
      if (!line.empty() && line.front() == '{') return json::parse(line);
    }
    ADD_FAILURE() << "no status: " << r.out;
    return json::object();
  }
  /// The stored skills' names, asked by the operator.
  static std::vector<std::string> Skills() {
    const Outcome r = Ctl("op1", {"skills", "--json"});
    EXPECT_EQ(r.code, 0) << r.out;
    std::vector<std::string> names;  // one JSON object per line
    std::istringstream lines(r.out);
    for (std::string line; std::getline(lines, line);) {
      if (!line.empty() && line.front() == '{') names.push_back(json::parse(line)["skill"]);
    }
    return names;
  }

  static std::string* dir_;
  static std::string* other_;
  static dds_domainid_t domain_;
  static DaemonProcess* daemon_;
};

std::string* SecurityTest::dir_ = nullptr;
std::string* SecurityTest::other_ = nullptr;
dds_domainid_t SecurityTest::domain_ = 0;
DaemonProcess* SecurityTest::daemon_ = nullptr;

TEST_F(SecurityTest, EveryProgramSaysItsProfileAtStart) {
  EXPECT_THAT(daemon_->Log(), HasSubstr("DDS profile: secured, as d1"));
  // Secured, a client says nothing of its profile unless asked (--verbose).
  const Outcome quiet = Ctl("v1", {"status"});
  EXPECT_EQ(quiet.code, 0) << quiet.out;
  EXPECT_THAT(quiet.out, ::testing::Not(HasSubstr("DDS profile")));
  const Outcome r = Ctl("v1", {"--verbose", "status"});
  EXPECT_EQ(r.code, 0) << r.out;
  EXPECT_THAT(r.out, HasSubstr("attractorctl: DDS profile: secured, as v1"));
  EXPECT_EQ(Status()["security_profile"], "secured");
}

TEST_F(SecurityTest, WithoutCredentialsNothingMatches) {
  const json before = Status();
  // Submit (raw, in r1's own partition), admin, models: no secured peer matches it.
  EXPECT_EQ(Probe("", {"batch", "attractor/batch/r1/alpha", "alpha", "r1", "9001"}).code,
            kProbeUnmatched);
  EXPECT_EQ(Probe("", {"admin", "attractor/admin/rw/op1", "delete", "alpha", "0"}).code,
            kProbeUnmatched);
  EXPECT_EQ(Probe("", {"models", "alpha"}).code, kProbeUnmatched);
  // attractorctl without an identity: a time-out that says why it may be one.
  setenv("CYCLONEDDS_URI", "file://" ATTRACTOR_DDS_LOOPBACK_CONFIG, 1);
  const Outcome ctl =
      Program(ATTRACTORCTL_PATH, {"--domain", std::to_string(domain_), "--timeout", "3", "status"});
  EXPECT_EQ(ctl.code, 4) << ctl.out;
  EXPECT_THAT(ctl.out, HasSubstr("a daemon running secured never matches it"));
  const json after = Status();
  EXPECT_EQ(after["batches_accepted"], before["batches_accepted"]);
  EXPECT_EQ(after["admin_requests"].get<int>(), before["admin_requests"].get<int>() + 1)
      << "only the operator's own status request reached the daemon";
  EXPECT_THAT(Skills(), ::testing::ElementsAre("alpha"));
}

TEST_F(SecurityTest, AnotherCasCredentialsMatchNothing) {
  const json before = Status();
  EXPECT_EQ(Probe(OtherId("r1"), {"batch", "attractor/batch/r1/alpha", "alpha", "r1", "9002"}).code,
            kProbeUnmatched);
  EXPECT_EQ(Probe(OtherId("op1"), {"admin", "attractor/admin/rw/op1", "delete", "alpha", "0"}).code,
            kProbeUnmatched);
  const Outcome ctl = Ctl(OtherId("op1"), {"--timeout", "3", "delete", "alpha", "--yes"});
  EXPECT_EQ(ctl.code, 4) << ctl.out;
  const json after = Status();
  EXPECT_EQ(after["batches_accepted"], before["batches_accepted"]);
  EXPECT_THAT(Skills(), ::testing::ElementsAre("alpha"));
}

TEST_F(SecurityTest, ARobotGrantedOneSkillCannotSubmitAnother) {
  // The real robot program: refused at once, in one line.
  const Outcome robot = Program(ATTRACTOR_ROBOT_PATH, {"--identity", Id("r1"), "--skill", "beta",
                                                       "--data", *dir_ + "/alpha.csv", "--domain",
                                                       std::to_string(domain_), "--timeout", "10"});
  EXPECT_NE(robot.code, 0);
  EXPECT_THAT(robot.out, HasSubstr("not permitted: robot \"r1\" may not publish batches of skill "
                                   "\"beta\""));
  // Raw: beta's partition is refused by r1's own access control...
  EXPECT_EQ(Probe(Id("r1"), {"batch", "attractor/batch/r1/beta", "beta", "r1", "9003"}).code,
            kProbeRefused);
  // ... and a batch of beta written in alpha's partition is refused by the daemon.
  const json before = Status();
  const Outcome raw = Probe(Id("r1"), {"batch", "attractor/batch/r1/alpha", "beta", "r1", "9004"});
  ASSERT_EQ(raw.code, 0) << raw.out;
  EXPECT_THAT(raw.out, HasSubstr("not permitted"));
  const json after = Status();
  EXPECT_EQ(after["batches_refused"].get<int>(), before["batches_refused"].get<int>() + 1);
  EXPECT_EQ(after["batches_accepted"], before["batches_accepted"]);
  EXPECT_THAT(after["last_refusal"].get<std::string>(),
              HasSubstr("batch beta r1/1/9004: not permitted"));
  EXPECT_THAT(Skills(), ::testing::ElementsAre("alpha")) << "beta was never stored";
  EXPECT_THAT(daemon_->Log(), HasSubstr("refused: not permitted"));
}

TEST_F(SecurityTest, ABatchIdBelongsToTheAuthenticatedRobot) {
  // r2 sends a batch under r1's next id from its own (granted) partition: refused, and the
  // refusal goes to r2, not to r1.
  const Outcome forged =
      Probe(Id("r2"), {"batch", "attractor/batch/r2/alpha", "alpha", "r1", "77"});
  ASSERT_EQ(forged.code, 0) << forged.out;
  EXPECT_THAT(forged.out, HasSubstr("robot=r2"));
  EXPECT_THAT(forged.out, HasSubstr("not permitted"));
  // r1's own batch with that id is then accepted, not answered DUPLICATE.
  const Outcome real = Ctl("r1", {"submit", "alpha", *dir_ + "/alpha.csv", "--batch-id", "r1/1/77",
                                  "--json", "--timeout", "30"});
  ASSERT_EQ(real.code, 0) << real.out;
  EXPECT_THAT(real.out, HasSubstr("\"status\":\"accepted\""));
  const Outcome versions = Ctl("op1", {"status", "--json"});
  EXPECT_THAT(versions.out, HasSubstr("\"batches_accepted\""));
}

TEST_F(SecurityTest, AControllerReadsItsSkillsModelsAndSendsNoAdminRequests) {
  const Outcome mine = Probe(Id("c1"), {"models", "alpha"});
  ASSERT_EQ(mine.code, 0) << mine.out;
  EXPECT_THAT(mine.out, HasSubstr("model alpha v"));
  EXPECT_EQ(Probe(Id("c1"), {"models", "beta"}).code, kProbeRefused);
  const json before = Status();
  const Outcome ctl = Ctl("c1", {"status"});
  EXPECT_EQ(ctl.code, 3) << ctl.out;
  EXPECT_THAT(ctl.out, HasSubstr("not permitted: the DDS identity \"c1\" may not send admin"));
  EXPECT_EQ(Probe(Id("c1"), {"admin", "attractor/admin/ro/c1", "status", "", "0"}).code,
            kProbeRefused);
  EXPECT_EQ(Status()["admin_requests"].get<int>(), before["admin_requests"].get<int>() + 1);
}

TEST_F(SecurityTest, AReadOnlyOperatorReadsButCannotPinDeleteOrImport) {
  const Outcome versions = Ctl("v1", {"versions", "alpha"});
  EXPECT_EQ(versions.code, 0) << versions.out;
  const std::string model = *dir_ + "/alpha-v1.pb";
  const Outcome exported = Ctl("v1", {"export", "alpha", "--out", model});
  ASSERT_EQ(exported.code, 0) << exported.out;
  for (const std::vector<std::string>& verb : std::vector<std::vector<std::string>>{
           {"pin", "alpha", "1"}, {"delete", "alpha", "--yes"}, {"import", "alpha", model}}) {
    const Outcome r = Ctl("v1", verb);
    EXPECT_EQ(r.code, 3) << verb[0] << ": " << r.out;
    EXPECT_THAT(r.out, HasSubstr("not permitted")) << verb[0];
  }
  // A patched client writing a pin in the read-only partition: refused by the daemon. A reply
  // written before the daemon's reply writer has matched the probe's reader is lost (the probe
  // sees only its own side of that match; a refusal is not cached for a repeat), so a run that
  // got no reply is made again, at most three runs; each run the daemon read is refused and
  // counted.
  const json before = Status();
  Outcome raw{-1, ""};
  int runs = 0;
  while (runs < 3 && (runs == 0 || raw.out.find("no reply") != std::string::npos)) {
    raw = Probe(Id("v1"), {"admin", "attractor/admin/ro/v1", "pin", "alpha", "1"});
    ++runs;
  }
  ASSERT_EQ(raw.code, 0) << raw.out;
  EXPECT_THAT(raw.out, HasSubstr("not permitted"));
  const json after = Status();
  const int refused = after["admin_refused"].get<int>() - before["admin_refused"].get<int>();
  EXPECT_GE(refused, 1);
  EXPECT_LE(refused, runs);
  for (const auto& s : after["skills"]) {
    if (s["skill"] == "alpha") {
      EXPECT_FALSE(s["pinned"].get<bool>());
    }
  }
  EXPECT_THAT(Skills(), ::testing::ElementsAre("alpha"));
}

TEST_F(SecurityTest, AnOperatorCanPinAndUnpin) {
  const Outcome pin = Ctl("op1", {"pin", "alpha", "1"});
  ASSERT_EQ(pin.code, 0) << pin.out;
  bool pinned = false;
  const json status = Status();
  for (const auto& s : status["skills"]) {
    if (s["skill"] == "alpha") pinned = s["pinned"].get<bool>();
  }
  EXPECT_TRUE(pinned) << status.dump();
  ASSERT_EQ(Ctl("op1", {"unpin", "alpha"}).code, 0);
  EXPECT_THAT(daemon_->Log(), HasSubstr("admin PIN by op1"));
}

TEST_F(SecurityTest, AcknowledgementsComeOnlyFromTheDaemon) {
  // A robot identity may not write acks at all.
  EXPECT_EQ(Probe(Id("r2"), {"ack", "r1"}).code, kProbeRefused);
  // A writer without credentials is never matched with a secured robot's ack reader: r2's
  // reader, held open longer than the forger tries, receives none of its acks. (Control: a
  // reader without credentials does receive them.)
  const auto forged_into = [&](const std::string& holder_identity, const std::string& robot,
                               const std::string& log) {
    setenv("CYCLONEDDS_URI",
           holder_identity.empty() ? "file://" ATTRACTOR_DDS_LOOPBACK_CONFIG
                                   : ("file://" + holder_identity + "/cyclonedds.xml").c_str(),
           1);
    Process holder(ATTRACTOR_SECURITY_PROBE_PATH,
                   {std::to_string(domain_), "hold-acks", robot, "20"}, *dir_ + "/" + log);
    const Outcome forger = Probe("", {"ack", robot});
    EXPECT_EQ(holder.WaitExitCode(std::chrono::seconds(60)), 0) << holder.Log();
    return std::make_pair(forger, holder.Log());
  };
  const auto [control_forger, control] = forged_into("", "forged", "hold-plain.log");
  EXPECT_EQ(control_forger.code, 0) << control_forger.out;
  EXPECT_THAT(control, HasSubstr("acks naming forged: 10")) << "the control reader gets them";
  const auto [forger, held] = forged_into(Id("r2"), "r2", "hold-secured.log");
  EXPECT_EQ(forger.code, kProbeUnmatched) << forger.out;
  EXPECT_THAT(held, HasSubstr("acks naming r2: 0"));
}

// A viewer writes a request under the operator's requester and the operator's next request id
// (ids are not secret). It is answered to the viewer alone, and the operator's pin with that id
// is then run, not answered from the cache with the viewer's reply: requests are keyed by the
// authenticated sender. Nor can the viewer read the operator's replies.
TEST_F(SecurityTest, AViewerCannotOccupyReadOrAnswerAnOperatorsRequests) {
  EXPECT_EQ(Probe(Id("v1"), {"hold-replies", "op1", "1"}).code, kProbeRefused)
      << "the operator's reply partition is the operator's alone";
  const Outcome squat =
      Probe(Id("v1"), {"admin", "attractor/admin/ro/v1", "status", "", "0", "op1-console", "41"});
  ASSERT_EQ(squat.code, 0) << squat.out;
  EXPECT_THAT(squat.out, HasSubstr("reply 0 ok"));
  const Outcome pin = Probe(
      Id("op1"), {"admin", "attractor/admin/rw/op1", "pin", "alpha", "1", "op1-console", "41"});
  ASSERT_EQ(pin.code, 0) << pin.out;
  EXPECT_THAT(pin.out, HasSubstr("alpha: v1 active and pinned"));
  bool pinned = false;
  const json status = Status();
  for (const json& skill : status["skills"]) {
    if (skill["skill"] == "alpha") pinned = skill["pinned"].get<bool>();
  }
  EXPECT_TRUE(pinned) << "the operator's pin was run: " << status.dump();
  const Outcome unpin = Probe(
      Id("op1"), {"admin", "attractor/admin/rw/op1", "unpin", "alpha", "0", "op1-console", "42"});
  EXPECT_THAT(unpin.out, HasSubstr("reply 0 alpha: unpinned")) << unpin.out;
}

// A robot reads its own acknowledgements only (its ack partition), and a rejection tells it
// its own batch's numbers, never the skill's attractor (that is in the daemon's log).
TEST_F(SecurityTest, ARobotReadsOnlyItsOwnAcknowledgements) {
  EXPECT_EQ(Probe(Id("r2"), {"hold-acks", "r1", "1"}).code, kProbeRefused);
  WriteCsv(MakeMotion(2, 21, 0, 150, Eigen::Vector2d(60.0, 60.0)), *dir_ + "/elsewhere.csv");
  const Outcome r = Ctl("r1", {"submit", "alpha", *dir_ + "/elsewhere.csv", "--timeout", "30"});
  EXPECT_EQ(r.code, 3) << r.out;
  EXPECT_THAT(r.out, HasSubstr("from skill \"alpha\"'s attractor: must be within"));
  EXPECT_THAT(r.out, Not(HasSubstr("attractor (")));
  EXPECT_THAT(daemon_->Log(), HasSubstr("the skill's attractor is ("));
}

// Finite but extreme batches are refused at ingest, naming the field and the rule, and nothing
// is stored (they were acknowledged ACCEPTED and then failed in learning).
TEST_F(SecurityTest, ExtremeBatchesAreRefusedAtIngest) {
  const json before = Status();
  const Outcome huge =
      Probe(Id("r1"), {"batch", "attractor/batch/r1/alpha", "alpha", "r1", "9101", "1e300"});
  ASSERT_EQ(huge.code, 0) << huge.out;
  EXPECT_THAT(huge.out, HasSubstr("ack 2 robot=r1"));
  EXPECT_THAT(huge.out, HasSubstr("must be at most 1e+20 in magnitude"));
  const Outcome tiny =
      Probe(Id("r1"), {"batch", "attractor/batch/r1/alpha", "alpha", "r1", "9102", "1e-300"});
  ASSERT_EQ(tiny.code, 0) << tiny.out;
  EXPECT_THAT(tiny.out, HasSubstr("ack 2 robot=r1"));
  EXPECT_THAT(tiny.out, HasSubstr("positions: extent"));
  const json after = Status();
  EXPECT_EQ(after["batches_accepted"], before["batches_accepted"]);
  EXPECT_EQ(after["batches_rejected"].get<int>(), before["batches_rejected"].get<int>() + 2);
}

// Revocation covers every certificate ever issued to a name, and re-issuing a robot for fewer
// skills revokes the certificate it supersedes: after the daemon restarts with the new CRL, the
// old files (with their old grant) match nothing, and the new certificate does not take the old
// permissions. The attacker's copies leave the CRL out of their own configuration, so that only
// the daemon's check stands between them and the domain.
TEST_F(SecurityTest, RevokedAndSupersededCertificatesMatchNothingAfterARestart) {
  const std::string ids = *dir_ + "/ids";
  const std::string make = std::string(ATTRACTOR_MAKE_IDENTITIES) + " " + ids;
  const auto copy_without_crl = [&](const std::string& from, const std::string& to) {
    fs::remove_all(to);
    fs::copy(from, to, fs::copy_options::recursive);
    std::string xml = ReadFile(to + "/cyclonedds.xml");
    const auto begin = xml.find("<CRL>");
    const auto end = xml.find("</CRL>");
    ASSERT_NE(begin, std::string::npos);
    xml.erase(begin, end + 6 - begin);
    for (const char* file : {"identity.pem", "identity_key.pem", "permissions.p7s"}) {
      const auto at = xml.find(from + "/" + file);
      if (at != std::string::npos) xml.replace(at, from.size(), to);
    }
    std::ofstream(to + "/cyclonedds.xml") << xml;
  };
  ASSERT_EQ(Shell(make + " --robot r5:alpha,gamma >>" + *dir_ + "/make.log 2>&1"), 0);
  copy_without_crl(Id("r5"), *dir_ + "/r5-first");
  ASSERT_EQ(Shell(make + " --robot r5:alpha >>" + *dir_ + "/make.log 2>&1"), 0);
  EXPECT_THAT(ReadFile(*dir_ + "/make.log"), HasSubstr("revoked r5's superseded certificate"));
  copy_without_crl(Id("r5"), *dir_ + "/r5-second");
  // The new certificate with the old (wider) permissions: Cyclone refuses the mismatch.
  const std::string mixed = *dir_ + "/r5-mixed";
  copy_without_crl(Id("r5"), mixed);
  fs::copy_file(*dir_ + "/r5-first/permissions.p7s", mixed + "/permissions.p7s",
                fs::copy_options::overwrite_existing);

  const dds_domainid_t domain = UniqueTestDomain(1);  // not the suite daemon's
  fs::create_directories(*dir_ + "/revoke-data");
  DaemonProcess fresh(*dir_ + "/revoke-data", domain, "revoke", {"--identity", Id("d1")});
  fresh.Start();
  const auto probe = [&](const std::string& identity, std::vector<std::string> args) {
    setenv("CYCLONEDDS_URI", ("file://" + identity + "/cyclonedds.xml").c_str(), 1);
    args.insert(args.begin(), std::to_string(domain));
    return Program(ATTRACTOR_SECURITY_PROBE_PATH, args);
  };
  // Control: the current certificate is matched and heard.
  const Outcome current =
      probe(*dir_ + "/r5-second", {"batch", "attractor/batch/r5/alpha", "alpha", "r5", "1"});
  EXPECT_EQ(current.code, 0) << current.out << fresh.Log();
  EXPECT_THAT(current.out, HasSubstr("ack 0 robot=r5"));
  // The superseded certificate and its old grant: never matched.
  EXPECT_EQ(
      probe(*dir_ + "/r5-first", {"batch", "attractor/batch/r5/gamma", "gamma", "r5", "2"}).code,
      kProbeUnmatched);
  const Outcome mixed_run = probe(mixed, {"batch", "attractor/batch/r5/gamma", "gamma", "r5", "3"});
  EXPECT_NE(mixed_run.code, 0) << mixed_run.out;
  EXPECT_THAT(mixed_run.out, Not(HasSubstr("ack 0")));

  // Revoking the name revokes both certificates; after a restart the current one is refused too.
  ASSERT_EQ(Shell(make + " --revoke r5 >>" + *dir_ + "/make.log 2>&1"), 0);
  const Outcome crl = Program("/bin/sh", {"-c", "openssl crl -in " + ids +
                                                    "/ca/crl.pem -noout -text | grep -c 'Serial "
                                                    "Number'"});
  EXPECT_EQ(std::stoi(crl.out), 3) << "gone, and both of r5's certificates";
  fresh.Terminate();
  fresh.Start();
  EXPECT_EQ(
      probe(*dir_ + "/r5-second", {"batch", "attractor/batch/r5/alpha", "alpha", "r5", "4"}).code,
      kProbeUnmatched);
  fresh.Terminate();
}

// The profile is what Cyclone runs: a <Security> element inside an XML comment is the plain
// profile (said as a warning, and in status), and a daemon given an identity, or told to
// require security, refuses to start when it does not end up secured.
TEST_F(SecurityTest, ACommentedOutSecurityBlockIsPlainAndAnUnsecuredIdentityStopsTheDaemon) {
  const std::string commented = *dir_ + "/commented";
  fs::remove_all(commented);
  fs::copy(Id("d1"), commented, fs::copy_options::recursive);
  std::string xml = ReadFile(commented + "/cyclonedds.xml");
  xml.replace(xml.find("<Security>"), 10, "<!-- <Security>");
  xml.replace(xml.find("</Security>"), 11, "</Security> -->");
  std::ofstream(commented + "/cyclonedds.xml") << xml;

  // Given as an identity: refused at start, exit 3 (a refusal), with the reason.
  fs::create_directories(*dir_ + "/commented-data");
  const dds_domainid_t domain = UniqueTestDomain(1);  // not the suite daemon's
  DaemonProcess given(*dir_ + "/commented-data", domain, "commented", {"--identity", commented});
  given.Start();
  EXPECT_EQ(given.process().WaitExitCode(std::chrono::seconds(30)), 3) << given.Log();
  EXPECT_THAT(given.Log(), HasSubstr("DDS Security is required (--identity"));
  EXPECT_THAT(given.Log(), HasSubstr("refusing to run open"));

  // Through CYCLONEDDS_URI alone: plain, said as a warning, and status says plain.
  setenv("CYCLONEDDS_URI", ("file://" + commented + "/cyclonedds.xml").c_str(), 1);
  DaemonProcess open(*dir_ + "/commented-data", domain, "open");
  open.Start();
  setenv("CYCLONEDDS_URI", "file://" ATTRACTOR_DDS_LOOPBACK_CONFIG, 1);
  const Outcome status = Program(ATTRACTORCTL_PATH, {"--domain", std::to_string(domain), "--json",
                                                     "--timeout", "30", "status"});
  EXPECT_EQ(status.code, 0) << status.out << open.Log();
  EXPECT_THAT(status.out, HasSubstr("\"security_profile\":\"plain\""));
  EXPECT_THAT(status.out, HasSubstr("attractorctl: warning: DDS profile: plain"));
  EXPECT_THAT(open.Log(), HasSubstr("warning attractord: DDS profile: plain"));
  open.Terminate();

  // --require-security without credentials: the daemon and every client refuse to run.
  DaemonProcess demanding(*dir_ + "/commented-data", domain, "demanding", {"--require-security"});
  demanding.Start();
  EXPECT_EQ(demanding.process().WaitExitCode(std::chrono::seconds(30)), 3) << demanding.Log();
  EXPECT_THAT(demanding.Log(), HasSubstr("DDS Security is required (require_security is set)"));
  const Outcome ctl = Program(ATTRACTORCTL_PATH,
                              {"--domain", std::to_string(domain), "--require-security", "status"});
  EXPECT_EQ(ctl.code, 3) << ctl.out;
  EXPECT_THAT(ctl.out, HasSubstr("DDS Security is required (--require-security)"));
  setenv("ATTRACTOR_REQUIRE_SECURITY", "1", 1);
  const Outcome robot =
      Program(ATTRACTOR_ROBOT_PATH, {"--skill", "alpha", "--data", *dir_ + "/alpha.csv", "--domain",
                                     std::to_string(domain), "--timeout", "5"});
  unsetenv("ATTRACTOR_REQUIRE_SECURITY");
  EXPECT_NE(robot.code, 0) << robot.out;
  EXPECT_THAT(robot.out, HasSubstr("DDS Security is required (ATTRACTOR_REQUIRE_SECURITY=1)"));
}

// A private key that others may read is refused before it is used, as ssh refuses its keys.
TEST_F(SecurityTest, APrivateKeyReadableByOthersIsRefused) {
  const std::string loose = *dir_ + "/v1-loose";
  fs::remove_all(loose);
  fs::copy(Id("v1"), loose, fs::copy_options::recursive);
  std::string xml = ReadFile(loose + "/cyclonedds.xml");
  xml.replace(xml.find(Id("v1") + "/identity_key.pem"), Id("v1").size(), loose);
  std::ofstream(loose + "/cyclonedds.xml") << xml;
  fs::permissions(loose + "/identity_key.pem", fs::perms::owner_read | fs::perms::owner_write |
                                                   fs::perms::group_read | fs::perms::others_read);
  const Outcome r = Ctl(loose, {"status"});
  EXPECT_EQ(r.code, 3) << r.out;
  EXPECT_THAT(r.out, HasSubstr("may be read or changed by other users (mode 0644)"));
  EXPECT_THAT(r.out, HasSubstr("chmod 600"));
  fs::permissions(loose + "/identity_key.pem", fs::perms::owner_read | fs::perms::owner_write);
  EXPECT_EQ(Ctl(loose, {"status"}).code, 0);
}

// Two live daemons with one --daemon-id (here: both as d1, on separate stores): the later one
// refuses to serve and exits 1, saying why; the first serves on.
TEST_F(SecurityTest, ASecondDaemonWithTheSameIdRefusesToServe) {
  fs::create_directories(*dir_ + "/twin-data");
  DaemonProcess twin(*dir_ + "/twin-data", domain_, "secured", {"--identity", Id("d1")});
  twin.Start();
  EXPECT_EQ(twin.process().WaitExitCode(std::chrono::seconds(60)), 1) << twin.Log();
  EXPECT_THAT(twin.Log(), HasSubstr("another live daemon has this daemon's id \"secured-0\""));
  EXPECT_THAT(Skills(), ::testing::ElementsAre("alpha"));
  EXPECT_EQ(Status()["daemon_id"], "secured-0");
}

// Operators may act on what supervision holds, viewers may only look: approve, reject, exclude
// and include from a viewer are refused and change nothing; batches is a viewer's to read.
TEST_F(SecurityTest, AViewerCannotApproveRejectExcludeOrInclude) {
  const json before = Status();
  for (const std::vector<std::string>& verb :
       std::vector<std::vector<std::string>>{{"approve", "alpha", "1"},
                                             {"reject", "alpha", "1"},
                                             {"exclude", "alpha", "1"},
                                             {"include", "alpha", "1"}}) {
    const Outcome r = Ctl("v1", verb);
    EXPECT_EQ(r.code, 3) << r.out;
    EXPECT_THAT(r.out, HasSubstr("not permitted")) << r.out;
  }
  const Outcome batches = Ctl("v1", {"--json", "batches", "alpha"});
  EXPECT_EQ(batches.code, 0) << batches.out;
  EXPECT_THAT(batches.out, HasSubstr("\"batch_id\":1"));
  const json after = Status();
  EXPECT_EQ(after["batches_accepted"], before["batches_accepted"]);
  EXPECT_EQ(after["skills"][0]["latest_version"], before["skills"][0]["latest_version"])
      << "no version was learned";
}

TEST_F(SecurityTest, ExpiredOrRevokedCredentialsAreRefusedAtStart) {
  const Outcome expired = Ctl("old", {"status"});
  EXPECT_EQ(expired.code, 3) << expired.out;
  EXPECT_THAT(expired.out, HasSubstr("expired"));
  const Outcome revoked = Ctl("gone", {"status"});
  EXPECT_EQ(revoked.code, 3) << revoked.out;
  EXPECT_THAT(revoked.out, HasSubstr("revoked"));
  // The README's minimal controller too: a refusal (3) with the reason, not an uncaught exception.
  const Outcome minimal =
      Program(ATTRACTOR_MINIMAL_CONTROLLER_PATH,
              {"alpha", "0", "0", "--domain", std::to_string(domain_), "--identity", Id("old")});
  EXPECT_EQ(minimal.code, 3) << minimal.out;
  EXPECT_THAT(minimal.out, HasSubstr("credentials refused: "));
  EXPECT_THAT(minimal.out, HasSubstr("expired"));
  // The daemon refuses to start with them too.
  DaemonProcess bad(*dir_ + "/bad-data", domain_, "bad", {"--identity", Id("gone")});
  fs::create_directories(*dir_ + "/bad-data");
  bad.Start();
  EXPECT_EQ(bad.process().WaitExitCode(std::chrono::seconds(30)), 3);
  EXPECT_THAT(bad.Log(), HasSubstr("revoked"));
}

TEST_F(SecurityTest, OnlyADaemonIdentityRunsTheDaemon) {
  DaemonProcess impostor(*dir_ + "/impostor-data", domain_, "impostor", {"--identity", Id("op1")});
  fs::create_directories(*dir_ + "/impostor-data");
  impostor.Start();
  EXPECT_EQ(impostor.process().WaitExitCode(std::chrono::seconds(30)), 3);
  EXPECT_THAT(impostor.Log(), HasSubstr("not permitted: the DDS identity \"op1\" may not run "
                                        "the daemon"));
  // Nothing of the real daemon's changed.
  EXPECT_THAT(Skills(), ::testing::ElementsAre("alpha"));
}

}  // namespace
}  // namespace attractor::testing
