#include "attractor/dds/ros2.hpp"

#include <dds/dds.h>

#include <algorithm>
#include <cctype>

#include "attractor/model/error.hpp"
#include "attractor/model/names.hpp"

namespace attractor::dds {

std::string Ros2TopicName(std::string_view ros_topic, std::string_view field) {
  const std::string shown = core::ShownName(std::string(ros_topic));
  ATTRACTOR_THROW_UNLESS(!ros_topic.empty() && ros_topic != "/",
                         std::string(field) + " = \"" + shown + "\": a ROS 2 topic name is needed");
  const bool allowed = std::all_of(ros_topic.begin(), ros_topic.end(), [](char c) {
    return std::isalnum(static_cast<unsigned char>(c)) != 0 || c == '_' || c == '/';
  });
  ATTRACTOR_THROW_UNLESS(allowed && ros_topic.back() != '/' &&
                             std::isdigit(static_cast<unsigned char>(
                                 ros_topic[ros_topic.front() == '/' ? 1 : 0])) == 0,
                         std::string(field) + " = \"" + shown +
                             "\": a ROS 2 topic name has letters, digits, '_' and '/', does not "
                             "start with a digit nor end with '/' (e.g. /ee_pose)");
  return std::string("rt") + (ros_topic.front() == '/' ? "" : "/") + std::string(ros_topic);
}

Qos Ros2DefaultQos() {
  Qos q;
  dds_qset_reliability(q.get(), DDS_RELIABILITY_RELIABLE, DDS_MSECS(100));
  dds_qset_durability(q.get(), DDS_DURABILITY_VOLATILE);
  dds_qset_history(q.get(), DDS_HISTORY_KEEP_LAST, 10);
  // XCDR1, as rmw_cyclonedds_cpp serializes (CDR with 8-byte alignment of 64-bit fields).
  const dds_data_representation_id_t xcdr1[] = {DDS_DATA_REPRESENTATION_XCDR1};
  dds_qset_data_representation(q.get(), 1, xcdr1);
  return q;
}

Qos Ros2LatchedQos() {
  Qos q = Ros2DefaultQos();
  dds_qset_durability(q.get(), DDS_DURABILITY_TRANSIENT_LOCAL);
  dds_qset_history(q.get(), DDS_HISTORY_KEEP_LAST, 1);
  return q;
}

}  // namespace attractor::dds
