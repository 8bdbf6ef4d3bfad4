#include "ownership.hpp"

#include <spdlog/spdlog.h>

#include <algorithm>
#include <chrono>
#include <limits>
#include <set>
#include <string>
#include <vector>

#include "attractor/model/names.hpp"

namespace attractor::server {
namespace {

std::string Shown(const std::string& skill) {
  return skill.empty() ? std::string("the requests naming no skill") : "skill " + skill;
}

}  // namespace

Ownership::Ownership(const DaemonConfig& config, Store& store, SkillRegistry& registry, Hooks hooks)
    : daemon_(config.daemon_id),
      store_(store),
      registry_(registry),
      shared_(config.shared_store()),
      ttl_ms_(static_cast<std::int64_t>(config.lease_s * 1000.0)),
      hooks_(std::move(hooks)) {
  if (shared_) store_.FenceWrites(daemon_);
}

bool Ownership::Owns(const std::string& skill) const {
  if (!shared_) return true;
  std::lock_guard lock(mu_);
  return owned_.count(skill) != 0;
}

std::int32_t Ownership::Strength(const std::string& skill) const {
  if (!shared_) return 0;
  std::lock_guard lock(mu_);
  const auto it = owned_.find(skill);
  if (it == owned_.end()) return 0;
  return static_cast<std::int32_t>(
      std::min<std::int64_t>(it->second, std::numeric_limits<std::int32_t>::max()));
}

std::size_t Ownership::held() const {
  std::lock_guard lock(mu_);
  return owned_.size();
}

bool Ownership::Serves(const std::string& skill) {
  if (!shared_) return true;
  {
    std::lock_guard lock(mu_);
    if (owned_.count(skill) != 0) return true;
    if (const auto it = elsewhere_.find(skill);
        it != elsewhere_.end() && it->second > core::UnixMillisNow()) {
      return false;
    }
  }
  Lease lease;
  try {
    lease = store_.ClaimSkill(skill, daemon_, ttl_ms_);
  } catch (const std::exception& e) {
    registry_.SetCondition("storage: cannot claim " + Shown(skill) + ": " + e.what());
    return false;  // not answered: its sender re-sends, and a daemon that can claim it answers
  }
  if (lease.owner == daemon_) {
    Gain(skill, lease.token);
    return true;
  }
  std::lock_guard lock(mu_);
  // Held by (or just given to) another: not asked again while its lease lasts.
  elsewhere_[skill] = lease.expires_at_ms;
  return false;
}

void Ownership::Gain(const std::string& skill, std::int64_t token) {
  {
    std::lock_guard lock(mu_);
    if (!owned_.emplace(skill, token).second) return;
    elsewhere_.erase(skill);
  }
  spdlog::info("{}: now served by this daemon (lease token {})", Shown(skill), token);
  if (hooks_.gained && !skill.empty()) hooks_.gained(skill);
}

void Ownership::NoteLost(const std::string& skill) {
  {
    std::lock_guard lock(mu_);
    if (owned_.erase(skill) == 0) return;
    elsewhere_.erase(skill);
  }
  spdlog::warn("{}: lost to another daemon (its lease expired and was taken)", Shown(skill));
  if (hooks_.lost && !skill.empty()) hooks_.lost(skill);
}

void Ownership::Look() {
  if (!shared_) return;
  try {
    const std::vector<Lease> held = store_.Heartbeat(daemon_, ttl_ms_);
    std::set<std::string> still;
    for (const Lease& l : held) still.insert(l.skill);
    std::vector<std::string> lost;
    {
      std::lock_guard lock(mu_);
      for (const auto& [skill, token] : owned_) {
        if (still.count(skill) == 0) lost.push_back(skill);
      }
    }
    for (const std::string& skill : lost) NoteLost(skill);
    // Leases another daemon gave this one (it saw the skill first and this one was the least
    // loaded).
    for (const Lease& l : held) {
      if (!Owns(l.skill)) Gain(l.skill, l.token);
    }
    // Skills without a live owner: every skill in the store, and "" (requests naming none).
    const std::int64_t now = core::UnixMillisNow();
    std::map<std::string, Lease> leases;
    for (Lease& l : store_.ListLeases()) leases.emplace(l.skill, std::move(l));
    std::vector<std::string> candidates{""};
    for (const SkillInfo& info : store_.ListSkills()) candidates.push_back(info.name);
    for (const std::string& skill : candidates) {
      const auto it = leases.find(skill);
      if (it != leases.end() && it->second.expires_at_ms > now) continue;  // live
      if (Owns(skill)) continue;
      const Lease claim = store_.ClaimSkill(skill, daemon_, ttl_ms_);
      if (claim.owner == daemon_) Gain(skill, claim.token);
    }
    registry_.ClearCondition();
  } catch (const std::exception& e) {
    registry_.SetCondition(std::string("storage: lease heartbeat failed: ") + e.what() +
                           " (the skills stay served until their leases expire)");
    spdlog::warn("lease heartbeat failed: {}", e.what());
  }
}

void Ownership::Loop(const std::function<bool()>& stopping) {
  if (!shared_) return;
  const auto period = std::chrono::milliseconds(std::max<std::int64_t>(ttl_ms_ / 4, 1));
  while (!stopping()) {
    Look();
    std::unique_lock lock(wake_mu_);
    wake_.wait_for(lock, period, stopping);
  }
}

void Ownership::Release() {
  if (!shared_) return;
  try {
    store_.ReleaseLeases(daemon_);
    std::lock_guard lock(mu_);
    owned_.clear();
    spdlog::info("leases released: the other daemons take this daemon's skills");
  } catch (const std::exception& e) {
    spdlog::warn(
        "cannot release the leases ({}): the other daemons take the skills when they "
        "expire",
        e.what());
  }
}

}  // namespace attractor::server
