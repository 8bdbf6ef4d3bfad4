// The daemon's parts on their own (the batch check, the learning step, the scheduler) and the
// daemon as a library constructed in this process (server::Daemon), over loopback DDS.
#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <atomic>
#include <condition_variable>
#include <filesystem>
#include <mutex>
#include <nlohmann/json.hpp>

#include "attractor/server/daemon.hpp"
#include "batch_check.hpp"
#include "daemon_peer.hpp"
#include "learner.hpp"
#include "learning.hpp"
#include "publisher.hpp"
#include "registry.hpp"
#include "scheduler.hpp"
#include "small_fs.hpp"
#include "versions.hpp"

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
  EXPECT_THAT(*v.rejection, HasSubstr("from skill \"reach\"'s attractor: must be within"));
  EXPECT_THAT(*v.rejection, HasSubstr("learning.attractor_tolerance = 0.02"));
  // The robot hears its own batch's numbers only; the skill's attractor is for the log.
  EXPECT_THAT(*v.rejection, Not(HasSubstr("30")));
  EXPECT_THAT(v.detail, HasSubstr("the skill's attractor is (30, 30)"));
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

// Finite but extreme batches that the learner is certain to fail on are refused at ingest with
// the field and the rule (they were acknowledged ACCEPTED and then failed in learning).
TEST(BatchCheck, RejectsWhatTheLearnerIsCertainToFailOn) {
  const auto check = [](const std::function<void(core::Trajectory&)>& edit) {
    std::vector<core::Trajectory> t = MakeMotion(2, 1).trajectories();
    edit(t[1]);
    const auto msg = WireBatch("reach", core::Demonstrations(t), 1);
    return CheckBatch(msg.get(), Limits(), "reach", SkillFacts{}, 0.02).rejection;
  };
  const auto huge_position = check([](core::Trajectory& t) { t.position(1, 4) = 3e300; });
  ASSERT_TRUE(huge_position.has_value());
  EXPECT_THAT(*huge_position,
              HasSubstr("trajectory 1 (id 1): position(1, 4) = 3e+300: must be at most 1e+20 in "
                        "magnitude"));
  const auto one_point = check([](core::Trajectory& t) { t.position(0, 0) = 1e308; });
  ASSERT_TRUE(one_point.has_value());
  EXPECT_THAT(*one_point, HasSubstr("position(0, 0) = 1e+308"));
  const auto fast = check([](core::Trajectory& t) { t.velocity.setConstant(-2e300); });
  ASSERT_TRUE(fast.has_value());
  EXPECT_THAT(*fast, HasSubstr("velocity(0, 0) = -2e+300: must be at most 1e+20"));
  const auto late = check([](core::Trajectory& t) {
    t.time = Eigen::VectorXd::LinSpaced(t.time.size(), 1e300, 2e300);
  });
  ASSERT_TRUE(late.has_value());
  EXPECT_THAT(*late, HasSubstr("time(0) = 1e+300: must be at most 1e+12 s in magnitude"));
  // Scaled down to nothing: an extent the learner cannot resolve.
  const auto nothing = [] {
    std::vector<core::Trajectory> t = MakeMotion(2, 1).trajectories();
    for (core::Trajectory& one : t) {
      one.position *= 1e-300;
      one.velocity *= 1e-300;
    }
    const auto msg = WireBatch("reach", core::Demonstrations(t), 1);
    return CheckBatch(msg.get(), Limits(), "reach", SkillFacts{}, 0.02).rejection;
  }();
  ASSERT_TRUE(nothing.has_value());
  EXPECT_THAT(*nothing, HasSubstr("positions: extent"));
  EXPECT_THAT(*nothing, HasSubstr("must be at least 1e-20"));
  // Far from the origin, moving in the last digits only.
  const auto far = [] {
    std::vector<core::Trajectory> t = MakeMotion(1, 1).trajectories();
    t[0].position = (t[0].position * 1e-9).array() + 1e10;
    const auto msg = WireBatch("reach", core::Demonstrations(t), 1);
    return CheckBatch(msg.get(), Limits(), "reach", SkillFacts{}, 0.02).rejection;
  }();
  ASSERT_TRUE(far.has_value());
  EXPECT_THAT(*far, HasSubstr("of the largest |position|"));
  // At the edges of the range, a batch is accepted.
  std::vector<core::Trajectory> edge = MakeMotion(2, 1).trajectories();
  for (core::Trajectory& one : edge) {
    one.position *= 1e17;
    one.velocity *= 1e17;
  }
  const auto edge_msg = WireBatch("reach", core::Demonstrations(edge), 1);
  EXPECT_FALSE(
      CheckBatch(edge_msg.get(), Limits(), "reach", SkillFacts{}, 0.02).rejection.has_value());
}

