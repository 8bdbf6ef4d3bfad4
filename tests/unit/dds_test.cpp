// Tests of the DDS layer (dds/): round trips over Cyclone on the loopback configuration,
// latching of models for late joiners, KEEP_LAST 1 per instance, the KEEP_ALL model reader,
// matched statuses, and error mapping.
// Each test process uses its own domain id so that parallel runs do not meet.

#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <unistd.h>

#include <chrono>
#include <cstdlib>
#include <map>
#include <memory>
#include <string>
#include <vector>

#include "attractor/dds/entity.hpp"
#include "attractor/dds/error.hpp"
#include "attractor/dds/qos.hpp"
#include "attractor/dds/sequence.hpp"
#include "attractor/dds/waitset.hpp"

namespace attractor::dds {
namespace {

using ::testing::ElementsAreArray;
using ::testing::HasSubstr;
using namespace std::chrono_literals;

constexpr auto kTimeout = 10s;

dds_domainid_t TestDomain() { return static_cast<dds_domainid_t>(getpid() % 200 + 20); }

class DdsTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    // Read by Cyclone when the first participant of a domain is created.
    ASSERT_EQ(setenv("CYCLONEDDS_URI", "file://" ATTRACTOR_DDS_LOOPBACK_CONFIG, 1), 0);
  }

  Participant participant_{TestDomain()};
};

std::vector<double> ToVector(const dds_sequence_double& seq) {
  auto span = AsSpan(seq);
  return {span.begin(), span.end()};
}

// Owns the memory a DemonstrationBatch borrows.
struct BatchData {
  std::string frame = "world";
  std::string skill = "reach";
  std::string robot = "robot-7";
  std::vector<double> time0 = {0.0, 0.1, 0.2};
  std::vector<double> pos0 = {1, 2, 3, 4, 5, 6};  // 3 x 2 row-major
  std::vector<double> vel0 = {10, 20, 30, 40, 50, 60};
  std::vector<double> time1 = {0.0, 0.5};
  std::vector<double> pos1 = {-1.5, 2.25, 1e-300, -7.0};  // 2 x 2, velocities derived
  std::vector<attractor_msg_Trajectory> trajectories;

  attractor_msg_DemonstrationBatch Message() {
    trajectories.clear();
    attractor_msg_Trajectory t0{};
    t0.id = 3;
    t0.time = BorrowSequence<dds_sequence_double>(time0);
    t0.positions = BorrowSequence<dds_sequence_double>(pos0);
    t0.velocities = BorrowSequence<dds_sequence_double>(vel0);
    attractor_msg_Trajectory t1{};
    t1.id = 9;
    t1.time = BorrowSequence<dds_sequence_double>(time1);
    t1.positions = BorrowSequence<dds_sequence_double>(pos1);
    trajectories = {t0, t1};

    attractor_msg_DemonstrationBatch msg{};
    msg.header.stamp.sec = 1700000000;
    msg.header.stamp.nanosec = 123456789;
    msg.header.frame_id = BorrowString(frame);
    msg.skill = BorrowString(skill);
    msg.robot = BorrowString(robot);
    msg.epoch = 0xFEEDFACECAFEULL;
    msg.sequence_number = 42;
    msg.dim = 2;
    msg.trajectories =
        BorrowSequence<dds_sequence_attractor_msg_Trajectory>(std::span(trajectories));
    return msg;
  }
};

// Owns the memory a Model borrows: M = 2, K = 1.
struct ModelData {
  std::string skill;
  std::string layout = "row-major";
  std::string frame = "base";
  std::string variant = "O1";
  std::string clustering = "pcgmm";
  std::vector<double> attractor = {0.5, -0.5};
  std::vector<double> priors = {1.0};
  std::vector<double> means = {1.0, 2.0};
  std::vector<double> covariances = {2.0, 0.5, 0.5, 1.0};
  std::vector<double> a = {-1.0, 0.2, -0.2, -3.0};
  std::vector<double> b = {0.6, -1.4};
  std::vector<double> p = {1.0, 0.0, 0.0, 1.0};
  double rmse = 0.25;

