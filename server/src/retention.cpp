#include "retention.hpp"

#include <spdlog/spdlog.h>

#include <cstdio>

namespace attractor::server {

RetentionReport Retain(Store& store, const RetentionConfig& config, const std::string& skill,
                       bool dry_run) {
  if (dry_run) return store.ApplyRetention(skill, config.policy, true);
  // In runs of at most kRowsPerRun removals, each one transaction that gives its space back, so
  // that the store's lock (which a batch's insert needs) is never held long.
  RetentionReport total;
  for (;;) {
    const RetentionReport run =
        store.ApplyRetention(skill, config.policy, false, std::nullopt, kRowsPerRun);
    if (run.removed()) store.ReturnSpace();
    total.versions_removed.insert(total.versions_removed.end(), run.versions_removed.begin(),
                                  run.versions_removed.end());
    total.batches_removed += run.batches_removed;
    total.bytes_removed += run.bytes_removed;
    total.skill = run.skill;
    total.versions_kept = run.versions_kept;
    total.batches_kept = run.batches_kept;
    if (!run.more || !run.removed()) break;
  }
  if (total.removed()) {
    spdlog::info("{}: retention {}; {} version(s) and {} batch(es) kept", skill,
                 RetentionWords(total), total.versions_kept, total.batches_kept);
  }
  return total;
}

bool RetentionDue(const RetentionConfig& config, std::int64_t before, std::int64_t after) {
  if (config.every_versions <= 0) return false;
  return after / config.every_versions > before / config.every_versions;
}

nlohmann::json RetentionJson(const RetentionReport& report) {
  return nlohmann::json{{"skill", report.skill},
                        {"dry_run", report.dry_run},
                        {"versions_removed", report.versions_removed},
                        {"versions_kept", report.versions_kept},
                        {"batches_removed", report.batches_removed},
                        {"batches_kept", report.batches_kept},
                        {"bytes_removed", report.bytes_removed}};
}

std::string RetentionWords(const RetentionReport& report) {
  std::string versions;
  const std::size_t shown = report.versions_removed.size() > 5 ? 5 : report.versions_removed.size();
  for (std::size_t i = 0; i < shown; ++i) {
    versions +=
        (i == 0 ? "" : ", ") + std::string("v") + std::to_string(report.versions_removed[i]);
  }
  if (shown < report.versions_removed.size()) versions += ", ...";
  char bytes[32];
  std::snprintf(bytes, sizeof bytes, "%.1f MB", static_cast<double>(report.bytes_removed) / 1e6);
  return std::string(report.dry_run ? "would remove " : "removed ") +
         std::to_string(report.versions_removed.size()) + " version(s)" +
         (versions.empty() ? "" : " (" + versions + ")") + " and " +
         std::to_string(report.batches_removed) + " batch(es), " + bytes;
}

}  // namespace attractor::server
