#pragma once
/// @file bag.hpp
/// Demonstrations as robots record them: ROS 2 bags (rosbag2), read without ROS.
///
/// A bag is a folder with metadata.yaml (rosbag2's; its storage_identifier and
/// relative_file_paths name the files), or one storage file: `.db3` (rosbag2's sqlite3 storage:
/// tables topics and messages) or `.mcap` (MCAP, chunks uncompressed, zstd or lz4; messages
/// with message_encoding "cdr"). Messages are decoded from CDR (XCDR1, either byte order) by
/// type, by ROS 2's layouts:
///   geometry_msgs/msg/PoseStamped       the pose's position (M = 3)
///   geometry_msgs/msg/PointStamped      the point (M = 3)
///   geometry_msgs/msg/TransformStamped  the translation (M = 3); with frames, only that pair
///   tf2_msgs/msg/TFMessage              the translation of the transform frames names (required)
///   sensor_msgs/msg/JointState          joint positions by name (M = the joints)
///   nav_msgs/msg/Path                   one demonstration per message: its poses' positions
/// Times are the messages' header stamps (seconds). Each bag is one demonstration, or several
/// when split_gap cuts it at pauses (a Path message is one each). Velocities come from a
/// smoothing differentiator (SmoothVelocities), since recorded poses are noisy.
#include <cstdint>
#include <string>
#include <vector>

#include "attractor/model/demonstrations.hpp"

namespace attractor::core {

struct BagOptions {
  /// The topic to read; empty: the bag's only topic of a supported type (several: refused,
  /// with their list).
  std::string topic;
  /// TFMessage and TransformStamped: the transform from `frames[0]` (parent, header.frame_id)
  /// to `frames[1]` (child_frame_id). Empty or two names.
  std::vector<std::string> frames;
  /// JointState: the joints to read, by name, in this order; empty: every joint of the first
  /// message, in its order.
  std::vector<std::string> joints;
  /// Cut a demonstration where the stamps pause longer than this many seconds; 0: never. >= 0.
  double split_gap = 0.0;
  /// The differentiator's window, seconds (SmoothVelocities); 0: finite differences. >= 0.
  double smoothing_window = 0.1;
  /// Largest bag (sum of its files) accepted, bytes. > 0.
  std::int64_t max_bytes = std::int64_t{1} << 32;

  /// @throws InvalidArgument naming the field, the value and the rule.
  void Validate() const;
};

/// One topic of a bag.
struct BagTopic {
  std::string name;
  std::string type;  ///< "geometry_msgs/msg/PoseStamped"
  std::int64_t messages = 0;
  double first_s = 0.0;  ///< the bag's receive times (not the stamps), seconds
  double last_s = 0.0;
  bool supported = false;  ///< a type LoadBag reads
};

struct BagInfo {
  std::string path;
  std::string storage;  ///< "sqlite3" or "mcap"
  std::vector<std::string> files;
  std::vector<BagTopic> topics;
  std::int64_t messages = 0;
  double duration_s = 0.0;
};

/// Whether `path` names a bag: a folder with metadata.yaml, or a file ending in .db3 or .mcap.
bool IsBagPath(const std::string& path);

/// The bag's topics, types, message counts and times. @throws DataError naming the file and
/// where (record, offset) for a malformed bag, or a missing file.
BagInfo ReadBagInfo(const std::string& path);

/// The demonstrations of the bag's topic (see the file comment), ids 0, 1, ... in time order.
/// @throws DataError naming the file, the topic and the message for what cannot be read (a
/// malformed message, a stamp that does not increase, fewer than 2 samples in a demonstration,
/// a joint missing from a message), InvalidArgument for options that do not fit the bag (an
/// unknown topic, several candidates, frames missing for TFMessage).
Demonstrations LoadBag(const std::string& path, const BagOptions& options = {});

/// Velocities of positions (M x T) at times (T, increasing) by a local quadratic least-squares
/// fit (Savitzky-Golay on the actual times): at each sample, the derivative at its time of the
/// quadratic fitted to the samples within +-window/2 of it (at least 2 on each side where
/// there are; near the ends the window is one-sided). window = 0: central differences inside,
/// one-sided at the ends. @throws InvalidArgument for a negative window or sizes that differ.
Eigen::MatrixXd SmoothVelocities(const Eigen::MatrixXd& position, const Eigen::VectorXd& time,
                                 double window);

}  // namespace attractor::core
