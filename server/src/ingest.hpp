#pragma once
// Ingest of demonstration batches (the ingest thread; it never learns): check (CheckBatch),
// persist (one SQLite transaction per group of batches that arrived together), and only then
// acknowledge: accepted, duplicate or rejected
// with the reason; then wake the skill's learning.
#include <attractor.h>

#include <optional>
#include <span>
#include <string_view>

#include "acks.hpp"
#include "attractor/dds/entity.hpp"
#include "attractor/server/config.hpp"
#include "attractor/server/store.hpp"
#include "ownership.hpp"
#include "publisher.hpp"
#include "registry.hpp"
#include "scheduler.hpp"
#include "serve.hpp"

namespace attractor::server {

class Ingest {
 public:
  Ingest(const DaemonConfig& config, Store& store, SkillRegistry& registry, Scheduler& scheduler,
         Publisher& publisher, Acknowledger& acks, Ownership* ownership = nullptr)
      : config_(config),
        store_(store),
        registry_(registry),
        scheduler_(scheduler),
        publisher_(publisher),
        acks_(acks),
        ownership_(ownership) {}

  /// Handles batches that arrived together: checks each (rejections answered at once), stores
  /// the valid ones in one transaction (one fsync: a group commit), and only then acknowledges
  /// each (accepted, duplicate or conflict); a store failure answers them all UNAVAILABLE.
  /// First, each batch's writer must be in the partition of the batch's robot and skill
  /// (dds::BatchPartition; with DDS Security, what its permissions grant): a batch from any
  /// other writer is refused, counted and logged, and answered to the robot that sent it.
  /// Every answer goes to its robot's ack partition (dds::AckPartition) alone.
  void HandleGroup(std::span<const Received<attractor_msg_DemonstrationBatch>> group);
  /// With a shared store (`ownership` of the constructor; null when every skill is this
  /// daemon's): a batch of a skill another daemon holds is left to it (not answered), and a
  /// group whose commit is fenced off for a skill (LeaseLost) is stored without that skill's
  /// batches, which are not answered either.

 private:
  /// `robot`: the robot the ack names and is sent to (the batch's own unless the batch was
  /// refused); a name that is not a robot's (a partition pattern) is answered nowhere.
  void Ack(const attractor_msg_DemonstrationBatch& msg, attractor_msg_BatchStatus status,
           const std::string& reason, std::uint64_t model_version,
           std::optional<std::string_view> robot = std::nullopt);
  /// Whether the batch's writer may send it; refuses it (log, status, ack) when not.
  bool Permitted(const Received<attractor_msg_DemonstrationBatch>& received);

  const DaemonConfig& config_;
  Store& store_;
  SkillRegistry& registry_;
  Scheduler& scheduler_;
  Publisher& publisher_;
  Acknowledger& acks_;
  Ownership* ownership_;
};

}  // namespace attractor::server
