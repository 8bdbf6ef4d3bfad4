#pragma once
// Which skills this daemon serves. With its own store (a SQLite file) it serves every skill.
// With a store that several daemons share (PostgreSQL), skills are divided by leases in the store
// (Store::ClaimSkill): a daemon serves a skill (acknowledges its batches, learns it, publishes
// its model, answers its admin requests) only while it holds the skill's lease, and the lease of
// the skill "" makes it the one that answers requests naming no skill. Leases are renewed by a
// heartbeat every lease_s / 4; a daemon that stops renewing (killed, paused, cut off) loses its
// skills lease_s after its last renewal, and the others take them at their next look: the least
// loaded first. Every write of an owner is fenced by its token (Store::FenceWrites), and the
// token is the DDS ownership strength of its model writer, so a paused old owner can neither
// write to the store nor outweigh the new owner on the model topic.
#include <chrono>
#include <condition_variable>
#include <cstdint>
#include <functional>
#include <map>
#include <mutex>
#include <string>

#include "attractor/server/config.hpp"
#include "attractor/server/store.hpp"
#include "registry.hpp"

namespace attractor::server {

class Ownership {
 public:
  struct Hooks {
    /// The daemon now holds `skill` (taken at a look or on a first batch or request): load its
    /// state from the store, publish its active version, learn its queued batches.
    std::function<void(const std::string& skill)> gained;
    /// It no longer does (another daemon holds it): stop publishing and learning it.
    std::function<void(const std::string& skill)> lost;
  };

  /// `hooks` are called from Serves and Look (not before the first call of either).
  Ownership(const DaemonConfig& config, Store& store, SkillRegistry& registry, Hooks hooks = {});

  /// Whether skills are divided by leases (a shared store).
  bool shared() const { return shared_; }

  /// Whether this daemon serves `skill` ("" = requests naming no skill): always with its own
  /// store; with a shared store when it holds the lease or takes it now. A skill another daemon
  /// holds is not asked for again until that lease could have expired.
  bool Serves(const std::string& skill);

  /// Whether this daemon holds `skill` now (no store access). Always true with its own store.
  bool Owns(const std::string& skill) const;

  /// The lease token of a held skill (0 with its own store): the model writer's DDS ownership
  /// strength.
  std::int32_t Strength(const std::string& skill) const;

  /// One heartbeat (leases renewed, lost ones reported) and a look for skills without a live
  /// owner, which it takes when it is the least loaded. No-op with its own store. Store errors
  /// are logged and noted, not thrown: the next look tries again.
  void Look();

  /// Looks every lease_s / 4 until `stopping()`.
  void Loop(const std::function<bool()>& stopping);

  /// Ends Loop's wait at once (the daemon stops).
  void Wake() { wake_.notify_all(); }

  /// Hands every lease back (a clean stop): the others take the skills at their next look.
  void Release();

  /// A fenced write failed: `skill` was taken by another daemon.
  void NoteLost(const std::string& skill);

  /// Skills held, for the status.
  std::size_t held() const;

 private:
  void Gain(const std::string& skill, std::int64_t token);

  const std::string daemon_;
  Store& store_;
  SkillRegistry& registry_;
  const bool shared_;
  const std::int64_t ttl_ms_;
  Hooks hooks_;
  mutable std::mutex mu_;
  std::map<std::string, std::int64_t> owned_;  // skill -> token
  // Skills another daemon holds (or was left): not asked for before this time [Unix ms].
  std::map<std::string, std::int64_t> elsewhere_;
  std::mutex wake_mu_;
  std::condition_variable wake_;
};

}  // namespace attractor::server
