// ROS 2 bags as demonstrations: every storage and compression the reader takes, written here
// from the published formats (tests/support/bag_writer.hpp), read to the same samples; noisy
// recordings learned to the model of the clean motion; every refusal with where and why.
#include "attractor/bag/bag.hpp"

#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <unistd.h>

#include <cmath>
#include <filesystem>
#include <random>
#include <string>
#include <vector>

#include "attractor/learning/metrics.hpp"
#include "attractor/learning/pipeline.hpp"
#include "attractor/model/error.hpp"
#include "attractor/model/lpvds.hpp"
#include "bag_writer.hpp"

namespace attractor {
namespace {

using core::BagOptions;
using core::DataError;
using core::Demonstrations;
using core::InvalidArgument;
using core::LoadBag;
using testing::BagMessage;
using ::testing::HasSubstr;

// A 3-D motion to the origin: a turning, descending arc of 3 s, sampled at `rate` Hz, in metres
// (about 0.4 m across), demo `d` a little different from the others.
struct Motion {
  std::vector<double> t;
  std::vector<std::array<double, 3>> x;
};

Motion MakeArc(int d, double rate, double start = 0.0) {
  Motion m;
  const int n = static_cast<int>(3.0 * rate) + 1;
  for (int i = 0; i < n; ++i) {
    const double s = static_cast<double>(i) / (n - 1);
    const double angle = (1.0 - s) * (2.6 + 0.08 * d);
    const double radius = 0.3 * std::pow(1.0 - s, 1.2) * (1.0 + 0.04 * d);
    m.t.push_back(start + 3.0 * s);
    m.x.push_back(
        {radius * std::cos(angle), radius * std::sin(angle), 0.1 * (1.0 - s) * (1 + 0.1 * d)});
  }
  return m;
}

std::vector<BagMessage> PoseMessages(const std::vector<Motion>& demos, double noise,
                                     std::uint32_t seed, const std::string& topic = "/ee_pose") {
  std::mt19937 rng(seed);
  std::normal_distribution<double> gauss(0.0, noise);
  std::vector<BagMessage> out;
  for (const Motion& m : demos) {
    for (std::size_t i = 0; i < m.t.size(); ++i) {
      const auto& p = m.x[i];
      out.push_back({topic, "geometry_msgs/msg/PoseStamped",
                     static_cast<std::int64_t>((1.7e9 + m.t[i]) * 1e9),
                     testing::PoseStamped(1.7e9 + m.t[i], "base_link", p[0] + gauss(rng),
                                          p[1] + gauss(rng), p[2] + gauss(rng))});
    }
  }
  return out;
}

class BagTest : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = (std::filesystem::temp_directory_path() /
            ("attractor-bag-" + std::to_string(::getpid()) + "-" +
             ::testing::UnitTest::GetInstance()->current_test_info()->name()))
               .string();
    std::filesystem::remove_all(dir_);
    std::filesystem::create_directories(dir_);
  }
  void TearDown() override { std::filesystem::remove_all(dir_); }
  std::string Path(const std::string& name) const { return dir_ + "/" + name; }
  std::string dir_;
};

