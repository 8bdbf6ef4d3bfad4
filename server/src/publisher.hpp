#pragma once
// The model topic: per skill, the store's active version. One part with its own lock, so that
// two publications of a skill never interleave.
#include <attractor.h>

#include <cstdint>
#include <map>
#include <mutex>
#include <string>

#include "attractor/dds/entity.hpp"
#include "attractor/server/store.hpp"
#include "registry.hpp"

namespace attractor::server {

class Publisher {
 public:
  Publisher(Store& store, dds::Writer<attractor_msg_Model>& writer, SkillRegistry& registry)
      : store_(store), writer_(writer), registry_(registry) {}

  /// Publishes the store's active version of `skill` if it is not what was published last
  /// (always when force); disposes the instance of a skill without one. The stored payload is
  /// checked again, stability included: an unstable model is never published.
  /// @throws core::Error when the active version is missing or invalid, dds::DdsError.
  void PublishActive(const std::string& skill, bool force = false);

 private:
  Store& store_;
  dds::Writer<attractor_msg_Model>& writer_;
  SkillRegistry& registry_;
  std::mutex mu_;
  std::map<std::string, std::int64_t> published_;
};

}  // namespace attractor::server
