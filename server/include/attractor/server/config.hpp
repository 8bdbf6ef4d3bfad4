#pragma once
/// @file config.hpp
/// attractord's configuration: defaults that run out of the box, a YAML file that overrides
/// them, and command-line flags that override the file. Validate() names the field (as spelled
/// in the YAML file), the value and the rule; unknown keys in a file are errors, so that a typo
/// never silently leaves a default in place.
///
/// YAML layout (every key optional; see deploy/attractord.yaml for the annotated defaults):
///   data_dir: ./attractor-data       # the store lives here
///   store_file: attractor.db         # relative to data_dir unless absolute
///   store: ""                        # a postgresql:// URI (a store daemons share), or a file
///   domain: 0                        # DDS domain id, 0..232
///   daemon_id: ""                    # "" = attractord-<host>-<pid>
///   log_level: info                  # trace, debug, info, warn, error, critical, off
///   status_period_s: 1.0             # status topic refresh
///   admin_reply_cache: 256           # replies kept to answer re-sent admin requests
///   lease_s: 5.0                     # shared store: a skill's owner is replaced this long
///                                    # after its last heartbeat
///   require_security: false          # refuse to start unless DDS Security runs
///   limits: {max_dim, max_trajectories, max_samples_per_trajectory, max_total_samples,
///            min_samples}
///   learning: {on_unlike_batch: hold|learn|reject, variant: o1|o3, seed, subsample, tau,
///   stability_margin (absent = relative),
///              relative_stability_margin, attractor_tolerance, workers,
///              max_batches_per_version, max_bytes_per_version, max_learn_s,
///              consolidation_every_updates, consolidation_max_k_ratio,
///              consolidation_max_e_dot_ratio, consolidation_max_samples,
///              history_batches, history_max_samples, clustering}
///   retention: {every_versions, keep_versions, hourly_hours, daily_days, keep_batches,
///               min_batch_age_s, reservoir_batches}

#include <cstdint>
#include <filesystem>
#include <optional>
#include <string>

#include "attractor/dds/batch_limits.hpp"
#include "attractor/learning/clustering_options.hpp"
#include "attractor/learning/incremental.hpp"
#include "attractor/learning/optimize.hpp"
#include "attractor/learning/pipeline.hpp"
#include "attractor/server/store.hpp"

