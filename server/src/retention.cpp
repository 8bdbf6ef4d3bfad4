#include "retention.hpp"

#include <spdlog/spdlog.h>

#include <cstdio>

namespace attractor::server {

RetentionReport Retain(Store& store, const RetentionConfig& config, const std::string& skill,
                       bool dry_run) {
  RetentionReport report = store.ApplyRetention(skill, config.policy, dry_run);
  const bool removed = !report.versions_removed.empty() || report.batches_removed > 0;
  if (!dry_run && removed) {
    store.ReturnSpace();
    spdlog::info("{}: retention {}; {} version(s) and {} batch(es) kept", skill,
                 RetentionWords(report), report.versions_kept, report.batches_kept);
  }
  return report;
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