TEST_F(BagTest, EveryStorageAndCompressionReadsTheSameSamples) {
  const std::vector<BagMessage> msgs = PoseMessages({MakeArc(0, 100.0)}, 0.0, 1);
  testing::WriteSqliteBag(Path("a.db3"), msgs);
  testing::WriteFile(Path("b.mcap"), testing::McapWriter::Write(msgs, ""));
  testing::WriteFile(Path("c.mcap"), testing::McapWriter::Write(msgs, "zstd", 70));
  testing::WriteFile(Path("d.mcap"), testing::McapWriter::Write(msgs, "lz4", 70));
  std::filesystem::create_directory(Path("folder"));
  testing::WriteFile(Path("folder/rec_0.mcap"), testing::McapWriter::Write(msgs, "zstd"));
  testing::WriteMetadata(Path("folder"), "mcap", "rec_0.mcap");
  std::filesystem::create_directory(Path("sqlfolder"));
  testing::WriteSqliteBag(Path("sqlfolder/rec_0.db3"), msgs);
  testing::WriteMetadata(Path("sqlfolder"), "sqlite3", "rec_0.db3");

  const Demonstrations ref = LoadBag(Path("a.db3"));
  ASSERT_EQ(ref.size(), 1u);
  const core::Trajectory& t = ref.trajectories()[0];
  EXPECT_EQ(t.position.rows(), 3);
  EXPECT_EQ(t.time.size(), 301);
  EXPECT_NEAR(t.time(0), 0.0, 1e-12);  // times from the stamps, from the demonstration's start
  EXPECT_NEAR(t.time(300), 3.0, 1e-6);
  const Motion arc = MakeArc(0, 100.0);
  EXPECT_DOUBLE_EQ(t.position(0, 10), arc.x[10][0]);
  EXPECT_DOUBLE_EQ(t.position(2, 10), arc.x[10][2]);
  for (const char* name : {"b.mcap", "c.mcap", "d.mcap", "folder", "sqlfolder"}) {
    const Demonstrations d = LoadBag(Path(name));
    ASSERT_EQ(d.size(), 1u) << name;
    EXPECT_EQ(d.trajectories()[0].position, t.position) << name;
    EXPECT_EQ(d.trajectories()[0].time, t.time) << name;
  }
  EXPECT_TRUE(core::IsBagPath(Path("folder")));
  EXPECT_TRUE(core::IsBagPath(Path("a.db3")));
  EXPECT_FALSE(core::IsBagPath(Path("x.csv")));

  const core::BagInfo info = core::ReadBagInfo(Path("c.mcap"));
  EXPECT_EQ(info.storage, "mcap");
  ASSERT_EQ(info.topics.size(), 1u);
  EXPECT_EQ(info.topics[0].name, "/ee_pose");
  EXPECT_EQ(info.topics[0].type, "geometry_msgs/msg/PoseStamped");
  EXPECT_EQ(info.topics[0].messages, 301);
  EXPECT_TRUE(info.topics[0].supported);
  EXPECT_NEAR(info.duration_s, 3.0, 1e-6);
  EXPECT_EQ(core::ReadBagInfo(Path("sqlfolder")).storage, "sqlite3");
}

TEST_F(BagTest, ANoisyRecordingLearnsTheModelOfTheCleanMotion) {
  // Three demonstrations in one bag at 500 Hz, 2 s apart, with 1 mm of noise on 0.4 m; cut by
  // --split-gap, velocities by the smoothing differentiator.
  std::vector<Motion> demos;
  std::vector<core::Trajectory> clean;
  for (int d = 0; d < 3; ++d) {
    demos.push_back(MakeArc(d, 500.0, 5.0 * d));
    const Motion& m = demos.back();
    core::Trajectory t;
    t.id = d;
    const auto n = static_cast<Eigen::Index>(m.t.size());
    t.time.resize(n);
    t.position.resize(3, n);
    for (Eigen::Index i = 0; i < n; ++i) {
      t.time(i) = m.t[static_cast<std::size_t>(i)] - m.t[0];
      for (int k = 0; k < 3; ++k)
        t.position(k, i) = m.x[static_cast<std::size_t>(i)][static_cast<std::size_t>(k)];
    }
    t.velocity = core::DeriveVelocities(t.position, t.time);
    clean.push_back(t);
  }
  const Demonstrations truth(clean);
  testing::WriteFile(Path("noisy.mcap"),
                     testing::McapWriter::Write(PoseMessages(demos, 0.001, 7), "zstd", 500));
  BagOptions o;
  o.split_gap = 1.0;
  const Demonstrations bag = LoadBag(Path("noisy.mcap"), o);
  ASSERT_EQ(bag.size(), 3u);

  // The smoothed velocities are close to the clean ones; finite differences of the noise are not.
  BagOptions raw = o;
  raw.smoothing_window = 0.0;
  const Demonstrations unsmoothed = LoadBag(Path("noisy.mcap"), raw);
  const double smooth_err =
      (bag.trajectories()[1].velocity - truth.trajectories()[1].velocity).norm();
  const double raw_err =
      (unsmoothed.trajectories()[1].velocity - truth.trajectories()[1].velocity).norm();
  EXPECT_LT(smooth_err, 0.1 * raw_err) << smooth_err << " vs " << raw_err;

  core::FitOptions fit;
  const core::FitResult from_bag = core::FitModel(bag, fit);
  const core::FitResult from_clean = core::FitModel(truth, fit);
  ASSERT_EQ(from_bag.summary.termination, core::FitTermination::kStable)
      << from_bag.summary.message;
  ASSERT_EQ(from_clean.summary.termination, core::FitTermination::kStable);
  const core::Metrics a = core::ComputeMetrics(core::LpvDs(from_bag.parameters), truth);
  const core::Metrics b = core::ComputeMetrics(core::LpvDs(from_clean.parameters), truth);
  // Judged on the clean motion, the model learned from the noisy bag is as good as the one
  // learned from the clean data, within 0.03 of e_dot, and reaches x* from every start.
  EXPECT_NEAR(a.e_dot, b.e_dot, 0.03) << a.e_dot << " vs " << b.e_dot;
  EXPECT_LT(a.e_dot, 0.15);
  EXPECT_DOUBLE_EQ(a.converged_fraction, 1.0);
}

