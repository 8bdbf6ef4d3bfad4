#pragma once
// The daemon's retention runs (config `retention`): in the background after every
// retention.every_versions-th version of a skill, and when an operator asks (attractorctl gc),
// both on the skill's learning worker. A run that removes something gives the space back and
// says so in the log; its report is JSON for the admin reply and the status.
#include <cstdint>
#include <nlohmann/json.hpp>
#include <string>

#include "attractor/server/config.hpp"
#include "attractor/server/store.hpp"

namespace attractor::server {

/// The most rows one transaction of a daemon's retention run removes (Store::ApplyRetention's
/// max_rows): 200 removals of 40 KB batches and their space given back held the store for at
/// most 0.97 s in retention_bench (README, "Running for months: storage").
inline constexpr std::int64_t kRowsPerRun = 200;

/// Applies `config.policy` to `skill` (a dry run changes nothing), in transactions of at most
/// kRowsPerRun removals, each followed by Store::ReturnSpace; logs when something was removed.
RetentionReport Retain(Store& store, const RetentionConfig& config, const std::string& skill,
                       bool dry_run);

/// Whether the background run is due once the skill's versions went from `before` to `after`
/// (it passed a multiple of every_versions).
bool RetentionDue(const RetentionConfig& config, std::int64_t before, std::int64_t after);

/// {"skill", "dry_run", "versions_removed": [...], "versions_kept", "batches_removed",
///  "batches_kept", "bytes_removed"}.
nlohmann::json RetentionJson(const RetentionReport& report);

/// The report in words: "removed 3 version(s) (v4, v5, v6) and 120 batch(es), 4.7 MB".
std::string RetentionWords(const RetentionReport& report);

}  // namespace attractor::server
