#include "registry.hpp"

#include <spdlog/spdlog.h>

#include <algorithm>
#include <utility>

#include "attractor/model/names.hpp"

namespace attractor::server {
namespace {
constexpr std::size_t kMaxTimings = 1000;
}  // namespace

void StatusSignal::Raise() {
  {
    std::lock_guard lock(mu_);
    raised_ = true;
  }
  cv_.notify_all();
}

void StatusSignal::Notify() {
  { std::lock_guard lock(mu_); }
  cv_.notify_all();
}

SkillFacts SkillRegistry::Facts(const std::string& skill) const {
  std::lock_guard lock(mu_);
  const auto it = runtime_.find(skill);
  return it == runtime_.end() ? SkillFacts{} : it->second.facts;
}

void SkillRegistry::LearnFacts(const std::string& skill, int dim,
                               const Eigen::VectorXd& attractor) {
  std::lock_guard lock(mu_);
  SkillFacts& f = runtime_[skill].facts;
  if (!f.dim) {
    f.dim = dim;
    f.attractor = attractor;
  }
}

void SkillRegistry::SetFacts(const std::string& skill, SkillFacts facts) {
  std::lock_guard lock(mu_);
  runtime_[skill].facts = std::move(facts);
}

void SkillRegistry::CountRejected(const std::string& skill) {
  {
    std::lock_guard lock(mu_);
    ++data_.counters.batches_rejected;
    if (auto it = data_.skills.find(skill); it != data_.skills.end()) ++it->second.rejected;
  }
  status_.Raise();
}

void SkillRegistry::CountUnavailable() {
  {
    std::lock_guard lock(mu_);
    ++data_.counters.batches_unavailable;
  }
  status_.Raise();
}

void SkillRegistry::CountDuplicate(const std::string& skill, const std::string& label) {
  {
    std::lock_guard lock(mu_);
    ++data_.counters.batches_duplicate;
    ++data_.skills[skill].duplicate;
    // The duplicate's own record goes; the stored original's, still queued, stays.
    auto& ingest = runtime_[skill].ingest;
    if (auto it = ingest.find(label); it != ingest.end() && !it->second.accepted) ingest.erase(it);
  }
  status_.Raise();
}

void SkillRegistry::CountAccepted(const std::string& skill, const std::string& label,
                                  double persist_s) {
  {
    std::lock_guard lock(mu_);
    SkillCounts& c = data_.skills[skill];
    ++c.accepted;
    ++c.queue_depth;
    ++data_.counters.batches_accepted;
    auto& ingest = runtime_[skill].ingest;
    if (auto it = ingest.find(label); it != ingest.end()) {
      it->second.persist_s = persist_s;
      it->second.acked_at = SteadyClock::now();
      it->second.accepted = true;
    }
  }
  status_.Raise();
}

void SkillRegistry::RecordIngest(const std::string& skill, const std::string& label,
                                 double receive_s, double validate_s) {
  const SteadyClock::time_point now = SteadyClock::now();
  const auto received = now - std::chrono::duration_cast<SteadyClock::duration>(
                                  std::chrono::duration<double>(receive_s + validate_s));
  std::lock_guard lock(mu_);
  // A re-send of a batch already accepted (and queued) keeps the original's timing.
  auto& ingest = runtime_[skill].ingest;
  if (auto it = ingest.find(label); it != ingest.end() && it->second.accepted) return;
  ingest[label] = IngestTiming{receive_s, validate_s, 0.0, received, now, false};
}

std::optional<IngestTiming> SkillRegistry::TakeIngest(const std::string& skill,
                                                      const std::string& label) {
  std::lock_guard lock(mu_);
  auto& ingest = runtime_[skill].ingest;
  const auto it = ingest.find(label);
  if (it == ingest.end()) return std::nullopt;
  IngestTiming t = it->second;
  ingest.erase(it);
  return t;
}

void SkillRegistry::SetQueued(const std::string& skill, std::uint32_t depth) {
  {
    std::lock_guard lock(mu_);
    data_.skills[skill].queue_depth = depth;
  }
  status_.Raise();
}

void SkillRegistry::Dequeue(const std::string& skill, std::size_t batches) {
  {
    std::lock_guard lock(mu_);
    SkillCounts& c = data_.skills[skill];
    c.queue_depth -= std::min<std::uint32_t>(c.queue_depth, static_cast<std::uint32_t>(batches));
  }
  status_.Raise();
}

std::uint32_t SkillRegistry::QueueDepth(const std::string& skill) const {
  std::lock_guard lock(mu_);
  const auto it = data_.skills.find(skill);
  return it == data_.skills.end() ? 0 : it->second.queue_depth;
}

void SkillRegistry::Forget(const std::string& skill) {
  {
    std::lock_guard lock(mu_);
    runtime_[skill] = Runtime{};
    data_.skills[skill].queue_depth = 0;
    data_.skills[skill].quarantine.clear();
  }
  status_.Raise();
}

void SkillRegistry::SetLearning(const std::string& skill, bool learning) {
  {
    std::lock_guard lock(mu_);
    data_.skills[skill].learning = learning;
  }
  status_.Raise();
}

void SkillRegistry::RecordConsolidation(const std::string& skill, std::int64_t after, bool ok,
                                        const std::string& what) {
  {
    std::lock_guard lock(mu_);
    SkillCounts& c = data_.skills[skill];
    ++(ok ? c.consolidations : c.consolidations_failed);
    c.consolidation_failed_after = ok ? 0 : after;
    c.last_consolidation = what;
  }
  status_.Raise();
}

void SkillRegistry::RecordRetention(const std::string& skill, const std::string& what) {
  {
    std::lock_guard lock(mu_);
    data_.skills[skill].last_retention = what;
  }
  status_.Raise();
}

std::int64_t SkillRegistry::ConsolidationFailedAfter(const std::string& skill) const {
  std::lock_guard lock(mu_);
  const auto it = data_.skills.find(skill);
  return it == data_.skills.end() ? 0 : it->second.consolidation_failed_after;
}

void SkillRegistry::Quarantine(const std::string& skill, const std::string& reason) {
  {
    std::lock_guard lock(mu_);
    data_.skills[skill].quarantine = reason;
  }
  NoteError("skill " + skill + " quarantined: " + reason);
}

void SkillRegistry::Release(const std::string& skill) {
  {
    std::lock_guard lock(mu_);
    auto it = data_.skills.find(skill);
    if (it == data_.skills.end() || it->second.quarantine.empty()) return;
    it->second.quarantine.clear();
  }
  spdlog::info("skill {}: quarantine lifted", skill);
  status_.Raise();
}

std::string SkillRegistry::QuarantineOf(const std::string& skill) const {
  std::lock_guard lock(mu_);
  auto it = data_.skills.find(skill);
  return it == data_.skills.end() ? std::string() : it->second.quarantine;
}

void SkillRegistry::CountPublished() {
  {
    std::lock_guard lock(mu_);
    ++data_.counters.models_published;
  }
  status_.Raise();
}

void SkillRegistry::CountFailedModel(const std::string& skill) {
  {
    std::lock_guard lock(mu_);
    ++data_.counters.models_failed;
    ++data_.skills[skill].failed;
  }
  status_.Raise();
}

void SkillRegistry::CountRefused(bool admin, const std::string& refusal) {
  {
    std::lock_guard lock(mu_);
    ++(admin ? data_.counters.admin_refused : data_.counters.batches_refused);
    data_.last_refusal = refusal;
  }
  status_.Raise();
}

void SkillRegistry::CountAdminRequest() {
  std::lock_guard lock(mu_);
  ++data_.counters.admin_requests;
}

void SkillRegistry::AddTiming(VersionTiming timing) {
  {
    std::lock_guard lock(mu_);
    data_.timings.push_back(std::move(timing));
    while (data_.timings.size() > kMaxTimings) data_.timings.pop_front();
  }
  status_.Raise();
}

void SkillRegistry::UpdateTiming(const VersionTiming& timing) {
  std::lock_guard lock(mu_);
  for (auto it = data_.timings.rbegin(); it != data_.timings.rend(); ++it) {
    if (it->skill == timing.skill && it->version == timing.version) {
      *it = timing;
      return;
    }
  }
}

void SkillRegistry::NoteError(const std::string& error) {
  spdlog::error("{}", error);
  {
    std::lock_guard lock(mu_);
    data_.last_error = error;
    data_.last_error_ms = core::UnixMillisNow();
  }
  status_.Raise();
}

void SkillRegistry::SetCondition(const std::string& condition) {
  {
    std::lock_guard lock(mu_);
    if (data_.condition == condition) return;
    if (data_.condition.empty()) data_.condition_since_ms = core::UnixMillisNow();
    data_.condition = condition;
    data_.last_error = condition;
    data_.last_error_ms = core::UnixMillisNow();
  }
  spdlog::error("{}", condition);
  status_.Raise();
}

void SkillRegistry::ClearCondition() {
  std::string was;
  {
    std::lock_guard lock(mu_);
    if (data_.condition.empty()) return;
    was = std::exchange(data_.condition, std::string());
    data_.condition_since_ms = 0;
  }
  spdlog::info("condition over: {}", was);
  status_.Raise();
}

std::string SkillRegistry::condition() const {
  std::lock_guard lock(mu_);
  return data_.condition;
}

DaemonCounters SkillRegistry::counters() const {
  std::lock_guard lock(mu_);
  return data_.counters;
}

std::size_t SkillRegistry::queue_depth() const {
  std::lock_guard lock(mu_);
  std::size_t n = 0;
  for (const auto& [name, c] : data_.skills) n += c.queue_depth;
  return n;
}

std::vector<VersionTiming> SkillRegistry::timings() const {
  std::lock_guard lock(mu_);
  return {data_.timings.begin(), data_.timings.end()};
}

std::vector<std::string> SkillRegistry::skills() const {
  std::lock_guard lock(mu_);
  std::vector<std::string> out;
  for (const auto& [name, c] : data_.skills) out.push_back(name);
  return out;
}

}  // namespace attractor::server