namespace attractor::server {

/// What the daemon does with a batch unlike its skill's model (BatchResemblance: another
/// motion, or other units): hold it in a candidate version that an operator approves or rejects
/// (nothing is activated meanwhile, and the skill's later batches wait), learn it as any other
/// (with a warning), or refuse to learn it (the batch is excluded; include takes it back).
enum class UnlikeBatchPolicy { kHold, kLearn, kReject };
/// "hold", "learn", "reject".
std::string_view ToString(UnlikeBatchPolicy policy);
/// @throws core::InvalidArgument for anything else, naming learning.on_unlike_batch.
UnlikeBatchPolicy ParseUnlikeBatchPolicy(std::string_view text);

struct LearningConfig {
  /// A batch unlike the skill's model: held for review (default), learned, or refused.
  UnlikeBatchPolicy on_unlike_batch = UnlikeBatchPolicy::kHold;
  /// First fits and refits: O1 (QLF) or O3 (P-QLF); O2 is not offered to the daemon.
  core::StabilityVariant variant = core::StabilityVariant::kO1;
  /// Seed of the PC-GMM sampler, for first fits and for every batch update.
  std::uint64_t seed = 1;
  /// Learn from every subsample-th sample (and the last) of each demonstration. >= 1.
  int subsample = 1;
  /// KL threshold of the incremental merge [nats]. > 0.
  double tau = 1.0;
  /// Consolidate the components of every update (core::UpdateOptions::consolidate).
  bool consolidate = true;
  /// Absolute stability margin eps [1/s]; unset = relative_stability_margin times the data's
  /// rate (core::OptimizeOptions).
  std::optional<double> stability_margin;
  /// eps relative to the data's rate rms ||v|| / rms ||x - x*|| when no absolute one is set. > 0.
  double relative_stability_margin = core::kDefaultRelativeStabilityMargin;
  /// Largest distance of a batch's attractor from the skill's x*, as a fraction of the
  /// diagonal of the batch's bounding box. In (0, 1].
  double attractor_tolerance = 0.02;
  /// Learning threads (skills are learned in parallel, each skill in batch order). >= 1.
  int workers = 1;
  /// A skill's backlog is learned as one update: up to this many queued batches (oldest first)
  /// become one version. 1 = one version per batch. In [1, 10000].
  int max_batches_per_version = 64;
  /// ... and no more than this many bytes of stored batch payload per version (the oldest batch
  /// is always taken), so that what one update loads stays bounded. >= 1.
  std::int64_t max_bytes_per_version = 64LL << 20;
  /// Time budget of one learning job (a version of one or more batches, a refit) [s]: a job
  /// that takes longer is stopped and its batch fails with the reason. > 0.
  double max_learn_s = 120.0;
  /// When a skill's chain of updates is relearned from all its stored batches (a
  /// consolidation, core::ConsolidationPolicy): `learning.consolidation_every_updates`,
  /// `consolidation_max_k_ratio` and `consolidation_max_e_dot_ratio`; 0 turns each off. Not to
  /// be confused with `consolidate`, which merges components within one update.
  core::ConsolidationPolicy consolidation;
  /// Every update solves all its A_k again on the batch and a sample of the skill's learned
  /// batches (core::UpdateOptions::history): up to history_batches of them spread over the
  /// history, and at most history_max_samples samples. 0 batches = the paper's update (the new
  /// components' A_k on the batch alone). history_batches in [0, 1000]; max_samples >= 1.
  int history_batches = 8;
  std::int64_t history_max_samples = 50'000;
  /// A consolidation learns from at most this many stored samples (the skill's learned batches,
  /// evenly over its history with the newest kept when they hold more), so that its cost stays
  /// bounded however long the skill has been taught. >= 1.
  std::int64_t consolidation_max_samples = 500'000;
  /// The clustering of first fits, refits and batch updates: `learning.clustering`, with the
  /// names of core/clustering_options.hpp (those of `attractorctl cluster`). Its seed is `seed`.
  core::ClusteringOptions clustering;
};

/// What the daemon keeps of each skill over months (`retention`): the store's RetentionPolicy,
/// applied in the background after every `every_versions`-th version of a skill (on the skill's
/// learning worker, so never during its learning) and by `attractorctl gc`.
struct RetentionConfig {
  /// 0 = only when an operator asks (attractorctl gc). In [0, 1000000].
  std::int64_t every_versions = 50;
  RetentionPolicy policy;
};

struct DaemonConfig {
  std::filesystem::path data_dir = "attractor-data";
  std::filesystem::path store_file = "attractor.db";
  /// Where the store is: "" = the SQLite file store_path(); a postgresql:// or postgres:// URI =
  /// a PostgreSQL database that several daemons may share (data_dir is then unused); anything
  /// else = a SQLite file (relative to data_dir unless absolute), as store_file.
  std::string store;
  int domain = 0;
  std::string daemon_id;  ///< "" = attractord-<host>-<pid> (resolved by Resolve()).
  std::string log_level = "info";
  double status_period_s = 1.0;
  int admin_reply_cache = 256;
  /// With a shared store: how long a daemon's lease on a skill lasts without renewal [s]. A
  /// daemon that dies or is cut off loses its skills this long after its last heartbeat (sent
  /// every lease_s / 4), and the others take them. In [0.5, 600].
  double lease_s = 5.0;
  /// Refuse to start unless the daemon's participant runs DDS Security (--require-security).
  bool require_security = false;
  dds::BatchLimits limits;
  LearningConfig learning;
  RetentionConfig retention;

  /// The SQLite file: data_dir / store_file (store_file when absolute); `store` when it names
  /// a file.
  std::filesystem::path store_path() const;
  /// Whether `store` is a database URI (a shared PostgreSQL store).
  bool shared_store() const;
  /// The store as logs and the status name it: the file, or the URI without its password.
  std::string store_label() const;
  /// Fills defaults that depend on the machine (daemon_id).
  void Resolve();
  /// @throws core::InvalidArgument "<field> = <value>: <rule>" with the YAML field name.
  void Validate() const;
  /// The effective configuration as YAML (logged at start).
  std::string ToYaml() const;

  /// The options of a first fit / refit and of an update, from `learning`. The offline
  /// `attractorctl fit` / `update` with the same seed, subsample and variant build the same.
  core::FitOptions MakeFitOptions(std::optional<core::StabilityVariant> variant = {}) const;
  core::UpdateOptions MakeUpdateOptions() const;
};

/// Overrides `config` with the keys present in the YAML file at `path`.
/// @throws core::DataError(path, line, column, what) for unreadable files, YAML syntax errors,
/// unknown keys and values of the wrong type (line/column 1-based from yaml-cpp).
void LoadConfigFile(const std::filesystem::path& path, DaemonConfig& config);
/// As LoadConfigFile, from text; `source` names it in messages.
void ParseConfig(const std::string& yaml, const std::string& source, DaemonConfig& config);

}  // namespace attractor::server
