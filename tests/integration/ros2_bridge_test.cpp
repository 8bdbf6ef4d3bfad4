// attractor_ros2_bridge against a stand-in ROS 2 node: a raw Cyclone participant (the C API, no
// Attractor code) on the ROS 2 DDS names (rt/ee_pose, rt/desired_twist), types
// (geometry_msgs::msg::dds_::PoseStamped_, TwistStamped_) and default QoS (RELIABLE, VOLATILE,
// KEEP_LAST 10). It publishes poses and receives twists: each twist is the model's f(x) at the
// pose, its speed capped; its bytes are ROS 2's CDR layout of TwistStamped (decoded by hand
// here); a pose in another frame is never followed.
#include <dds/dds.h>
#include <dds/ddsi/ddsi_serdata.h>
#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <ros2.h>

#include <chrono>
#include <cmath>
#include <csignal>
#include <cstring>
#include <filesystem>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <vector>

#include "attractor/model/lpvds.hpp"
#include "attractor/model/model_io.hpp"
#include "daemon_peer.hpp"
#include "dds_env.hpp"
#include "model_fixtures.hpp"
#include "process.hpp"

namespace attractor::testing {
namespace {

using ::testing::HasSubstr;

// A twist as ROS 2 serializes geometry_msgs/msg/TwistStamped (XCDR1): header (stamp: int32
// sec, uint32 nanosec; frame_id: uint32 length with NUL, bytes), then six doubles at 8-byte
// alignment from the end of the 4-byte encapsulation header.
struct WireTwist {
  std::string frame;
  Eigen::Vector3d linear;
  Eigen::Vector3d angular;
};

WireTwist DecodeTwist(const std::vector<unsigned char>& b) {
  EXPECT_GE(b.size(), 4u);
  EXPECT_EQ(b[0], 0);
  EXPECT_EQ(b[1], 1) << "little-endian CDR";
  std::size_t pos = 4;
  const auto u32 = [&] {
    pos = 4 + (pos - 4 + 3) / 4 * 4;
    std::uint32_t v = 0;
    std::memcpy(&v, b.data() + pos, 4);
    pos += 4;
    return v;
  };
  const auto f64 = [&] {
    pos = 4 + (pos - 4 + 7) / 8 * 8;
    double v = 0;
    std::memcpy(&v, b.data() + pos, 8);
    pos += 8;
    return v;
  };
  WireTwist t;
  u32();
  u32();
  const std::uint32_t n = u32();
  t.frame.assign(reinterpret_cast<const char*>(b.data() + pos), n - 1);
  pos += n;
  for (int i = 0; i < 3; ++i) t.linear(i) = f64();
  for (int i = 0; i < 3; ++i) t.angular(i) = f64();
  EXPECT_EQ(pos, b.size()) << "no bytes beyond ROS 2's TwistStamped";
  return t;
}

class Ros2BridgeTest : public ::testing::Test {
 protected:
  void SetUp() override {
    UseLoopbackConfig();
    domain_ = UniqueTestDomain();
    dir_ = MakeTempDir("ros2-bridge");
    core::ModelFile file;
    file.params = RandomPqlfParameters(3, 4, 17);
    file.metadata.skill = "reach";
    core::SaveModel(file, dir_ + "/reach.pb");
    model_.emplace(file.params);

    participant_ = dds_create_participant(domain_, nullptr, nullptr);
    ASSERT_GT(participant_, 0);
    dds_qos_t* qos = dds_create_qos();
    dds_qset_reliability(qos, DDS_RELIABILITY_RELIABLE, DDS_MSECS(100));
    dds_qset_durability(qos, DDS_DURABILITY_VOLATILE);
    dds_qset_history(qos, DDS_HISTORY_KEEP_LAST, 10);
    const dds_entity_t pose_topic = dds_create_topic(
        participant_, &geometry_msgs_msg_dds__PoseStamped__desc, "rt/ee_pose", qos, nullptr);
    const dds_entity_t twist_topic = dds_create_topic(
        participant_, &geometry_msgs_msg_dds__TwistStamped__desc, "rt/desired_twist", qos, nullptr);
    ASSERT_GT(pose_topic, 0);
    ASSERT_GT(twist_topic, 0);
    pose_writer_ = dds_create_writer(participant_, pose_topic, qos, nullptr);
    twist_reader_ = dds_create_reader(participant_, twist_topic, qos, nullptr);
    dds_delete_qos(qos);
    ASSERT_GT(pose_writer_, 0);
    ASSERT_GT(twist_reader_, 0);
    waitset_ = dds_create_waitset(participant_);
    const dds_entity_t cond = dds_create_readcondition(twist_reader_, DDS_ANY_STATE);
    dds_waitset_attach(waitset_, cond, 0);
    dds_set_status_mask(pose_writer_, DDS_PUBLICATION_MATCHED_STATUS);
    dds_waitset_attach(waitset_, pose_writer_, 1);
  }
  void TearDown() override {
    if (bridge_) {
      bridge_->Signal(SIGKILL);
      bridge_->Wait(std::chrono::seconds(10));
    }
    dds_delete(participant_);
    std::filesystem::remove_all(dir_);
  }