  attractor_msg_Model Message(std::uint64_t version) {
    attractor_msg_Model msg{};
    msg.header.frame_id = BorrowString(frame);
    msg.skill = BorrowString(skill);
    msg.version = version;
    msg.parent_version = version - 1;
    msg.created_at.sec = 1700000100;
    msg.layout = BorrowString(layout);
    msg.dim = 2;
    msg.num_components = 1;
    msg.attractor = BorrowSequence<dds_sequence_double>(attractor);
    msg.priors = BorrowSequence<dds_sequence_double>(priors);
    msg.means = BorrowSequence<dds_sequence_double>(means);
    msg.covariances = BorrowSequence<dds_sequence_double>(covariances);
    msg.A = BorrowSequence<dds_sequence_double>(a);
    msg.b = BorrowSequence<dds_sequence_double>(b);
    msg.lyapunov_type = attractor_msg_LYAPUNOV_TYPE_QLF;
    msg.P = BorrowSequence<dds_sequence_double>(p);
    msg.stability_margin = 1e-3;
    msg.variant = BorrowString(variant);
    msg.clustering = BorrowString(clustering);
    msg.seed = 17;
    msg.metrics.rmse = &rmse;  // the other optional metrics stay absent (null)
    msg.metrics.n_points = 1000;
    msg.metrics.n_demos = 4;
    return msg;
  }
};

TEST_F(DdsTest, BatchRoundTripsEveryField) {
  Topic<attractor_msg_DemonstrationBatch> topic(participant_);
  Reader<attractor_msg_DemonstrationBatch> reader(participant_, topic);
  Writer<attractor_msg_DemonstrationBatch> writer(participant_, topic);
  ASSERT_EQ(WaitForWriters(reader, 1, kTimeout), WaitOutcome::kTriggered);
  ASSERT_EQ(WaitForReaders(writer, 1, kTimeout), WaitOutcome::kTriggered);
  EXPECT_EQ(writer.MatchedReaders(), 1u);
  EXPECT_EQ(reader.MatchedWriters(), 1u);

  BatchData data;
  writer.Write(data.Message());
  ASSERT_EQ(WaitForData(participant_, reader, kTimeout), WaitOutcome::kTriggered);
  auto samples = reader.Take();
  ASSERT_EQ(samples.size(), 1u);
  ASSERT_TRUE(samples[0].valid_data());
  const auto& got = samples[0].data();
  EXPECT_EQ(got.header.stamp.sec, 1700000000);
  EXPECT_EQ(got.header.stamp.nanosec, 123456789u);
  EXPECT_EQ(AsStringView(got.header.frame_id), "world");
  EXPECT_EQ(AsStringView(got.skill), "reach");
  EXPECT_EQ(AsStringView(got.robot), "robot-7");
  EXPECT_EQ(got.epoch, 0xFEEDFACECAFEULL);
  EXPECT_EQ(got.sequence_number, 42u);
  EXPECT_EQ(got.dim, 2u);
  auto trajectories = AsSpan(got.trajectories);
  ASSERT_EQ(trajectories.size(), 2u);
  EXPECT_EQ(trajectories[0].id, 3);
  EXPECT_THAT(ToVector(trajectories[0].time), ElementsAreArray(data.time0));
  EXPECT_THAT(ToVector(trajectories[0].positions), ElementsAreArray(data.pos0));
  EXPECT_THAT(ToVector(trajectories[0].velocities), ElementsAreArray(data.vel0));
  EXPECT_EQ(trajectories[1].id, 9);
  EXPECT_THAT(ToVector(trajectories[1].time), ElementsAreArray(data.time1));
  EXPECT_THAT(ToVector(trajectories[1].positions), ElementsAreArray(data.pos1));
  EXPECT_TRUE(ToVector(trajectories[1].velocities).empty());

  // Taken means gone.
  EXPECT_TRUE(reader.Take().empty());
  EXPECT_EQ(WaitForData(participant_, reader, 0ms), WaitOutcome::kTimeout);
}

