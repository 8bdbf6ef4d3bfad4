// Several attractord sharing one PostgreSQL store (a real server: tests/support/
// postgres_server.hpp), over loopback DDS: skills divided between them by leases, every batch
// and request answered once, and a killed owner's skills taken over with nothing acknowledged
// lost and versions gap-free.
#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <algorithm>
#include <filesystem>
#include <map>
#include <random>
#include <regex>
#include <set>
#include <sstream>
#include <string>
#include <vector>

#include "attractor/server/store.hpp"
#include "daemon_peer.hpp"
#include "postgres_server.hpp"

namespace attractor::testing {
namespace {

using ::testing::HasSubstr;
using ::testing::Not;

// How many lines of `log` match `pattern`.
std::size_t CountMatches(const std::string& log, const std::string& pattern) {
  const std::regex re(pattern);
  return static_cast<std::size_t>(
      std::distance(std::sregex_iterator(log.begin(), log.end(), re), std::sregex_iterator()));
}

class FleetTest : public ::testing::Test {
 protected:
  static constexpr double kLeaseS = 2.0;

  void SetUp() override {
    PostgresServer& server = PostgresServer::Get();
    if (!server.available()) {
      if (PostgresServer::required()) FAIL() << server.why();
      GTEST_SKIP() << server.why();
    }
    uri_ = server.NewDatabase(::testing::UnitTest::GetInstance()->current_test_info()->name());
    UseLoopbackConfig();
    domain_ = UniqueTestDomain();
    peer_ = std::make_unique<Peer>(domain_);
  }
  void TearDown() override {
    for (auto& d : daemons_) {
      if (HasFailure()) {
        std::fprintf(stderr, "---- %s log ----\n%s\n", d->current_id().c_str(), d->Log().c_str());
      }
      d->Terminate();
    }
    for (const std::string& dir : dirs_) std::filesystem::remove_all(dir);
    if (!uri_.empty()) PostgresServer::Get().DropDatabases();
  }

  // Starts a daemon on the shared store (its folder holds only its log).
  DaemonProcess& StartDaemon(const std::string& name) {
    dirs_.push_back(MakeTempDir("fleet-" + name));
    daemons_.push_back(std::make_unique<DaemonProcess>(
        dirs_.back(), domain_, name + "-" + std::to_string(getpid()),
        std::vector<std::string>{"--store", uri_, "--lease-s", std::to_string(kLeaseS),
                                 "--log-level", "info"}));
    DaemonProcess& d = *daemons_.back();
    d.Start();
    EXPECT_TRUE(peer_->WaitForDaemon(d.current_id())) << d.Log();
    return d;
  }

  AckInfo SubmitOk(const std::string& skill, const core::Demonstrations& demos, std::uint64_t seq,
                   std::uint64_t epoch = 7) {
    auto msg = WireBatch(skill, demos, seq, "robot-1", epoch);
    const auto ack = peer_->Submit(msg.get(), 90s);
    EXPECT_TRUE(ack.has_value()) << "no ack for batch " << skill << "/" << seq;
    if (!ack) return {};
    EXPECT_TRUE(ack->status == attractor_msg_BATCH_STATUS_ACCEPTED ||
                ack->status == attractor_msg_BATCH_STATUS_DUPLICATE)
        << ack->reason;
    return *ack;
  }

  // Whether a model of `skill` with a version >= `version` arrives at `reader` within 60 s.
  bool WaitForModelAtLeast(const dds::Reader<attractor_msg_Model>& reader, const std::string& skill,
                           std::uint64_t version) {
    const auto deadline = Clock::now() + 60s;
    while (Clock::now() < deadline) {
      dds::WaitForData(peer_->participant(), reader, deadline - Clock::now());
      for (const auto& m : reader.Take(64)) {
        if (m.valid_data() && dds::View(m.data().skill) == skill && m.data().version >= version) {
          return true;
        }
      }
    }
    return false;
  }

  // The store as the daemons see it (a connection of the test's own).
  server::Store Store() const { return server::Store::Connect(uri_); }
  std::map<std::string, std::string> Owners() const {
    std::map<std::string, std::string> owners;
    for (const server::Lease& l : Store().ListLeases()) owners[l.skill] = l.owner;
    return owners;
  }
  std::string AllLogs() const {
    std::string all;
    for (const auto& d : daemons_) all += d->Log();
    return all;
  }