  void StartBridge(const std::vector<std::string>& extra) {
    std::vector<std::string> args = {
        "--model", dir_ + "/reach.pb", "--domain", std::to_string(domain_), "--rate", "200",
        "--json"};
    args.insert(args.end(), extra.begin(), extra.end());
    bridge_.emplace(ATTRACTOR_ROS2_BRIDGE_PATH, args, dir_ + "/bridge.log");
    // Matched both ways: the bridge's pose reader found our writer (the twists follow).
    const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(30);
    dds_publication_matched_status_t st{};
    while (dds_get_publication_matched_status(pose_writer_, &st) == DDS_RETCODE_OK &&
           st.current_count == 0) {
      ASSERT_LT(std::chrono::steady_clock::now(), deadline) << bridge_->Log();
      dds_waitset_wait(waitset_, nullptr, 0, DDS_MSECS(200));
    }
  }

  void PublishPose(const std::string& frame, const Eigen::Vector3d& x) {
    geometry_msgs_msg_dds__PoseStamped_ p{};
    p.header.stamp.sec = 1;
    p.header.frame_id = const_cast<char*>(frame.c_str());
    p.pose.position.x = x.x();
    p.pose.position.y = x.y();
    p.pose.position.z = x.z();
    p.pose.orientation.w = 1.0;
    ASSERT_EQ(dds_write(pose_writer_, &p), DDS_RETCODE_OK);
  }

  // The next twist on the wire (as bytes, decoded by ROS 2's layout), within 10 s.
  std::optional<WireTwist> NextTwist() {
    const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(10);
    while (std::chrono::steady_clock::now() < deadline) {
      ddsi_serdata* data = nullptr;
      dds_sample_info_t info;
      if (dds_takecdr(twist_reader_, &data, 1, &info, DDS_ANY_STATE) == 1) {
        std::vector<unsigned char> bytes(ddsi_serdata_size(data));
        ddsi_serdata_to_ser(data, 0, bytes.size(), bytes.data());
        ddsi_serdata_unref(data);
        if (info.valid_data) return DecodeTwist(bytes);
        continue;
      }
      dds_waitset_wait(waitset_, nullptr, 0, DDS_MSECS(100));
    }
    return std::nullopt;
  }

  // The first twist that is not zero, within `n` twists.
  std::optional<WireTwist> FirstMoving(int n) {
    for (int i = 0; i < n; ++i) {
      const auto t = NextTwist();
      if (!t) return std::nullopt;
      if (t->linear.norm() > 0) return t;
    }
    return std::nullopt;
  }

