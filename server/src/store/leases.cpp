// The leases of a shared store: a daemon's heartbeat, claiming a skill, handing skills back,
// and the fencing of every write by the lease it holds.
#include <string>
#include <vector>

#include "attractor/model/error.hpp"
#include "attractor/server/store.hpp"
#include "store_internal.hpp"

namespace attractor::server {

using namespace internal;  // the connection, statements and row helpers (store_internal.hpp)

namespace {

void CheckLeaseArguments(std::string_view daemon, std::int64_t ttl_ms, std::string_view what) {
  ATTRACTOR_THROW_UNLESS(!daemon.empty(), std::string(what) + " daemon = '': must not be empty");
  ATTRACTOR_THROW_UNLESS(
      ttl_ms >= 1, std::string(what) + " ttl_ms = " + std::to_string(ttl_ms) + ": must be >= 1");
}

void MarkAlive(const Connection& db, std::string_view daemon, std::int64_t now) {
  Statement s(db,
              "INSERT INTO daemons (id, seen_at) VALUES (?1, ?2)"
              " ON CONFLICT (id) DO UPDATE SET seen_at = excluded.seen_at");
  s.BindText(1, daemon).BindInt64(2, now).Run();
}

void WriteLease(const Connection& db, const Lease& lease) {
  Statement s(db,
              "INSERT INTO skill_leases (skill, owner, token, expires_at) VALUES (?1, ?2, ?3, ?4)"
              " ON CONFLICT (skill) DO UPDATE SET owner = excluded.owner,"
              " token = excluded.token, expires_at = excluded.expires_at");
  s.BindText(1, lease.skill)
      .BindText(2, lease.owner)
      .BindInt64(3, lease.token)
      .BindInt64(4, lease.expires_at_ms)
      .Run();
}

Lease ReadLease(const Statement& s) {
  return Lease{s.ColumnText(0), s.ColumnText(1), s.ColumnInt64(2), s.ColumnInt64(3)};
}

}  // namespace

std::vector<Lease> Store::Heartbeat(std::string_view daemon, std::int64_t ttl_ms) {
  CheckLeaseArguments(daemon, ttl_ms, "Heartbeat");
  Impl& d = impl();
  std::lock_guard lock(d.mutex);
  Transaction txn(*d.db);
  const std::int64_t now = NowMs();
  MarkAlive(*d.db, daemon, now);
  {
    // An expired lease that nobody took is still this daemon's: renewing it is safe.
    Statement s(*d.db, "UPDATE skill_leases SET expires_at = ?1 WHERE owner = ?2");
    s.BindInt64(1, now + ttl_ms).BindText(2, daemon).Run();
  }
  std::vector<Lease> held;
  {
    Statement s(*d.db,
                "SELECT skill, owner, token, expires_at FROM skill_leases WHERE owner = ?1"
                " ORDER BY skill");
    s.BindText(1, daemon);
    while (s.Step() == StepResult::kRow) held.push_back(ReadLease(s));
  }
  txn.Commit();
  if (d.fence_owner == daemon) {
    d.tokens.clear();
    for (const Lease& l : held) d.tokens[l.skill] = l.token;
  }
  return held;
}

Lease Store::ClaimSkill(std::string_view skill, std::string_view daemon, std::int64_t ttl_ms) {
  CheckLeaseArguments(daemon, ttl_ms, "ClaimSkill");
  Impl& d = impl();
  std::lock_guard lock(d.mutex);
  Transaction txn(*d.db);
  const std::int64_t now = NowMs();
  MarkAlive(*d.db, daemon, now);
  std::optional<Lease> current;
  {
    Statement s(*d.db, "SELECT skill, owner, token, expires_at FROM skill_leases WHERE skill = ?1");
    s.BindText(1, skill);
    if (s.Step() == StepResult::kRow) current = ReadLease(s);
  }
  if (current && current->owner != daemon && current->expires_at_ms > now) return *current;
  if (!current || current->owner != daemon) {
    // Free (never held, released, or its owner stopped renewing): the least loaded live daemon
    // takes it. Loads count live leases; a daemon is live while its heartbeat is younger than
    // the time to live.
    Statement s(*d.db,
                "SELECT daemons.id, (SELECT COUNT(*) FROM skill_leases"
                " WHERE skill_leases.owner = daemons.id AND skill_leases.expires_at > ?2)"
                " FROM daemons WHERE daemons.seen_at > ?1 OR daemons.id = ?3");
    s.BindInt64(1, now - ttl_ms).BindInt64(2, now).BindText(3, daemon);
    std::string best;
    std::int64_t best_load = 0;
    while (s.Step() == StepResult::kRow) {
      const std::string id = s.ColumnText(0);
      const std::int64_t load = s.ColumnInt64(1);
      if (best.empty() || std::tie(load, id) < std::tie(best_load, best)) {
        best = id;
        best_load = load;
      }
    }
    if (best != daemon) {
      // Given to that daemon now, so that whichever daemon looks first decides: the others
      // (that one included) then find a live lease, whatever order they see the skill in.
      Lease given{std::string(skill), best, current ? current->token + 1 : 1, now + ttl_ms};
      WriteLease(*d.db, given);
      txn.Commit();
      return given;
    }
  }
  Lease lease{std::string(skill), std::string(daemon),
              current ? current->token + (current->owner == daemon ? 0 : 1) : 1, now + ttl_ms};
  WriteLease(*d.db, lease);
  txn.Commit();
  if (d.fence_owner == daemon) d.tokens[lease.skill] = lease.token;
  return lease;
}

void Store::ReleaseLeases(std::string_view daemon) {
  Impl& d = impl();
  std::lock_guard lock(d.mutex);
  Transaction txn(*d.db);
  {
    // Expired now, token kept: the next owner's token is still larger.
    Statement s(*d.db, "UPDATE skill_leases SET expires_at = 0 WHERE owner = ?1");
    s.BindText(1, daemon).Run();
  }
  {
    Statement s(*d.db, "DELETE FROM daemons WHERE id = ?1");
    s.BindText(1, daemon).Run();
  }
  txn.Commit();
  if (d.fence_owner == daemon) d.tokens.clear();
}

std::vector<Lease> Store::ListLeases() const {
  Impl& d = impl();
  std::lock_guard lock(d.mutex);
  Statement s(*d.db, "SELECT skill, owner, token, expires_at FROM skill_leases ORDER BY skill");
  std::vector<Lease> leases;
  while (s.Step() == StepResult::kRow) leases.push_back(ReadLease(s));
  return leases;
}

void Store::FenceWrites(std::string daemon) {
  ATTRACTOR_THROW_UNLESS(!daemon.empty(), "FenceWrites daemon = '': must not be empty");
  Impl& d = impl();
  std::lock_guard lock(d.mutex);
  d.fence_owner = std::move(daemon);
  d.tokens.clear();
}

}  // namespace attractor::server
