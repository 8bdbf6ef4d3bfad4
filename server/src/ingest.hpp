#pragma once
// Ingest of demonstration batches (the ingest thread; it never learns): check (CheckBatch),
// persist (one SQLite transaction), and only then acknowledge: accepted, duplicate or rejected
// with the reason; then wake the skill's learning.
#include <attractor.h>

#include "attractor/dds/entity.hpp"
#include "attractor/server/config.hpp"
#include "attractor/server/store.hpp"
#include "registry.hpp"
#include "scheduler.hpp"

namespace attractor::server {

class Ingest {
 public:
  Ingest(const DaemonConfig& config, Store& store, SkillRegistry& registry, Scheduler& scheduler,
         dds::Writer<attractor_msg_BatchAck>& acks)
      : config_(config), store_(store), registry_(registry), scheduler_(scheduler), acks_(acks) {}

  /// Handles one batch. @throws on a store failure: the batch is then not acknowledged, so
  /// that its producer sends it again.
  void Handle(const attractor_msg_DemonstrationBatch& msg);

 private:
  void Ack(const attractor_msg_DemonstrationBatch& msg, attractor_msg_BatchStatus status,
           const std::string& reason, std::uint64_t model_version);

  const DaemonConfig& config_;
  Store& store_;
  SkillRegistry& registry_;
  Scheduler& scheduler_;
  dds::Writer<attractor_msg_BatchAck>& acks_;
};

}  // namespace attractor::server
