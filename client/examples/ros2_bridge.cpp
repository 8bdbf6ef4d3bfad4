// attractor_ros2_bridge: a learned motion driving a ROS 2 robot, without ROS 2 installed.
//
//   attractor_ros2_bridge (--skill S | --model FILE.pb) [--pose-topic /ee_pose]
//                         [--twist-topic /desired_twist] [--frame base_link] [--rate 500]
//                         [--max-speed V] [--pose-timeout S] [--domain N] [--count N] [--json]
//
// Reads the robot's end-effector pose as geometry_msgs/msg/PoseStamped on a ROS 2 topic and
// publishes x_dot = f(x) of the skill's model (the daemon's current version, followed as a
// controller does, or a model file) as geometry_msgs/msg/TwistStamped at --rate Hz, its speed
// capped at --max-speed, in the pose's frame. Plain Cyclone DDS with ROS 2's names, types and
// default QoS (attractor/dds/ros2.hpp): any ROS 2 node on rmw_cyclonedds_cpp (or another RMW on
// the same DDS domain) talks to it. A pose in another frame than --frame is refused: it is
// never followed (said once per frame); without a fresh pose (--pose-timeout) the twist is zero.
#include <ros2.h>
#include <spdlog/sinks/stdout_color_sinks.h>
#include <spdlog/spdlog.h>

#include <CLI/CLI.hpp>
#include <Eigen/Core>
#include <atomic>
#include <chrono>
#include <cmath>
#include <csignal>
#include <cstdio>
#include <memory>
#include <nlohmann/json.hpp>
#include <optional>
#include <set>
#include <string>
#include <thread>
#include <utility>
#include <vector>

#include "attractor/client/cli_checks.hpp"
#include "attractor/client/model_subscriber.hpp"
#include "attractor/dds/entity.hpp"
#include "attractor/dds/ros2.hpp"
#include "attractor/dds/security.hpp"
#include "attractor/dds/waitset.hpp"
#include "attractor/model/error.hpp"
#include "attractor/model/lpvds.hpp"
#include "attractor/model/model_io.hpp"
#include "attractor/model/names.hpp"

namespace {

using Clock = std::chrono::steady_clock;
using Pose = geometry_msgs_msg_dds__PoseStamped_;
using Twist = geometry_msgs_msg_dds__TwistStamped_;

constexpr int kExitOk = 0;
constexpr int kExitBadInput = 2;
constexpr int kExitError = 3;

std::atomic<bool> g_stop{false};
void Stop(int) { g_stop.store(true); }

using ModelMsg = attractor_msgs_msg_dds__LpvDsModel_;

// A sequence member borrowing `v` (which outlives the write).
template <typename Seq>
void Borrow(Seq& seq, std::vector<double>& v) {
  seq._maximum = static_cast<std::uint32_t>(v.size());
  seq._length = static_cast<std::uint32_t>(v.size());
  seq._buffer = v.data();
  seq._release = false;
}

// attractor_msgs/msg/LpvDsModel of a model: matrices row-major, as the .msg says.
struct ModelMessage {
  std::vector<double> priors, means, covariances, a, b, attractor, p;
  std::string skill, frame;
  ModelMsg msg{};

