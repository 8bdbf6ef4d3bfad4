#pragma once
// The model topic: per skill, the store's active version. One part with its own lock, so that
// two publications of a skill never interleave. Each skill has its own writer, in the skill's
// partition (dds::ModelPartition): a controller's permissions grant the models of its skills.
#include <attractor.h>

#include <chrono>
#include <cstdint>
#include <map>
#include <mutex>
#include <string>

#include "attractor/dds/entity.hpp"
#include "attractor/server/store.hpp"
#include "ownership.hpp"
#include "registry.hpp"

namespace attractor::server {

class Publisher {
 public:
  static constexpr std::chrono::milliseconds kFirstAckWait{2000};

  /// `ownership` (may be null: every skill is this daemon's): with a shared store, only skills
  /// this daemon holds are published, each by a writer whose DDS ownership strength is its lease
  /// token (the model topic's ownership is EXCLUSIVE, so readers follow the newest owner even
  /// while an old one still writes).
  Publisher(Store& store, const dds::Participant& participant,
            const dds::Topic<attractor_msg_Model>& topic, SkillRegistry& registry,
            const Ownership* ownership = nullptr)
      : store_(store),
        participant_(participant),
        topic_(topic),
        registry_(registry),
        ownership_(ownership) {}

  /// Publishes the store's active version of `skill` if it is not what was published last
  /// (always when force); disposes the instance of a skill without one. The stored payload is
  /// checked again, stability included: an unstable model is never published.
  /// A writer's first write waits (at most kFirstAckWait, outside the lock) until every reader it
  /// matched has acknowledged it: a reader that the writer matched but that has not discovered
  /// the writer yet (e.g. a `watch` on a loaded machine) would otherwise miss that version when
  /// the next one replaces it (KEEP_LAST 1).
  /// @throws core::Error when the active version is missing or invalid, dds::DdsError.
  void PublishActive(const std::string& skill, bool force = false);
  /// Makes the skill's writer now, so that it is discovered by the model readers (e.g. a
  /// `watch`) while the skill's first version is learned: a reader matched only after the first
  /// versions were written would receive just the newest (KEEP_LAST 1). Ingest calls it for
  /// every accepted batch (a map lookup when the writer exists).
  void Prepare(const std::string& skill);
  /// The skill went to another daemon: its writer is deleted (not disposed, so readers keep the
  /// model until the new owner's arrives).
  void Forget(const std::string& skill);

 private:
  const dds::Writer<attractor_msg_Model>& WriterOf(const std::string& skill);

  Store& store_;
  const dds::Participant& participant_;
  const dds::Topic<attractor_msg_Model>& topic_;
  SkillRegistry& registry_;
  const Ownership* ownership_;
  std::mutex mu_;
  std::map<std::string, dds::Writer<attractor_msg_Model>> writers_;  // per skill
  std::map<std::string, std::int64_t> published_;
  // Skills whose writer has not written yet: its first write waits for the readers' acks.
  std::map<std::string, bool> unwritten_;
};

}  // namespace attractor::server
