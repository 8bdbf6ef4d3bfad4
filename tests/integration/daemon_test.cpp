// attractord end to end: a real daemon process, this test process as robot, controller and
// operator, over loopback DDS on a domain of its own (tests/support/dds_env.hpp).
#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <random>
#include <set>

#include "attractor/learning/incremental.hpp"
#include "attractor/learning/pipeline.hpp"
#include "attractor/server/config.hpp"
#include "attractor/server/store.hpp"
#include "daemon_peer.hpp"
#include "model_fixtures.hpp"

namespace attractor::testing {
namespace {

using ::testing::HasSubstr;

class DaemonTest : public ::testing::Test {
 protected:
  void SetUp() override {
    UseLoopbackConfig();
    domain_ = UniqueTestDomain();
    dir_ = MakeTempDir("daemon");
    peer_ = std::make_unique<Peer>(domain_);
  }
  void TearDown() override {
    if (daemon_) {
      if (HasFailure())
        std::fprintf(stderr, "---- attractord log ----\n%s\n", daemon_->Log().c_str());
      daemon_->Terminate();
    }
    std::filesystem::remove_all(dir_);
  }
  void StartDaemon(std::vector<std::string> extra = {}) {
    daemon_ = std::make_unique<DaemonProcess>(dir_, domain_, "d" + std::to_string(getpid()),
                                              std::move(extra));
    daemon_->Start();
    ASSERT_TRUE(peer_->WaitForDaemon(daemon_->current_id())) << daemon_->Log();
  }
  void Restart() {
    daemon_->Start();
    ASSERT_TRUE(peer_->WaitForDaemon(daemon_->current_id())) << daemon_->Log();
  }
  AckInfo SubmitOk(const std::string& skill, const core::Demonstrations& demos, std::uint64_t seq) {
    auto msg = WireBatch(skill, demos, seq);
    const auto ack = peer_->Submit(msg.get());
    EXPECT_TRUE(ack.has_value()) << "no ack for batch " << seq;
    if (!ack) return {};
    EXPECT_EQ(ack->status, attractor_msg_BATCH_STATUS_ACCEPTED) << ack->reason;
    return *ack;
  }
  ReplyInfo AdminOk(attractor_msg_AdminVerb verb, const std::string& skill = "",
                    std::uint64_t version = 0, const std::string& variant = "") {
    const auto reply = peer_->Admin(verb, skill, version, variant);
    EXPECT_TRUE(reply.has_value()) << "no admin reply";
    if (!reply) return {};
    EXPECT_EQ(reply->status, attractor_msg_ADMIN_STATUS_OK) << reply->message;
    return *reply;
  }

