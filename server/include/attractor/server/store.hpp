#pragma once
/// @file store.hpp
/// The daemon's transactional store: every accepted batch, every model version (ok or failed),
/// the learner state behind each version and the per-skill "active" alias, in one SQLite file
/// (WAL mode; Open, the default) or in a PostgreSQL database that several daemons share
/// (Connect). Payloads are opaque bytes: the caller encodes them (Protobuf) and the store
/// never looks inside.
///
/// Durability: a mutating call returns only after its transaction has committed with
/// synchronous=FULL, so whatever a call reported as stored survives a crash of the process
/// (kill -9) and of the machine (power loss): the daemon may acknowledge a batch, or publish a
/// version, as soon as the call returns.
///
/// Thread safety: a Store owns one SQLite connection guarded by a mutex inside the Store, so all
/// member functions may be called from any number of threads at once; calls are serialised.
/// Several Stores (in one process or in several) may open the same file: SQLite's locking
/// serialises their writes and a busy timeout (StoreOptions::busy_timeout_ms) makes a writer wait
/// for another instead of failing at once.
///
/// Errors: storage failures (I/O, a file that is not a store, a corrupt file, a schema newer than
/// this build, a lock held past the busy timeout) throw StoreError; requests that break a rule
/// (unknown skill, pin to a failed or missing version, malformed arguments) throw
/// core::InvalidArgument. Both derive from core::Error. Expected outcomes (a duplicate batch, a
/// skill that was already gone) are enum values.
///
/// Times are Unix time in milliseconds (system clock) assigned by the store.

#include <cstddef>
#include <cstdint>
#include <filesystem>
#include <memory>
#include <optional>
#include <span>
#include <string>
#include <string_view>
#include <vector>

#include "attractor/model/error.hpp"
#include "attractor/server/store_error.hpp"