  std::string uri_;
  dds_domainid_t domain_ = 0;
  std::unique_ptr<Peer> peer_;
  std::vector<std::string> dirs_;
  std::vector<std::unique_ptr<DaemonProcess>> daemons_;
};

// Two daemons: new skills go to the least loaded, so four skills split two and two; each batch
// is stored and answered by one daemon, each admin request answered by one.
TEST_F(FleetTest, SkillsAreDividedAndEveryBatchAndRequestIsAnsweredOnce) {
  DaemonProcess& a = StartDaemon("a");
  DaemonProcess& b = StartDaemon("b");
  const std::vector<std::string> skills = {"reach", "wipe", "pour", "stack"};
  for (std::size_t i = 0; i < skills.size(); ++i) {
    SubmitOk(skills[i], MakeMotion(2, static_cast<unsigned>(i + 1)), 1);
  }
  const std::map<std::string, std::string> owners = Owners();
  std::map<std::string, int> load;
  for (const std::string& s : skills) {
    ASSERT_EQ(owners.count(s), 1u) << s;
    ++load[owners.at(s)];
  }
  ASSERT_EQ(load.size(), 2u) << "both daemons hold skills";
  EXPECT_EQ(load[a.current_id()] + load[b.current_id()], 4);
  EXPECT_LE(std::abs(load[a.current_id()] - load[b.current_id()]), 2) << "the '' lease counts";
  ASSERT_EQ(owners.count(""), 1u) << "one daemon answers the requests naming no skill";

  // Requests: each answered, and by the skill's owner alone.
  for (const std::string& s : skills) {
    const auto reply = peer_->Admin(attractor_msg_ADMIN_VERB_LIST_VERSIONS, s);
    ASSERT_TRUE(reply.has_value()) << s;
    EXPECT_EQ(reply->status, attractor_msg_ADMIN_STATUS_OK) << reply->message;
  }
  const auto status = peer_->Admin(attractor_msg_ADMIN_VERB_STATUS);
  ASSERT_TRUE(status.has_value());
  // The status shows the division (the store's leases) and the store, without its password.
  ASSERT_EQ(status->payload["leases"].size(), 5u) << status->payload.dump();
  for (const auto& l : status->payload["leases"]) {
    EXPECT_EQ(l["daemon"], owners.at(l["skill"].get<std::string>())) << l.dump();
  }
  EXPECT_THAT(status->payload["store"].get<std::string>(), HasSubstr("postgresql://attractor@/"));
  // Every version learned, by its owner: wait for them through the store.
  server::Store store = Store();
  for (const std::string& s : skills) {
    auto models = peer_->NewModelReader();
    ASSERT_TRUE(WaitForModel(peer_->participant(), *models, s, 1).has_value()) << s;
  }
  // The audit, from the daemons' own logs and the store: 4 batches accepted once in all, each by
  // its skill's owner; 4 + 1 requests handled once in all.
  const std::string logs = AllLogs();
  EXPECT_EQ(CountMatches(logs, R"(batch [a-z]+ robot-1/7/1 accepted as stored batch)"), 4u);
  for (const std::string& s : skills) {
    DaemonProcess& owner = owners.at(s) == a.current_id() ? a : b;
    EXPECT_EQ(CountMatches(owner.Log(), "batch " + s + " robot-1/7/1 accepted"), 1u) << s;
    EXPECT_EQ(CountMatches(logs, "admin LIST_VERSIONS[^\\n]*skill \"" + s + "\""), 1u) << s;
    EXPECT_EQ(store.ListVersions(s).size(), 1u) << s;
  }
  EXPECT_EQ(CountMatches(logs, "admin STATUS "), 1u);
  EXPECT_EQ(store.Counts().batches_learned, 4);
}

// Kill -9 of a skill's owner while its robot streams batches: the other daemon takes the skill
// within the lease time plus a heartbeat, republishes its active version, and goes on; after
// each of several seeded rounds every acknowledged batch is stored once and learned, and the
// versions are gap-free and increasing. The takeover times are printed.
// Two live daemons with one --daemon-id on the shared store would both hold its leases: the
// later one refuses to serve and exits 1, saying why, before it took a lease; the first serves on.
TEST_F(FleetTest, ASecondDaemonWithTheSameIdRefusesToServe) {
  DaemonProcess& a = StartDaemon("a");
  SubmitOk("reach", MakeMotion(2, 3), 1);
  dirs_.push_back(MakeTempDir("fleet-twin"));
  DaemonProcess twin(
      dirs_.back(), domain_, "a-" + std::to_string(getpid()),
      {"--store", uri_, "--lease-s", std::to_string(kLeaseS), "--log-level", "info"});
  twin.Start();
  ASSERT_EQ(twin.current_id(), a.current_id());
  EXPECT_EQ(twin.process().WaitExitCode(60s), 1) << twin.Log();
  EXPECT_THAT(twin.Log(),
              HasSubstr("refusing to serve: another live daemon has this daemon's id \"" +
                        a.current_id() + "\""));
  EXPECT_THAT(twin.Log(), Not(HasSubstr("lease(s) held")));
  SubmitOk("reach", MakeMotion(2, 4), 2);
  const server::StoreCounts counts = Store().Counts("reach");
  EXPECT_EQ(counts.batches_queued + counts.batches_learned, 2) << "each batch stored once";
  for (const auto& [skill, owner] : Owners()) EXPECT_EQ(owner, a.current_id()) << skill;
}

TEST_F(FleetTest, AKilledOwnersSkillsAreTakenOverWithNothingAcknowledgedLost) {
  StartDaemon("a");
  StartDaemon("b");
  auto history = peer_->NewModelHistoryReader();  // a controller's view of the whole test
  std::mt19937 rng(20261217);
  std::uint64_t seq = 0;
  std::vector<double> takeover_s;
  for (int round = 0; round < 3; ++round) {
    SCOPED_TRACE("round " + std::to_string(round));
    const int before = std::uniform_int_distribution<int>(1, 2)(rng);
    for (int i = 0; i < before; ++i) {
      ++seq;
      SubmitOk("reach", MakeMotion(2, static_cast<unsigned>(100 + seq)), seq);
    }
    const std::map<std::string, std::string> owners = Owners();
    ASSERT_EQ(owners.count("reach"), 1u);
    auto victim = std::find_if(daemons_.begin(), daemons_.end(), [&](const auto& d) {
      return d->current_id() == owners.at("reach");
    });
    ASSERT_NE(victim, daemons_.end()) << owners.at("reach");
    auto models = peer_->NewModelReader();
    const auto killed_at = Clock::now();
    (*victim)->Kill9();
    // The next batch is answered once the survivor holds the skill (Submit re-sends each 1 s).
    ++seq;
    SubmitOk("reach", MakeMotion(2, static_cast<unsigned>(100 + seq)), seq);
    takeover_s.push_back(std::chrono::duration<double>(Clock::now() - killed_at).count());
    EXPECT_LT(takeover_s.back(), kLeaseS + 8.0) << "takeover took too long";
    // The survivor republished the active version, or already a newer one (a reader keeps
    // the newest sample of a skill: KEEP_LAST 1).
    const std::int64_t active = Store().ActiveVersion("reach").value_or(0);
    if (active > 0) {
      EXPECT_TRUE(WaitForModelAtLeast(*models, "reach", static_cast<std::uint64_t>(active)));
    }
    (*victim)->Start();  // back as a standby
    ASSERT_TRUE(peer_->WaitForDaemon((*victim)->current_id())) << (*victim)->Log();
  }
  // Everything acknowledged is stored once and, in the end, learned.
  const auto deadline = Clock::now() + 180s;
  auto models = peer_->NewModelReader();
  while (Clock::now() < deadline && Store().Counts("reach").batches_queued > 0) {
    dds::WaitForData(peer_->participant(), *models, 1s);
    models->Take(64);
  }
  server::Store store = Store();
  const std::vector<server::BatchRecord> batches = store.ListBatches("reach");
  ASSERT_EQ(batches.size(), seq);
  std::set<std::int64_t> sequences;
  for (const server::BatchRecord& b : batches) {
    sequences.insert(b.key.sequence);
    EXPECT_EQ(b.status, server::BatchStatus::kLearned) << b.key.sequence << ": " << b.error;
  }
  EXPECT_EQ(sequences.size(), seq);
  const std::vector<server::ModelVersionInfo> versions = store.ListVersions("reach");
  for (std::size_t i = 0; i < versions.size(); ++i) {
    EXPECT_EQ(versions[i].version, static_cast<std::int64_t>(i) + 1) << "gap-free";
  }
  // The controller's view: versions of the skill never went backwards across the takeovers
  // (EXCLUSIVE ownership, the newest lease the strongest writer).
  std::vector<std::uint64_t> seen;
  for (auto batch = history->Take(256); !batch.empty(); batch = history->Take(256)) {
    for (const auto& m : batch) {
      if (m.valid_data() && dds::View(m.data().skill) == "reach") seen.push_back(m.data().version);
    }
  }
  ASSERT_FALSE(seen.empty());
  EXPECT_TRUE(std::is_sorted(seen.begin(), seen.end())) << ::testing::PrintToString(seen);
  EXPECT_EQ(seen.back(), versions.back().version);
  std::string figures;
  for (const double t : takeover_s) figures += std::to_string(t) + " ";
  std::printf("takeover times [s] (lease %.1f s): %s\n", kLeaseS, figures.c_str());
}

// An owner paused (SIGSTOP) past its lease loses the skill to the other daemon, which serves
// on; woken up (SIGCONT), the old owner finds its lease gone at its next heartbeat and drops the
// skill: later batches are answered once, by the new owner, and versions stay gap-free.
TEST_F(FleetTest, APausedOwnerLosesItsSkillsAndDropsThemWhenItWakes) {
  StartDaemon("a");
  StartDaemon("b");
  auto history = peer_->NewModelHistoryReader();
  SubmitOk("reach", MakeMotion(2, 11), 1);
  const std::string first_owner = Owners().at("reach");
  auto paused = std::find_if(daemons_.begin(), daemons_.end(),
                             [&](const auto& d) { return d->current_id() == first_owner; });
  ASSERT_NE(paused, daemons_.end());
  (*paused)->process().Signal(SIGSTOP);
  SubmitOk("reach", MakeMotion(2, 12), 2);  // answered once the other holds the lease
  const std::string second_owner = Owners().at("reach");
  EXPECT_NE(second_owner, first_owner);
  (*paused)->process().Signal(SIGCONT);
  // Its next heartbeat (lease_s / 4) tells it; the status it then publishes comes after.
  const auto deadline = Clock::now() + 60s;
  while (Clock::now() < deadline &&
         (*paused)->Log().find("skill reach: lost to another daemon") == std::string::npos) {
    ASSERT_TRUE(peer_->WaitForDaemon((*paused)->current_id(), 5s));
  }
  EXPECT_THAT((*paused)->Log(), HasSubstr("skill reach: lost to another daemon"));
  SubmitOk("reach", MakeMotion(2, 13), 3);
  // Learned to the end by the new owner: versions 1..N, and what a controller saw never went
  // backwards.
  server::Store store = Store();
  const auto until = Clock::now() + 120s;
  auto models = peer_->NewModelReader();
  while (Clock::now() < until && store.Counts("reach").batches_queued > 0) {
    dds::WaitForData(peer_->participant(), *models, 1s);
    models->Take(64);
  }
  const std::vector<server::ModelVersionInfo> versions = store.ListVersions("reach");
  ASSERT_FALSE(versions.empty());
  for (std::size_t i = 0; i < versions.size(); ++i) {
    EXPECT_EQ(versions[i].version, static_cast<std::int64_t>(i) + 1);
  }
  std::vector<std::uint64_t> seen;
  for (auto batch = history->Take(256); !batch.empty(); batch = history->Take(256)) {
    for (const auto& m : batch) {
      if (m.valid_data() && dds::View(m.data().skill) == "reach") seen.push_back(m.data().version);
    }
  }
  EXPECT_TRUE(std::is_sorted(seen.begin(), seen.end())) << ::testing::PrintToString(seen);
  // Each batch accepted once, in all (a daemon logs an acceptance just after its ack: read the
  // logs once the versions are learned). The woken owner's attempt is fenced off.
  const std::string logs = AllLogs();
  for (int seq = 1; seq <= 3; ++seq) {
    EXPECT_EQ(CountMatches(logs, "batch reach robot-1/7/" + std::to_string(seq) + " accepted"), 1u)
        << seq;
  }
  EXPECT_EQ(store.ListBatches("reach").size(), 3u);
}

// attractorctl --json submit, with two daemons on the domain, prints exactly one
// acknowledgement line: for a new skill (given to one of them) and for its next batch.
TEST_F(FleetTest, SubmitPrintsOneAcknowledgementWhicheverDaemonAnswers) {
  StartDaemon("a");
  StartDaemon("b");
  const std::string csv = dirs_.front() + "/three.csv";
  WriteCsv(MakeMotion(3, 5), csv);
  for (int id = 1; id <= 2; ++id) {
    SCOPED_TRACE("batch " + std::to_string(id));
    const auto [code, output] = RunProgram(
        ATTRACTORCTL_PATH,
        {"--json", "--domain", std::to_string(domain_), "--timeout", "90", "submit", "pick", csv,
         "--demos", id == 1 ? "0,1" : "2", "--robot", "op-1", "--batch-id", std::to_string(id)},
        dirs_.front() + "/ctl.log");
    EXPECT_EQ(code, 0) << output;
    std::vector<nlohmann::json> acks;
    std::istringstream lines(output);
    for (std::string line; std::getline(lines, line);) {
      if (!line.empty() && line.front() == '{') acks.push_back(nlohmann::json::parse(line));
    }
    ASSERT_EQ(acks.size(), 1u) << output;
    EXPECT_EQ(acks[0].value("status", ""), "accepted") << output;
    EXPECT_EQ(acks[0].value("sequence", 0), id);
  }
  // A daemon logs an acceptance just after its ack, and learns the batch after that: once v2
  // is out, both acceptances are in the logs.
  auto models = peer_->NewModelReader();
  ASSERT_TRUE(WaitForModelAtLeast(*models, "pick", 2));
  EXPECT_EQ(CountMatches(AllLogs(), R"(batch pick op-1/\d+/\d+ accepted as stored batch)"), 2u);
}

// Supervision on the shared store (PostgreSQL): a batch in other units is held, not
// published; approve publishes it; exclude learns a version without it, include with it; the
// store keeps each batch's review and each version's lineage.
TEST_F(FleetTest, SupervisionHoldsApprovesAndExcludesOnTheSharedStore) {
  StartDaemon("a");
  SubmitOk("reach", MakeMotion(3, 5), 1);
  auto models = peer_->NewModelReader();
  ASSERT_TRUE(WaitForModelAtLeast(*models, "reach", 1));
  // The same motion in metres (x 1/1000): in other units, so held.
  std::vector<core::Trajectory> metres = MakeMotion(2, 8, 10).trajectories();
  for (core::Trajectory& t : metres) {
    t.position /= 1000.0;
    t.velocity /= 1000.0;
  }
  SubmitOk("reach", core::Demonstrations(metres), 2);
  const auto held = peer_->WaitForFollowUp(7, 2);
  ASSERT_TRUE(held.has_value());
  EXPECT_EQ(held->status, attractor_msg_BATCH_STATUS_HELD) << held->reason;
  EXPECT_EQ(held->model_version, 2u);
  EXPECT_EQ(Store().PendingCandidate("reach"), 2);
  EXPECT_EQ(Store().ActiveVersion("reach"), 1);
  const auto approve = peer_->Admin(attractor_msg_ADMIN_VERB_APPROVE, "reach", 2);
  ASSERT_TRUE(approve.has_value());
  EXPECT_EQ(approve->status, attractor_msg_ADMIN_STATUS_OK) << approve->message;
  ASSERT_TRUE(WaitForModelAtLeast(*models, "reach", 2));
  EXPECT_EQ(Store().ActiveVersion("reach"), 2);
  const auto exclude =
      peer_->Admin(attractor_msg_ADMIN_VERB_EXCLUDE, "reach", 0, "", std::string("2"));
  ASSERT_TRUE(exclude.has_value());
  ASSERT_EQ(exclude->status, attractor_msg_ADMIN_STATUS_OK) << exclude->message;
  EXPECT_EQ(exclude->payload.value("version", 0), 3);
  EXPECT_EQ(Store().Lineage("reach", 3), std::vector<std::int64_t>{1});
  EXPECT_EQ(Store().BatchSummaries("reach")[1].review, server::BatchReview::kExcluded);
  const auto include =
      peer_->Admin(attractor_msg_ADMIN_VERB_INCLUDE, "reach", 0, "", std::string("2"));
  ASSERT_TRUE(include.has_value());
  ASSERT_EQ(include->status, attractor_msg_ADMIN_STATUS_OK) << include->message;
  EXPECT_EQ(Store().Lineage("reach", 4), (std::vector<std::int64_t>{1, 2}));
  const auto listed = peer_->Admin(attractor_msg_ADMIN_VERB_LIST_BATCHES, "reach");
  ASSERT_TRUE(listed.has_value());
  ASSERT_EQ(listed->payload["batches"].size(), 2u);
  EXPECT_EQ(listed->payload["batches"][1].value("status", ""), "learned");
}

}  // namespace
}  // namespace attractor::testing