TEST_F(DdsTest, LateReaderReceivesModelWrittenBeforeItExisted) {
  Topic<attractor_msg_Model> topic(participant_);
  Writer<attractor_msg_Model> writer(participant_, topic);
  ModelData data;
  data.skill = "reach";
  writer.Write(data.Message(3));

  // The reader is created after the write: only TRANSIENT_LOCAL (latching) can deliver it.
  Reader<attractor_msg_Model> reader(participant_, topic);
  ASSERT_EQ(WaitForData(participant_, reader, kTimeout), WaitOutcome::kTriggered);
  auto samples = reader.Take();
  ASSERT_EQ(samples.size(), 1u);
  const auto& got = samples[0].data();
  EXPECT_EQ(AsStringView(got.skill), "reach");
  EXPECT_EQ(AsStringView(got.header.frame_id), "base");
  EXPECT_EQ(got.version, 3u);
  EXPECT_EQ(got.parent_version, 2u);
  EXPECT_EQ(got.created_at.sec, 1700000100);
  EXPECT_EQ(AsStringView(got.layout), "row-major");
  EXPECT_EQ(got.dim, 2u);
  EXPECT_EQ(got.num_components, 1u);
  EXPECT_THAT(ToVector(got.attractor), ElementsAreArray(data.attractor));
  EXPECT_THAT(ToVector(got.priors), ElementsAreArray(data.priors));
  EXPECT_THAT(ToVector(got.means), ElementsAreArray(data.means));
  EXPECT_THAT(ToVector(got.covariances), ElementsAreArray(data.covariances));
  EXPECT_THAT(ToVector(got.A), ElementsAreArray(data.a));
  EXPECT_THAT(ToVector(got.b), ElementsAreArray(data.b));
  EXPECT_EQ(got.lyapunov_type, attractor_msg_LYAPUNOV_TYPE_QLF);
  EXPECT_THAT(ToVector(got.P), ElementsAreArray(data.p));
  EXPECT_EQ(got.stability_margin, 1e-3);
  EXPECT_EQ(AsStringView(got.variant), "O1");
  EXPECT_EQ(AsStringView(got.clustering), "pcgmm");
  EXPECT_EQ(got.seed, 17u);
  ASSERT_NE(got.metrics.rmse, nullptr);
  EXPECT_EQ(*got.metrics.rmse, 0.25);
  EXPECT_EQ(got.metrics.e_dot, nullptr);
  EXPECT_EQ(got.metrics.dtwd, nullptr);
  EXPECT_EQ(got.metrics.n_points, 1000u);
  EXPECT_EQ(got.metrics.n_demos, 4u);
}

// Collects latched models until `skills` distinct skills were seen; returns skill -> versions.
std::map<std::string, std::vector<std::uint64_t>> CollectModels(
    const Participant& participant, const Reader<attractor_msg_Model>& reader, std::size_t skills) {
  std::map<std::string, std::vector<std::uint64_t>> seen;
  WaitSet waitset(participant);
  ReadCondition condition(reader);
  waitset.Attach(condition, 1);
  const auto deadline = std::chrono::steady_clock::now() + kTimeout;
  while (seen.size() < skills && std::chrono::steady_clock::now() < deadline) {
    if (waitset.Wait(deadline - std::chrono::steady_clock::now()).outcome ==
        WaitOutcome::kTimeout) {
      break;
    }
    for (auto& s : reader.Take()) {
      if (s.valid_data())
        seen[std::string(AsStringView(s.data().skill))].push_back(s.data().version);
    }
  }
  return seen;
}

TEST_F(DdsTest, KeepLastOnePerSkillLatchesOnlyTheNewestVersionOfEachSkill) {
  Topic<attractor_msg_Model> topic(participant_);
  Writer<attractor_msg_Model> writer(participant_, topic);
  ModelData reach;
  reach.skill = "reach";
  ModelData pour;
  pour.skill = "pour";
  writer.Write(reach.Message(1));
  writer.Write(reach.Message(2));
  writer.Write(pour.Message(5));

  // A reader that would keep up to 10 samples per instance: whatever it gets beyond one per
  // skill would come from the writer's history, which must hold only the newest.
  Qos deep = ModelQos();
  dds_qset_history(deep.get(), DDS_HISTORY_KEEP_LAST, 10);
  Reader<attractor_msg_Model> deep_reader(participant_, topic, deep);
  // And one with the profile itself.
  Reader<attractor_msg_Model> reader(participant_, topic);

  for (const auto* r : {&deep_reader, &reader}) {
    auto seen = CollectModels(participant_, *r, 2);
    ASSERT_EQ(seen.size(), 2u);
    EXPECT_THAT(seen["reach"], ElementsAreArray({2u}));
    EXPECT_THAT(seen["pour"], ElementsAreArray({5u}));
    // Nothing else is pending: an older version did not arrive late.
    EXPECT_TRUE(r->Take().empty());
  }
}

