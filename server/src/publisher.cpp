#include "publisher.hpp"

#include <spdlog/spdlog.h>

#include <chrono>
#include <utility>

#include "attractor/dds/convert.hpp"
#include "attractor/model/error.hpp"
#include "attractor/model/model_io.hpp"

namespace attractor::server {

const dds::Writer<attractor_msg_Model>& Publisher::WriterOf(const std::string& skill) {
  auto it = writers_.find(skill);
  if (it == writers_.end()) {
    const std::int32_t strength = ownership_ != nullptr ? ownership_->Strength(skill) : 0;
    it = writers_.try_emplace(skill, participant_, topic_, dds::ModelWriterQos(skill, strength))
             .first;
    unwritten_[skill] = true;
  }
  return it->second;
}

void Publisher::Prepare(const std::string& skill) {
  std::lock_guard lock(mu_);
  if (ownership_ != nullptr && !ownership_->Owns(skill)) return;
  WriterOf(skill);
}

void Publisher::Forget(const std::string& skill) {
  std::lock_guard lock(mu_);
  writers_.erase(skill);
  unwritten_.erase(skill);
  published_.erase(skill);
}

void Publisher::PublishActive(const std::string& skill, bool force) {
  std::unique_lock lock(mu_);
  if (ownership_ != nullptr && !ownership_->Owns(skill)) return;  // another daemon's
  const std::optional<SkillInfo> info = store_.GetSkill(skill);
  const auto last = published_.find(skill);
  if (!info || !info->active_version) {
    if (last != published_.end()) {
      dds::Message<attractor_msg_Model> key;
      key->skill = dds::DupString(skill);
      key->header.frame_id = dds::DupString("");
      key->layout = dds::DupString("row-major");
      key->variant = dds::DupString("");
      key->clustering = dds::DupString("");
      WriterOf(skill).Dispose(key.get());
      writers_.erase(skill);  // disposed first: readers see the skill deleted, not orphaned
      unwritten_.erase(skill);
      published_.erase(last);
      spdlog::info("{}: model instance disposed (no active version)", skill);
    }
    return;
  }
  if (!force && last != published_.end() && last->second == *info->active_version) return;
  const std::optional<ModelVersion> version = store_.GetVersion(skill, *info->active_version);
  if (!version) throw core::Error(skill + ": active version missing from the store");
  const core::ModelFile model =
      core::ParseModel(version->payload, {}, skill + " v" + std::to_string(*info->active_version));
  const dds::Message<attractor_msg_Model> msg = dds::ToWire(model);
  // Counted before the write, so that a status asked for after the model arrives includes it.
  registry_.CountPublished();
  const dds::Writer<attractor_msg_Model>& writer = WriterOf(skill);
  writer.Write(msg.get());
  published_[skill] = *info->active_version;
  spdlog::info("{} v{} published (K = {})", skill, *info->active_version, model.params.size());
  const bool first = std::exchange(unwritten_[skill], false);
  if (!first) return;
  // Outside the lock: ingest (Prepare) and other skills' publications go on meanwhile. The
  // writer may be deleted by then (the skill disposed): the wait then fails, which is harmless.
  lock.unlock();
  if (!writer.WaitForAcks(kFirstAckWait)) {
    spdlog::debug("{}: not every model reader acknowledged the first version within {} ms", skill,
                  kFirstAckWait.count());
  }
}

}  // namespace attractor::server