TEST_F(BagTest, TransformsJointsPointsAndPaths) {
  std::vector<BagMessage> msgs;
  const Motion m = MakeArc(0, 50.0);
  for (std::size_t i = 0; i < m.t.size(); ++i) {
    const auto ns = static_cast<std::int64_t>(m.t[i] * 1e9) + 1;
    msgs.push_back(
        {"/tf", "tf2_msgs/msg/TFMessage", ns,
         testing::TfMessage({{m.t[i], "world", "base_link", 9, 9, 9},
                             {m.t[i], "base_link", "tool0", m.x[i][0], m.x[i][1], m.x[i][2]}})});
    msgs.push_back({"/joint_states", "sensor_msgs/msg/JointState", ns,
                    testing::JointState(m.t[i], {"elbow", "shoulder", "wrist"},
                                        {m.x[i][1], m.x[i][0], m.x[i][2]})});
    msgs.push_back({"/point", "geometry_msgs/msg/PointStamped", ns,
                    testing::PointStamped(m.t[i], "base_link", m.x[i][0], m.x[i][1], m.x[i][2])});
  }
  testing::WriteSqliteBag(Path("multi.db3"), msgs);

  // Several topics could be read: refused, with the list.
  try {
    LoadBag(Path("multi.db3"));
    ADD_FAILURE() << "no error";
  } catch (const InvalidArgument& e) {
    EXPECT_THAT(e.what(), HasSubstr("3 topics that could be read: name one with --topic"));
    EXPECT_THAT(e.what(), HasSubstr("/joint_states (sensor_msgs/msg/JointState, 151 messages)"));
  }
  BagOptions o;
  o.topic = "/tf";
  try {
    LoadBag(Path("multi.db3"), o);
    ADD_FAILURE() << "no error";
  } catch (const InvalidArgument& e) {
    EXPECT_THAT(e.what(), HasSubstr("--frames: topic /tf is tf2_msgs/msg/TFMessage"));
  }
  o.frames = {"base_link", "tool0"};
  const Demonstrations tf = LoadBag(Path("multi.db3"), o);
  EXPECT_DOUBLE_EQ(tf.trajectories()[0].position(0, 5), m.x[5][0]);
  o.frames = {"/base_link", "gripper"};
  try {
    LoadBag(Path("multi.db3"), o);
    ADD_FAILURE() << "no error";
  } catch (const DataError& e) {
    EXPECT_THAT(e.what(), HasSubstr("no samples of the transform /base_link->gripper (its "
                                    "transforms: world->base_link, base_link->tool0)"));
  }

  BagOptions j;
  j.topic = "/joint_states";
  j.joints = {"shoulder", "elbow", "wrist"};
  const Demonstrations joints = LoadBag(Path("multi.db3"), j);
  EXPECT_EQ(joints.trajectories()[0].position, tf.trajectories()[0].position);
  j.joints = {"shoulder", "knee"};
  try {
    LoadBag(Path("multi.db3"), j);
    ADD_FAILURE() << "no error";
  } catch (const DataError& e) {
    EXPECT_THAT(e.what(), HasSubstr("multi.db3, message id"));
    EXPECT_THAT(e.what(), HasSubstr("joint \"knee\" is not in this message (it has 3 joints)"));
  }
  BagOptions p;
  p.topic = "/point";
  EXPECT_EQ(LoadBag(Path("multi.db3"), p).trajectories()[0].position,
            tf.trajectories()[0].position);
  p.topic = "/nope";
  try {
    LoadBag(Path("multi.db3"), p);
    ADD_FAILURE() << "no error";
  } catch (const InvalidArgument& e) {
    EXPECT_THAT(e.what(), HasSubstr("--topic /nope: not in"));
  }

  // nav_msgs/Path: one demonstration per message.
  std::vector<BagMessage> paths;
  for (int d = 0; d < 2; ++d) {
    const Motion arc = MakeArc(d, 20.0);
    testing::CdrWriter w;
    w.Header(100.0 * d, "map").U32(static_cast<std::uint32_t>(arc.t.size()));
    for (std::size_t i = 0; i < arc.t.size(); ++i) {
      w.Header(arc.t[i], "map").F64(arc.x[i][0]).F64(arc.x[i][1]).F64(arc.x[i][2]);
      w.F64(0).F64(0).F64(0).F64(1);
    }
    paths.push_back({"/plan", "nav_msgs/msg/Path", d + 1, w.bytes()});
  }
  testing::WriteFile(Path("path.mcap"), testing::McapWriter::Write(paths, "lz4"));
  const Demonstrations two = LoadBag(Path("path.mcap"));
  ASSERT_EQ(two.size(), 2u);
  EXPECT_EQ(two.trajectories()[1].time.size(), 61);
  EXPECT_DOUBLE_EQ(two.trajectories()[1].position(1, 3), MakeArc(1, 20.0).x[3][1]);
}