TEST_F(DdsTest, KeepAllModelReaderKeepsEveryVersionAfterTheLatchedOne) {
  Topic<attractor_msg_Model> topic(participant_);
  Writer<attractor_msg_Model> writer(participant_, topic);
  ModelData reach;
  reach.skill = "reach";
  writer.Write(reach.Message(1));
  writer.Write(reach.Message(2));

  // Late: only the newest version is latched for it. Then three versions in quick succession,
  // none taken in between: a KEEP_LAST 1 reader would keep only the last of them.
  Reader<attractor_msg_Model> reader(participant_, topic, ModelKeepAllQos());
  ASSERT_EQ(WaitForWriters(reader, 1, kTimeout), WaitOutcome::kTriggered);
  ASSERT_EQ(WaitForData(participant_, reader, kTimeout), WaitOutcome::kTriggered);
  writer.Write(reach.Message(3));
  writer.Write(reach.Message(4));
  writer.Write(reach.Message(5));

  std::vector<std::uint64_t> versions;
  WaitSet waitset(participant_);
  ReadCondition condition(reader);
  waitset.Attach(condition, 1);
  const auto deadline = std::chrono::steady_clock::now() + kTimeout;
  while ((versions.empty() || versions.back() < 5) &&
         waitset.Wait(deadline - std::chrono::steady_clock::now()).outcome ==
             WaitOutcome::kTriggered) {
    for (auto& s : reader.Take()) {
      if (s.valid_data()) versions.push_back(s.data().version);
    }
  }
  EXPECT_THAT(versions, ElementsAreArray({2u, 3u, 4u, 5u}));
}

TEST_F(DdsTest, MatchedStatusCountsPeersResetsOnReadAndWakesAWaitSet) {
  Topic<attractor_msg_BatchAck> topic(participant_);
  Writer<attractor_msg_BatchAck> writer(participant_, topic);
  writer.EnableMatchedStatus();
  WaitSet writer_waitset(participant_);
  writer_waitset.Attach(writer, 1);
  const MatchedStatus none = writer.PublicationMatched();
  EXPECT_EQ(none.total_count, 0u);
  EXPECT_EQ(none.current_count, 0u);
  EXPECT_EQ(writer_waitset.Wait(0ms).outcome, WaitOutcome::kTimeout);

  // A reader matches: the writer's waitset wakes, and the status says one new peer.
  auto reader = std::make_unique<Reader<attractor_msg_BatchAck>>(participant_, topic);
  const WaitResult matched = writer_waitset.Wait(kTimeout);
  ASSERT_EQ(matched.outcome, WaitOutcome::kTriggered);
  EXPECT_THAT(matched.triggered, ElementsAreArray({dds_attach_t{1}}));
  const MatchedStatus pub = writer.PublicationMatched();
  EXPECT_EQ(pub.total_count, 1u);
  EXPECT_EQ(pub.total_count_change, 1);
  EXPECT_EQ(pub.current_count, 1u);
  EXPECT_EQ(pub.current_count_change, 1);
  // Read means reset: no change any more, and the waitset no longer triggers.
  const MatchedStatus pub_again = writer.PublicationMatched();
  EXPECT_EQ(pub_again.current_count, 1u);
  EXPECT_EQ(pub_again.total_count_change, 0);
  EXPECT_EQ(pub_again.current_count_change, 0);
  EXPECT_EQ(writer_waitset.Wait(0ms).outcome, WaitOutcome::kTimeout);

  // The reader's side: a second writer matches, then goes.
  reader->EnableMatchedStatus();
  ASSERT_EQ(WaitForWriters(*reader, 1, kTimeout), WaitOutcome::kTriggered);
  EXPECT_EQ(reader->SubscriptionMatched().current_count, 1u);
  WaitSet reader_waitset(participant_);
  reader_waitset.Attach(*reader, 2);
  EXPECT_EQ(reader_waitset.Wait(0ms).outcome, WaitOutcome::kTimeout);
  auto second = std::make_unique<Writer<attractor_msg_BatchAck>>(participant_, topic);
  ASSERT_EQ(reader_waitset.Wait(kTimeout).outcome, WaitOutcome::kTriggered);
  const MatchedStatus sub = reader->SubscriptionMatched();
  EXPECT_EQ(sub.total_count, 2u);
  EXPECT_EQ(sub.total_count_change, 1);
  EXPECT_EQ(sub.current_count, 2u);
  EXPECT_EQ(sub.current_count_change, 1);
  second.reset();
  ASSERT_EQ(reader_waitset.Wait(kTimeout).outcome, WaitOutcome::kTriggered);
  const MatchedStatus sub_gone = reader->SubscriptionMatched();
  EXPECT_EQ(sub_gone.total_count, 2u);
  EXPECT_EQ(sub_gone.total_count_change, 0);
  EXPECT_EQ(sub_gone.current_count, 1u);
  EXPECT_EQ(sub_gone.current_count_change, -1);

  // The reader goes: the writer's waitset wakes again and the count drops.
  reader_waitset.Detach(*reader);
  reader.reset();
  ASSERT_EQ(writer_waitset.Wait(kTimeout).outcome, WaitOutcome::kTriggered);
  const MatchedStatus pub_gone = writer.PublicationMatched();
  EXPECT_EQ(pub_gone.total_count, 1u);
  EXPECT_EQ(pub_gone.current_count, 0u);
  EXPECT_EQ(pub_gone.current_count_change, -1);
}

