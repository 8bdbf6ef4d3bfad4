#pragma once
/// @file ros2.hpp
/// Speaking to ROS 2 nodes over plain Cyclone DDS, as rmw_cyclonedds_cpp does: a ROS topic
/// `/name` is the DDS topic `rt/name`, a message type `pkg/msg/Name` the DDS type
/// `pkg::msg::dds_::Name_` (idl/ros2.idl), serialized as XCDR1, and ROS 2's default QoS
/// (rmw_qos_profile_default: RELIABLE, VOLATILE, KEEP_LAST 10).
#include <ros2.h>

#include <string>
#include <string_view>

#include "attractor/dds/qos.hpp"

namespace attractor::dds {

/// The DDS topic of ROS 2 topic `ros_topic`: "rt" + the name, a leading '/' added when missing
/// ("/ee_pose" and "ee_pose" give "rt/ee_pose"). @throws core::InvalidArgument for an empty
/// name, a name ending in '/' or with characters ROS 2 does not allow ([A-Za-z0-9_/~{}]).
std::string Ros2TopicName(std::string_view ros_topic, std::string_view field);

/// ROS 2's default QoS for topics: RELIABLE, VOLATILE, KEEP_LAST 10.
Qos Ros2DefaultQos();
/// A latched topic, as ROS 2 has them (a late subscriber gets the last sample): RELIABLE,
/// TRANSIENT_LOCAL, KEEP_LAST 1.
Qos Ros2LatchedQos();

// The bridge's two types, on ROS 2's default topics and QoS (Topic<T> takes another name).
template <>
struct TopicTraits<geometry_msgs_msg_dds__PoseStamped_> {
  static const dds_topic_descriptor_t* Descriptor() {
    return &geometry_msgs_msg_dds__PoseStamped__desc;
  }
  static constexpr std::string_view kName = "rt/ee_pose";
  static Qos MakeQos() { return Ros2DefaultQos(); }
};
template <>
struct TopicTraits<attractor_msgs_msg_dds__LpvDsModel_> {
  static const dds_topic_descriptor_t* Descriptor() {
    return &attractor_msgs_msg_dds__LpvDsModel__desc;
  }
  static constexpr std::string_view kName = "rt/attractor/model";
  static Qos MakeQos() { return Ros2LatchedQos(); }
};
template <>
struct TopicTraits<geometry_msgs_msg_dds__TwistStamped_> {
  static const dds_topic_descriptor_t* Descriptor() {
    return &geometry_msgs_msg_dds__TwistStamped__desc;
  }
  static constexpr std::string_view kName = "rt/desired_twist";
  static Qos MakeQos() { return Ros2DefaultQos(); }
};

}  // namespace attractor::dds