namespace attractor::server {

/// Opaque bytes (the Protobuf wire format written by the caller). Any content, including empty.
using Bytes = std::string;

/// Where a batch is in the learning pipeline.
enum class BatchStatus {
  kQueued,   ///< Persisted, not learned yet.
  kLearned,  ///< Learned into a model version (BatchRecord::model_version).
  kFailed,   ///< Learning failed (BatchRecord::error says why).
};

/// Whether a model version passed the pre-publication check.
enum class VersionStatus {
  kOk,      ///< Passed; may become active.
  kFailed,  ///< Stored for inspection, never active (ModelVersionInfo::failure_reason).
};

/// Result of InsertBatch.
enum class InsertOutcome {
  kInserted,   ///< New batch, committed.
  kDuplicate,  ///< (skill, robot, epoch, sequence) was already stored; nothing changed.
  /// The key was already stored with another payload; the first one is kept, nothing changed.
  kConflict,
};

/// Result of DeleteSkill.
enum class DeleteOutcome {
  kDeleted,   ///< The skill and everything under it are gone.
  kNotFound,  ///< There was no such skill.
};

/// What AddModelVersion (or ApproveVersion) did with the active alias.
enum class Activation {
  kActivated,  ///< The new version is now the skill's active version.
  kPinned,     ///< The skill is pinned; its active version did not move.
  kNotOk,      ///< The new version failed; failed versions never become active.
  kHeld,       ///< A candidate: stored, never active until an operator approves it.
};

/// Where a batch stands with the operators (supervision), beside its status.
enum class BatchReview {
  kNone,      ///< Learned (or queued, or failed) as usual.
  kHeld,      ///< Learned into a candidate version that awaits an operator (ApproveVersion).
  kExcluded,  ///< Taken out of learning (ExcludeBatches, RejectVersion): no version learns it.
};

/// A version's review (supervision).
enum class VersionReview {
  kNone,      ///< Learned as usual.
  kPending,   ///< A candidate: stored, never active nor published, until approved or rejected.
  kApproved,  ///< A candidate an operator approved: an ordinary version since.
  kRejected,  ///< A candidate an operator rejected: never active; its batches are excluded.
};
std::string_view ToString(BatchReview review);
std::string_view ToString(VersionReview review);

std::string_view ToString(BatchStatus status);
std::string_view ToString(VersionStatus status);
std::string_view ToString(InsertOutcome outcome);
std::string_view ToString(Activation activation);

/// The producer-chosen identity of a batch within a skill; re-sending the same key is idempotent.
struct BatchKey {
  std::string robot;          ///< Producer id; must not be empty.
  std::int64_t epoch = 0;     ///< Producer epoch (e.g. its start count or start time).
  std::int64_t sequence = 0;  ///< Sequence number within the epoch.
};

/// A stored batch.
struct BatchRecord {
  std::int64_t id = 0;  ///< Store-assigned, strictly increasing in arrival order, never reused.
  std::string skill;
  BatchKey key;
  std::int64_t received_at_ms = 0;  ///< When it was first stored.
  Bytes payload;
  BatchStatus status = BatchStatus::kQueued;
  std::string error;                          ///< Empty unless kFailed.
  std::optional<std::int64_t> model_version;  ///< The version that learned (or failed on) it.
  BatchReview review = BatchReview::kNone;
  std::string review_reason;  ///< Why it is held or excluded; empty when kNone.
  /// Its resemblance to the model it met (JSON: e_dot, outside_fraction, extent_ratio, ...,
  /// and the warnings learning it found); empty when not compared (a skill's first batch).
  std::string resemblance;
  std::optional<std::int64_t> demos;    ///< Its demonstrations (unset: stored before schema 5).
  std::optional<std::int64_t> samples;  ///< Its samples (unset: stored before schema 5).
};

/// Result of InsertBatch. For a duplicate or a conflict, status and model_version are those of
/// the batch already stored, so that the re-sent batch can be acknowledged as the first one was.
struct InsertBatchResult {
  InsertOutcome outcome = InsertOutcome::kInserted;
  std::int64_t batch_id = 0;  ///< BatchRecord::id of the stored batch.
  BatchStatus status = BatchStatus::kQueued;
  std::optional<std::int64_t> model_version;
};

/// A batch to insert (InsertBatches).
struct NewBatch {
  std::string skill;
  BatchKey key;
  Bytes payload;
  std::optional<std::int64_t> demos;  ///< Its size, kept for listings (BatchSummaries).
  std::optional<std::int64_t> samples;
  /// Arrival time [Unix ms] to record (e.g. a replayed recording's, or a soak benchmark's
  /// simulated clock); unset = the time of the insert.
  std::optional<std::int64_t> received_at_ms;
};

/// A model version to add; the store assigns the version number.
struct NewModelVersion {
  /// The version this one was derived from (an existing version of the same skill, ok or
  /// failed), or none for a model learned from scratch. Must be >= 1 when set.
  std::optional<std::int64_t> parent_version;
  VersionStatus status = VersionStatus::kOk;
  /// Why the version failed: required (non-empty) when status is kFailed, empty when kOk.
  std::string failure_reason;
  int k = 0;            ///< Number of mixture components; must be >= 0.
  bool stable = false;  ///< Whether the stability condition held with its margin.
  Bytes payload;        ///< The encoded model.
  /// The learner's state after this version (stored in the same transaction), if any.
  std::optional<Bytes> learner_state;
  /// Queued batches of the same skill that this version consumed. In the same transaction they
  /// become kLearned (kOk) or kFailed with failure_reason as error (kFailed), with model_version
  /// set to the new version, so that a crash can never leave a version without its batches
  /// marked (or the reverse). Must be distinct.
  std::vector<std::int64_t> learned_batches;
  /// Creation time [Unix ms] to record, e.g. the one inside the payload, so that a version has
  /// one creation time everywhere; unset = the time of the insert.
  std::optional<std::int64_t> created_at_ms;
  /// What the version was learned with (variant, clustering and its options, margin, data
  /// budget...) and its training metrics, as JSON objects written by the caller (the store
  /// keeps them as text); empty = not recorded.
  std::string parameters;
  std::string metrics;
  /// A candidate (supervision): stored with review pending and never activated (AddModelVersion
  /// answers Activation::kHeld); its learned batches are held. Only an ok version can be one.
  bool candidate = false;
  /// Why it is a candidate (required for one, empty otherwise).
  std::string review_reason;
  /// The resemblance of its learned batches to the model they met (JSON), kept with each.
  std::string resemblance;
  /// Its lineage when it is learned from scratch (a fit, a refit): every batch it was learned
  /// from. Unset: its parent's lineage plus learned_batches (an update).
  std::optional<std::vector<std::int64_t>> lineage;

