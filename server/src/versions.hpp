#pragma once
// Versions in the store: adding one (stored before it is published; a failed one never is) and
// reading a skill's head, the newest learned version with its learner state.
#include <optional>
#include <string>

#include "attractor/server/store.hpp"
#include "learner.hpp"
#include "publisher.hpp"
#include "registry.hpp"

namespace attractor::server {

class VersionWriter {
 public:
  VersionWriter(Store& store, SkillRegistry& registry, Publisher& publisher)
      : store_(store), registry_(registry), publisher_(publisher) {}

  /// Stores the version (with its learner state and the marking of its batches, one
  /// transaction), takes its batches off the skill's queue count and publishes it if it became
  /// active. A failed version is counted and reported, never published. timing may be null;
  /// else its store and publish times are filled in and it is recorded (before publishing).
  AddVersionResult Add(const std::string& skill, const NewModelVersion& version,
                       VersionTiming* timing);

  /// The newest ok version and its learner state (rebuilt from the model when the version has
  /// none), if the skill has one.
  std::optional<Head> HeadOf(const std::string& skill);

  /// The number the next version of `skill` gets.
  std::int64_t NextVersion(const std::string& skill);

 private:
  Store& store_;
  SkillRegistry& registry_;
  Publisher& publisher_;
};

}  // namespace attractor::server
