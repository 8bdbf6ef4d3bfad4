#pragma once
/// @file batch_publisher.hpp
/// Robot side: publish batches of demonstrations and wait for the daemon's acknowledgements,
/// through an outbox that re-sends every batch until it is acknowledged.
///
/// DDS reliability covers a lost packet, not a restart of either side, and a reader that a writer
/// has not discovered yet misses what the writer sends. So the publisher re-sends a batch (same
/// producer id: robot, epoch, sequence) every resend_interval until an acknowledgement for that
/// id arrives; the daemon stores a batch once and answers repeats with DUPLICATE. An ack with
/// DUPLICATE for a batch this publisher has sent more than once means "accepted earlier": it is
/// reported as kAccepted with `resent` set. An UNAVAILABLE answer (the daemon cannot store the
/// batch now) is not final: the batch is re-sent until the timeout. With an outbox folder,
/// unacknowledged batches are also kept on disk (one Protobuf file per batch, written atomically)
/// and re-sent after the robot restarts (ResendOutbox).

#include <chrono>
#include <cstdint>
#include <filesystem>
#include <memory>
#include <optional>
#include <string>

#include "attractor/dds/entity.hpp"
#include "attractor/model/model_io.hpp"
#include "attractor/model/names.hpp"

namespace attractor::client {

enum class AckStatus {
  kAccepted,   ///< Validated and persisted by the daemon.
  kDuplicate,  ///< The daemon already had this batch id (sent before by someone).
  kRejected,   ///< Invalid: reason says why (field, value, rule).
  kTimeout,    ///< No acknowledgement within the timeout.
  /// Until the timeout, the daemon answered that it cannot store the batch now (reason says
  /// why, e.g. its disk is full). Not final: the batch stays in the outbox and can be re-sent.
  kUnavailable,
};
/// "accepted", "duplicate", "rejected", "timeout", "unavailable"
std::string_view ToString(AckStatus status);

struct AckResult {
  AckStatus status = AckStatus::kTimeout;
  std::string reason;               ///< The daemon's reason ("" when accepted).
  std::uint64_t model_version = 0;  ///< As in BatchAck (0 = not yet known).
  int sends = 0;                    ///< How many times the batch was written.
  bool resent = false;              ///< sends > 1.
  /// The daemon answered DUPLICATE: it had stored this id before, and model_version and reason
  /// describe that stored batch (a version > 0: its learning is recorded, no follow-up comes).
  bool answered_duplicate = false;
  core::BatchId id;
  std::string skill;  ///< The batch's skill.
};

/// What became of an accepted batch, once the daemon recorded its learning (the follow-up to
/// its acknowledgement, BatchAck LEARNED / HELD / FAILED).
struct BatchOutcome {
  enum class Kind {
    kLearned,  ///< Learned into `version`; `active` unless the skill is pinned.
    kHeld,     ///< Learned into the candidate `version`, held for an operator's review.
    kFailed,   ///< Learning failed, or the policy refused it: `reason` says why.
  };
  Kind kind = Kind::kLearned;
  std::uint64_t version = 0;  ///< 0 = none (a failure without a version).
  bool active = false;        ///< kLearned: the version is the skill's active one.
  std::string reason;         ///< kHeld, kFailed: why; kLearned and not active: why not.
};
/// "learned", "held", "failed".
std::string_view ToString(BatchOutcome::Kind kind);

struct BatchPublisherOptions {
  std::string robot;  ///< Producer id, required (core::ValidateId).
  /// Producer epoch; unset = the current Unix time in nanoseconds at construction.
  std::optional<std::uint64_t> epoch;
  /// First sequence number used by Submit when the batch's own id is not set.
  std::uint64_t first_sequence = 1;
  std::chrono::milliseconds resend_interval{1000};  ///< > 0.
  /// Keep unacknowledged batches here (created if missing); empty = in memory only.
  std::filesystem::path outbox_dir;
  std::string frame_id;  ///< header.frame_id of the batches.
  /// Send velocities (true) or let the daemon derive them (false).
  bool send_velocities = true;
  void Validate() const;  ///< @throws core::InvalidArgument naming the field.
};

class BatchPublisher {
 public:
  /// Creates the batch writer and the ack reader. `participant` must outlive this object.
  BatchPublisher(const dds::Participant& participant, BatchPublisherOptions options);
  ~BatchPublisher();
  BatchPublisher(const BatchPublisher&) = delete;
  BatchPublisher& operator=(const BatchPublisher&) = delete;

  /// Publishes `demos` as one batch of `skill` with the next sequence number of this publisher
  /// (or the explicit `id` when given: robot must equal options.robot), and blocks until it is
  /// acknowledged or `timeout` passes (re-sending meanwhile). Waits without sleeping (waitset on
  /// the ack reader). @throws core::InvalidArgument for an invalid skill or an empty batch.
  AckResult Submit(const std::string& skill, const core::Demonstrations& demos,
                   std::chrono::nanoseconds timeout, std::optional<core::BatchId> id = {});

  /// Re-sends every batch left in the outbox folder (from an earlier run) until acknowledged or
  /// timeout (for the whole call); returns one result per batch, oldest first (by epoch, then
  /// sequence). `sends` counts the earlier run's send as one, so a DUPLICATE answer is reported
  /// as kAccepted with `resent` set. Unreadable files are logged and left in place.
  std::vector<AckResult> ResendOutbox(std::chrono::nanoseconds timeout);

  /// Waits until the daemon says what became of batch `ack` (accepted, or a duplicate of a
  /// batch not yet learned), at most `timeout`; nullopt when nothing came (e.g. the skill's
  /// learning waits for the review of a candidate). A follow-up that came while Submit waited
  /// is kept for this call. A duplicate of a batch learned earlier has its outcome in the ack.
  std::optional<BatchOutcome> WaitForOutcome(const AckResult& ack,
                                             std::chrono::nanoseconds timeout);

  const BatchPublisherOptions& options() const;
  std::uint64_t epoch() const;
  std::uint64_t next_sequence() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace attractor::client