  /// @throws core::InvalidArgument naming the field, its value and the rule broken.
  void Validate() const;
};

/// A stored model version without its payload.
struct ModelVersionInfo {
  std::string skill;
  std::int64_t version = 0;  ///< 1, 2, 3, ... per skill, in creation order.
  std::optional<std::int64_t> parent_version;
  std::int64_t created_at_ms = 0;
  VersionStatus status = VersionStatus::kOk;
  std::string failure_reason;  ///< Empty unless kFailed.
  int k = 0;
  bool stable = false;
  std::string parameters;  ///< NewModelVersion::parameters; empty for versions of schema < 4.
  std::string metrics;     ///< NewModelVersion::metrics; empty for versions of schema < 4.
  std::string note;        ///< The operators' note (SetVersionNote); empty when none.
  std::vector<std::string> tags;  ///< The operators' tags (TagVersion), sorted.
  VersionReview review = VersionReview::kNone;
  std::string review_reason;  ///< Why it was held for review; empty when kNone.
};

/// The most tags a version may have, and the longest tag and note (TagVersion, SetVersionNote).
inline constexpr std::int64_t kMaxTagsPerVersion = 32;
inline constexpr std::size_t kMaxTagBytes = 64;
inline constexpr std::size_t kMaxNoteBytes = 4096;

/// A stored model version with its payload.
struct ModelVersion {
  ModelVersionInfo info;
  Bytes payload;
};

/// Result of AddModelVersion.
struct AddVersionResult {
  ModelVersionInfo info;
  Activation activation = Activation::kActivated;
};

/// A skill and its active alias.
struct SkillInfo {
  std::string name;
  std::int64_t created_at_ms = 0;
  std::optional<std::int64_t> active_version;  ///< None until a first ok version exists.
  /// When pinned (SetActive, Rollback), new ok versions do not move the active alias; Unpin
  /// resumes following the latest ok version.
  bool pinned = false;
  std::optional<std::int64_t> latest_version;  ///< Highest version, ok or failed.
};

/// What a store keeps of a skill (Store::ApplyRetention). Never removed, whatever the numbers:
/// the active version, a pinned one, tagged and annotated versions, a candidate that awaits
/// review, an ok version without a kept descendant (the tip of a branch, e.g. after a rollback),
/// queued and held batches, the batches that a never-removed version learned. Of the rest, a
/// version is kept when it is one of the newest `keep_versions`, or the newest ok version of its
/// clock hour within the last `hourly_hours`, or of its day (UTC) within the last `daily_days`;
/// a batch when it is one of the newest `keep_batches`, younger than `min_batch_age_s` (so that
/// a robot's retries still find it: a re-sent batch older than that is stored anew), or one of
/// the `reservoir_batches` learned, not excluded batches spread evenly in time over the older
/// history (what a refit and a consolidation learn from). Removed versions hand their lineage
/// to their kept children (re-parented to the nearest kept ancestor), so every kept version's
/// lineage stays what it was, less the batches that were removed, which it counts
/// (Store::LineageThinned).
struct RetentionPolicy {
  std::int64_t keep_versions = 100;
  std::int64_t hourly_hours = 48;
  std::int64_t daily_days = 365;
  std::int64_t keep_batches = 1000;
  std::int64_t min_batch_age_s = 600;
  std::int64_t reservoir_batches = 1000;

  /// @throws core::InvalidArgument naming the field, its value and the rule broken (every
  ///         number >= 0, keep_versions and keep_batches >= 1).
  void Validate() const;
};

/// What Store::ApplyRetention removed (or, for a dry run, would remove) from one skill.
struct RetentionReport {
  std::string skill;
  bool dry_run = false;
  std::vector<std::int64_t> versions_removed;  ///< By increasing version.
  std::int64_t versions_kept = 0;
  std::int64_t batches_removed = 0;
  std::int64_t batches_kept = 0;
  /// Payload bytes of the removed batches, versions and learner states.
  std::int64_t bytes_removed = 0;
  /// The run stopped at its max_rows: more is due (run it again).
  bool more = false;

