#pragma once
// Versions in the store, made one way: named (NextName: the next number, and its parent), learned
// (learner.hpp's Learn, or ImportedVersion) and added (Add: stored before it is published; a
// failed one never is). And a skill's newest good version: its head (with its learner state) for
// the next update, and its facts when the daemon resumes.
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

  /// The newest ok version of `skill` (its model parsed without the stability requirement, to
  /// read its facts), if it has one.
  std::optional<core::ModelFile> NewestGood(const std::string& skill);

  /// What the next version of `skill` is parented on.
  enum class Parent {
    kNewestGood,  ///< the version it updates (learning): the newest ok one
    kActive,      ///< the version active now (a refit replaces it)
    kNone,        ///< none (an import)
  };
  /// The name of the next version of `skill`: the next number, its parent, `source` and
  /// `notes` (learner.hpp's VersionName).
  VersionName NextName(const std::string& skill, Parent parent, std::string source,
                       std::string notes = "");

  /// The number the next version of `skill` gets.
  std::int64_t NextVersion(const std::string& skill);

 private:
  Store& store_;
  SkillRegistry& registry_;
  Publisher& publisher_;
};

}  // namespace attractor::server
