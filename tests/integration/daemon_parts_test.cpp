// The daemon's parts on their own (the batch check, the learning step, the scheduler) and the
// daemon as a library constructed in this process (server::Daemon), over loopback DDS.
#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <atomic>
#include <condition_variable>
#include <filesystem>
#include <mutex>

#include "attractor/server/daemon.hpp"
#include "batch_check.hpp"
#include "daemon_peer.hpp"
#include "learner.hpp"
#include "scheduler.hpp"

namespace attractor::testing {
namespace {

using server::BatchVerdict;
using server::CheckBatch;
using server::SkillFacts;
using ::testing::HasSubstr;

dds::BatchLimits Limits() { return dds::BatchLimits{}; }

// ---- The batch check: pure, every rejection names the field, the value and the rule ----

TEST(BatchCheck, AcceptsAValidBatchAndDecodesIt) {
  const auto msg = WireBatch("reach", MakeMotion(2, 1), 1);
  const BatchVerdict v = CheckBatch(msg.get(), Limits(), "reach", SkillFacts{}, 0.02);
  ASSERT_FALSE(v.rejection.has_value()) << *v.rejection;
  EXPECT_EQ(v.batch.demonstrations.size(), 2);
  EXPECT_EQ(v.batch.id.sequence, 1u);
}

TEST(BatchCheck, RejectsAnotherDimension) {
  const auto msg = WireBatch("reach", MakeMotion(1, 1), 1);
  SkillFacts facts;
  facts.dim = 3;
  const BatchVerdict v = CheckBatch(msg.get(), Limits(), "reach", facts, 0.02);
  ASSERT_TRUE(v.rejection.has_value());
  EXPECT_THAT(*v.rejection, HasSubstr("dim = 2: skill \"reach\" has dimension 3"));
}

TEST(BatchCheck, RejectsAnotherAttractorWithTheOffsetAndTheLimit) {
  const auto msg = WireBatch("reach", MakeMotion(1, 1), 1);  // ends at the origin
  SkillFacts facts;
  facts.dim = 2;
  facts.attractor = Eigen::Vector2d(30.0, 30.0);
  const BatchVerdict v = CheckBatch(msg.get(), Limits(), "reach", facts, 0.02);
  ASSERT_TRUE(v.rejection.has_value());
  EXPECT_THAT(*v.rejection, HasSubstr("attractor: the trajectories end at ("));
  EXPECT_THAT(*v.rejection, HasSubstr("from skill \"reach\"'s attractor (30, 30)"));
  EXPECT_THAT(*v.rejection, HasSubstr("learning.attractor_tolerance = 0.02"));
  // Within the tolerance it is accepted.
  facts.attractor = Eigen::Vector2d(0.5, 0.0);
  EXPECT_FALSE(CheckBatch(msg.get(), Limits(), "reach", facts, 0.02).rejection.has_value());
}

TEST(BatchCheck, RejectsABatchThatDoesNotMoveAndWireErrors) {
  core::Demonstrations still = MakeMotion(1, 1);
  std::vector<core::Trajectory> t = still.trajectories();
  t[0].position.colwise() = t[0].position.col(0).eval();
  t[0].velocity.setZero();
  const auto msg = WireBatch("reach", core::Demonstrations(t), 1);
  const BatchVerdict v = CheckBatch(msg.get(), Limits(), "reach", SkillFacts{}, 0.02);
  ASSERT_TRUE(v.rejection.has_value());
  EXPECT_THAT(*v.rejection, HasSubstr("every velocity is zero"));

  auto big = WireBatch("reach", MakeMotion(1, 1), 1);
  big.get().epoch = std::numeric_limits<std::uint64_t>::max();
  const BatchVerdict e = CheckBatch(big.get(), Limits(), "reach", SkillFacts{}, 0.02);
  ASSERT_TRUE(e.rejection.has_value());
  EXPECT_THAT(*e.rejection, HasSubstr("epoch = 18446744073709551615: must be <="));

  dds::BatchLimits tight;
  tight.max_trajectories = 1;
  const auto two = WireBatch("reach", MakeMotion(2, 1), 1);
  const BatchVerdict l = CheckBatch(two.get(), tight, "reach", SkillFacts{}, 0.02);
  ASSERT_TRUE(l.rejection.has_value());
  EXPECT_THAT(*l.rejection, HasSubstr("trajectories"));
}

// ---- The learning step: one function for first fits, updates and refits ----

TEST(Learn, FitsWithoutAHeadAndUpdatesWithOne) {
  server::DaemonConfig config;
  server::VersionName name{"reach", 1, std::nullopt, ""};
  const server::LearnOutcome first = server::Learn(
      std::nullopt, MakeMotion(3, 2), name, config.MakeFitOptions(), config.MakeUpdateOptions());
  ASSERT_TRUE(first.version.has_value()) << first.failure;
  EXPECT_EQ(first.version->status, server::VersionStatus::kOk);
  EXPECT_TRUE(first.version->stable);
  ASSERT_TRUE(first.version->learner_state.has_value());
  const core::ModelFile model = core::ParseModel(first.version->payload);
  EXPECT_EQ(model.metadata.skill, "reach");
  EXPECT_EQ(model.metadata.version, 1u);
  EXPECT_EQ(model.metadata.parent_version, 0u);

  server::Head head{1, core::ParseLearnerState(*first.version->learner_state)};
  name = server::VersionName{"reach", 2, 1, ""};
  const server::LearnOutcome second = server::Learn(
      head, MakeMotion(1, 3, 10), name, config.MakeFitOptions(), config.MakeUpdateOptions());
  ASSERT_TRUE(second.version.has_value()) << second.failure;
  EXPECT_EQ(second.version->parent_version, std::optional<std::int64_t>(1));
  EXPECT_EQ(core::ParseModel(second.version->payload).metadata.parent_version, 1u);

  // A batch that leads elsewhere is a failure of the batch, not a version.
  core::Demonstrations elsewhere = MakeMotion(1, 4, 20, 150, Eigen::Vector2d(60.0, 60.0));
  const server::LearnOutcome rejected =
      server::Learn(head, elsewhere, name, config.MakeFitOptions(), config.MakeUpdateOptions());
  EXPECT_FALSE(rejected.version.has_value());
  EXPECT_THAT(rejected.failure, HasSubstr("update rejected the batch"));
  EXPECT_THAT(rejected.failure, HasSubstr("attractor"));
}

// ---- The scheduler: per skill in order, jobs after the batches, one worker per skill ----

TEST(Scheduler, RunsEachSkillOnOneWorkerAtATimeAndJobsAfterItsBatches) {
  std::mutex mu;
  std::condition_variable cv;
  std::vector<std::string> log;
  std::map<std::string, int> busy;
  int max_busy = 0;
  std::atomic<int> done{0};
  server::Scheduler::Hooks hooks;
  hooks.learn_queued = [&](const std::string& skill) {
    std::lock_guard lock(mu);
    max_busy = std::max(max_busy, ++busy[skill]);
    log.push_back("learn " + skill);
    --busy[skill];
    return true;
  };
  hooks.run_job = [&](const std::string& skill, server::SkillJob job) {
    {
      std::lock_guard lock(mu);
      log.push_back("job " + skill + " " + std::to_string(job.request.second));
    }
    ++done;
    cv.notify_all();
  };
  server::Scheduler s(2, hooks);
  s.Start();
  for (int i = 0; i < 3; ++i) {
    server::SkillJob job;
    job.request = {"test", static_cast<std::uint64_t>(i)};
    s.Wake("a");
    s.Enqueue("a", job);
  }
  {
    std::unique_lock lock(mu);
    ASSERT_TRUE(cv.wait_for(lock, std::chrono::seconds(30), [&] { return done.load() == 3; }));
  }
  s.Stop();
  s.Join();
  EXPECT_EQ(max_busy, 1);
  // Jobs ran in the order queued, each after a look at the skill's batches.
  std::vector<std::string> jobs;
  for (const std::string& l : log) {
    if (l.rfind("job", 0) == 0) jobs.push_back(l);
  }
  EXPECT_EQ(jobs, (std::vector<std::string>{"job a 0", "job a 1", "job a 2"}));
  EXPECT_EQ(log.front(), "learn a");
}

// ---- The daemon as a library in this process ----

TEST(InProcessDaemon, LearnsAPublishedVersionAndStopsCleanly) {
  UseLoopbackConfig();
  const dds_domainid_t domain = UniqueTestDomain();
  const std::string dir = MakeTempDir("inprocess");
  server::DaemonConfig config;
  config.data_dir = dir;
  config.domain = static_cast<int>(domain);
  config.daemon_id = "inprocess";
  config.log_level = "warn";
  {
    server::Daemon daemon(config);
    daemon.Start();
    Peer peer(domain);
    ASSERT_TRUE(peer.WaitForDaemon("inprocess"));
    auto models = peer.NewModelReader();
    auto msg = WireBatch("reach", MakeMotion(3, 5), 1);
    const auto ack = peer.Submit(msg.get());
    ASSERT_TRUE(ack.has_value());
    EXPECT_EQ(ack->status, attractor_msg_BATCH_STATUS_ACCEPTED) << ack->reason;
    const auto model = WaitForModel(peer.participant(), *models, "reach", 1);
    ASSERT_TRUE(model.has_value());
    EXPECT_TRUE(core::CheckStability(model->params).stable);
    // The library's own view agrees with what went over the wire.
    const server::DaemonCounters c = daemon.counters();
    EXPECT_EQ(c.batches_accepted, 1u);
    EXPECT_EQ(c.models_published, 1u);
    EXPECT_EQ(daemon.queue_depth(), 0u);
    const std::vector<server::VersionTiming> t = daemon.timings();
    ASSERT_EQ(t.size(), 1u);
    EXPECT_EQ(t[0].skill, "reach");
    EXPECT_EQ(t[0].version, 1);
    EXPECT_GT(t[0].learn_s, 0.0);
    // A rejected batch is counted and answered.
    auto bad = WireBatch("reach", MakeMotion(1, 6, 10, 150, Eigen::Vector2d(80.0, 80.0)), 2);
    const auto nack = peer.Submit(bad.get());
    ASSERT_TRUE(nack.has_value());
    EXPECT_EQ(nack->status, attractor_msg_BATCH_STATUS_REJECTED);
    EXPECT_EQ(daemon.counters().batches_rejected, 1u);
    daemon.Stop();
    daemon.Wait();
  }
  std::filesystem::remove_all(dir);
}

}  // namespace
}  // namespace attractor::testing