TEST_F(DdsTest, ErrorCodeBecomesExceptionNamingTheCall) {
  try {
    Check(DDS_RETCODE_BAD_PARAMETER, "dds_write(attractor_models)");
    FAIL() << "Check did not throw";
  } catch (const DdsError& e) {
    EXPECT_EQ(e.code(), DDS_RETCODE_BAD_PARAMETER);
    EXPECT_THAT(e.what(), HasSubstr("dds_write(attractor_models)"));
    EXPECT_THAT(e.what(), HasSubstr(dds_strretcode(DDS_RETCODE_BAD_PARAMETER)));
    EXPECT_THAT(e.what(), HasSubstr("DDS_RETCODE -3"));
  }
  EXPECT_EQ(Check(7, "dds_take(x)"), 7);  // non-negative values pass through

  // A real failing call: a topic name Cyclone refuses.
  try {
    Topic<attractor_msg_Model> bad(participant_, "");
    FAIL() << "an empty topic name was accepted";
  } catch (const DdsError& e) {
    EXPECT_LT(e.code(), 0);
    EXPECT_THAT(e.what(), HasSubstr("dds_create_topic()"));
  }
}

TEST_F(DdsTest, UseAfterParticipantDeletionThrowsNamingTheCall) {
  auto participant = std::make_unique<Participant>(TestDomain());
  Topic<attractor_msg_BatchAck> topic(*participant);
  Writer<attractor_msg_BatchAck> writer(*participant, topic);
  participant.reset();  // deletes the writer's entity with it
  attractor_msg_BatchAck ack{};
  std::string empty;
  ack.header.frame_id = BorrowString(empty);
  ack.skill = BorrowString(empty);
  ack.robot = BorrowString(empty);
  ack.reason = BorrowString(empty);
  try {
    writer.Write(ack);
    FAIL() << "write on a deleted writer succeeded";
  } catch (const DdsError& e) {
    EXPECT_THAT(e.what(), HasSubstr("dds_write(attractor_batch_acks)"));
  }
  try {
    writer.PublicationMatched();
    FAIL() << "a matched status of a deleted writer was read";
  } catch (const DdsError& e) {
    EXPECT_THAT(e.what(), HasSubstr("dds_get_publication_matched_status(attractor_batch_acks)"));
  }
  try {
    writer.EnableMatchedStatus();
    FAIL() << "the status mask of a deleted writer was set";
  } catch (const DdsError& e) {
    EXPECT_THAT(e.what(), HasSubstr("dds_set_status_mask(attractor_batch_acks)"));
  }
}