  dds_domainid_t domain_ = 0;
  std::string dir_;
  std::unique_ptr<Peer> peer_;
  std::unique_ptr<DaemonProcess> daemon_;
};

// Two daemons on one domain with different stores would each acknowledge every batch: the one
// that started later refuses to serve and exits 1, saying why; the first serves on. The same
// store again (a restart) is not refused (the kill -9 tests restart on the same store).
TEST_F(DaemonTest, ASecondDaemonWithAnotherStoreRefusesToServe) {
  StartDaemon();
  SubmitOk("reach", MakeMotion(2, 3), 1);
  const std::string other_dir = MakeTempDir("daemon-other");
  DaemonProcess second(other_dir, domain_, "second", {"--log-level", "info"});
  second.Start();
  EXPECT_EQ(second.process().WaitExitCode(60s), 1) << second.Log();
  EXPECT_THAT(second.Log(), HasSubstr("refusing to serve: daemon \"" + daemon_->current_id()));
  EXPECT_THAT(second.Log(), HasSubstr("with another store than this one"));
  // The first one still serves, and learned its batch once.
  const ReplyInfo status = AdminOk(attractor_msg_ADMIN_VERB_STATUS);
  EXPECT_EQ(status.payload["batches_accepted"], 1);
  EXPECT_EQ(status.payload["store_id"].get<std::string>().size(), 32u);
  SubmitOk("reach", MakeMotion(2, 4), 2);
  // It refused before it served: nothing in its store, no status of it seen by the first.
  EXPECT_THAT(daemon_->Log(), Not(HasSubstr("second-0")));
  std::filesystem::remove_all(other_dir);
}

// Two live daemons with one --daemon-id on different stores would split the acknowledged
// batches between them: the status topic carries each process's instance id, and the one that
// started later refuses to serve and exits 1, saying why, before it stored or answered anything.
TEST_F(DaemonTest, ASecondDaemonWithTheSameIdRefusesToServe) {
  StartDaemon();
  SubmitOk("reach", MakeMotion(2, 3), 1);
  const std::string other_dir = MakeTempDir("daemon-same-id");
  DaemonProcess twin(other_dir, domain_, "d" + std::to_string(getpid()), {"--log-level", "info"});
  twin.Start();
  ASSERT_EQ(twin.current_id(), daemon_->current_id());
  EXPECT_EQ(twin.process().WaitExitCode(60s), 1) << twin.Log();
  EXPECT_THAT(twin.Log(),
              HasSubstr("refusing to serve: another live daemon has this daemon's id \"" +
                        daemon_->current_id() + "\""));
  EXPECT_THAT(twin.Log(), HasSubstr("give each daemon its own --daemon-id"));
  EXPECT_THAT(twin.Log(), Not(HasSubstr("serving domain")));
  // The first one serves on; every batch is acknowledged once, by it, into its store.
  for (std::uint64_t seq = 2; seq <= 4; ++seq) SubmitOk("reach", MakeMotion(2, 3, seq), seq);
  const ReplyInfo status = AdminOk(attractor_msg_ADMIN_VERB_STATUS);
  EXPECT_EQ(status.payload["batches_accepted"], 4);
  EXPECT_TRUE(peer_->TakeAcks(1s).empty()) << "no second answer to any batch";
  const server::Store twin_store = server::Store::Open(other_dir + "/attractor.db");
  EXPECT_TRUE(twin_store.ListSkills().empty()) << "the twin stored nothing";
  std::filesystem::remove_all(other_dir);
}

TEST_F(DaemonTest, BatchesYieldAcksThenVersionsWithParents) {
  StartDaemon();
  auto models = peer_->NewModelReader();
  SubmitOk("reach", MakeMotion(3, 1), 1);
  const auto v1 = WaitForModel(peer_->participant(), *models, "reach", 1);
  ASSERT_TRUE(v1.has_value()) << daemon_->Log();
  EXPECT_EQ(v1->metadata.parent_version, 0u);
  EXPECT_EQ(v1->metadata.skill, "reach");
  EXPECT_TRUE(core::CheckStability(v1->params).stable);

  SubmitOk("reach", MakeMotion(2, 2, 10), 2);
  const auto v2 = WaitForModel(peer_->participant(), *models, "reach", 2);
  ASSERT_TRUE(v2.has_value()) << daemon_->Log();
  EXPECT_EQ(v2->metadata.parent_version, 1u);
  EXPECT_GE(v2->params.size(), v1->params.size());

  // A late subscriber gets the current version at once.
  auto late = peer_->NewModelReader();
  const auto current = WaitForModel(peer_->participant(), *late, "reach", 2, 30s);
  ASSERT_TRUE(current.has_value());

  const ReplyInfo versions = AdminOk(attractor_msg_ADMIN_VERB_LIST_VERSIONS, "reach");
  ASSERT_EQ(versions.payload["versions"].size(), 2u);
  EXPECT_EQ(versions.payload["versions"][1]["parent_version"], 1);
  EXPECT_EQ(versions.payload["versions"][1]["active"], true);
  EXPECT_EQ(versions.payload["versions"][0]["K"], v1->params.size());
}

TEST_F(DaemonTest, DuplicateBatchIsAcknowledgedAsDuplicateAndNotLearnedTwice) {
  StartDaemon();
  auto models = peer_->NewModelReader();
  auto batch = WireBatch("reach", MakeMotion(3, 1), 1);
  const auto first = peer_->Submit(batch.get());
  ASSERT_TRUE(first.has_value());
  EXPECT_EQ(first->status, attractor_msg_BATCH_STATUS_ACCEPTED);
  ASSERT_TRUE(WaitForModel(peer_->participant(), *models, "reach", 1).has_value());

  const auto again = peer_->Submit(batch.get());
  ASSERT_TRUE(again.has_value());
  EXPECT_EQ(again->status, attractor_msg_BATCH_STATUS_DUPLICATE);
  EXPECT_EQ(again->model_version, 1u) << again->reason;

  // A later batch becomes version 2: the duplicate made no version.
  SubmitOk("reach", MakeMotion(2, 5, 20), 2);
  std::vector<std::uint64_t> seen;
  ASSERT_TRUE(WaitForModel(peer_->participant(), *models, "reach", 2, 90s, &seen).has_value());
  const ReplyInfo versions = AdminOk(attractor_msg_ADMIN_VERB_LIST_VERSIONS, "reach");
  EXPECT_EQ(versions.payload["versions"].size(), 2u);
  const ReplyInfo status = AdminOk(attractor_msg_ADMIN_VERB_STATUS);
  EXPECT_EQ(status.payload["batches_accepted"], 2);
  EXPECT_EQ(status.payload["batches_duplicate"], 1);
}

// ACCEPTED means "it will be learned": once its learning is recorded the robot hears the
// outcome, LEARNED with the version, or FAILED with the reason (here: a time budget no fit can
// meet), and the store marks the batch failed.
TEST_F(DaemonTest, AnAcceptedBatchIsFollowedByItsOutcome) {
  StartDaemon();
  const AckInfo first = SubmitOk("reach", MakeMotion(3, 1), 1);
  EXPECT_EQ(first.status, attractor_msg_BATCH_STATUS_ACCEPTED);
  const auto learned = peer_->WaitForFollowUp(7, 1);
  ASSERT_TRUE(learned.has_value()) << daemon_->Log();
  EXPECT_EQ(learned->status, attractor_msg_BATCH_STATUS_LEARNED) << learned->reason;
  EXPECT_EQ(learned->model_version, 1u);
  daemon_->Terminate();

  const std::string config = dir_ + "/budget.yaml";
  {
    std::ofstream out(config);
    out << "learning:\n  max_learn_s: 0.000001\n";
  }
  daemon_ = std::make_unique<DaemonProcess>(dir_, domain_, "budget",
                                            std::vector<std::string>{"--config", config});
  daemon_->Start();
  ASSERT_TRUE(peer_->WaitForDaemon(daemon_->current_id())) << daemon_->Log();
  SubmitOk("reach", MakeMotion(2, 5, 10), 2);
  const auto failed = peer_->WaitForFollowUp(7, 2);
  ASSERT_TRUE(failed.has_value()) << daemon_->Log();
  EXPECT_EQ(failed->status, attractor_msg_BATCH_STATUS_FAILED);
  EXPECT_THAT(failed->reason, HasSubstr("learning failed"));
  EXPECT_THAT(failed->reason, HasSubstr("time budget"));
  daemon_->Terminate();
  // What the daemon stored: batch 1 learned into v1, batch 2 failed with the reason.
  const server::Store store = server::Store::Open(dir_ + "/attractor.db");
  const server::StoreCounts counts = store.Counts("reach");
  EXPECT_EQ(counts.batches_failed, 1);
  EXPECT_EQ(counts.batches_queued, 0);
  daemon_.reset();
}

// Every malformed batch is rejected with a reason naming the field; the daemon keeps serving.
TEST_F(DaemonTest, MalformedBatchesAreRejectedWithTheirReason) {
  const std::string config = dir_ + "/limits.yaml";
  {
    std::ofstream out(config);
    out << "limits:\n  max_trajectories: 4\n  max_samples_per_trajectory: 400\n  max_dim: 8\n";
  }
  StartDaemon({"--config", config});
  auto models = peer_->NewModelReader();
  SubmitOk("reach", MakeMotion(3, 1), 1);  // the skill now has M = 2 and x* = 0
  std::uint64_t seq = 100;

  struct Case {
    std::string name;
    std::function<void(attractor_msg_DemonstrationBatch&)> mutate;
    std::string reason;
  };
  const double nan = std::numeric_limits<double>::quiet_NaN();
  std::vector<Case> cases = {
      {"nan position", [&](auto& b) { b.trajectories._buffer[1].positions._buffer[7] = nan; },
       "trajectories[1].positions[7] = nan: must be finite"},
      {"nan velocity", [&](auto& b) { b.trajectories._buffer[0].velocities._buffer[3] = nan; },
       "trajectories[0].velocities[3]"},
      {"inf time", [&](auto& b) { b.trajectories._buffer[0].time._buffer[2] = INFINITY; },
       "trajectories[0].time[2] = inf: must be finite"},
      {"time not increasing",
       [&](auto& b) {
         b.trajectories._buffer[0].time._buffer[5] = b.trajectories._buffer[0].time._buffer[4];
       },
       "trajectories[0].time[5]"},
      {"dim zero", [&](auto& b) { b.dim = 0; }, "dim = 0: must be in [1, 8]"},
      {"huge dim", [&](auto& b) { b.dim = 1000000; }, "dim = 1000000"},
      {"positions length", [&](auto& b) { b.trajectories._buffer[0].positions._length -= 1; },
       "trajectories[0].positions has 299 values, expected 300"},
      {"velocities length", [&](auto& b) { b.trajectories._buffer[2].velocities._length = 5; },
       "trajectories[2].velocities has 5 values"},
      {"one sample",
       [&](auto& b) {
         auto& t = b.trajectories._buffer[0];
         t.time._length = 1;
         t.positions._length = 2;
         t.velocities._length = 2;
       },
       "trajectories[0].time has 1 samples: must have >= 2"},
      {"no trajectories", [&](auto& b) { b.trajectories._length = 0; }, "trajectories"},
      {"repeated id", [&](auto& b) { b.trajectories._buffer[1].id = b.trajectories._buffer[0].id; },
       "trajectories[1].id = 0: must be distinct"},
      {"bad skill name",
       [&](auto& b) {
         dds_free(b.skill);
         b.skill = dds::DupString("no spaces allowed");
       },
       "skill = \"no spaces allowed\""},
      {"stationary",
       [&](auto& b) {
         for (std::uint32_t i = 0; i < b.trajectories._length; ++i) {
           auto& t = b.trajectories._buffer[i];
           std::fill(t.positions._buffer, t.positions._buffer + t.positions._length, 0.0);
           std::fill(t.velocities._buffer, t.velocities._buffer + t.velocities._length, 0.0);
         }
       },
       "trajectories: every velocity is zero"},
      {"stationary, velocities derived",
       [&](auto& b) {
         for (std::uint32_t i = 0; i < b.trajectories._length; ++i) {
           auto& t = b.trajectories._buffer[i];
           std::fill(t.positions._buffer, t.positions._buffer + t.positions._length, 0.0);
           t.velocities._length = 0;
         }
       },
       "trajectories: every velocity is zero"},
      {"empty robot",
       [&](auto& b) {
         dds_free(b.robot);
         b.robot = dds::DupString("");
       },
       "robot = \"\""},
  };
  for (Case& c : cases) {
    SCOPED_TRACE(c.name);
    auto msg = WireBatch("reach", MakeMotion(3, 3), ++seq);
    c.mutate(msg.get());
    const auto ack = peer_->Submit(msg.get());
    ASSERT_TRUE(ack.has_value());
    EXPECT_EQ(ack->status, attractor_msg_BATCH_STATUS_REJECTED);
    EXPECT_THAT(ack->reason, HasSubstr(c.reason));
  }
  // Dimension of the skill, attractor of the skill, size limits.
  {
    std::vector<core::Trajectory> three;
    const core::Demonstrations two = MakeMotion(2, 4);
    for (const core::Trajectory& t : two.trajectories()) {
      core::Trajectory u = t;
      u.position.conservativeResize(3, Eigen::NoChange);
      u.position.row(2).setConstant(1.0);
      u.velocity.conservativeResize(3, Eigen::NoChange);
      u.velocity.row(2).setZero();
      three.push_back(u);
    }
    auto msg = WireBatch("reach", core::Demonstrations(three), ++seq);
    const auto ack = peer_->Submit(msg.get());
    ASSERT_TRUE(ack.has_value());
    EXPECT_EQ(ack->status, attractor_msg_BATCH_STATUS_REJECTED);
    EXPECT_THAT(ack->reason, HasSubstr("dim = 3: skill \"reach\" has dimension 2"));
  }
  {
    auto msg = WireBatch("reach", MakeMotion(2, 4, 0, 150, Eigen::Vector2d(30, 30)), ++seq);
    const auto ack = peer_->Submit(msg.get());
    ASSERT_TRUE(ack.has_value());
    EXPECT_EQ(ack->status, attractor_msg_BATCH_STATUS_REJECTED);
    EXPECT_THAT(ack->reason, HasSubstr("attractor: the trajectories end at (30, 30)"));
    EXPECT_THAT(ack->reason, HasSubstr("learning.attractor_tolerance"));
  }
  {
    auto msg = WireBatch("reach", MakeMotion(5, 4), ++seq);
    const auto ack = peer_->Submit(msg.get());
    ASSERT_TRUE(ack.has_value());
    EXPECT_EQ(ack->status, attractor_msg_BATCH_STATUS_REJECTED);
    EXPECT_THAT(ack->reason, HasSubstr("trajectories has 5 entries: must be <= 4"));
  }
  {
    auto msg = WireBatch("reach", MakeMotion(2, 4, 0, 401), ++seq);
    const auto ack = peer_->Submit(msg.get());
    ASSERT_TRUE(ack.has_value());
    EXPECT_EQ(ack->status, attractor_msg_BATCH_STATUS_REJECTED);
    EXPECT_THAT(ack->reason, HasSubstr("trajectories[0].time has 401 samples: must have <= 400"));
  }
  // Still serving: a valid batch is accepted and learned; nothing rejected became a version.
  SubmitOk("reach", MakeMotion(2, 6, 30), ++seq);
  ASSERT_TRUE(WaitForModel(peer_->participant(), *models, "reach", 2).has_value())
      << daemon_->Log();
  const ReplyInfo status = AdminOk(attractor_msg_ADMIN_VERB_STATUS);
  EXPECT_EQ(status.payload["batches_rejected"], cases.size() + 4);
  EXPECT_EQ(status.payload["batches_accepted"], 2);
  EXPECT_EQ(AdminOk(attractor_msg_ADMIN_VERB_LIST_VERSIONS, "reach").payload["versions"].size(),
            2u);
}

// kill -9 right after the acknowledgement: the batch is in the store, and on restart it is
// learned and published as version 1; a second kill -9 and restart republishes the same version
// without learning anything again.
// Resident memory of a process [bytes], from /proc/PID/status (VmRSS).
std::size_t ResidentBytes(pid_t pid) {
  std::ifstream in("/proc/" + std::to_string(pid) + "/status");
  std::string line;
  while (std::getline(in, line)) {
    if (line.rfind("VmRSS:", 0) == 0) return std::stoul(line.substr(6)) * 1024;  // in kB
  }
  return 0;
}

// A bounded flood of hostile batches, each naming a new 1 MB skill and a new 1 MB robot: every
// one is answered (rejected, the names cut in the reason), the daemon's memory stays flat and
// its log does not grow with the names.
TEST_F(DaemonTest, AFloodOfHostileNamesKeepsMemoryAndTheLogFlat) {
  StartDaemon({"--log-level", "info"});
  const auto& writer = peer_->BatchWriterIn(dds::BatchPartition("flood", "reach"));
  const auto flood = [&](int from, int to) {
    for (int i = from; i < to; ++i) {
      auto msg = WireBatch("reach", MakeMotion(1, 1, 0, 20), static_cast<std::uint64_t>(i));
      const std::string skill =
          std::string(1 << 20, static_cast<char>('a' + i % 26)) + std::to_string(i);
      const std::string robot = "r" + skill;
      dds_string_free(msg->skill);
      msg->skill = dds_string_dup(skill.c_str());
      dds_string_free(msg->robot);
      msg->robot = dds_string_dup(robot.c_str());
      // From a writer of robot "flood" (names in the data, not in the partition: Cyclone cannot
      // make a writer with a 2 MB partition name), so refused as not the sender's to send.
      writer.Write(msg.get());
      // The answer names the batch with its names cut: matched here by epoch and sequence.
      const auto ack = peer_->WaitForAck(msg->epoch, msg->sequence_number);
      ASSERT_TRUE(ack.has_value()) << "no answer to hostile batch " << i;
      EXPECT_EQ(ack->status, attractor_msg_BATCH_STATUS_REJECTED);
      EXPECT_THAT(ack->reason, HasSubstr("not permitted"));
      EXPECT_LT(ack->reason.size(), 1024u) << "the reason carries the name";
    }
  };
  flood(0, 30);  // warm-up: allocator arenas and DDS buffers reach their working size
  if (HasFatalFailure()) return;
  const std::size_t rss_before = ResidentBytes(daemon_->process().pid());
  const std::size_t log_before = daemon_->Log().size();
  flood(30, 180);
  if (HasFatalFailure()) return;
  const std::size_t rss_after = ResidentBytes(daemon_->process().pid());
  const std::size_t log_after = daemon_->Log().size();
  ASSERT_GT(rss_before, 0u);
  // 150 more names of 2 MB each would be 300 MB if any of them were kept.
  EXPECT_LT(rss_after, rss_before + (32u << 20))
      << "RSS " << rss_before / 1e6 << " MB -> " << rss_after / 1e6 << " MB";
  EXPECT_LT(log_after - log_before, 150u * 1024) << "log grew by " << log_after - log_before;
  // The daemon still serves.
  SubmitOk("reach", MakeMotion(2, 3), 1);
  const ReplyInfo status = AdminOk(attractor_msg_ADMIN_VERB_STATUS);
  EXPECT_EQ(status.payload["batches_refused"], 180);
  EXPECT_EQ(status.payload["batches_rejected"], 0);
  std::fprintf(stderr, "hostile flood: RSS %.1f MB -> %.1f MB over 150 batches, log +%zu bytes\n",
               rss_before / 1e6, rss_after / 1e6, log_after - log_before);
}

TEST_F(DaemonTest, KillNineAfterAckThenRestartLosesNothing) {
  StartDaemon();
  auto msg = WireBatch("reach", MakeMotion(3, 1), 1);
  const auto ack = peer_->Submit(msg.get());
  ASSERT_TRUE(ack.has_value());
  ASSERT_EQ(ack->status, attractor_msg_BATCH_STATUS_ACCEPTED);
  daemon_->Kill9();

  Restart();
  auto models = peer_->NewModelReader();
  const auto v1 = WaitForModel(peer_->participant(), *models, "reach", 1);
  ASSERT_TRUE(v1.has_value()) << daemon_->Log();
  const ReplyInfo versions = AdminOk(attractor_msg_ADMIN_VERB_LIST_VERSIONS, "reach");
  ASSERT_EQ(versions.payload["versions"].size(), 1u);
  const auto created = versions.payload["versions"][0]["created_at"];

  daemon_->Kill9();
  Restart();
  auto again = peer_->NewModelReader();
  const auto republished = WaitForModel(peer_->participant(), *again, "reach", 1);
  ASSERT_TRUE(republished.has_value()) << daemon_->Log();
  EXPECT_EQ(republished->metadata.created_at_unix_ms, v1->metadata.created_at_unix_ms);
  const ReplyInfo after = AdminOk(attractor_msg_ADMIN_VERB_LIST_VERSIONS, "reach");
  ASSERT_EQ(after.payload["versions"].size(), 1u);
  EXPECT_EQ(after.payload["versions"][0]["created_at"], created);
  // The re-sent batch is a duplicate of the stored one.
  const auto dup = peer_->Submit(msg.get());
  ASSERT_TRUE(dup.has_value());
  EXPECT_EQ(dup->status, attractor_msg_BATCH_STATUS_DUPLICATE);
}

// Fault injection: rounds of a batch stream into one skill, each ended by kill -9 at a seeded
// random point (after a random number of batches written and of their acks received, so the
// kill falls before, during or after ingest and learning), then a restart and the re-send of
// every batch not acknowledged yet, as a robot's outbox does. At the end: every batch stored
// once and learned, versions gap-free from 1, and the published version the store's active one.
TEST_F(DaemonTest, KillNineAtSeededRandomPointsLosesNothing) {
  constexpr int kRounds = 12;
  constexpr int kBatchesPerRound = 5;
  std::mt19937 rng(20261217);
  StartDaemon({"--log-level", "info"});
  std::vector<dds::Message<attractor_msg_DemonstrationBatch>> sent;
  std::set<std::uint64_t> acked;
  const auto take_acks = [&](std::chrono::milliseconds wait) {
    for (const auto& [seq, a] : peer_->TakeAcks(wait)) {
      EXPECT_NE(a.status, attractor_msg_BATCH_STATUS_REJECTED) << a.reason;
      acked.insert(seq);
    }
  };
  // Re-sends what is not acknowledged until it is (the outbox after a restart).
  const auto resend_all = [&] {
    const auto deadline = Clock::now() + std::chrono::seconds(120);
    while (acked.size() < sent.size() && Clock::now() < deadline) {
      for (const auto& m : sent) {
        if (acked.count(m->sequence_number) == 0) peer_->Write(m.get());
      }
      take_acks(std::chrono::milliseconds(500));
    }
    ASSERT_EQ(acked.size(), sent.size()) << daemon_->Log();
  };
  for (int round = 0; round < kRounds; ++round) {
    const int write = std::uniform_int_distribution<int>(1, kBatchesPerRound)(rng);
    const int wait_for = std::uniform_int_distribution<int>(0, write)(rng);
    const std::size_t before = acked.size();
    for (int b = 0; b < write; ++b) {
      const auto seq = static_cast<std::uint64_t>(sent.size() + 1);
      sent.push_back(WireBatch(
          "fault", MakeMotion(1, static_cast<std::uint32_t>(seq), static_cast<int>(seq), 80), seq,
          "robot-fault"));
      peer_->Write(sent.back().get());
    }
    const auto deadline = Clock::now() + std::chrono::seconds(60);
    while (acked.size() < before + static_cast<std::size_t>(wait_for) && Clock::now() < deadline) {
      take_acks(std::chrono::milliseconds(200));
    }
    daemon_->Kill9();
    Restart();
    resend_all();
    if (HasFatalFailure()) return;
  }
  // Everything learned: the queue drains, then the store is checked directly.
  const auto drained_by = Clock::now() + std::chrono::seconds(120);
  ReplyInfo status = AdminOk(attractor_msg_ADMIN_VERB_STATUS);
  while (status.payload.value("queue_depth", 1) != 0 && Clock::now() < drained_by) {
    take_acks(std::chrono::milliseconds(200));
    status = AdminOk(attractor_msg_ADMIN_VERB_STATUS);
  }
  ASSERT_EQ(status.payload.value("queue_depth", -1), 0) << status.payload.dump();
  auto models = peer_->NewModelReader();
  const ReplyInfo versions = AdminOk(attractor_msg_ADMIN_VERB_LIST_VERSIONS, "fault");
  const std::int64_t latest = versions.payload["versions"].back().value("version", 0);
  ASSERT_TRUE(
      WaitForModel(peer_->participant(), *models, "fault", static_cast<std::uint64_t>(latest))
          .has_value())
      << "the published version is not the newest";
  daemon_->Terminate();
  server::Store store = server::Store::Open(std::filesystem::path(dir_) / "attractor.db");
  const std::vector<server::BatchRecord> batches = store.ListBatches("fault");
  ASSERT_EQ(batches.size(), sent.size());  // each once
  std::set<std::int64_t> sequences;
  for (const server::BatchRecord& b : batches) {
    sequences.insert(b.key.sequence);
    EXPECT_EQ(b.status, server::BatchStatus::kLearned)
        << "batch " << b.key.sequence << " " << b.error;
  }
  EXPECT_EQ(sequences.size(), sent.size());
  const std::vector<server::ModelVersionInfo> infos = store.ListVersions("fault");
  for (std::size_t i = 0; i < infos.size(); ++i) {
    EXPECT_EQ(infos[i].version, static_cast<std::int64_t>(i + 1)) << "versions have a gap";
  }
  EXPECT_EQ(store.ActiveVersion("fault"), std::optional<std::int64_t>(latest));
  std::fprintf(stderr, "fault injection: %d kill -9 over %zu batches, %zu versions\n", kRounds,
               sent.size(), infos.size());
}

TEST_F(DaemonTest, RollbackAndPinChangeWhatIsPublished) {
  StartDaemon();
  auto models = peer_->NewModelReader();
  SubmitOk("reach", MakeMotion(3, 1), 1);
  ASSERT_TRUE(WaitForModel(peer_->participant(), *models, "reach", 1).has_value());
  SubmitOk("reach", MakeMotion(2, 2, 10), 2);
  ASSERT_TRUE(WaitForModel(peer_->participant(), *models, "reach", 2).has_value());

  const ReplyInfo rolled = AdminOk(attractor_msg_ADMIN_VERB_ROLLBACK, "reach");
  EXPECT_EQ(rolled.payload["active_version"], 1);
  EXPECT_EQ(rolled.payload["pinned"], true);
  ASSERT_TRUE(WaitForModel(peer_->participant(), *models, "reach", 1, 30s).has_value());
  auto late = peer_->NewModelReader();
  ASSERT_TRUE(WaitForModel(peer_->participant(), *late, "reach", 1, 30s).has_value());

  const ReplyInfo pinned = AdminOk(attractor_msg_ADMIN_VERB_PIN, "reach", 2);
  EXPECT_EQ(pinned.payload["active_version"], 2);
  ASSERT_TRUE(WaitForModel(peer_->participant(), *models, "reach", 2, 30s).has_value());

  // Errors: unknown skill, missing version, nothing before v1.
  auto r = peer_->Admin(attractor_msg_ADMIN_VERB_PIN, "reach", 9);
  ASSERT_TRUE(r.has_value());
  EXPECT_EQ(r->status, attractor_msg_ADMIN_STATUS_NOT_FOUND);
  EXPECT_THAT(r->message, HasSubstr("version = 9"));
  r = peer_->Admin(attractor_msg_ADMIN_VERB_ROLLBACK, "nope");
  ASSERT_TRUE(r.has_value());
  EXPECT_EQ(r->status, attractor_msg_ADMIN_STATUS_NOT_FOUND);
  EXPECT_THAT(r->message, HasSubstr("skill = \"nope\": no such skill"));
  AdminOk(attractor_msg_ADMIN_VERB_PIN, "reach", 1);
  r = peer_->Admin(attractor_msg_ADMIN_VERB_ROLLBACK, "reach");
  ASSERT_TRUE(r.has_value());
  EXPECT_EQ(r->status, attractor_msg_ADMIN_STATUS_FAILED_PRECONDITION);
}

// A chain of updates is relearned from its learned batches when the consolidation policy says
// so (here: after every 2 updates): the consolidation is the next version, stable, published,
// parented on the update it follows, with every learned batch in its lineage; the update before
// it says why it was due, the status counts it, and the chain goes on from it.
TEST_F(DaemonTest, AChainOfUpdatesIsConsolidatedWhenThePolicySaysSo) {
  const std::string config = dir_ + "/consolidation.yaml";
  {
    std::ofstream out(config);
    out << "learning:\n  consolidation_every_updates: 2\n  consolidation_max_k_ratio: 0\n"
           "  consolidation_max_e_dot_ratio: 0\n";
  }
  StartDaemon({"--config", config});
  auto models = peer_->NewModelReader();
  SubmitOk("reach", MakeMotion(3, 1), 1);
  ASSERT_TRUE(WaitForModel(peer_->participant(), *models, "reach", 1).has_value());
  SubmitOk("reach", MakeMotion(2, 2, 10), 2);
  ASSERT_TRUE(WaitForModel(peer_->participant(), *models, "reach", 2).has_value());
  SubmitOk("reach", MakeMotion(2, 5, 20), 3);
  ASSERT_TRUE(WaitForModel(peer_->participant(), *models, "reach", 3).has_value());
  const auto v4 = WaitForModel(peer_->participant(), *models, "reach", 4);
  ASSERT_TRUE(v4.has_value()) << daemon_->Log();
  EXPECT_TRUE(core::CheckStability(v4->params).stable);

  const ReplyInfo versions = AdminOk(attractor_msg_ADMIN_VERB_LIST_VERSIONS, "reach");
  ASSERT_EQ(versions.payload["versions"].size(), 4u);
  const nlohmann::json& due = versions.payload["versions"][2];
  EXPECT_EQ(due["metrics"]["drift"]["updates_since_full_fit"], 2);
  EXPECT_THAT(due["metrics"]["drift"]["consolidation_due"].get<std::string>(),
              HasSubstr("2 updates since the last full fit"));
  const nlohmann::json& consolidated = versions.payload["versions"][3];
  EXPECT_EQ(consolidated["parameters"]["source"], "consolidation");
  EXPECT_EQ(consolidated["parent_version"], 3);
  EXPECT_EQ(consolidated["active"], true);
  const ReplyInfo shown = AdminOk(attractor_msg_ADMIN_VERB_SHOW, "reach", 4);
  EXPECT_EQ(shown.payload["lineage"].size(), 3u);

  // The next update learns on top of the consolidation, one update after its full fit.
  SubmitOk("reach", MakeMotion(2, 7, 30), 4);
  ASSERT_TRUE(WaitForModel(peer_->participant(), *models, "reach", 5).has_value());
  const ReplyInfo after = AdminOk(attractor_msg_ADMIN_VERB_LIST_VERSIONS, "reach");
  ASSERT_EQ(after.payload["versions"].size(), 5u);
  EXPECT_EQ(after.payload["versions"][4]["parent_version"], 4);
  EXPECT_EQ(after.payload["versions"][4]["metrics"]["drift"]["updates_since_full_fit"], 1);
  EXPECT_EQ(after.payload["versions"][4]["metrics"]["drift"]["K_full_fit"], v4->params.size());

  // The status counts it (recorded after v4, before the skill's next batch was learned).
  const ReplyInfo status = AdminOk(attractor_msg_ADMIN_VERB_STATUS);
  EXPECT_EQ(status.payload["consolidation"]["every_updates"], 2);
  const nlohmann::json& skill = status.payload["skills"][0];
  EXPECT_EQ(skill["consolidations"], 1);
  EXPECT_EQ(skill["consolidations_failed"], 0);
  EXPECT_THAT(skill["last_consolidation"].get<std::string>(), HasSubstr("v4 from 3 batch(es)"));
}

// Retention: in the background after every retention.every_versions versions, and when an
// operator asks (GC, a dry run first); the tagged version, the active one and the newest stay,
// lineages count what went, and the status says what was and would be removed.
TEST_F(DaemonTest, RetentionThinsVersionsAndBatchesInTheBackgroundAndOnRequest) {
  const std::string config = dir_ + "/retention.yaml";
  {
    std::ofstream out(config);
    out << "learning:\n  consolidation_every_updates: 0\n  consolidation_max_k_ratio: 0\n"
           "  consolidation_max_e_dot_ratio: 0\n"
           "retention:\n  every_versions: 4\n  keep_versions: 2\n  hourly_hours: 0\n"
           "  daily_days: 0\n  keep_batches: 2\n  min_batch_age_s: 0\n"
           "  reservoir_batches: 0\n";
  }
  StartDaemon({"--config", config});
  auto models = peer_->NewModelReader();
  SubmitOk("reach", MakeMotion(3, 1), 1);
  ASSERT_TRUE(WaitForModel(peer_->participant(), *models, "reach", 1).has_value());
  const auto tagged = peer_->Admin(attractor_msg_ADMIN_VERB_ANNOTATE, "reach", 1, "tag", "first");
  ASSERT_TRUE(tagged.has_value());
  ASSERT_EQ(tagged->status, attractor_msg_ADMIN_STATUS_OK) << tagged->message;
  for (std::uint64_t seq = 2; seq <= 4; ++seq) {
    SubmitOk("reach", MakeMotion(2, static_cast<int>(seq), 10 * static_cast<int>(seq)), seq);
    ASSERT_TRUE(WaitForModel(peer_->participant(), *models, "reach", seq).has_value())
        << daemon_->Log();
  }
  // The dry run is queued behind v4's learning and its background run: nothing is left to do.
  const ReplyInfo dry = AdminOk(attractor_msg_ADMIN_VERB_GC, "reach", 0, "dry-run");
  EXPECT_EQ(dry.payload["dry_run"], true);
  EXPECT_TRUE(dry.payload["versions_removed"].empty()) << dry.payload.dump();
  EXPECT_EQ(dry.payload["batches_removed"], 0);
  ReplyInfo versions = AdminOk(attractor_msg_ADMIN_VERB_LIST_VERSIONS, "reach");
  std::vector<int> numbers;
  for (const auto& v : versions.payload["versions"]) numbers.push_back(v["version"].get<int>());
  EXPECT_EQ(numbers, (std::vector<int>{1, 3, 4})) << "v2 went: v1 is tagged, v3 and v4 newest";
  EXPECT_EQ(versions.payload["versions"][1]["parent_version"], 1);
  ReplyInfo status = AdminOk(attractor_msg_ADMIN_VERB_STATUS);
  EXPECT_EQ(status.payload["retention"]["every_versions"], 4);
  const nlohmann::json& retention = status.payload["skills"][0]["retention"];
  EXPECT_EQ(retention["thinned_versions"], 1);
  EXPECT_EQ(retention["thinned_batches"], 2);
  EXPECT_EQ(retention["would_remove_versions"], 0);
  EXPECT_THAT(retention["last"].get<std::string>(),
              HasSubstr("after v4: removed 1 version(s) (v2) and 2 batch(es)"));
  EXPECT_THAT(daemon_->Log(), HasSubstr("reach: retention removed 1 version(s) (v2)"));

  // One more version: below the next multiple of 4, so only an operator's GC removes v3.
  SubmitOk("reach", MakeMotion(2, 9, 90), 5);
  ASSERT_TRUE(WaitForModel(peer_->participant(), *models, "reach", 5).has_value());
  const ReplyInfo would = AdminOk(attractor_msg_ADMIN_VERB_GC, "reach", 0, "dry-run");
  EXPECT_EQ(would.payload["versions_removed"], nlohmann::json::array({3}));
  EXPECT_EQ(would.payload["batches_removed"], 1);
  status = AdminOk(attractor_msg_ADMIN_VERB_STATUS);
  EXPECT_EQ(status.payload["skills"][0]["retention"]["would_remove_versions"], 1);
  const ReplyInfo done = AdminOk(attractor_msg_ADMIN_VERB_GC, "reach");
  EXPECT_EQ(done.payload["dry_run"], false);
  EXPECT_EQ(done.payload["versions_removed"], nlohmann::json::array({3}));
  EXPECT_GT(done.payload["store_bytes"].get<std::int64_t>(), 0);
  versions = AdminOk(attractor_msg_ADMIN_VERB_LIST_VERSIONS, "reach");
  ASSERT_EQ(versions.payload["versions"].size(), 3u);
  EXPECT_EQ(versions.payload["versions"][1]["version"], 4);
  EXPECT_EQ(versions.payload["versions"][1]["parent_version"], 1);
  const ReplyInfo shown = AdminOk(attractor_msg_ADMIN_VERB_SHOW, "reach", 5);
  EXPECT_EQ(shown.payload["lineage"].size(), 2u) << "the newest two batches";
  EXPECT_EQ(shown.payload["lineage_thinned"], 3);
  // The model the controllers follow is untouched, and learning goes on.
  SubmitOk("reach", MakeMotion(2, 11, 110), 6);
  ASSERT_TRUE(WaitForModel(peer_->participant(), *models, "reach", 6).has_value());

  // Refusals: an unknown mode, an unknown skill; a thinned version is not found.
  auto bad = peer_->Admin(attractor_msg_ADMIN_VERB_GC, "reach", 0, "everything");
  ASSERT_TRUE(bad.has_value());
  EXPECT_EQ(bad->status, attractor_msg_ADMIN_STATUS_INVALID_ARGUMENT);
  EXPECT_THAT(bad->message, HasSubstr("annotation = \"everything\": GC takes \"dry-run\""));
  bad = peer_->Admin(attractor_msg_ADMIN_VERB_GC, "nope");
  ASSERT_TRUE(bad.has_value());
  EXPECT_EQ(bad->status, attractor_msg_ADMIN_STATUS_NOT_FOUND);
  EXPECT_THAT(bad->message, HasSubstr("skill = \"nope\": no such skill"));
  bad = peer_->Admin(attractor_msg_ADMIN_VERB_SHOW, "reach", 2);
  ASSERT_TRUE(bad.has_value());
  EXPECT_EQ(bad->status, attractor_msg_ADMIN_STATUS_NOT_FOUND);
  EXPECT_THAT(bad->message, HasSubstr("has no such version (retention removed it"));
  bad = peer_->Admin(attractor_msg_ADMIN_VERB_SHOW, "reach", 99);
  ASSERT_TRUE(bad.has_value());
  EXPECT_EQ(bad->message, "version = 99: skill \"reach\" has no such version");
}

TEST_F(DaemonTest, RefitExportImportAndDelete) {
  StartDaemon();
  auto models = peer_->NewModelReader();
  SubmitOk("reach", MakeMotion(3, 1), 1);
  ASSERT_TRUE(WaitForModel(peer_->participant(), *models, "reach", 1).has_value());
  SubmitOk("reach", MakeMotion(2, 2, 10), 2);
  ASSERT_TRUE(WaitForModel(peer_->participant(), *models, "reach", 2).has_value());

  const ReplyInfo refit = AdminOk(attractor_msg_ADMIN_VERB_REFIT, "reach", 0, "O3");
  EXPECT_EQ(refit.payload["version"], 3);
  EXPECT_EQ(refit.payload["parent_version"], 2);
  const auto v3 = WaitForModel(peer_->participant(), *models, "reach", 3);
  ASSERT_TRUE(v3.has_value());
  EXPECT_EQ(v3->params.lyapunov, core::LyapunovType::kPqlf);

  const ReplyInfo exported = AdminOk(attractor_msg_ADMIN_VERB_EXPORT, "reach", 1);
  const core::ModelFile v1 = core::ParseModel(exported.bytes);
  EXPECT_EQ(v1.metadata.version, 1u);
  const auto imported =
      peer_->Admin(attractor_msg_ADMIN_VERB_IMPORT, "copy", 0, "binary", exported.bytes);
  ASSERT_TRUE(imported.has_value());
  ASSERT_EQ(imported->status, attractor_msg_ADMIN_STATUS_OK) << imported->message;
  const auto copy = WaitForModel(peer_->participant(), *models, "copy", 1);
  ASSERT_TRUE(copy.has_value());
  EXPECT_EQ(copy->params.a[0], v1.params.a[0]);

  auto bad = peer_->Admin(attractor_msg_ADMIN_VERB_IMPORT, "copy", 0, "binary", "not a model");
  ASSERT_TRUE(bad.has_value());
  EXPECT_EQ(bad->status, attractor_msg_ADMIN_STATUS_INVALID_ARGUMENT);

  // Imports meet the limits and the skill's facts, as batches do.
  const auto refused = [&](const core::ModelFile& model, const std::string& skill) {
    const auto r = peer_->Admin(attractor_msg_ADMIN_VERB_IMPORT, skill, 0, "binary",
                                core::SerializeModel(model));
    EXPECT_TRUE(r.has_value());
    EXPECT_NE(r->status, attractor_msg_ADMIN_STATUS_OK) << r->message;
    return r ? r->message : std::string();
  };
  core::ModelFile moved = v1;
  const Eigen::VectorXd shift = Eigen::VectorXd::Constant(v1.params.dim(), 5000.0);
  moved.params.attractor += shift;
  for (std::size_t k = 0; k < moved.params.b.size(); ++k) {
    moved.params.b[k] = -moved.params.a[k] * moved.params.attractor;
  }
  EXPECT_THAT(refused(moved, "reach"), HasSubstr("from skill \"reach\"'s attractor"));
  EXPECT_THAT(refused(moved, "reach"), HasSubstr("learning.attractor_tolerance"));
  core::ModelFile wide;
  wide.params = RandomPqlfParameters(33, 2, 5);
  wide.metadata.n_points = 100;
  EXPECT_THAT(refused(wide, "wide"), HasSubstr("dim = 33: must be <= limits.max_dim = 32"));
  core::ModelFile many;
  many.params = RandomPqlfParameters(2, 1001, 6);
  many.metadata.n_points = 5000;
  EXPECT_THAT(refused(many, "many"), HasSubstr("K = 1001: must be <= limits.max_components"));
  core::ModelFile stiff = v1;  // stable, but no controller integrates x_dot = -1e6 (x - x*)
  for (std::size_t k = 0; k < stiff.params.a.size(); ++k) {
    stiff.params.a[k] = -1e6 * Eigen::MatrixXd::Identity(stiff.params.dim(), stiff.params.dim());
    stiff.params.b[k] = -stiff.params.a[k] * stiff.params.attractor;
  }
  EXPECT_THAT(refused(stiff, "reach"), HasSubstr("must be <= limits.max_rate = 1000 1/s"));
  const ReplyInfo listed = AdminOk(attractor_msg_ADMIN_VERB_LIST_VERSIONS, "reach");
  EXPECT_EQ(listed.payload["versions"].size(), 3u);  // nothing was added
  bad = peer_->Admin(attractor_msg_ADMIN_VERB_REFIT, "reach", 0, "O7");
  ASSERT_TRUE(bad.has_value());
  EXPECT_EQ(bad->status, attractor_msg_ADMIN_STATUS_INVALID_ARGUMENT);
  EXPECT_THAT(bad->message, HasSubstr("variant = \"O7\""));

  AdminOk(attractor_msg_ADMIN_VERB_DELETE, "copy");
  const ReplyInfo skills = AdminOk(attractor_msg_ADMIN_VERB_LIST_SKILLS);
  ASSERT_EQ(skills.payload["skills"].size(), 1u);
  EXPECT_EQ(skills.payload["skills"][0]["skill"], "reach");
}

// Compact incremental models (the consolidation): ten one-demo batches of a motion end within
// 1.3x the components of a refit on the same ten demos, and every version is stable.
TEST_F(DaemonTest, OneDemoBatchesStayAsCompactAsARefit) {
  StartDaemon();
  auto models = peer_->NewModelReader();
  for (int b = 1; b <= 10; ++b) {
    SubmitOk("reach", MakeMotion(1, static_cast<std::uint32_t>(40 + b)),
             static_cast<std::uint64_t>(b));
    // Its version (a consolidation may have followed the one before, so not always b).
    const auto learned = peer_->WaitForFollowUp(7, static_cast<std::uint64_t>(b));
    ASSERT_TRUE(learned.has_value()) << "batch " << b << "\n" << daemon_->Log();
    ASSERT_EQ(learned->status, attractor_msg_BATCH_STATUS_LEARNED) << learned->reason;
    const auto model = WaitForModel(peer_->participant(), *models, "reach", learned->model_version);
    ASSERT_TRUE(model.has_value()) << "batch " << b << "\n" << daemon_->Log();
    EXPECT_TRUE(core::CheckStability(model->params).stable) << "batch " << b;
  }
  // The refit runs after everything the batches started (the skill's worker runs it last): the
  // version before it is the chain's newest, an update or the consolidation that followed one.
  const ReplyInfo refit = AdminOk(attractor_msg_ADMIN_VERB_REFIT, "reach", 0, "O1");
  const auto refit_version = refit.payload["version"].get<std::uint64_t>();
  const ReplyInfo versions = AdminOk(attractor_msg_ADMIN_VERB_LIST_VERSIONS, "reach");
  ASSERT_EQ(versions.payload["versions"].size(), refit_version);
  const int k_chain = versions.payload["versions"][refit_version - 2]["K"];
  const int k_refit = versions.payload["versions"][refit_version - 1]["K"];
  EXPECT_LE(k_chain, 1.3 * k_refit) << "incremental K " << k_chain << " vs refit K " << k_refit;
}

// The daemon learns the same model as the offline pipeline from the same batches and seed:
// FitModel for the first batch, Update for the second (what `attractorctl fit` / `update` run).
TEST_F(DaemonTest, DaemonLearnsWhatTheOfflinePipelineLearns) {
  StartDaemon();
  auto models = peer_->NewModelReader();
  const core::Demonstrations first = MakeMotion(3, 11);
  const core::Demonstrations second = MakeMotion(2, 12, 10);
  SubmitOk("reach", first, 1);
  const auto v1 = WaitForModel(peer_->participant(), *models, "reach", 1);
  ASSERT_TRUE(v1.has_value());
  SubmitOk("reach", second, 2);
  const auto v2 = WaitForModel(peer_->participant(), *models, "reach", 2);
  ASSERT_TRUE(v2.has_value());

  // attractorctl fit / update on the same data as CSV files (full-precision text).
  WriteCsv(first, dir_ + "/first.csv");
  WriteCsv(second, dir_ + "/second.csv");
  auto [fit_rc, fit_out] = RunProgram(ATTRACTORCTL_PATH,
                                      {"fit", "--data", dir_ + "/first.csv", "--variant", "o1",
                                       "--seed", "1", "--out", dir_ + "/offline1.pb"},
                                      dir_ + "/fit.log");
  ASSERT_EQ(fit_rc, 0) << fit_out;
  auto [up_rc, up_out] =
      RunProgram(ATTRACTORCTL_PATH,
                 {"update", "--model", dir_ + "/offline1.pb", "--data", dir_ + "/second.csv",
                  "--history", dir_ + "/first.csv", "--seed", "1", "--out", dir_ + "/offline2.pb"},
                 dir_ + "/update.log");
  ASSERT_EQ(up_rc, 0) << up_out;
  const core::ModelFile offline1 = core::LoadModel(dir_ + "/offline1.pb");
  const core::ModelFile offline2 = core::LoadModel(dir_ + "/offline2.pb");

  auto expect_same = [](const core::LpvDsParameters& a, const core::LpvDsParameters& b) {
    ASSERT_EQ(a.size(), b.size());
    EXPECT_LE((a.attractor - b.attractor).norm(), 1e-9);
    EXPECT_LE((a.mixture.priors - b.mixture.priors).norm(), 1e-9);
    for (int k = 0; k < a.size(); ++k) {
      const auto sk = static_cast<std::size_t>(k);
      EXPECT_LE((a.mixture.means[sk] - b.mixture.means[sk]).norm(),
                1e-9 * (1 + a.mixture.means[sk].norm()));
      EXPECT_LE((a.mixture.covariances[sk] - b.mixture.covariances[sk]).norm(),
                1e-9 * (1 + a.mixture.covariances[sk].norm()));
      EXPECT_LE((a.a[sk] - b.a[sk]).norm(), 1e-6 * (1 + a.a[sk].norm()));
    }
    EXPECT_DOUBLE_EQ(a.stability_margin, b.stability_margin);
  };
  {
    SCOPED_TRACE("version 1 vs attractorctl fit");
    expect_same(v1->params, offline1.params);
  }
  {
    SCOPED_TRACE("version 2 vs attractorctl update");
    expect_same(v2->params, offline2.params);
  }
}

TEST_F(DaemonTest, ConfigurationErrorsNameTheField) {
  const std::string config = dir_ + "/bad.yaml";
  {
    std::ofstream out(config);
    out << "learning:\n  variant: o3\n  workerz: 2\n";
  }
  auto [rc, out] =
      RunProgram(ATTRACTORD_PATH, {"--config", config, "--data-dir", dir_}, dir_ + "/bad.log");
  EXPECT_EQ(rc, 2);
  EXPECT_THAT(out, HasSubstr("bad.yaml:3:3: unknown key \"learning.workerz\""));
  auto [rc2, out2] =
      RunProgram(ATTRACTORD_PATH, {"--data-dir", dir_, "--domain", "400"}, dir_ + "/bad2.log");
  EXPECT_EQ(rc2, 2);
  EXPECT_THAT(out2, HasSubstr("domain = 400: must be in [0, 232]"));
  {
    std::ofstream o(config);
    o << "limits:\n  min_samples: 1\n";
  }
  auto [rc3, out3] =
      RunProgram(ATTRACTORD_PATH, {"--config", config, "--data-dir", dir_}, dir_ + "/bad3.log");
  EXPECT_EQ(rc3, 2);
  EXPECT_THAT(out3, HasSubstr("limits.min_samples = 1: must be >= 2"));
  auto [rc4, out4] = RunProgram(
      ATTRACTORD_PATH, {"--data-dir", dir_, "--print-config", "--variant", "o3"}, dir_ + "/ok.log");
  EXPECT_EQ(rc4, 0);
  EXPECT_THAT(out4, HasSubstr("variant: o3"));
}

// The status topic is latched: a reader that joins late gets the daemon's current status, with
// per-skill versions and counts.
TEST_F(DaemonTest, StatusIsLatchedWithPerSkillVersions) {
  StartDaemon();
  auto models = peer_->NewModelReader();
  SubmitOk("reach", MakeMotion(3, 1), 1);
  ASSERT_TRUE(WaitForModel(peer_->participant(), *models, "reach", 1).has_value());
  auto bad = WireBatch("reach", MakeMotion(3, 2), 2);
  bad->dim = 0;
  ASSERT_TRUE(peer_->Submit(bad.get()).has_value());
  // The status after these events; the daemon rewrites it soon after every change.
  auto status = peer_->NewStatusReader();
  const auto deadline = Clock::now() + 60s;
  bool seen = false;
  while (!seen && Clock::now() < deadline) {
    dds::WaitForData(peer_->participant(), *status, deadline - Clock::now());
    for (const auto& sample : status->Take(16)) {
      const attractor_msg_DaemonStatus& st = sample.data();
      if (!sample.valid_data() || dds::View(st.daemon_id) != daemon_->current_id()) continue;
      // The first status that shows both events (an earlier one may precede the second).
      if (st.skills._length != 1 || st.batches_rejected != 1 ||
          st.skills._buffer[0].active_version != 1)
        continue;
      const attractor_msg_SkillStatus& k = st.skills._buffer[0];
      EXPECT_EQ(dds::View(k.skill), "reach");
      EXPECT_EQ(k.active_version, 1u);
      EXPECT_EQ(k.latest_version, 1u);
      EXPECT_FALSE(k.pinned);
      EXPECT_EQ(k.queue_depth, 0u);
      EXPECT_EQ(k.batches_accepted, 1u);
      EXPECT_EQ(k.batches_rejected, 1u);
      EXPECT_EQ(st.batches_accepted, 1u);
      EXPECT_GE(st.models_published, 1u);
      EXPECT_GT(st.uptime_s, 0.0);
      seen = true;
    }
  }
  EXPECT_TRUE(seen) << "no status with the skill at v1 and one rejected batch";
}

TEST_F(DaemonTest, SigtermShutsDownCleanly) {
  StartDaemon();
  EXPECT_EQ(daemon_->Terminate(), 0);
  EXPECT_THAT(daemon_->Log(), HasSubstr("received SIGTERM, shutting down"));
  daemon_.reset();
}

}  // namespace
}  // namespace attractor::testing
