#pragma once
// Learning a skill's queued batches on a worker: oldest first, one version each (Learn), stored
// through the VersionWriter. A batch that cannot be learned is marked failed with the reason.
#include <functional>
#include <string>

#include "attractor/server/config.hpp"
#include "attractor/server/store.hpp"
#include "registry.hpp"
#include "versions.hpp"

namespace attractor::server {

class Learning {
 public:
  Learning(const DaemonConfig& config, Store& store, SkillRegistry& registry,
           VersionWriter& versions, std::function<bool()> stopping)
      : config_(config),
        store_(store),
        registry_(registry),
        versions_(versions),
        stopping_(std::move(stopping)) {}

  /// Learns the queued batches of `skill` until none is left or the daemon stops. Returns false
  /// when the store failed (the skill is looked at again when woken).
  bool LearnQueued(const std::string& skill);

 private:
  void LearnBatch(const std::string& skill, const BatchRecord& record);

  const DaemonConfig& config_;
  Store& store_;
  SkillRegistry& registry_;
  VersionWriter& versions_;
  std::function<bool()> stopping_;
};

}  // namespace attractor::server