TEST_F(BagTest, MalformedBagsAreRefusedWithWhereAndWhy) {
  const std::vector<BagMessage> msgs = PoseMessages({MakeArc(0, 50.0)}, 0.0, 1);
  const std::string good = testing::McapWriter::Write(msgs, "zstd");
  const auto error = [this](const std::string& name, const std::string& bytes) {
    testing::WriteFile(Path(name), bytes);
    try {
      LoadBag(Path(name));
    } catch (const DataError& e) {
      return std::string(e.what());
    }
    ADD_FAILURE() << name << ": no DataError";
    return std::string();
  };
  EXPECT_THAT(error("magic.mcap", "not an mcap file at all"),
              HasSubstr("byte 0: not an MCAP file"));
  EXPECT_THAT(error("truncated.mcap", good.substr(0, good.size() / 2)),
              HasSubstr("runs past the end"));
  EXPECT_THAT(error("nofooter.mcap", good.substr(0, good.size() - 8 - 29)),
              HasSubstr("without a footer record"));
  std::string corrupt = good;
  corrupt[120] = static_cast<char>(corrupt[120] ^ 0x5a);  // inside the compressed chunk
  EXPECT_THAT(error("corrupt.mcap", corrupt), HasSubstr("the file is corrupt"));
  std::string frame = good;
  const std::size_t zstd_magic = frame.find("\x28\xb5\x2f\xfd");
  ASSERT_NE(zstd_magic, std::string::npos);
  frame[zstd_magic] = 0;
  EXPECT_THAT(error("frame.mcap", frame), HasSubstr("zstd chunk does not decompress"));
  std::string unknown = testing::McapWriter::Write(msgs, "zstd");
  const std::size_t at = unknown.find("zstd");
  unknown.replace(at, 4, "brot");
  EXPECT_THAT(error("brotli.mcap", unknown), HasSubstr("compression \"brot\": expected"));

  // A message too short for its type: the file, the message and the byte.
  std::vector<BagMessage> bad = msgs;
  bad[7].data = bad[7].data.substr(0, 30);
  testing::WriteSqliteBag(Path("short.db3"), bad);
  try {
    LoadBag(Path("short.db3"));
    ADD_FAILURE() << "no error";
  } catch (const DataError& e) {
    EXPECT_THAT(e.what(), HasSubstr("short.db3, message id 8"));
    EXPECT_THAT(e.what(), HasSubstr("topic /ee_pose (geometry_msgs/msg/PoseStamped): a 64-bit "
                                    "field at byte"));
  }
  testing::WriteFile(Path("notsqlite.db3"), "garbage garbage garbage garbage");
  try {
    LoadBag(Path("notsqlite.db3"));
    ADD_FAILURE() << "no error";
  } catch (const DataError& e) {
    EXPECT_THAT(e.what(), HasSubstr("expected rosbag2's sqlite3 storage"));
  }
  std::filesystem::create_directory(Path("empty"));
  testing::WriteMetadata(Path("empty"), "mcap", "missing.mcap");
  try {
    LoadBag(Path("empty"));
    ADD_FAILURE() << "no error";
  } catch (const DataError& e) {
    EXPECT_THAT(e.what(), HasSubstr("missing.mcap"));
    EXPECT_THAT(e.what(), HasSubstr("the bag's file is missing"));
  }
  BagOptions o;
  o.split_gap = -1;
  EXPECT_THROW(LoadBag(Path("short.db3"), o), InvalidArgument);
}

TEST(SmoothVelocitiesTest, ExactOnQuadraticsAndSmootherThanDifferences) {
  Eigen::VectorXd t(41);
  Eigen::MatrixXd x(1, 41);
  for (int i = 0; i < 41; ++i) {
    t(i) = 0.01 * i + (i % 3) * 0.001;  // uneven sampling
    x(0, i) = 2.0 + 3.0 * t(i) - 4.0 * t(i) * t(i);
  }
  const Eigen::MatrixXd v = core::SmoothVelocities(x, t, 0.05);
  for (int i = 0; i < 41; ++i) EXPECT_NEAR(v(0, i), 3.0 - 8.0 * t(i), 1e-9) << i;
  EXPECT_THROW(core::SmoothVelocities(x, t, -1.0), InvalidArgument);
  EXPECT_THROW(core::SmoothVelocities(x, t.head(3), 0.1), InvalidArgument);
}

}  // namespace
}  // namespace attractor