  /// Whether the run removed (or, dry, would remove) anything.
  bool removed() const { return !versions_removed.empty() || batches_removed > 0; }
};

/// Row counts, for status reports.
struct StoreCounts {
  std::int64_t skills = 0;
  std::int64_t batches_queued = 0;  ///< Waiting to be learned (not excluded).
  std::int64_t batches_learned = 0;
  std::int64_t batches_failed = 0;
  std::int64_t batches_held = 0;      ///< In a candidate that awaits review.
  std::int64_t batches_excluded = 0;  ///< Taken out of learning (any status).
  std::int64_t versions_ok = 0;
  std::int64_t versions_failed = 0;
  /// Removed by retention so far (Store::ApplyRetention), over the store's life.
  std::int64_t versions_thinned = 0;
  std::int64_t batches_thinned = 0;
};

/// A daemon's lease on a skill: while it holds it (until expires_at_ms, renewed by its
/// heartbeats), it alone learns, stores and publishes the skill. The skill "" is the domain's
/// admin requests that name no skill. token grows by one at every change of owner: the fencing
/// token that every write of the owner is checked against, and the DDS ownership strength of its
/// model writer.
struct Lease {
  std::string skill;
  std::string owner;  ///< The daemon id; empty when ClaimSkill left the skill to another.
  std::int64_t token = 0;
  std::int64_t expires_at_ms = 0;
};

struct StoreOptions {
  /// How long a write waits for a lock held by another connection before StoreError [ms].
  /// Must be >= 0.
  int busy_timeout_ms = 5000;
  /// Run SQLite's quick_check when opening an existing store, so that a damaged file is rejected
  /// at start-up rather than at the first read of a damaged page. Costs a full read of the file.
  bool check_integrity = true;

  /// @throws core::InvalidArgument naming the field, its value and the rule broken.
  void Validate() const;
};

/// The store. Movable, not copyable; see the file comment for durability and thread safety.
class Store {
 public:
  /// The schema version this build writes (SQLite's PRAGMA user_version). Older stores are
  /// migrated on Open, newer ones are rejected.
  static constexpr int kSchemaVersion = 6;

  /// Opens the store at `path`, creating the file and its parent folders when absent, and
  /// migrating the schema to kSchemaVersion.
  /// @throws core::InvalidArgument when options are invalid.
  /// @throws StoreError when the folder or file cannot be created or opened, the file is not an
  ///         Attractor store (garbage, or another application's SQLite database), fails the
  ///         integrity check, or has a schema newer than kSchemaVersion.
  static Store Open(const std::filesystem::path& path, const StoreOptions& options = {});

  /// Whether `location` names a database server (a postgresql:// or postgres:// URI) rather
  /// than a file.
  static bool IsDatabaseUri(std::string_view location);

  /// Connects to the store in a PostgreSQL database (a libpq connection URI, e.g.
  /// postgresql://user@host:5432/attractor), making its schema when the database is empty.
  /// Several daemons (Stores) may share it: each write transaction takes the store's write lock
  /// (an advisory lock), and every commit is synchronous (on disk before the call returns), as
  /// with the file. A connection that breaks is re-made at the next call: calls in between fail
  /// with transient StoreErrors. Messages name the URI without its password.
  /// @throws core::InvalidArgument when options are invalid or `uri` is not such a URI.
  /// @throws StoreError when the server cannot be reached (transient), the database holds
  ///         other tables and no store, or its schema is not kSchemaVersion.
  static Store Connect(const std::string& uri, const StoreOptions& options = {});

  Store(Store&&) noexcept;
  Store& operator=(Store&&) noexcept;
  Store(const Store&) = delete;
  Store& operator=(const Store&) = delete;
  ~Store();

  /// The file of an embedded store; empty for a database server.
  const std::filesystem::path& path() const;
  /// The store as messages name it: the file, or the database URI without its password.
  const std::string& location() const;

  // ---- Batches ---------------------------------------------------------------------------

