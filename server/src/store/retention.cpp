// Retention: what a store keeps of a skill over months (RetentionPolicy). A plan is made in
// memory from the skill's rows (which versions and batches go), then carried out in the same
// transaction: removed versions hand their lineage to their children, their learned batches to
// the child that inherits them, and removed batches are counted in the lineage they leave.
#include <algorithm>
#include <cstdint>
#include <iterator>
#include <map>
#include <optional>
#include <set>
#include <string>
#include <vector>

#include "attractor/model/error.hpp"
#include "attractor/server/store.hpp"
#include "store_internal.hpp"

namespace attractor::server {

using namespace internal;  // the connection, statements and row helpers (store_internal.hpp)

void RetentionPolicy::Validate() const {
  const auto at_least = [](std::int64_t value, std::int64_t min, const char* field) {
    ATTRACTOR_THROW_UNLESS(value >= min, std::string("RetentionPolicy.") + field + " = " +
                                             std::to_string(value) +
                                             ": must be >= " + std::to_string(min));
  };
  at_least(keep_versions, 1, "keep_versions");
  at_least(hourly_hours, 0, "hourly_hours");
  at_least(daily_days, 0, "daily_days");
  at_least(keep_batches, 1, "keep_batches");
  at_least(min_batch_age_s, 0, "min_batch_age_s");
  at_least(reservoir_batches, 0, "reservoir_batches");
}

namespace {

constexpr std::int64_t kHourMs = 3'600'000;
constexpr std::int64_t kDayMs = 24 * kHourMs;

struct VersionRow {
  std::int64_t version = 0;
  std::optional<std::int64_t> parent;
  std::int64_t created_at = 0;
  bool ok = false;
  bool pending = false;
  bool annotated = false;  // a tag or a note
  bool lineage_base = false;
  std::int64_t thinned_batches = 0;
  std::int64_t bytes = 0;  // payload and learner state
};

struct BatchRow {
  std::int64_t id = 0;
  std::int64_t received_at = 0;
  bool queued = false;
  bool learned = false;
  bool held = false;
  bool excluded = false;
  std::int64_t bytes = 0;
};

struct Plan {
  std::vector<VersionRow> versions;  // by version
  std::set<std::int64_t> remove_versions;
  std::vector<BatchRow> batches;  // by id
  std::set<std::int64_t> remove_batches;
  bool more = false;  // removals left for the next run (max_rows)
};

std::vector<VersionRow> LoadVersionRows(const Connection& db, std::string_view skill) {
  std::set<std::int64_t> tagged;
  {
    Statement s(db, "SELECT DISTINCT version FROM version_tags WHERE skill = ?1");
    s.BindText(1, skill);
    while (s.Step() == StepResult::kRow) tagged.insert(s.ColumnInt64(0));
  }
  std::vector<VersionRow> rows;
  Statement s(db,
              "SELECT v.version, v.parent_version, v.created_at, v.status, v.review, v.note <> '',"
              " v.lineage_base, v.thinned_batches,"
              " length(v.payload) + COALESCE((SELECT length(l.payload) FROM learner_states l"
              "   WHERE l.skill = v.skill AND l.version = v.version), 0)"
              " FROM model_versions v WHERE v.skill = ?1 ORDER BY v.version");
  s.BindText(1, skill);
  while (s.Step() == StepResult::kRow) {
    VersionRow r;
    r.version = s.ColumnInt64(0);
    r.parent = s.ColumnOptionalInt64(1);
    r.created_at = s.ColumnInt64(2);
    r.ok = s.ColumnText(3) == "ok";
    r.pending = s.ColumnText(4) == "pending";
    r.annotated = s.ColumnInt64(5) != 0 || tagged.contains(r.version);
    r.lineage_base = s.ColumnInt64(6) != 0;
    r.thinned_batches = s.ColumnInt64(7);
    r.bytes = s.ColumnInt64(8);
    rows.push_back(r);
  }
  return rows;
}

std::vector<BatchRow> LoadBatchRows(const Connection& db, std::string_view skill) {
  std::vector<BatchRow> rows;
  Statement s(db,
              "SELECT id, received_at, status, review, length(payload)"
              " FROM batches WHERE skill = ?1 ORDER BY id");
  s.BindText(1, skill);
  while (s.Step() == StepResult::kRow) {
    BatchRow r;
    r.id = s.ColumnInt64(0);
    r.received_at = s.ColumnInt64(1);
    const std::string status = s.ColumnText(2);
    const std::string review = s.ColumnText(3);
    r.queued = status == "queued";
    r.learned = status == "learned";
    r.held = review == "held";
    r.excluded = review == "excluded";
    r.bytes = s.ColumnInt64(4);
    rows.push_back(r);
  }
  return rows;
}

// The versions the policy keeps whatever their age: active (pinned or not), annotated, pending.
std::set<std::int64_t> ProtectedVersions(const std::vector<VersionRow>& versions,
                                         std::optional<std::int64_t> active) {
  std::set<std::int64_t> kept;
  if (active) kept.insert(*active);
  for (const VersionRow& v : versions) {
    if (v.annotated || v.pending) kept.insert(v.version);
  }
  return kept;
}

std::set<std::int64_t> KeptVersions(const std::vector<VersionRow>& versions,
                                    const std::set<std::int64_t>& protected_versions,
                                    const RetentionPolicy& policy, std::int64_t now) {
  std::set<std::int64_t> kept = protected_versions;
  const auto n = static_cast<std::int64_t>(versions.size());
  for (std::int64_t i = std::max<std::int64_t>(0, n - policy.keep_versions); i < n; ++i) {
    kept.insert(versions[static_cast<std::size_t>(i)].version);
  }
  // The newest ok version of each hour (day) bucket in its window; versions are by creation.
  std::map<std::int64_t, std::int64_t> hourly;
  std::map<std::int64_t, std::int64_t> daily;
  for (const VersionRow& v : versions) {
    if (!v.ok) continue;
    if (v.created_at >= now - (policy.hourly_hours * kHourMs)) {
      hourly[v.created_at / kHourMs] = v.version;
    }
    if (v.created_at >= now - (policy.daily_days * kDayMs))
      daily[v.created_at / kDayMs] = v.version;
  }
  for (const auto& [bucket, version] : hourly) kept.insert(version);
  for (const auto& [bucket, version] : daily) kept.insert(version);
  // An ok version without a kept ok descendant is the tip of a branch: kept, so that every
  // removed ok version hands its lineage and its learned batches to a kept ok one. From the
  // newest down, so that a version's descendants are decided before it.
  std::set<std::int64_t> has_kept_descendant;
  for (auto it = versions.rbegin(); it != versions.rend(); ++it) {
    const bool descendant = has_kept_descendant.contains(it->version);
    const bool keep = kept.contains(it->version) || (it->ok && !descendant);
    if (keep) kept.insert(it->version);
    if (it->parent && ((keep && it->ok) || descendant)) has_kept_descendant.insert(*it->parent);
  }
  return kept;
}

// The learned, not excluded batches to keep among `old` (by id, so by arrival): `count` spread
// evenly in time, the nearest to each of `count` evenly spaced instants.
std::set<std::int64_t> Reservoir(const std::vector<const BatchRow*>& old, std::int64_t count) {
  std::set<std::int64_t> kept;
  if (old.empty() || count <= 0) return kept;
  if (static_cast<std::int64_t>(old.size()) <= count) {
    for (const BatchRow* b : old) kept.insert(b->id);
    return kept;
  }
  const std::int64_t first = old.front()->received_at;
  const std::int64_t span = old.back()->received_at - first;
  for (std::int64_t i = 0; i < count; ++i) {
    // Integer arithmetic: the same picks on every machine.
    const std::int64_t target = first + ((2 * i + 1) * span) / (2 * count);
    const auto it =
        std::lower_bound(old.begin(), old.end(), target,
                         [](const BatchRow* b, std::int64_t t) { return b->received_at < t; });
    const BatchRow* pick = it == old.end() ? old.back() : *it;
    if (it != old.begin() && it != old.end() &&
        target - (*(it - 1))->received_at <= (*it)->received_at - target) {
      pick = *(it - 1);
    }
    kept.insert(pick->id);
  }
  return kept;
}

// The plan of a run; with max_rows > 0 at most that many removals (the oldest versions first,
// then the oldest batches), the others left for the next run (Plan::more).
Plan MakePlan(const Connection& db, std::string_view skill, const RetentionPolicy& policy,
              std::int64_t now, std::int64_t max_rows) {
  const SkillInfo info = RequireSkill(db, skill);
  Plan plan;
  plan.versions = LoadVersionRows(db, skill);
  plan.batches = LoadBatchRows(db, skill);
  const std::set<std::int64_t> protected_versions =
      ProtectedVersions(plan.versions, info.active_version);
  const std::set<std::int64_t> kept_versions =
      KeptVersions(plan.versions, protected_versions, policy, now);
  for (const VersionRow& v : plan.versions) {
    if (!kept_versions.contains(v.version)) plan.remove_versions.insert(v.version);
  }

  const auto n = static_cast<std::int64_t>(plan.batches.size());
  const std::int64_t newest_from = n - policy.keep_batches;
  const std::int64_t young_from = now - (policy.min_batch_age_s * 1000);
  std::vector<const BatchRow*> reservoir_candidates;
  std::vector<const BatchRow*> removable;
  for (std::int64_t i = 0; i < n; ++i) {
    const BatchRow& b = plan.batches[static_cast<std::size_t>(i)];
    const bool kept = b.queued || b.held || i >= newest_from || b.received_at >= young_from;
    if (kept) continue;
    removable.push_back(&b);
    if (b.learned && !b.excluded) reservoir_candidates.push_back(&b);
  }
  const std::set<std::int64_t> reservoir =
      Reservoir(reservoir_candidates, policy.reservoir_batches);
  for (const BatchRow* b : removable) {
    if (!reservoir.contains(b->id)) plan.remove_batches.insert(b->id);
  }
  if (max_rows > 0) {
    const auto trim = [&plan](std::set<std::int64_t>& rows, std::int64_t keep) {
      while (static_cast<std::int64_t>(rows.size()) > keep) {
        rows.erase(std::prev(rows.end()));
        plan.more = true;
      }
    };
    trim(plan.remove_versions, max_rows);
    trim(plan.remove_batches, max_rows - static_cast<std::int64_t>(plan.remove_versions.size()));
  }
  return plan;
}

// Carries out the removal of plan.remove_versions with one write per removed version and per
// kept version that changes (never a row handed on from version to version):
// - a kept version whose parent goes is re-parented to its nearest kept ancestor; an update
//   (not learned from scratch) takes the own lineage rows, and the count of removed batches, of
//   every removed version between, up to and including the first one learned from scratch
//   (which makes it learned from scratch too);
// - the learned batches of a removed version go to its heir: the kept ok version reached by
//   following, from it, a child that is kept ok or leads to one (an ok child first); failed
//   batches keep their error and lose the version they failed on.
void RemoveVersions(const Connection& db, std::string_view skill, const Plan& plan) {
  std::map<std::int64_t, const VersionRow*> rows;
  std::map<std::int64_t, std::vector<std::int64_t>> children;
  for (const VersionRow& v : plan.versions) {
    rows[v.version] = &v;
    if (v.parent) children[*v.parent].push_back(v.version);
  }
  const auto removed = [&](std::int64_t v) { return plan.remove_versions.contains(v); };
  // Kept ok versions, and the versions that lead to one; from the newest down.
  std::set<std::int64_t> reach;
  for (auto it = plan.versions.rbegin(); it != plan.versions.rend(); ++it) {
    if ((it->ok && !removed(it->version)) || reach.contains(it->version)) {
      reach.insert(it->version);
      if (it->parent) reach.insert(*it->parent);
    }
  }
  for (const VersionRow& c : plan.versions) {
    if (removed(c.version) || !c.parent || !removed(*c.parent)) continue;
    std::optional<std::int64_t> parent = c.parent;
    bool base = c.lineage_base;
    std::int64_t thinned = c.thinned_batches;
    while (parent && removed(*parent)) {
      const VersionRow& r = *rows.at(*parent);
      if (!base) {
        Statement copy(db,
                       "INSERT INTO version_batches (skill, version, batch_id)"
                       " SELECT skill, ?3, batch_id FROM version_batches"
                       " WHERE skill = ?1 AND version = ?2 ON CONFLICT DO NOTHING");
        copy.BindText(1, skill).BindInt64(2, r.version).BindInt64(3, c.version).Run();
        thinned += r.thinned_batches;
        base = r.lineage_base;
      }
      parent = r.parent;
    }
    Statement s(db,
                "UPDATE model_versions SET parent_version = ?3, lineage_base = ?4,"
                " thinned_batches = ?5 WHERE skill = ?1 AND version = ?2");
    s.BindText(1, skill)
        .BindInt64(2, c.version)
        .BindOptionalInt64(3, parent)
        .BindInt64(4, base ? 1 : 0)
        .BindInt64(5, thinned)
        .Run();
  }
  for (const std::int64_t v : plan.remove_versions) {
    std::optional<std::int64_t> heir = v;
    while (heir && removed(*heir)) {
      std::optional<std::int64_t> next;
      for (const std::int64_t c : children[*heir]) {
        if (!reach.contains(c)) continue;
        if (!next || (rows.at(c)->ok && !rows.at(*next)->ok)) next = c;
      }
      heir = next;
    }
    Statement s(db,
                "UPDATE batches SET model_version = CASE WHEN status = 'learned' THEN"
                " CAST(?3 AS BIGINT) END WHERE skill = ?1 AND model_version = ?2");
    s.BindText(1, skill).BindInt64(2, v).BindOptionalInt64(3, heir).Run();
  }
  for (const std::int64_t v : plan.remove_versions) {
    Statement s(db, "DELETE FROM model_versions WHERE skill = ?1 AND version = ?2");
    s.BindText(1, skill).BindInt64(2, v).Run();
  }
}

RetentionReport Report(std::string_view skill, const Plan& plan, bool dry_run) {
  RetentionReport report;
  report.skill = std::string(skill);
  report.dry_run = dry_run;
  report.versions_removed.assign(plan.remove_versions.begin(), plan.remove_versions.end());
  report.versions_kept =
      static_cast<std::int64_t>(plan.versions.size() - plan.remove_versions.size());
  report.batches_removed = static_cast<std::int64_t>(plan.remove_batches.size());
  report.batches_kept = static_cast<std::int64_t>(plan.batches.size() - plan.remove_batches.size());
  report.more = plan.more;
  for (const VersionRow& v : plan.versions) {
    if (plan.remove_versions.contains(v.version)) report.bytes_removed += v.bytes;
  }
  for (const BatchRow& b : plan.batches) {
    if (plan.remove_batches.contains(b.id)) report.bytes_removed += b.bytes;
  }
  return report;
}

}  // namespace

RetentionReport Store::ApplyRetention(std::string_view skill, const RetentionPolicy& policy,
                                      bool dry_run, std::optional<std::int64_t> now_ms,
                                      std::int64_t max_rows) {
  ATTRACTOR_THROW_UNLESS(max_rows >= 0, "ApplyRetention: max_rows = " + std::to_string(max_rows) +
                                            ": must be >= 0 (0 = no limit)");
  policy.Validate();
  const std::int64_t now = now_ms.value_or(NowMs());
  Impl& d = impl();
  std::lock_guard lock(d.mutex);
  if (dry_run) return Report(skill, MakePlan(*d.db, skill, policy, now, 0), /*dry_run=*/true);

  Transaction txn(*d.db);
  d.CheckFence(skill);
  const Plan plan = MakePlan(*d.db, skill, policy, now, max_rows);
  RemoveVersions(*d.db, skill, plan);
  if (!plan.remove_batches.empty()) {
    // Each kept version counts the batches of its own lineage that go.
    std::map<std::int64_t, std::int64_t> lost;
    {
      Statement s(*d.db, "SELECT version, batch_id FROM version_batches WHERE skill = ?1");
      s.BindText(1, skill);
      while (s.Step() == StepResult::kRow) {
        if (plan.remove_batches.contains(s.ColumnInt64(1))) ++lost[s.ColumnInt64(0)];
      }
    }
    for (const auto& [version, count] : lost) {
      Statement s(*d.db,
                  "UPDATE model_versions SET thinned_batches = thinned_batches + ?3"
                  " WHERE skill = ?1 AND version = ?2");
      s.BindText(1, skill).BindInt64(2, version).BindInt64(3, count).Run();
    }
    for (const std::int64_t id : plan.remove_batches) {
      Statement s(*d.db, "DELETE FROM batches WHERE id = ?1");
      s.BindInt64(1, id).Run();
    }
  }
  {
    Statement s(*d.db,
                "UPDATE skills SET thinned_versions = thinned_versions + ?2,"
                " thinned_batches = thinned_batches + ?3 WHERE name = ?1");
    s.BindText(1, skill)
        .BindInt64(2, static_cast<std::int64_t>(plan.remove_versions.size()))
        .BindInt64(3, static_cast<std::int64_t>(plan.remove_batches.size()))
        .Run();
  }
  txn.Commit();
  return Report(skill, plan, /*dry_run=*/false);
}

void Store::ReturnSpace() {
  Impl& d = impl();
  std::lock_guard lock(d.mutex);
  d.db->ReturnSpace();
}

}  // namespace attractor::server