TEST_F(DdsTest, MatchedStatusOfADeletedReaderThrowsNamingTheCall) {
  auto participant = std::make_unique<Participant>(TestDomain());
  Topic<attractor_msg_AdminReply> topic(*participant);
  Reader<attractor_msg_AdminReply> reader(*participant, topic);
  participant.reset();  // deletes the reader's entity with it
  try {
    reader.SubscriptionMatched();
    FAIL() << "a matched status of a deleted reader was read";
  } catch (const DdsError& e) {
    EXPECT_THAT(e.what(),
                HasSubstr("dds_get_subscription_matched_status(attractor_admin_replies)"));
  }
  try {
    reader.EnableMatchedStatus();
    FAIL() << "the status mask of a deleted reader was set";
  } catch (const DdsError& e) {
    EXPECT_THAT(e.what(), HasSubstr("dds_set_status_mask(attractor_admin_replies)"));
  }
}

TEST_F(DdsTest, GuardConditionWakesAWaitAndTimeoutIsAnOutcome) {
  WaitSet waitset(participant_);
  GuardCondition guard(participant_);
  waitset.Attach(guard, 42);
  EXPECT_EQ(waitset.Wait(1ms).outcome, WaitOutcome::kTimeout);
  guard.Trigger();
  const WaitResult result = waitset.Wait(kTimeout);
  EXPECT_EQ(result.outcome, WaitOutcome::kTriggered);
  EXPECT_THAT(result.triggered, ElementsAreArray({dds_attach_t{42}}));
  guard.Reset();
  EXPECT_EQ(waitset.Wait(0ms).outcome, WaitOutcome::kTimeout);
}

TEST(DdsQosTest, ProfilesMatchTheWireTable) {
  const auto durability = [](const Qos& q) {
    dds_durability_kind_t kind{};
    EXPECT_TRUE(dds_qget_durability(q.get(), &kind));
    return kind;
  };
  const auto history = [](const Qos& q) {
    dds_history_kind_t kind{};
    int32_t depth = 0;
    EXPECT_TRUE(dds_qget_history(q.get(), &kind, &depth));
    return std::pair(kind, depth);
  };
  const auto reliable = [](const Qos& q) {
    dds_reliability_kind_t kind{};
    dds_duration_t blocking = 0;
    EXPECT_TRUE(dds_qget_reliability(q.get(), &kind, &blocking));
    return kind == DDS_RELIABILITY_RELIABLE;
  };
  for (const Qos& q : {BatchQos(), BatchAckQos(), AdminRequestQos(), AdminReplyQos()}) {
    EXPECT_TRUE(reliable(q));
    EXPECT_EQ(durability(q), DDS_DURABILITY_VOLATILE);
    EXPECT_EQ(history(q).first, DDS_HISTORY_KEEP_ALL);
  }
  for (const Qos& q : {ModelQos(), StatusQos(), ModelKeepAllQos()}) {
    EXPECT_TRUE(reliable(q));
    EXPECT_EQ(durability(q), DDS_DURABILITY_TRANSIENT_LOCAL);
    dds_duration_t cleanup = 0;
    dds_history_kind_t kind{};
    int32_t depth = 0, samples = 0, instances = 0, per_instance = 0;
    ASSERT_TRUE(dds_qget_durability_service(q.get(), &cleanup, &kind, &depth, &samples, &instances,
                                            &per_instance));
    EXPECT_EQ(kind, DDS_HISTORY_KEEP_LAST);
    EXPECT_EQ(depth, 1);  // what late joiners get per instance
  }
  EXPECT_EQ(history(ModelQos()), std::pair(DDS_HISTORY_KEEP_LAST, int32_t{1}));
  EXPECT_EQ(history(StatusQos()), std::pair(DDS_HISTORY_KEEP_LAST, int32_t{1}));
  EXPECT_EQ(history(ModelKeepAllQos()).first, DDS_HISTORY_KEEP_ALL);  // the one difference
  for (const Qos& q : {ModelQos(), ModelKeepAllQos()}) {
    bool autodispose = true;
    ASSERT_TRUE(dds_qget_writer_data_lifecycle(q.get(), &autodispose));
    EXPECT_FALSE(autodispose);
  }
  EXPECT_EQ(TopicTraits<attractor_msg_Model>::kName, "attractor_models");
  EXPECT_EQ(TopicTraits<attractor_msg_DemonstrationBatch>::kName, "attractor_batches");
  EXPECT_EQ(kStatusTopic.find('/'), std::string_view::npos);
}

}  // namespace
}  // namespace attractor::dds
