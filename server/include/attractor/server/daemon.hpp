#pragma once
/// @file daemon.hpp
/// attractord as a library: ingest of demonstration batches over DDS, learning per skill,
/// storage of every version, publishing of the active model, admin requests and the status
/// topic. `attractord` (server/app/attractord.cpp) is a thin main around it; tests and the
/// latency benchmark run it in-process the same way.
///
/// Threads (docs: README "The daemon"):
///  - ingest: waits on the batch reader; validates (dds::FromWire with the configured limits,
///    then dimension and attractor against the skill), persists (Store::InsertBatch, committed),
///    acknowledges (accepted / duplicate / rejected with the reason) and wakes the skill's
///    learning. It never learns.
///  - admin: waits on the admin request reader and answers every request with exactly one reply
///    (re-sent unchanged when a request is repeated). Verbs that create or remove versions
///    (REFIT, IMPORT, DELETE) are queued to the skill's learning and answered when done.
///  - learning workers (LearningConfig::workers): each takes one skill at a time and processes
///    its queued batches in arrival order, one version per batch: the first batch of a skill is
///    fitted (PC-GMM + O1/O3), later ones update the newest learned version incrementally. A
///    version is stored (with its learner state, and its batch marked learned, in one
///    transaction) before it is published; a version that fails its check is stored as failed
///    and never published.
///  - status: writes DaemonStatus every status_period_s and soon after every change.
///
/// Publishing: the model topic carries, per skill, the store's ACTIVE version; pin, unpin and
/// rollback move the alias and republish. On start the active version of every skill is
/// republished and queued batches are learned: nothing acknowledged is lost or learned twice.

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "attractor/dds/security.hpp"
#include "attractor/model/names.hpp"
#include "attractor/server/config.hpp"

namespace attractor::server {

/// Where the time went for one learned version [s]; a backlog learned as one update is one
/// version of several batches (the ingest figures are those of its oldest batch).
struct VersionTiming {
  std::string skill;
  std::int64_t version = 0;  ///< 0 when no version was stored (the batch failed).
  std::string batch;         ///< core::BatchLabel of the (oldest) batch, "(+N more)" for a group.
  int batches = 1;           ///< How many batches the version learned.
  // The parts add up to total_s (other_s is what lies between them: hand-overs, logging).
  double receive_s = 0.0;   ///< Ingest: written by the robot (its clock) to taken by the daemon.
  double validate_s = 0.0;  ///< Ingest: FromWire + skill checks.
  double persist_s = 0.0;   ///< Ingest: serialization and the InsertBatch transaction.
  double queued_s = 0.0;    ///< From the ack to the start of learning.
  double read_s = 0.0;      ///< Learning: the batches read back from the store and combined.
  double learn_s = 0.0;     ///< Fit or update (clustering, optimization, checks).
  double metrics_s = 0.0;   ///< An update's training metrics on its batch (a fit's are in learn).
  double store_s = 0.0;     ///< The AddModelVersion transaction.
  double publish_s = 0.0;   ///< ToWire + write.
  double other_s = 0.0;     ///< total_s minus the parts above.
  double total_s = 0.0;     ///< Written by the robot to published (0 when not known).
};

struct DaemonCounters {
  std::uint64_t batches_accepted = 0;
  std::uint64_t batches_duplicate = 0;
  std::uint64_t batches_rejected = 0;
  /// Valid batches answered UNAVAILABLE because the store could not take them (e.g. disk full).
  std::uint64_t batches_unavailable = 0;
  std::uint64_t models_published = 0;
  std::uint64_t models_failed = 0;
  std::uint64_t admin_requests = 0;
  /// Batches and admin requests refused because their writer was not permitted to send them.
  std::uint64_t batches_refused = 0;
  std::uint64_t admin_refused = 0;
};

class Daemon {
 public:
  /// Validates the configuration, opens (or creates) the store and creates the DDS entities on
  /// config.domain (Cyclone reads CYCLONEDDS_URI). Nothing runs before Start().
  /// @throws core::InvalidArgument for an invalid configuration; StoreError when the store
  /// cannot be opened; dds::DdsError when DDS cannot start; dds::CredentialError when the
  /// credentials are refused, or config.require_security is set and the participant does not
  /// run DDS Security.
  explicit Daemon(DaemonConfig config);
  /// Stops and joins every thread.
  ~Daemon();
  Daemon(const Daemon&) = delete;
  Daemon& operator=(const Daemon&) = delete;

  /// Republishes the active models, schedules queued batches and starts the threads.
  void Start();
  /// Asks every thread to finish (a learning job in progress completes first). Idempotent and
  /// thread safe; not async-signal-safe (attractord calls it from a signal-waiting thread).
  void Stop();
  /// Blocks until Stop() was called and every thread has finished.
  void Wait();

  const DaemonConfig& config() const;
  /// The DDS profile the daemon's participant runs under (secured is what Cyclone runs).
  const dds::SecurityProfile& security_profile() const;
  DaemonCounters counters() const;
  /// Why this daemon stopped itself, "" when it did not: another daemon with another store
  /// serves the same domain and started first, or another live daemon has the same daemon id
  /// and started first (the later one refuses to serve).
  std::string refusal() const;
  /// Accepted batches waiting to be learned, over all skills.
  std::size_t queue_depth() const;
  /// Timings of the most recent learned batches (at most 1000, oldest first).
  std::vector<VersionTiming> timings() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace attractor::server