  /// Stores a batch (creating the skill on its first batch) in one transaction and returns after
  /// the commit, or reports kDuplicate (same key, same payload) or kConflict (same key, other
  /// payload), leaving the stored batch (payload included) untouched.
  /// @throws core::InvalidArgument for an empty skill or robot.
  InsertBatchResult InsertBatch(std::string_view skill, const BatchKey& key, const Bytes& payload);

  /// InsertBatch for several batches in one transaction, so one commit (one fsync) makes them
  /// all durable: a group commit for batches that arrived together. Results are in input order;
  /// a key given twice is inserted once, the second a duplicate (or a conflict). On a failure
  /// nothing is stored. @throws core::InvalidArgument for an empty skill or robot (nothing
  /// stored).
  std::vector<InsertBatchResult> InsertBatches(std::span<const NewBatch> batches);

  /// The batch with this key, if stored.
  std::optional<BatchRecord> FindBatch(std::string_view skill, const BatchKey& key) const;

  /// The skill's queued batches (not excluded), in arrival order.
  /// @throws core::InvalidArgument for an unknown skill.
  std::vector<BatchRecord> PendingBatches(std::string_view skill) const;

  /// The skill's oldest queued batches, in arrival order: at most `max_batches` (>= 1), and no
  /// more than fit in `max_bytes` of payload, except that the oldest is always returned. Later
  /// batches are not read.
  /// @throws core::InvalidArgument for an unknown skill or max_batches = 0.
  std::vector<BatchRecord> PendingBatches(std::string_view skill, std::size_t max_batches,
                                          std::int64_t max_bytes) const;

  /// All of the skill's batches (any status), in arrival order.
  /// @throws core::InvalidArgument for an unknown skill.
  std::vector<BatchRecord> ListBatches(std::string_view skill) const;

  /// The skill's batches a refit learns from: every one not excluded (nor held in a candidate),
  /// in arrival order.
  /// @throws core::InvalidArgument for an unknown skill.
  std::vector<BatchRecord> RefitBatches(std::string_view skill) const;

  /// The skill's batch with store id `id` (any status), with its payload; none when the skill
  /// has no such batch. @throws core::InvalidArgument for an unknown skill.
  std::optional<BatchRecord> GetBatch(std::string_view skill, std::int64_t id) const;

  /// ListBatches without the payloads (and with each batch's size): for listings.
  /// @throws core::InvalidArgument for an unknown skill.
  std::vector<BatchRecord> BatchSummaries(std::string_view skill) const;

  /// Marks batches excluded (any status; a held one too) with `reason`; returns those that
  /// changed. A queued one is then never learned, a learned one is left out of every refit.
  /// @throws core::InvalidArgument for an unknown batch or one of another skill (nothing
  ///         changed).
  std::vector<std::int64_t> ExcludeBatches(std::string_view skill,
                                           std::span<const std::int64_t> batch_ids,
                                           std::string_view reason);

  /// Takes batches back (excluded -> none); returns those that changed. A queued one is learned
  /// again as usual.
  /// @throws core::InvalidArgument as ExcludeBatches.
  std::vector<std::int64_t> IncludeBatches(std::string_view skill,
                                           std::span<const std::int64_t> batch_ids);

  /// Marks a queued batch failed with `reason` and excluded (a batch that the supervision
  /// policy refuses to learn: include takes it back).
  /// @throws core::InvalidArgument as MarkBatchFailed.
  void MarkBatchRejected(std::int64_t batch_id, std::string_view reason);

  /// Marks a queued batch learned by `model_version` (a version of the batch's skill).
  /// @throws core::InvalidArgument for an unknown batch, a batch that is not queued, or a
  ///         version the batch's skill does not have.
  void MarkBatchLearned(std::int64_t batch_id, std::int64_t model_version);

  /// Marks a queued batch failed with a non-empty reason.
  /// @throws core::InvalidArgument for an unknown batch, a batch that is not queued, or an
  ///         empty reason.
  void MarkBatchFailed(std::int64_t batch_id, std::string_view error);

  // ---- Versions --------------------------------------------------------------------------

