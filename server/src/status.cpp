#include "status.hpp"

#include <dds/dds.h>
#include <spdlog/spdlog.h>

#include <algorithm>
#include <ctime>
#include <random>

#include "attractor/dds/convert.hpp"
#include "attractor/dds/security.hpp"
#include "attractor/dds/sequence.hpp"
#include "attractor/model/format.hpp"
#include "attractor/model/names.hpp"

namespace attractor::server {
namespace {

// Random (the clock alone could repeat for two daemons started at one instant), never 0.
std::uint64_t NewInstanceId() {
  std::random_device device;
  std::uint64_t id = 0;
  while (id == 0) id = (static_cast<std::uint64_t>(device()) << 32) ^ device();
  return id;
}

}  // namespace

using json = nlohmann::json;

std::string FormatTime(std::int64_t unix_ms) {
  const std::time_t seconds =
      static_cast<std::time_t>(unix_ms >= 0 ? unix_ms / 1000 : (unix_ms - 999) / 1000);
  const int ms = static_cast<int>(unix_ms - static_cast<std::int64_t>(seconds) * 1000);
  std::tm tm{};
  gmtime_r(&seconds, &tm);
  char buffer[64];
  std::snprintf(buffer, sizeof buffer, "%04d-%02d-%02dT%02d:%02d:%02d.%03dZ", tm.tm_year + 1900,
                tm.tm_mon + 1, tm.tm_mday, tm.tm_hour, tm.tm_min, tm.tm_sec, ms);
  return buffer;
}

StatusService::StatusService(const DaemonConfig& config, Store& store, SkillRegistry& registry,
                             StatusSignal& signal, dds::Writer<attractor_msg_DaemonStatus>& writer,
                             bool secured)
    : config_(config),
      store_(store),
      registry_(registry),
      signal_(signal),
      writer_(writer),
      security_profile_(secured ? "secured" : "plain"),
      store_id_(store.StoreId()),
      started_at_ms_(core::UnixMillisNow()),
      instance_id_(NewInstanceId()),
      started_steady_(SteadyClock::now()) {}

namespace {
// A skill's rows in the store, for the operator watching it grow (what retention would thin).
json StoredRows(const StoreCounts& c) {
  return json{{"batches", c.batches_queued + c.batches_learned + c.batches_failed + c.batches_held +
                              c.batches_excluded},
              {"versions", c.versions_ok + c.versions_failed}};
}
}  // namespace

// What retention removed from the skill so far, and what it would remove now (a dry run).
json StatusService::Retention(const std::string& skill, const StoreCounts& c,
                              const std::string& last) const {
  const RetentionReport would = store_.ApplyRetention(skill, config_.retention.policy, true);
  return json{{"thinned_versions", c.versions_thinned},
              {"thinned_batches", c.batches_thinned},
              {"would_remove_versions", would.versions_removed.size()},
              {"would_remove_batches", would.batches_removed},
              {"would_free_bytes", would.bytes_removed},
              {"last", last}};
}

json StatusService::Leases() const {
  json leases = json::array();
  if (!config_.shared_store()) return leases;
  try {
    for (const Lease& l : store_.ListLeases()) {
      leases.push_back({{"skill", l.skill},
                        {"daemon", l.owner},
                        {"token", l.token},
                        {"expires_at", FormatTime(l.expires_at_ms)}});
    }
  } catch (const std::exception& e) {
    leases.push_back({{"error", e.what()}});
  }
  return leases;
}

json StatusService::Json() const {
  return registry_.View([&](const RegistryData& d) {
    const std::vector<SkillInfo> infos = store_.ListSkills();
    json skills = json::array();
    std::uint32_t depth = 0;
    for (const SkillInfo& info : infos) {
      SkillCounts c;
      if (auto it = d.skills.find(info.name); it != d.skills.end()) c = it->second;
      depth += c.queue_depth;
      const StoreCounts rows = store_.Counts(info.name);
      skills.push_back(json{{"skill", info.name},
                            {"active_version", info.active_version.value_or(0)},
                            {"latest_version", info.latest_version.value_or(0)},
                            {"pinned", info.pinned},
                            {"queue_depth", c.queue_depth},
                            {"batches_accepted", c.accepted},
                            {"batches_duplicate", c.duplicate},
                            {"batches_rejected", c.rejected},
                            {"models_failed", c.failed},
                            {"quarantined", c.quarantine},
                            {"learning", c.learning},
                            {"consolidations", c.consolidations},
                            {"consolidations_failed", c.consolidations_failed},
                            {"last_consolidation", c.last_consolidation},
                            {"pending_review", store_.PendingCandidate(info.name).value_or(0)},
                            {"stored", StoredRows(rows)},
                            {"retention", Retention(info.name, rows, c.last_retention)}});
    }
    json recent = json::array();
    const std::size_t first = d.timings.size() > 20 ? d.timings.size() - 20 : 0;
    for (std::size_t i = first; i < d.timings.size(); ++i) {
      const VersionTiming& t = d.timings[i];
      recent.push_back(json{{"skill", t.skill},
                            {"version", t.version},
                            {"batch", t.batch},
                            {"batches", t.batches},
                            {"receive_s", t.receive_s},
                            {"validate_s", t.validate_s},
                            {"persist_s", t.persist_s},
                            {"queued_s", t.queued_s},
                            {"read_s", t.read_s},
                            {"learn_s", t.learn_s},
                            {"metrics_s", t.metrics_s},
                            {"store_s", t.store_s},
                            {"publish_s", t.publish_s},
                            {"other_s", t.other_s},
                            {"total_s", t.total_s}});
    }
    const DaemonCounters& k = d.counters;
    return json{{"daemon_id", config_.daemon_id},
                {"recent", std::move(recent)},
                {"started_at", FormatTime(started_at_ms_)},
                {"uptime_s", core::SecondsSince(started_steady_)},
                {"queue_depth", depth},
                {"batches_accepted", k.batches_accepted},
                {"batches_duplicate", k.batches_duplicate},
                {"batches_rejected", k.batches_rejected},
                {"batches_unavailable", k.batches_unavailable},
                {"models_published", k.models_published},
                {"models_failed", k.models_failed},
                {"admin_requests", k.admin_requests},
                {"batches_refused", k.batches_refused},
                {"admin_refused", k.admin_refused},
                {"last_refusal", d.last_refusal},
                {"security_profile", security_profile_},
                {"store_id", store_id_},
                {"store", config_.store_label()},
                {"store_bytes", store_.SizeBytes()},
                {"leases", Leases()},
                {"last_error", d.last_error},
                {"condition", d.condition},
                {"on_unlike_batch", std::string(ToString(config_.learning.on_unlike_batch))},
                {"consolidation",
                 {{"every_updates", config_.learning.consolidation.every_updates},
                  {"max_k_ratio", config_.learning.consolidation.max_k_ratio},
                  {"max_e_dot_ratio", config_.learning.consolidation.max_e_dot_ratio},
                  {"min_updates", config_.learning.consolidation.min_updates},
                  {"max_samples", config_.learning.consolidation_max_samples}}},
                {"retention",
                 {{"every_versions", config_.retention.every_versions},
                  {"keep_versions", config_.retention.policy.keep_versions},
                  {"hourly_hours", config_.retention.policy.hourly_hours},
                  {"daily_days", config_.retention.policy.daily_days},
                  {"keep_batches", config_.retention.policy.keep_batches},
                  {"min_batch_age_s", config_.retention.policy.min_batch_age_s},
                  {"reservoir_batches", config_.retention.policy.reservoir_batches}}},
                {"condition_since",
                 d.condition_since_ms ? json(FormatTime(d.condition_since_ms)) : json(nullptr)},
                {"skills", std::move(skills)}};
  });
}

void StatusService::Write() {
  registry_.View([&](const RegistryData& d) {
    const std::vector<SkillInfo> infos = store_.ListSkills();
    dds::Message<attractor_msg_DaemonStatus> msg;
    attractor_msg_DaemonStatus& s = msg.get();
    s.header.stamp = dds::WireNow();
    s.header.frame_id = dds::DupString("");
    s.daemon_id = dds::DupString(config_.daemon_id);
    s.started_at = dds::ToWireTime(started_at_ms_);
    s.uptime_s = core::SecondsSince(started_steady_);
    s.skills = dds::OwnedSequence<dds_sequence_attractor_msg_SkillStatus>(infos.size());
    s.skills._length = 0;  // filled below
    std::uint32_t depth = 0;
    for (const SkillInfo& info : infos) {
      attractor_msg_SkillStatus& k = s.skills._buffer[s.skills._length++];
      k = attractor_msg_SkillStatus{};
      k.skill = dds::DupString(info.name);
      k.active_version = static_cast<std::uint64_t>(info.active_version.value_or(0));
      k.latest_version = static_cast<std::uint64_t>(info.latest_version.value_or(0));
      k.pinned = info.pinned;
      if (auto it = d.skills.find(info.name); it != d.skills.end()) {
        const SkillCounts& c = it->second;
        k.queue_depth = c.queue_depth;
        k.batches_accepted = c.accepted;
        k.batches_duplicate = c.duplicate;
        k.batches_rejected = c.rejected;
        k.models_failed = c.failed;
        k.learning = c.learning;
        k.quarantined = dds::DupString(c.quarantine);
        depth += c.queue_depth;
      }
      if (k.quarantined == nullptr) k.quarantined = dds::DupString("");
    }
    const DaemonCounters& counters = d.counters;
    s.queue_depth = depth;
    s.batches_accepted = counters.batches_accepted;
    s.batches_duplicate = counters.batches_duplicate;
    s.batches_rejected = counters.batches_rejected;
    s.models_published = counters.models_published;
    s.models_failed = counters.models_failed;
    s.admin_requests = counters.admin_requests;
    s.last_error = dds::DupString(d.last_error);
    s.last_error_at = d.last_error_ms ? dds::ToWireTime(d.last_error_ms) : attractor_msg_Time{};
    s.batches_unavailable = counters.batches_unavailable;
    s.condition = dds::DupString(d.condition);
    s.batches_refused = counters.batches_refused;
    s.admin_refused = counters.admin_refused;
    s.last_refusal = dds::DupString(d.last_refusal);
    s.security_profile = dds::DupString(security_profile_);
    s.store_id = dds::DupString(store_id_);
    s.instance_id = instance_id_;
    s.condition_since =
        d.condition_since_ms ? dds::ToWireTime(d.condition_since_ms) : attractor_msg_Time{};
    writer_.Write(s);
    return 0;
  });
}

void StatusService::Loop(const std::function<bool()>& stopping) {
  const auto period = std::chrono::duration_cast<SteadyClock::duration>(
      std::chrono::duration<double>(config_.status_period_s));
  auto next = SteadyClock::now();
  for (;;) {
    // Changes are reported at most every 50 ms; otherwise once per period.
    signal_.WaitUntil(next, stopping);
    if (stopping()) return;
    try {
      Write();
    } catch (const std::exception& e) {
      spdlog::error("status: {}", e.what());
    }
    next = SteadyClock::now() + period;
    signal_.Pause(SteadyClock::now() + std::chrono::milliseconds(50), stopping);
    if (stopping()) return;
  }
}

}  // namespace attractor::server