  ModelMessage(const attractor::core::LpvDsParameters& params, std::string skill_name,
               std::uint64_t version, std::string frame_id)
      : skill(std::move(skill_name)), frame(std::move(frame_id)) {
    const int m = params.dim();
    const auto rows = [](const Eigen::MatrixXd& x, std::vector<double>* out) {
      for (Eigen::Index i = 0; i < x.rows(); ++i) {
        for (Eigen::Index j = 0; j < x.cols(); ++j) out->push_back(x(i, j));
      }
    };
    for (int k = 0; k < params.size(); ++k) {
      const auto i = static_cast<std::size_t>(k);
      priors.push_back(params.mixture.priors(k));
      rows(params.mixture.means[i].transpose(), &means);
      rows(params.mixture.covariances[i], &covariances);
      rows(params.a[i], &a);
      rows(params.b[i].transpose(), &b);
    }
    rows(params.attractor.transpose(), &attractor);
    rows(params.p.size() > 0 ? params.p : Eigen::MatrixXd::Identity(m, m), &p);
    msg.skill = skill.data();
    msg.header.frame_id = frame.data();
    msg.version = version;
    msg.dim = static_cast<std::uint32_t>(m);
    msg.components = static_cast<std::uint32_t>(params.size());
    Borrow(msg.priors, priors);
    Borrow(msg.means, means);
    Borrow(msg.covariances, covariances);
    Borrow(msg.a, a);
    Borrow(msg.b, b);
    Borrow(msg.attractor, attractor);
    Borrow(msg.p, p);
    msg.stability_margin = params.stability_margin;
    const auto ns = std::chrono::duration_cast<std::chrono::nanoseconds>(
                        std::chrono::system_clock::now().time_since_epoch())
                        .count();
    msg.header.stamp.sec = static_cast<std::int32_t>(ns / 1000000000);
    msg.header.stamp.nanosec = static_cast<std::uint32_t>(ns % 1000000000);
  }
};

// x_dot = f(x) with its speed capped: the direction kept, the norm at most max_speed (0: none).
Eigen::Vector3d Capped(const Eigen::Vector3d& v, double max_speed) {
  Eigen::Vector3d out = v;
  const double n = out.norm();
  if (max_speed > 0.0 && n > max_speed) out *= max_speed / n;
  return out;
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{
      "attractor_ros2_bridge: follows a skill's model for a ROS 2 robot: PoseStamped in, "
      "TwistStamped out (plain Cyclone DDS with ROS 2's conventions)"};
  app.footer(
      "Exit codes: 0 stopped (--count, SIGINT, SIGTERM), 2 bad input (topic names, model "
      "dimension), 3 no model in time, credentials refused, other errors.");
  std::string skill, model_path, pose_topic = "/ee_pose", twist_topic = "/desired_twist";
  std::string frame = "base_link", identity, log_level = "warn", model_topic;
  double rate = 500.0, max_speed = 0.25, pose_timeout = 0.2, wait_s = 60.0;
  int domain = -1;
  long long count = 0;
  bool json = false;
  auto* source = app.add_option_group("model", "Where the model comes from (one of)");
  source->add_option("--skill", skill, "Follow the daemon's current version of SKILL");
  source->add_option("--model", model_path, "Or a model file (.pb or .json)");
  source->require_option(1);
  app.add_option("--pose-topic", pose_topic, "ROS 2 topic of geometry_msgs/msg/PoseStamped")
      ->capture_default_str();
  app.add_option("--twist-topic", twist_topic, "ROS 2 topic of geometry_msgs/msg/TwistStamped")
      ->capture_default_str();
  app.add_option("--model-topic", model_topic,
                 "Also publish each model version as attractor_msgs/msg/LpvDsModel on this ROS 2 "
                 "topic (latched: RELIABLE, TRANSIENT_LOCAL, KEEP_LAST 1; the .msg is in "
                 "ros2/attractor_msgs)");
  app.add_option("--frame", frame, "The poses' frame_id; poses in another frame are refused")
      ->capture_default_str();
  app.add_option("--rate", rate, "Twists per second")
      ->check(CLI::Range(1.0, 10000.0))
      ->capture_default_str();
  app.add_option("--max-speed", max_speed,
                 "Cap of the twist's linear speed, in the model's units per second (0: none)")
      ->check(CLI::NonNegativeNumber)
      ->capture_default_str();
  app.add_option("--pose-timeout", pose_timeout,
                 "Seconds after the last pose before the twist falls to zero")
      ->check(attractor::client::Positive())
      ->capture_default_str();
  app.add_option("--wait", wait_s, "Seconds to wait for the skill's first model (--skill)")
      ->check(attractor::client::Positive())
      ->capture_default_str();
  app.add_option("--count", count, "Stop after this many twists (0: run until stopped)")
      ->check(CLI::NonNegativeNumber);
  app.add_option("--domain", domain, "DDS domain id, 0..232 (default: the configuration's)")
      ->check(CLI::Range(0, 232));
  app.add_option("--identity", identity, std::string("DIR: ") + attractor::dds::kIdentityHelp);
  app.add_option("--log-level", log_level, "trace, debug, info, warn, error or off")
      ->check(CLI::IsMember({"trace", "debug", "info", "warn", "error", "off"}));
  app.add_flag("--json", json,
               "At the end (--count reached, SIGINT or SIGTERM), one JSON object: twists sent, "
               "poses followed and refused");
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    return app.exit(e) == 0 ? kExitOk : kExitBadInput;
  }
  spdlog::set_default_logger(spdlog::stderr_color_mt("attractor_ros2_bridge"));
  spdlog::set_level(spdlog::level::from_str(log_level));