  /// Adds the next version of `skill` (creating the skill if needed) in one transaction: the
  /// version number (previous maximum + 1), the optional learner state, the marking of
  /// learned_batches and the move of the active alias (an ok version of an unpinned skill
  /// becomes active). Returns after the commit.
  /// @throws core::InvalidArgument when `version` is invalid (NewModelVersion::Validate), its
  ///         parent does not exist, or a learned batch is unknown, of another skill or not queued.
  AddVersionResult AddModelVersion(std::string_view skill, const NewModelVersion& version);

  /// The version with its payload, if stored.
  std::optional<ModelVersion> GetVersion(std::string_view skill, std::int64_t version) const;

  /// The learner state stored with the version, if any.
  std::optional<Bytes> GetLearnerState(std::string_view skill, std::int64_t version) const;

  /// All versions of the skill, ok and failed, by increasing version.
  /// @throws core::InvalidArgument for an unknown skill.
  std::vector<ModelVersionInfo> ListVersions(std::string_view skill) const;

  /// The batches version `version` was learned from (its lineage), in arrival order.
  /// @throws core::InvalidArgument for an unknown skill or version.
  std::vector<std::int64_t> Lineage(std::string_view skill, std::int64_t version) const;

  // ---- Supervision: candidates that wait for an operator ---------------------------------

  /// The skill's candidate that awaits review, if any (at most one: learning waits for it).
  std::optional<std::int64_t> PendingCandidate(std::string_view skill) const;

  /// Approves a pending candidate: it becomes an ordinary version, its held batches learned,
  /// and the active version unless the skill is pinned (kActivated or kPinned).
  /// @throws core::InvalidArgument for an unknown skill or version, or one that is not a pending
  ///         candidate.
  Activation ApproveVersion(std::string_view skill, std::int64_t version);

  /// Rejects a pending candidate: it is never active, its held batches are excluded.
  /// @throws core::InvalidArgument as ApproveVersion.
  void RejectVersion(std::string_view skill, std::int64_t version, std::string_view reason);

  // ---- The operators' tags and notes of a version (a registry) ----------------------------

  /// Adds `tag` to the version; returns false when it had it already (nothing changed).
  /// @throws core::InvalidArgument for an unknown skill or version, a tag that is empty, longer
  ///         than kMaxTagBytes, not printable or padded with spaces, or a version that has
  ///         kMaxTagsPerVersion tags already.
  bool TagVersion(std::string_view skill, std::int64_t version, std::string_view tag);

  /// Removes `tag` from the version; returns false when it did not have it.
  /// @throws core::InvalidArgument as TagVersion (but for the count).
  bool UntagVersion(std::string_view skill, std::int64_t version, std::string_view tag);

  /// Replaces the version's note (empty = none).
  /// @throws core::InvalidArgument for an unknown skill or version, or a note longer than
  ///         kMaxNoteBytes or with control characters other than newlines and tabs.
  void SetVersionNote(std::string_view skill, std::int64_t version, std::string_view note);

  // ---- Skills and the active alias -------------------------------------------------------

  /// All skills, by name.
  std::vector<SkillInfo> ListSkills() const;
  /// The store's identity: 32 hex digits drawn when the store was made (or migrated to schema
  /// 2), the same for every process that opens it. Daemons on one domain compare it.
  std::string StoreId() const;

  /// The skill, if it exists.
  std::optional<SkillInfo> GetSkill(std::string_view skill) const;

  /// The skill's active version (none before its first ok version).
  /// @throws core::InvalidArgument for an unknown skill.
  std::optional<std::int64_t> ActiveVersion(std::string_view skill) const;

  /// Pins the skill's active alias to `version`, which must exist and be ok (and not a pending
  /// or rejected candidate).
  /// @throws core::InvalidArgument for an unknown skill, a missing version or a failed one, or a
  ///         pending or rejected candidate.
  void SetActive(std::string_view skill, std::int64_t version);

  /// Moves the active alias to the highest ok version below the current active one and pins it;
  /// returns that version.
  /// @throws core::InvalidArgument for an unknown skill, a skill without an active version, or
  ///         when no ok version precedes the active one.
  std::int64_t Rollback(std::string_view skill);

  /// Unpins the skill and moves the active alias to its latest ok version (returned; none if the
  /// skill has no ok version).
  /// @throws core::InvalidArgument for an unknown skill.
  std::optional<std::int64_t> Unpin(std::string_view skill);