  dds_domainid_t domain_ = 0;
  std::string dir_;
  std::optional<core::LpvDs> model_;
  dds_entity_t participant_ = 0, pose_writer_ = 0, twist_reader_ = 0, waitset_ = 0;
  std::optional<Process> bridge_;
};

TEST_F(Ros2BridgeTest, TwistsAreTheModelsVelocityCappedInRos2sLayout) {
  StartBridge({"--max-speed", "0"});
  // Before any pose: zero twists, in the frame.
  const auto idle = NextTwist();
  ASSERT_TRUE(idle) << bridge_->Log();
  EXPECT_EQ(idle->frame, "base_link");
  EXPECT_EQ(idle->linear.norm(), 0.0);

  const Eigen::Vector3d x(0.3, -0.2, 0.5);
  PublishPose("base_link", x);
  const auto moving = FirstMoving(200);
  ASSERT_TRUE(moving) << bridge_->Log();
  const Eigen::VectorXd f = model_->Evaluate(Eigen::VectorXd(x));
  EXPECT_NEAR((moving->linear - f).norm(), 0.0, 1e-12 * f.norm()) << moving->linear.transpose();
  EXPECT_EQ(moving->angular.norm(), 0.0);
  EXPECT_EQ(moving->frame, "base_link");

  bridge_->Signal(SIGTERM);
  const auto code = bridge_->WaitExitCode(std::chrono::seconds(30));
  ASSERT_TRUE(code);
  EXPECT_EQ(*code, 0) << bridge_->Log();
  EXPECT_THAT(bridge_->Log(), HasSubstr("\"poses_followed\":1"));
  bridge_.reset();
}

TEST_F(Ros2BridgeTest, TheSpeedIsCappedAndAWrongFrameIsNeverFollowed) {
  StartBridge({"--max-speed", "0.05", "--frame", "base_link"});
  // A pose in another frame: refused, the twists stay zero.
  PublishPose("map", Eigen::Vector3d(5.0, 5.0, 5.0));
  for (int i = 0; i < 40; ++i) {
    const auto t = NextTwist();
    ASSERT_TRUE(t) << bridge_->Log();
    ASSERT_EQ(t->linear.norm(), 0.0) << "a pose in frame map was followed";
  }
  // Far from x*: the speed is the cap, the direction f's.
  const Eigen::Vector3d x(4.0, -3.0, 2.0);
  PublishPose("base_link", x);
  const auto moving = FirstMoving(200);
  ASSERT_TRUE(moving) << bridge_->Log();
  const Eigen::VectorXd f = model_->Evaluate(Eigen::VectorXd(x));
  ASSERT_GT(f.norm(), 0.05);
  EXPECT_NEAR(moving->linear.norm(), 0.05, 1e-12);
  EXPECT_NEAR(moving->linear.normalized().dot(f.normalized()), 1.0, 1e-12);

  bridge_->Signal(SIGTERM);
  ASSERT_EQ(bridge_->WaitExitCode(std::chrono::seconds(30)).value_or(-1), 0) << bridge_->Log();
  const std::string log = bridge_->Log();
  EXPECT_THAT(log, HasSubstr("pose in frame 'map' refused: --frame is 'base_link'"));
  EXPECT_THAT(log, HasSubstr("\"refused_frames\":[\"map\"]"));
  bridge_.reset();
}

TEST_F(Ros2BridgeTest, TheModelIsPublishedLatchedAsAttractorMsgsLpvDsModel) {
  StartBridge({"--model-topic", "/attractor/model"});
  // A subscriber that comes later still gets it (TRANSIENT_LOCAL, as a latched ROS 2 topic).
  dds_qos_t* qos = dds_create_qos();
  dds_qset_reliability(qos, DDS_RELIABILITY_RELIABLE, DDS_MSECS(100));
  dds_qset_durability(qos, DDS_DURABILITY_TRANSIENT_LOCAL);
  dds_qset_history(qos, DDS_HISTORY_KEEP_LAST, 1);
  const dds_entity_t topic = dds_create_topic(
      participant_, &attractor_msgs_msg_dds__LpvDsModel__desc, "rt/attractor/model", qos, nullptr);
  const dds_entity_t reader = dds_create_reader(participant_, topic, qos, nullptr);
  dds_delete_qos(qos);
  ASSERT_GT(reader, 0);
  const dds_entity_t ws = dds_create_waitset(participant_);
  dds_waitset_attach(ws, dds_create_readcondition(reader, DDS_ANY_STATE), 0);
  void* samples[1] = {nullptr};
  dds_sample_info_t info;
  int n = 0;
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(20);
  while ((n = dds_take(reader, samples, &info, 1, 1)) <= 0) {
    ASSERT_LT(std::chrono::steady_clock::now(), deadline) << bridge_->Log();
    dds_waitset_wait(ws, nullptr, 0, DDS_MSECS(200));
  }
  const auto* m = static_cast<const attractor_msgs_msg_dds__LpvDsModel_*>(samples[0]);
  const core::LpvDsParameters& p = model_->parameters();
  EXPECT_STREQ(m->skill, "reach");
  EXPECT_EQ(m->dim, 3u);
  EXPECT_EQ(m->components, 4u);
  ASSERT_EQ(m->a._length, 4u * 9u);
  EXPECT_EQ(m->a._buffer[1], p.a[0](0, 1)) << "row-major";
  EXPECT_EQ(m->a._buffer[9 + 3], p.a[1](1, 0));
  ASSERT_EQ(m->attractor._length, 3u);
  EXPECT_EQ(m->attractor._buffer[2], p.attractor(2));
  EXPECT_EQ(m->means._buffer[3 + 1], p.mixture.means[1](1));
  EXPECT_EQ(m->stability_margin, p.stability_margin);
  dds_return_loan(reader, samples, n);
}

TEST_F(Ros2BridgeTest, BadTopicNamesAndModelsAreRefused) {
  auto [rc, log] =
      RunProgram(ATTRACTOR_ROS2_BRIDGE_PATH,
                 {"--model", dir_ + "/reach.pb", "--pose-topic", "/ee pose"}, dir_ + "/bad.log");
  EXPECT_EQ(rc, 2);
  EXPECT_THAT(log, HasSubstr("--pose-topic = \"/ee pose\": a ROS 2 topic name has letters"));
  std::tie(rc, log) = RunProgram(ATTRACTOR_ROS2_BRIDGE_PATH, {"--rate", "500"}, dir_ + "/none.log");
  EXPECT_EQ(rc, 2);
}

}  // namespace
}  // namespace attractor::testing