  try {
    const std::string pose_dds = attractor::dds::Ros2TopicName(pose_topic, "--pose-topic");
    const std::string twist_dds = attractor::dds::Ros2TopicName(twist_topic, "--twist-topic");
    if (!skill.empty()) attractor::core::ValidateSkillName(skill, "--skill");
    if (!identity.empty()) attractor::dds::UseIdentity(identity);
    attractor::dds::Participant participant(domain >= 0 ? static_cast<dds_domainid_t>(domain)
                                                        : DDS_DOMAIN_DEFAULT);

    // The model: a file, or the skill's versions as they are published.
    std::optional<attractor::core::LpvDs> file_model;
    std::unique_ptr<attractor::client::ModelSubscriber> subscriber;
    if (!model_path.empty()) {
      file_model.emplace(attractor::core::LoadModel(model_path).params);
    } else {
      attractor::client::ModelSubscriberOptions o;
      o.skill = skill;
      subscriber = std::make_unique<attractor::client::ModelSubscriber>(participant, o);
      if (!subscriber->WaitForModel(std::chrono::duration_cast<std::chrono::nanoseconds>(
              std::chrono::duration<double>(wait_s)))) {
        std::fprintf(stderr, "attractor_ros2_bridge: no model of '%s' within %g s\n", skill.c_str(),
                     wait_s);
        return kExitError;
      }
    }
    const int m = file_model ? file_model->dim() : subscriber->Current()->ds.dim();
    if (m != 2 && m != 3) {
      std::fprintf(stderr,
                   "attractor_ros2_bridge: the model has M = %d: a pose's position has 3 "
                   "coordinates (M = 3; M = 2 follows x, y with z still)\n",
                   m);
      return kExitBadInput;
    }

    // x_dot = f(x) at control rate, allocation-free: the subscriber's ModelEvaluator (it picks
    // up each new version between calls), or the file's model with its workspace.
    std::optional<attractor::client::ModelEvaluator> evaluator;
    std::optional<attractor::core::LpvDsWorkspace> workspace;
    if (subscriber) {
      evaluator.emplace(*subscriber);
    } else {
      workspace.emplace(*file_model);
    }
    Eigen::Vector3d xdot = Eigen::Vector3d::Zero();
    const auto evaluate = [&](const Eigen::Vector3d& x) {
      xdot.setZero();
      if (evaluator) return evaluator->Evaluate(x.head(m), xdot.head(m));
      file_model->Evaluate(x.head(m), *workspace, xdot.head(m));
      return true;
    };

    attractor::dds::Topic<Pose> pose_t(participant, pose_dds);
    attractor::dds::Topic<Twist> twist_t(participant, twist_dds);
    attractor::dds::Reader<Pose> poses(participant, pose_t);
    attractor::dds::Writer<Twist> twists(participant, twist_t);
    std::optional<attractor::dds::Topic<ModelMsg>> model_t;
    std::optional<attractor::dds::Writer<ModelMsg>> models;
    if (!model_topic.empty()) {
      model_t.emplace(participant, attractor::dds::Ros2TopicName(model_topic, "--model-topic"),
                      attractor::dds::Ros2LatchedQos());
      models.emplace(participant, *model_t, attractor::dds::Ros2LatchedQos());
    }
    std::uint64_t published_generation = 0;
    bool published = false;
    const auto publish_model = [&] {
      if (!models) return;
      if (file_model) {
        if (published) return;
        const attractor::core::ModelFile file = attractor::core::LoadModel(model_path);
        ModelMessage out(file.params, file.metadata.skill, file.metadata.version, frame);
        models->Write(out.msg);
        published = true;
        return;
      }
      if (subscriber->generation() == published_generation) return;
      published_generation = subscriber->generation();
      const auto held = subscriber->Current();
      if (!held) return;
      ModelMessage out(held->file.params, skill, held->version(), frame);
      models->Write(out.msg);
    };
    attractor::dds::ReadCondition has_pose(poses);
    attractor::dds::WaitSet waitset(participant);
    waitset.Attach(has_pose, 1);

    const std::string frame_id = frame;
    std::set<std::string> refused_frames;
    long long sent = 0, followed = 0, refused = 0;
    std::optional<Eigen::Vector3d> position;
    Clock::time_point pose_at{};
    const auto period =
        std::chrono::duration_cast<Clock::duration>(std::chrono::duration<double>(1.0 / rate));
    auto next = Clock::now();
    std::printf("attractor_ros2_bridge: %s -> %s at %g Hz (frame %s, speed cap %g)\n",
                pose_dds.c_str(), twist_dds.c_str(), rate, frame.c_str(), max_speed);
    std::fflush(stdout);
    std::signal(SIGINT, Stop);
    std::signal(SIGTERM, Stop);
    while ((count == 0 || sent < count) && !g_stop.load()) {
      // Poses until the next tick (the wait wakes for each new one).
      while (true) {
        for (auto& s : poses.Take()) {
          if (!s.valid_data()) continue;
          const Pose& p = s.data();
          const std::string got = p.header.frame_id != nullptr ? p.header.frame_id : "";
          if (got != frame_id) {
            ++refused;
            if (refused_frames.insert(got).second) {
              spdlog::warn("pose in frame '{}' refused: --frame is '{}' (not followed)",
                           attractor::core::ShownName(got), frame_id);
            }
            continue;
          }
          const Eigen::Vector3d x(p.pose.position.x, p.pose.position.y, p.pose.position.z);
          if (!x.allFinite()) {
            ++refused;
            continue;
          }
          position = x;
          pose_at = Clock::now();
          ++followed;
        }
        const auto now = Clock::now();
        if (now >= next) break;
        waitset.Wait(std::chrono::duration_cast<std::chrono::nanoseconds>(next - now));
      }
      next += period;
      publish_model();
      Twist out{};
      const auto stamp = std::chrono::duration_cast<std::chrono::nanoseconds>(
                             std::chrono::system_clock::now().time_since_epoch())
                             .count();
      out.header.stamp.sec = static_cast<std::int32_t>(stamp / 1000000000);
      out.header.stamp.nanosec = static_cast<std::uint32_t>(stamp % 1000000000);
      out.header.frame_id = const_cast<char*>(frame_id.c_str());
      if (position && Clock::now() - pose_at <= std::chrono::duration<double>(pose_timeout) &&
          evaluate(*position)) {
        const Eigen::Vector3d c = Capped(xdot, max_speed);
        out.twist.linear.x = c.x();
        out.twist.linear.y = c.y();
        out.twist.linear.z = c.z();
      }
      twists.Write(out);
      ++sent;
    }
    if (json) {
      std::printf("%s\n", nlohmann::json{{"twists", sent},
                                         {"poses_followed", followed},
                                         {"poses_refused", refused},
                                         {"refused_frames", refused_frames}}
                              .dump()
                              .c_str());
    }
    return kExitOk;
  } catch (const attractor::core::InvalidArgument& e) {
    std::fprintf(stderr, "attractor_ros2_bridge: %s\n", e.what());
    return kExitBadInput;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "attractor_ros2_bridge: %s\n", e.what());
    return kExitError;
  }
}