  /// Deletes the skill with all its batches, versions and learner states, in one transaction.
  DeleteOutcome DeleteSkill(std::string_view skill);

  // ---- Leases: skills divided between the daemons that share a store ----------------------
  // Times are the daemons' clocks (Unix ms): hosts that share a store keep their clocks in step
  // (NTP) to well within a lease's time to live.

  /// Records `daemon` as alive now and extends every lease it holds to now + ttl_ms; returns
  /// them (a lease that another daemon took meanwhile is not among them). Remembers their
  /// tokens for fencing.
  /// @throws core::InvalidArgument for an empty daemon or ttl_ms < 1.
  std::vector<Lease> Heartbeat(std::string_view daemon, std::int64_t ttl_ms);

  /// Renews `skill`'s lease when `daemon` holds it. When the skill has no live owner, gives it
  /// for ttl_ms to the least loaded live daemon (fewest live leases among those whose heartbeat
  /// is younger than ttl_ms, `daemon` included; ties go to the smaller id), which may be another
  /// daemon: whichever daemon asks first decides, the others then find a live lease. Returns
  /// the lease as it stands after the call (owner == daemon when this daemon holds it).
  /// @throws core::InvalidArgument for an empty daemon or ttl_ms < 1.
  Lease ClaimSkill(std::string_view skill, std::string_view daemon, std::int64_t ttl_ms);

  /// Ends every lease of `daemon` at once (a clean stop: the others take its skills at their
  /// next look, not after the time to live) and forgets the daemon.
  void ReleaseLeases(std::string_view daemon);

  /// Every lease, by skill.
  std::vector<Lease> ListLeases() const;

  /// From now on every write of a skill's data through this Store (batches, versions, marking,
  /// the active alias, deletion) checks, in its own transaction, that `daemon` holds the skill's
  /// live lease with the token it last got from ClaimSkill or Heartbeat; if not, nothing is
  /// written and LeaseLost is thrown. A daemon paused past its lease cannot write after another
  /// took the skill.
  void FenceWrites(std::string daemon);

  // ---- Status ----------------------------------------------------------------------------

  /// Counts over the whole store.
  StoreCounts Counts() const;

  /// Counts for one skill (StoreCounts::skills is 1).
  /// @throws core::InvalidArgument for an unknown skill.
  StoreCounts Counts(std::string_view skill) const;

  /// What the store takes on disk [bytes]: the SQLite file's pages, or the PostgreSQL
  /// database's size.
  std::int64_t SizeBytes() const;

  // ---- Retention: what a store keeps over months ------------------------------------------

  /// Removes from `skill` what `policy` does not keep (see RetentionPolicy), in one transaction
  /// (a crash leaves the store as before or as after), fenced as every write; with `dry_run`
  /// nothing changes and the report says what would go. `now_ms` is the clock the ages are
  /// measured against (unset = now). `max_rows` > 0 bounds the removals of one call (the oldest
  /// versions first, then the oldest batches; RetentionReport::more says that more are due), so
  /// that the store's lock is held briefly: other calls (a batch's insert) run between two.
  /// @throws core::InvalidArgument for an invalid policy, an unknown skill or max_rows < 0.
  RetentionReport ApplyRetention(std::string_view skill, const RetentionPolicy& policy,
                                 bool dry_run, std::optional<std::int64_t> now_ms = std::nullopt,
                                 std::int64_t max_rows = 0);

  /// Gives the space of removed rows back: SQLite's incremental vacuum and a truncating WAL
  /// checkpoint (the file shrinks), PostgreSQL's VACUUM (the space is reused). Outside any
  /// transaction; a checkpoint that readers block is left for later.
  void ReturnSpace();

  /// How many batches of version `version`'s lineage retention removed (0 when none).
  /// @throws core::InvalidArgument for an unknown skill or version.
  std::int64_t LineageThinned(std::string_view skill, std::int64_t version) const;

 private:
  struct Impl;
  explicit Store(std::unique_ptr<Impl> impl);
  Impl& impl() const;

  std::unique_ptr<Impl> impl_;
};

}  // namespace attractor::server
