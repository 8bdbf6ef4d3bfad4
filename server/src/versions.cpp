#include "versions.hpp"

#include <spdlog/spdlog.h>

#include <algorithm>

#include "attractor/model/format.hpp"
#include "attractor/model/model_io.hpp"

namespace attractor::server {

AddVersionResult VersionWriter::Add(const std::string& skill, const NewModelVersion& version,
                                    VersionTiming* timing) {
  const auto t0 = SteadyClock::now();
  const bool ok = version.status == VersionStatus::kOk;
  const std::string reason = version.failure_reason;
  const std::size_t consumed = version.learned_batches.size();
  AddVersionResult result = store_.AddModelVersion(skill, version);
  if (timing != nullptr) timing->store_s = core::SecondsSince(t0);
  // The batches it consumed are no longer queued: count that before anyone sees the model.
  registry_.Dequeue(skill, consumed);
  spdlog::info("{} v{} stored ({}, K = {}, {}){}", skill, result.info.version, ok ? "ok" : "FAILED",
               result.info.k, ToString(result.activation), ok ? "" : ": " + reason);
  if (!ok) {
    if (timing != nullptr) {
      timing->version = result.info.version;
      registry_.AddTiming(*timing);
    }
    registry_.CountFailedModel(skill);
    registry_.NoteError(skill + " v" + std::to_string(result.info.version) +
                        " failed its checks: " + reason);
    return result;
  }
  // The timing is recorded before the version is published: whoever sees the model also
  // finds its timing (the publish time is filled in after).
  if (timing != nullptr) {
    timing->version = result.info.version;
    registry_.AddTiming(*timing);
  }
  const auto t1 = SteadyClock::now();
  publisher_.PublishActive(skill);
  if (timing != nullptr) {
    timing->publish_s = core::SecondsSince(t1);
    registry_.UpdateTiming(*timing);
  }
  return result;
}

std::optional<core::ModelFile> VersionWriter::NewestGood(const std::string& skill) {
  const std::vector<ModelVersionInfo> versions = store_.ListVersions(skill);
  for (auto it = versions.rbegin(); it != versions.rend(); ++it) {
    if (it->status != VersionStatus::kOk) continue;
    const std::optional<ModelVersion> v = store_.GetVersion(skill, it->version);
    if (!v) return std::nullopt;
    core::LoadOptions lenient;
    lenient.require_stable = false;
    return core::ParseModel(v->payload, lenient, skill);
  }
  return std::nullopt;
}

VersionName VersionWriter::NextName(const std::string& skill, Parent parent, std::string source,
                                    std::string notes) {
  VersionName name;
  name.skill = skill;
  name.version = NextVersion(skill);
  name.source = std::move(source);
  name.notes = std::move(notes);
  if (parent == Parent::kActive) {
    if (const std::optional<SkillInfo> info = store_.GetSkill(skill);
        info && info->active_version) {
      name.parent = *info->active_version;
    }
  } else if (parent == Parent::kNewestGood) {
    const std::vector<ModelVersionInfo> versions = store_.ListVersions(skill);
    for (auto it = versions.rbegin(); it != versions.rend(); ++it) {
      if (it->status == VersionStatus::kOk) {
        name.parent = it->version;
        break;
      }
    }
  }
  return name;
}

std::optional<Head> VersionWriter::HeadOf(const std::string& skill) {
  const std::vector<ModelVersionInfo> versions = store_.ListVersions(skill);
  for (auto it = versions.rbegin(); it != versions.rend(); ++it) {
    if (it->status != VersionStatus::kOk) continue;
    if (std::optional<Bytes> state = store_.GetLearnerState(skill, it->version)) {
      return Head{it->version,
                  core::ParseLearnerState(*state, {}, skill + " v" + std::to_string(it->version))};
    }
    // An ok version without a state (not written by this daemon): rebuild it from the model.
    const std::optional<ModelVersion> v = store_.GetVersion(skill, it->version);
    const core::ModelFile model = core::ParseModel(v->payload, {}, skill);
    const double n = std::max<double>(static_cast<double>(model.metadata.n_points),
                                      static_cast<double>(model.params.size()));
    return Head{it->version, core::StartLearner(model, n)};
  }
  return std::nullopt;
}

std::int64_t VersionWriter::NextVersion(const std::string& skill) {
  const std::optional<SkillInfo> info = store_.GetSkill(skill);
  return info && info->latest_version ? *info->latest_version + 1 : 1;
}

}  // namespace attractor::server
