#pragma once
// Answers to robots: every acknowledgement goes to the partition of the robot it is for
// (dds::AckPartition), which only that robot may read; an accepted batch gets a follow-up once
// its learning is recorded (LEARNED with the version, or FAILED with the reason).
#include <attractor.h>

#include <cstdint>
#include <string_view>

#include "attractor/dds/partitioned_writer.hpp"

namespace attractor::server {

/// One answer to a batch (its id copied, its robot the one to answer).
struct AckFields {
  std::string_view skill;
  std::string_view robot;  ///< the robot answered: the authenticated sender's name
  std::uint64_t epoch = 0;
  std::uint64_t sequence = 0;
  attractor_msg_BatchStatus status = attractor_msg_BATCH_STATUS_ACCEPTED;
  std::string_view reason;
  std::uint64_t model_version = 0;
  std::string_view frame_id;
};

class Acknowledger {
 public:
  explicit Acknowledger(dds::PartitionedWriter<attractor_msg_BatchAck>& writer) : writer_(writer) {}

  /// Writes the answer in `fields.robot`'s partition. A robot name that is a partition pattern
  /// or longer than 128 bytes (the plain profile lets a writer claim any) is answered nowhere:
  /// logged. Throws DdsError
  /// when the write fails (the caller decides whether that loses anything).
  void Send(const AckFields& fields, bool wait_for_reader = true);
  /// Send() for a follow-up: a failure is logged, not thrown (the outcome is stored already;
  /// the follow-up only tells the robot sooner than it could ask), and a robot not listening
  /// now (no reader matched yet) is not waited for.
  void FollowUp(const AckFields& fields) noexcept;

 private:
  dds::PartitionedWriter<attractor_msg_BatchAck>& writer_;
};

}  // namespace attractor::server