// ---- The learning step: one function for first fits, updates and refits ----

TEST(Learn, FitsWithoutAHeadAndUpdatesWithOne) {
  server::DaemonConfig config;
  server::VersionName name{"reach", 1, std::nullopt, "", ""};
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
  // The registry's record: what it was learned with, and its training metrics.
  const nlohmann::json p1 = nlohmann::json::parse(first.version->parameters);
  EXPECT_EQ(p1["source"], "fit");
  EXPECT_EQ(p1["variant"], "o1");
  EXPECT_EQ(p1["options"]["clustering"]["data_budget"]["max_points"],
            config.MakeFitOptions().clustering.budget.max_points);
  EXPECT_DOUBLE_EQ(p1["stability_margin"].get<double>(), model.params.stability_margin);
  const nlohmann::json m1 = nlohmann::json::parse(first.version->metrics);
  ASSERT_TRUE(model.metadata.metrics.e_dot.has_value());
  EXPECT_DOUBLE_EQ(m1["e_dot"].get<double>(), *model.metadata.metrics.e_dot);

  server::Head head{1, core::ParseLearnerState(*first.version->learner_state)};
  name = server::VersionName{"reach", 2, 1, "", ""};
  const server::LearnOutcome second = server::Learn(
      head, MakeMotion(1, 3, 10), name, config.MakeFitOptions(), config.MakeUpdateOptions());
  ASSERT_TRUE(second.version.has_value()) << second.failure;
  EXPECT_EQ(second.version->parent_version, std::optional<std::int64_t>(1));
  EXPECT_EQ(core::ParseModel(second.version->payload).metadata.parent_version, 1u);
  const nlohmann::json p2 = nlohmann::json::parse(second.version->parameters);
  EXPECT_EQ(p2["source"], "update");
  EXPECT_EQ(p2["options"]["merge"]["tau"], config.MakeUpdateOptions().tau);
  // An update's metrics: the new model on the batch it learned, at the first fit's tolerance.
  const nlohmann::json m2 = nlohmann::json::parse(second.version->metrics);
  EXPECT_TRUE(m2["e_dot"].is_number()) << m2.dump();
  EXPECT_EQ(m2["converged_fraction"], 1.0) << m2.dump();
  EXPECT_EQ(m2["tolerance"], m1["tolerance"]) << m2.dump();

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
    return server::LearnProgress::kDone;
  };
  hooks.run_job = [&](const std::string& skill, server::SkillJob job) {
    {
      std::lock_guard lock(mu);
      log.push_back("job " + skill + " " + std::to_string(job.request.id));
    }
    ++done;
    cv.notify_all();
  };
  server::Scheduler s(2, hooks);
  s.Start();
  for (int i = 0; i < 3; ++i) {
    server::SkillJob job;
    job.request = {"test", "test", static_cast<std::uint64_t>(i)};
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

TEST(Scheduler, RetriesATransientFailureAfterABackoffByItself) {
  std::mutex mu;
  std::condition_variable cv;
  int calls = 0;
  server::Scheduler::Hooks hooks;
  hooks.learn_queued = [&](const std::string&) {
    std::lock_guard lock(mu);
    ++calls;
    cv.notify_all();
    return calls < 4 ? server::LearnProgress::kRetryLater : server::LearnProgress::kDone;
  };
  hooks.run_job = [](const std::string&, server::SkillJob) {};
  server::Scheduler s(
      1, hooks, server::RetryPolicy{std::chrono::milliseconds(1), std::chrono::milliseconds(4)});
  s.Start();
  s.Wake("a");  // one wake; the three retries come from the backoff alone
  {
    std::unique_lock lock(mu);
    ASSERT_TRUE(cv.wait_for(lock, std::chrono::seconds(30), [&] { return calls == 4; }));
  }
  s.Stop();
  s.Join();
  EXPECT_EQ(calls, 4);
  EXPECT_EQ(s.retrying(), 0u);
}

// ---- Learning: backlogs as one version, bad batches alone, transient failures retried ----

// The learning part with its store, registry, version writer and publisher, in this process.
class LearningParts {
 public:
  explicit LearningParts(const std::filesystem::path& store_path, server::DaemonConfig config = {})
      : config_(std::move(config)),
        store_(server::Store::Open(store_path)),
        participant_((UseLoopbackConfig(), UniqueTestDomain())),
        topic_(participant_),
        registry_(signal_),
        publisher_(store_, participant_, topic_, registry_),
        versions_(store_, registry_, publisher_),
        ack_topic_(participant_),
        ack_writer_(participant_, ack_topic_,
                    [](std::string_view robot) { return dds::AckQos(robot); }),
        acks_(ack_writer_),
        learning_(config_, store_, registry_, versions_, acks_, core::StopToken()) {}

  void Insert(const std::string& skill, const core::Demonstrations& demos, int sequence) {
    core::DemonstrationBatch batch;
    batch.skill = skill;
    batch.id = core::BatchId{"robot-1", 7, static_cast<std::uint64_t>(sequence)};
    batch.demonstrations = demos;
    ASSERT_EQ(
        store_.InsertBatch(skill, {"robot-1", 7, sequence}, core::SerializeDemonstrations(batch))
            .outcome,
        server::InsertOutcome::kInserted);
    registry_.SetQueued(skill, registry_.QueueDepth(skill) + 1);
  }
  /// Sequence number -> (status, version) of every batch of the skill.
  std::map<std::int64_t, std::pair<server::BatchStatus, std::int64_t>> Batches(
      const std::string& skill) {
    std::map<std::int64_t, std::pair<server::BatchStatus, std::int64_t>> out;
    for (const server::BatchRecord& b : store_.ListBatches(skill)) {
      out[b.key.sequence] = {b.status, b.model_version.value_or(0)};
    }
    return out;
  }

  server::Store& store() { return store_; }
  server::Learning& learning() { return learning_; }
  server::SkillRegistry& registry() { return registry_; }

 private:
  server::DaemonConfig config_;
  server::Store store_;
  dds::Participant participant_;
  dds::Topic<attractor_msg_Model> topic_;
  server::StatusSignal signal_;
  server::SkillRegistry registry_;
  server::Publisher publisher_;
  server::VersionWriter versions_;
  dds::Topic<attractor_msg_BatchAck> ack_topic_;
  // Follow-ups go to robot-1's partition, read by nobody here.
  dds::PartitionedWriter<attractor_msg_BatchAck> ack_writer_;
  server::Acknowledger acks_;
  server::Learning learning_;
};

TEST(Learning, ABacklogBecomesOneVersionAndABadBatchFailsAlone) {
  const std::string dir = MakeTempDir("learning_backlog");
  LearningParts parts(std::filesystem::path(dir) / "store.db");
  parts.Insert("reach", MakeMotion(3, 1), 1);
  ASSERT_EQ(parts.learning().LearnQueued("reach"), server::LearnProgress::kDone);
  ASSERT_EQ(parts.store().ListVersions("reach").size(), 1u);

  // Four queued batches: one update, one version, all four learned by it.
  for (int i = 2; i <= 5; ++i) parts.Insert("reach", MakeMotion(1, 10 + i, 10), i);
  ASSERT_EQ(parts.learning().LearnQueued("reach"), server::LearnProgress::kDone);
  const std::vector<server::ModelVersionInfo> versions = parts.store().ListVersions("reach");
  ASSERT_EQ(versions.size(), 2u);
  EXPECT_EQ(versions[1].status, server::VersionStatus::kOk);
  for (int i = 2; i <= 5; ++i) {
    EXPECT_EQ(parts.Batches("reach")[i],
              std::make_pair(server::BatchStatus::kLearned, std::int64_t{2}))
        << "batch " << i;
  }
  EXPECT_EQ(parts.registry().QueueDepth("reach"), 0u);
  const std::optional<server::ModelVersion> v2 = parts.store().GetVersion("reach", 2);
  EXPECT_THAT(core::ParseModel(v2->payload).metadata.notes, HasSubstr("4 batches"));

  // good, bad (another attractor), good: the bad one fails alone, the good ones are learned.
  parts.Insert("reach", MakeMotion(1, 20, 10), 6);
  parts.Insert("reach", MakeMotion(1, 21, 20, 150, Eigen::Vector2d(60.0, 60.0)), 7);
  parts.Insert("reach", MakeMotion(1, 22, 30), 8);
  ASSERT_EQ(parts.learning().LearnQueued("reach"), server::LearnProgress::kDone);
  auto batches = parts.Batches("reach");
  EXPECT_EQ(batches[6].first, server::BatchStatus::kLearned);
  EXPECT_EQ(batches[7].first, server::BatchStatus::kFailed);
  EXPECT_EQ(batches[8].first, server::BatchStatus::kLearned);
  EXPECT_EQ(parts.store().Counts("reach").batches_queued, 0);
  EXPECT_EQ(parts.registry().QueueDepth("reach"), 0u);
  std::filesystem::remove_all(dir);
}

TEST(Learning, AJobOverItsTimeBudgetFailsWithTheReason) {
  const std::string dir = MakeTempDir("learning_budget");
  server::DaemonConfig config;
  config.learning.max_learn_s = 1e-6;
  LearningParts parts(std::filesystem::path(dir) / "store.db", config);
  parts.Insert("reach", MakeMotion(3, 1), 1);
  ASSERT_EQ(parts.learning().LearnQueued("reach"), server::LearnProgress::kDone);
  const std::vector<server::BatchRecord> batches = parts.store().ListBatches("reach");
  ASSERT_EQ(batches.size(), 1u);
  EXPECT_EQ(batches[0].status, server::BatchStatus::kFailed);
  EXPECT_THAT(batches[0].error, HasSubstr("time budget of 1e-06 s exceeded"));
  std::filesystem::remove_all(dir);
}

TEST(Learning, AFullDiskLeavesTheBatchQueuedAndLearningResumesWhenSpaceIsBack) {
  std::string why;
  const auto small = SmallFilesystem::Make(4 << 20, &why);
  if (!small) GTEST_SKIP() << "cannot make a small filesystem: " << why;
  LearningParts parts(small->dir() / "store.db");
  parts.Insert("reach", MakeMotion(3, 1), 1);
  ASSERT_GT(small->Fill(), 0u);
  EXPECT_EQ(parts.learning().LearnQueued("reach"), server::LearnProgress::kRetryLater);
  EXPECT_EQ(parts.store().Counts("reach").batches_queued, 1);
  EXPECT_EQ(parts.store().Counts("reach").batches_failed, 0);
  EXPECT_TRUE(parts.store().ListVersions("reach").empty());
  EXPECT_THAT(parts.registry().condition(), HasSubstr("storage: learning reach"));
  EXPECT_EQ(parts.registry().QueueDepth("reach"), 1u);
  // Still full: still queued, never failed.
  EXPECT_EQ(parts.learning().LearnQueued("reach"), server::LearnProgress::kRetryLater);
  EXPECT_EQ(parts.store().Counts("reach").batches_failed, 0);

  small->Free();
  EXPECT_EQ(parts.learning().LearnQueued("reach"), server::LearnProgress::kDone);
  EXPECT_EQ(parts.Batches("reach")[1],
            std::make_pair(server::BatchStatus::kLearned, std::int64_t{1}));
  EXPECT_EQ(parts.registry().condition(), "");
  EXPECT_EQ(parts.registry().QueueDepth("reach"), 0u);
}

// ---- The daemon as a library in this process ----

// The configuration of an in-process daemon `id` with its store in `dir`, on a fresh domain
// over the loopback Cyclone configuration.
server::DaemonConfig InProcessConfig(const std::string& id, const std::filesystem::path& dir) {
  UseLoopbackConfig();
  server::DaemonConfig config;
  config.data_dir = dir;
  config.domain = static_cast<int>(UniqueTestDomain());
  config.daemon_id = id;
  config.log_level = "warn";
  return config;
}

TEST(InProcessDaemon, LearnsAPublishedVersionAndStopsCleanly) {
  const std::string dir = MakeTempDir("inprocess");
  const server::DaemonConfig config = InProcessConfig("inprocess", dir);
  const auto domain = static_cast<dds_domainid_t>(config.domain);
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

// A full disk at ingest: the robot hears UNAVAILABLE with the reason (not silence), status shows
// the condition, and the same batch re-sent once there is space is accepted and learned. The
// same id with other content is a conflict; the first content is kept.
TEST(InProcessDaemon, AFullDiskAnswersUnavailableAndOtherContentUnderAnIdIsAConflict) {
  std::string why;
  const auto small = SmallFilesystem::Make(8 << 20, &why);
  if (!small) GTEST_SKIP() << "cannot make a small filesystem: " << why;
  const server::DaemonConfig config = InProcessConfig("fulldisk", small->dir());
  const auto domain = static_cast<dds_domainid_t>(config.domain);
  server::Daemon daemon(config);
  daemon.Start();
  Peer peer(domain);
  ASSERT_TRUE(peer.WaitForDaemon("fulldisk"));
  auto models = peer.NewModelReader();
  auto first = WireBatch("reach", MakeMotion(3, 5), 1);
  ASSERT_EQ(peer.Submit(first.get())->status, attractor_msg_BATCH_STATUS_ACCEPTED);
  ASSERT_TRUE(WaitForModel(peer.participant(), *models, "reach", 1).has_value());

  // Same id, other content: rejected as a conflict, and the stored batch is unchanged.
  auto other = WireBatch("reach", MakeMotion(3, 6), 1);
  const auto conflict = peer.Submit(other.get());
  ASSERT_TRUE(conflict.has_value());
  EXPECT_EQ(conflict->status, attractor_msg_BATCH_STATUS_REJECTED);
  EXPECT_THAT(conflict->reason, HasSubstr("batch robot-1/7/1 already stored with other content"));
  EXPECT_EQ(peer.Submit(first.get())->status, attractor_msg_BATCH_STATUS_DUPLICATE);

  ASSERT_GT(small->Fill(), 0u);
  auto second = WireBatch("reach", MakeMotion(2, 7, 10), 2);
  const auto unavailable = peer.Submit(second.get());
  ASSERT_TRUE(unavailable.has_value());
  EXPECT_EQ(unavailable->status, attractor_msg_BATCH_STATUS_UNAVAILABLE);
  EXPECT_THAT(unavailable->reason, HasSubstr("not stored, re-send later"));
  EXPECT_THAT(unavailable->reason, HasSubstr("full"));
  EXPECT_GE(daemon.counters().batches_unavailable, 1u);
  const auto status = peer.Admin(attractor_msg_ADMIN_VERB_STATUS);
  ASSERT_TRUE(status.has_value());
  EXPECT_THAT(status->payload.value("condition", ""), HasSubstr("storage: cannot store batches"));
  EXPECT_TRUE(status->payload["condition_since"].is_string()) << status->payload.dump();

  small->Free();
  const auto accepted = peer.Submit(second.get());
  ASSERT_TRUE(accepted.has_value());
  EXPECT_EQ(accepted->status, attractor_msg_BATCH_STATUS_ACCEPTED) << accepted->reason;
  ASSERT_TRUE(WaitForModel(peer.participant(), *models, "reach", 2).has_value());
  const auto after = peer.Admin(attractor_msg_ADMIN_VERB_STATUS);
  ASSERT_TRUE(after.has_value());
  EXPECT_EQ(after->payload.value("condition", "?"), "");
  EXPECT_EQ(after->payload.value("batches_accepted", 0), 2);
  daemon.Stop();
  daemon.Wait();
}

// Stopping the daemon while it learns a large batch: learning stops within a unit of work (the
// batch takes seconds to learn), the daemon is down well within a second or two, and the batch
// is still queued for the next start (neither learned nor failed).
TEST(InProcessDaemon, StopDuringLearningIsPromptAndLosesNothing) {
  const std::string dir = MakeTempDir("stoplearning");
  const server::DaemonConfig config = InProcessConfig("stoplearning", dir);
  const auto domain = static_cast<dds_domainid_t>(config.domain);
  {
    server::Daemon daemon(config);
    daemon.Start();
    Peer peer(domain);
    ASSERT_TRUE(peer.WaitForDaemon("stoplearning"));
    auto big = WireBatch("reach", MakeMotion(4, 9, 0, 250000), 1);  // 1,000,000 samples
    const auto ack = peer.Submit(big.get(), std::chrono::milliseconds(120000));
    ASSERT_TRUE(ack.has_value());
    ASSERT_EQ(ack->status, attractor_msg_BATCH_STATUS_ACCEPTED) << ack->reason;
    ASSERT_TRUE(peer.WaitForLearning("reach"));  // status: the job runs
    const auto t0 = std::chrono::steady_clock::now();
    daemon.Stop();
    daemon.Wait();
    const double stop_s =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    EXPECT_LT(stop_s, 1.5) << "the daemon took " << stop_s << " s to stop";
  }
  server::Store store = server::Store::Open(config.store_path());
  const std::vector<server::BatchRecord> batches = store.ListBatches("reach");
  ASSERT_EQ(batches.size(), 1u);
  EXPECT_EQ(batches[0].status, server::BatchStatus::kQueued) << batches[0].error;
  EXPECT_TRUE(store.ListVersions("reach").empty());
  std::filesystem::remove_all(dir);
}

// A skill whose stored version cannot be read is quarantined at start; the others serve.
TEST(InProcessDaemon, AnUnreadableSkillIsQuarantinedAndTheOthersServe) {
  const std::string dir = MakeTempDir("quarantine");
  const server::DaemonConfig config = InProcessConfig("quarantine", dir);
  const auto domain = static_cast<dds_domainid_t>(config.domain);
  {
    // A good skill and one whose version record holds garbage.
    server::Store store = server::Store::Open(config.store_path());
    const server::LearnOutcome good =
        server::Learn(std::nullopt, MakeMotion(3, 2), server::VersionName{"good", 1, {}, "", ""},
                      config.MakeFitOptions(), config.MakeUpdateOptions());
    ASSERT_TRUE(good.version.has_value()) << good.failure;
    store.AddModelVersion("good", *good.version);
    server::NewModelVersion garbage;
    garbage.k = 3;
    garbage.stable = true;
    garbage.payload = "this is not a model";
    store.AddModelVersion("broken", garbage);
  }
  server::Daemon daemon(config);
  daemon.Start();
  Peer peer(domain);
  ASSERT_TRUE(peer.WaitForDaemon("quarantine"));
  auto models = peer.NewModelReader();
  EXPECT_TRUE(WaitForModel(peer.participant(), *models, "good", 1).has_value());
  const auto skills = peer.Admin(attractor_msg_ADMIN_VERB_LIST_SKILLS);
  ASSERT_TRUE(skills.has_value());
  ASSERT_EQ(skills->payload["skills"].size(), 2u) << skills->payload.dump();
  EXPECT_EQ(skills->message, "2 skill(s)");
  EXPECT_EQ(skills->payload["skills"][0]["skill"], "broken");
  EXPECT_THAT(skills->payload["skills"][0].value("quarantined", ""),
              HasSubstr("its stored state cannot be read"));
  EXPECT_EQ(skills->payload["skills"][1].value("quarantined", "?"), "");
  const auto status = peer.Admin(attractor_msg_ADMIN_VERB_STATUS);
  ASSERT_TRUE(status.has_value());
  EXPECT_THAT(status->payload["skills"][0].value("quarantined", ""), HasSubstr("cannot be read"));
  // Batches of the quarantined skill are not taken (and not lost: the robot keeps them).
  auto batch = WireBatch("broken", MakeMotion(1, 3), 1);
  const auto ack = peer.Submit(batch.get());
  ASSERT_TRUE(ack.has_value());
  EXPECT_EQ(ack->status, attractor_msg_BATCH_STATUS_UNAVAILABLE);
  EXPECT_THAT(ack->reason, HasSubstr("quarantined"));
  // Deleting the skill lifts the quarantine; its batches are taken again.
  const auto deleted = peer.Admin(attractor_msg_ADMIN_VERB_DELETE, "broken");
  ASSERT_TRUE(deleted.has_value());
  EXPECT_EQ(deleted->status, attractor_msg_ADMIN_STATUS_OK) << deleted->message;
  EXPECT_EQ(peer.Submit(batch.get())->status, attractor_msg_BATCH_STATUS_ACCEPTED);
  EXPECT_TRUE(WaitForModel(peer.participant(), *models, "broken", 1).has_value());
  daemon.Stop();
  daemon.Wait();
  std::filesystem::remove_all(dir);
}

}  // namespace
}  // namespace attractor::testing
