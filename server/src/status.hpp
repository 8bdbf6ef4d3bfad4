#pragma once
// The daemon's status: the latched DaemonStatus topic (rewritten every status_period_s and soon
// after every change) and the STATUS admin reply's JSON document, both from one snapshot of the
// store's view and the registry's counts.
#include <attractor.h>

#include <chrono>
#include <cstdint>
#include <functional>
#include <nlohmann/json.hpp>
#include <string>

#include "attractor/dds/entity.hpp"
#include "attractor/server/config.hpp"
#include "attractor/server/store.hpp"
#include "registry.hpp"

namespace attractor::server {

/// RFC 3339 UTC with milliseconds, e.g. "2026-12-14T23:10:00.123Z".
std::string FormatTime(std::int64_t unix_ms);

class StatusService {
 public:
  StatusService(const DaemonConfig& config, Store& store, SkillRegistry& registry,
                StatusSignal& signal, dds::Writer<attractor_msg_DaemonStatus>& writer,
                bool secured);

  /// The STATUS reply's document. With a shared store it lists the skills' leases ("leases":
  /// skill, daemon, token, expires_at; the skill "" is the requests naming no skill).
  nlohmann::json Json() const;
  /// Writes the status topic once.
  void Write();
  /// Writes it at least every status_period_s and at most every 50 ms after a change, until
  /// stopping() (the caller notifies the signal when it stops).
  void Loop(const std::function<bool()>& stopping);
  /// When this daemon started (Unix ms) and its store's identity, as on the status topic.
  std::int64_t started_at_ms() const { return started_at_ms_; }
  const std::string& store_id() const { return store_id_; }
  /// This process's id on the status topic (random, never 0): two live daemons with one
  /// daemon_id have different instance ids.
  std::uint64_t instance_id() const { return instance_id_; }

 private:
  nlohmann::json Leases() const;
  /// `rows`: Store::Counts(skill).
  nlohmann::json Retention(const std::string& skill, const StoreCounts& rows,
                           const std::string& last) const;

  const DaemonConfig& config_;
  Store& store_;
  SkillRegistry& registry_;
  StatusSignal& signal_;
  dds::Writer<attractor_msg_DaemonStatus>& writer_;
  std::string security_profile_;  ///< "secured" or "plain" (what the participant runs)
  std::string store_id_;          ///< Store::StoreId(), read once
  std::int64_t started_at_ms_;
  std::uint64_t instance_id_;
  SteadyClock::time_point started_steady_;
};

}  // namespace attractor::server
