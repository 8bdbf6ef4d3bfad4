#include "attractor/server/daemon.hpp"

#include <spdlog/spdlog.h>

#include <algorithm>
#include <cmath>
#include <ctime>
#include <limits>
#include <sstream>

#include "attractor/core/error.hpp"
#include "attractor/core/model_io.hpp"
#include "attractor/core/pipeline.hpp"
#include "daemon_internal.hpp"

namespace attractor::server {
namespace {

using Batch = attractor_msg_DemonstrationBatch;

constexpr std::size_t kMaxTimings = 1000;
constexpr std::uint64_t kMaxKey =
    static_cast<std::uint64_t>(std::numeric_limits<std::int64_t>::max());

std::string Vec(const Eigen::VectorXd& v) {
  std::ostringstream out;
  out.precision(6);
  out << "(";
  for (Eigen::Index i = 0; i < v.size(); ++i) out << (i ? ", " : "") << v(i);
  out << ")";
  return out.str();
}

std::string Num(double value) {
  std::ostringstream out;
  out.precision(6);
  out << value;
  return out.str();
}

/// Diagonal of the bounding box of every position of the demonstrations.
double Extent(const core::Demonstrations& demos) {
  Eigen::VectorXd lo =
      Eigen::VectorXd::Constant(demos.dim(), std::numeric_limits<double>::infinity());
  Eigen::VectorXd hi = -lo;
  for (const core::Trajectory& t : demos.trajectories()) {
    lo = lo.cwiseMin(t.position.rowwise().minCoeff());
    hi = hi.cwiseMax(t.position.rowwise().maxCoeff());
  }
  return (hi - lo).norm();
}

void Stamp(core::ModelMetadata& m, const std::string& skill, std::int64_t version,
           std::optional<std::int64_t> parent) {
  m.skill = skill;
  m.version = static_cast<std::uint64_t>(version);
  m.parent_version = parent ? static_cast<std::uint64_t>(*parent) : 0;
  m.created_at_unix_ms = dds::UnixMillisNow();
}

}  // namespace

std::string FormatTime(std::int64_t unix_ms) {
  const std::time_t seconds =
      static_cast<std::time_t>(unix_ms >= 0 ? unix_ms / 1000 : (unix_ms - 999) / 1000);
  const int ms = static_cast<int>(unix_ms - static_cast<std::int64_t>(seconds) * 1000);
  std::tm tm{};
  gmtime_r(&seconds, &tm);
  char buffer[64];
  std::snprintf(buffer, sizeof buffer, "%04d-%02d-%02dT%02d:%02d:%02d.%03dZ", tm.tm_year + 1900,
                tm.tm_mon + 1, tm.tm_mday, tm.tm_hour, tm.tm_min, tm.tm_sec, ms);
  return buffer;
}

double SecondsSince(SteadyClock::time_point t0) {
  return std::chrono::duration<double>(SteadyClock::now() - t0).count();
}

// ---- Construction ----------------------------------------------------------------------------

namespace {
DaemonConfig Validated(DaemonConfig c) {
  c.Resolve();
  c.Validate();
  return c;
}
}  // namespace

Daemon::Impl::Impl(DaemonConfig c)
    : config(Validated(std::move(c))),
      store(Store::Open(config.store_path())),
      participant(static_cast<dds_domainid_t>(config.domain)),
      batch_topic(participant),
      ack_topic(participant),
      model_topic(participant),
      request_topic(participant),
      reply_topic(participant),
      status_topic(participant),
      batch_reader(participant, batch_topic),
      ack_writer(participant, ack_topic),
      model_writer(participant, model_topic),
      request_reader(participant, request_topic),
      reply_writer(participant, reply_topic),
      status_writer(participant, status_topic),
      stop_guard(participant),
      started_at_ms(dds::UnixMillisNow()),
      started_steady(SteadyClock::now()) {}

Daemon::Daemon(DaemonConfig config) : impl_(std::make_unique<Impl>(std::move(config))) {}

Daemon::~Daemon() {
  Stop();
  Wait();
}

void Daemon::Start() { impl_->Start(); }
void Daemon::Stop() { impl_->Stop(); }

void Daemon::Wait() {
  Impl& d = *impl_;
  {
    std::unique_lock lock(d.mu);
    d.stopped_cv.wait(lock, [&] { return d.stopping || !d.started; });
    if (d.joined || !d.started) return;
    d.joined = true;
  }
  for (std::thread& t : d.threads) {
    if (t.joinable()) t.join();
  }
  spdlog::info("attractord {} stopped", d.config.daemon_id);
}

const DaemonConfig& Daemon::config() const { return impl_->config; }

DaemonCounters Daemon::counters() const {
  std::lock_guard lock(impl_->mu);
  return impl_->counters;
}

std::size_t Daemon::queue_depth() const {
  std::lock_guard lock(impl_->mu);
  std::size_t n = 0;
  for (const auto& [name, rt] : impl_->skills) n += rt.queue_depth;
  return n;
}

std::vector<VersionTiming> Daemon::timings() const {
  std::lock_guard lock(impl_->mu);
  return {impl_->timings.begin(), impl_->timings.end()};
}

void Daemon::Impl::Start() {
  {
    std::lock_guard lock(mu);
    ATTRACTOR_THROW_UNLESS(!started, "Daemon::Start: already started");
    started = true;
  }
  // Rebuild the in-memory view of every skill from the store, republish, resume.
  std::size_t resumed = 0;
  for (const SkillInfo& info : store.ListSkills()) {
    SkillRuntime rt;
    const std::vector<ModelVersionInfo> versions = store.ListVersions(info.name);
    for (auto it = versions.rbegin(); it != versions.rend(); ++it) {
      if (it->status != VersionStatus::kOk) continue;
      if (auto v = store.GetVersion(info.name, it->version)) {
        core::LoadOptions lenient;
        lenient.require_stable = false;
        const core::ModelFile model = core::ParseModel(v->payload, lenient, info.name);
        rt.dim = model.params.dim();
        rt.attractor = model.params.attractor;
      }
      break;
    }
    const std::vector<BatchRecord> pending = store.PendingBatches(info.name);
    rt.queue_depth = static_cast<std::uint32_t>(pending.size());
    if (!rt.dim && !pending.empty()) {
      const core::DemonstrationBatch first = core::ParseDemonstrations(pending.front().payload);
      rt.dim = first.demonstrations.dim();
      rt.attractor = first.demonstrations.EstimateAttractor();
    }
    resumed += pending.size();
    {
      std::lock_guard lock(mu);
      skills[info.name] = std::move(rt);
    }
    PublishActive(info.name, /*force=*/true);
  }
  {
    std::lock_guard lock(mu);
    for (auto& [name, rt] : skills) {
      if (rt.queue_depth > 0) {
        rt.dirty = true;
        Schedule(name);
      }
    }
  }
  spdlog::info("attractord {} serving domain {}: {} skill(s), {} queued batch(es) resumed",
               config.daemon_id, config.domain, skills.size(), resumed);
  threads.emplace_back([this] { IngestLoop(); });
  threads.emplace_back([this] { AdminLoop(); });
  threads.emplace_back([this] { StatusLoop(); });
  for (int i = 0; i < config.learning.workers; ++i) threads.emplace_back([this] { WorkerLoop(); });
}

void Daemon::Impl::Stop() {
  {
    std::lock_guard lock(mu);
    if (stopping) return;
    stopping = true;
  }
  spdlog::info("attractord {} stopping", config.daemon_id);
  try {
    stop_guard.Trigger();
  } catch (const std::exception& e) {
    spdlog::error("stop: {}", e.what());
  }
  work_cv.notify_all();
  status_cv.notify_all();
  stopped_cv.notify_all();
}

void Daemon::Impl::NoteError(const std::string& error) {
  spdlog::error("{}", error);
  std::lock_guard lock(mu);
  last_error = error;
  last_error_ms = dds::UnixMillisNow();
  status_dirty = true;
  status_cv.notify_all();
}

void Daemon::Impl::MarkStatusDirty() {
  std::lock_guard lock(mu);
  status_dirty = true;
  status_cv.notify_all();
}

// ---- Ingest ----------------------------------------------------------------------------------

void Daemon::Impl::IngestLoop() {
  Serve(
      batch_reader, "ingest", [this](const Batch& msg) { IngestSample(msg); },
      [this](const Batch& msg, const char* error) {
        // A store failure: the batch is not acknowledged, so its producer re-sends it.
        NoteError("ingest of batch " +
                  dds::BatchLabel(dds::View(msg.skill), dds::View(msg.robot), msg.epoch,
                                  msg.sequence_number) +
                  " failed, not acknowledged: " + error);
      });
}

void Daemon::Impl::SendAck(const Batch& msg, attractor_msg_BatchStatus status,
                           const std::string& reason, std::uint64_t model_version) {
  dds::Message<attractor_msg_BatchAck> ack;
  ack->header.stamp = dds::WireNow();
  ack->header.frame_id = dds::DupString(dds::View(msg.header.frame_id));
  ack->skill = dds::DupString(dds::View(msg.skill));
  ack->robot = dds::DupString(dds::View(msg.robot));
  ack->epoch = msg.epoch;
  ack->sequence_number = msg.sequence_number;
  ack->status = status;
  ack->reason = dds::DupString(reason);
  ack->model_version = model_version;
  ack_writer.Write(ack.get());
}

void Daemon::Impl::IngestSample(const Batch& msg) {
  const auto t0 = SteadyClock::now();
  const std::string skill(dds::View(msg.skill));
  const std::string label =
      dds::BatchLabel(skill, dds::View(msg.robot), msg.epoch, msg.sequence_number);

  auto reject = [&](const std::string& reason) {
    spdlog::warn("batch {} rejected: {}", label, reason);
    {
      std::lock_guard lock(mu);
      ++counters.batches_rejected;
      if (auto it = skills.find(skill); it != skills.end()) ++it->second.rejected;
      status_dirty = true;
    }
    status_cv.notify_all();
    SendAck(msg, attractor_msg_BATCH_STATUS_REJECTED, reason, 0);
  };

  core::DemonstrationBatch batch;
  try {
    ATTRACTOR_THROW_UNLESS(msg.epoch <= kMaxKey, "epoch = " + std::to_string(msg.epoch) +
                                                     ": must be <= " + std::to_string(kMaxKey));
    ATTRACTOR_THROW_UNLESS(msg.sequence_number <= kMaxKey,
                           "sequence_number = " + std::to_string(msg.sequence_number) +
                               ": must be <= " + std::to_string(kMaxKey));
    batch = dds::FromWire(msg, config.limits);
  } catch (const core::Error& e) {
    reject(e.what());
    return;
  }

  // A batch that does not move has nothing to learn from (the solver needs velocities).
  double speed = 0.0;
  for (const core::Trajectory& t : batch.demonstrations.trajectories()) {
    speed = std::max(speed, t.velocity.cwiseAbs().maxCoeff());
  }
  if (!(speed > 0.0)) {
    reject(
        "trajectories: every velocity is zero (given or derived from positions that never "
        "change): a batch must move to be learned from");
    return;
  }

  // The skill's dimension and attractor.
  Eigen::VectorXd estimate = batch.demonstrations.EstimateAttractor();
  {
    std::optional<int> dim;
    std::optional<Eigen::VectorXd> attractor;
    {
      std::lock_guard lock(mu);
      if (auto it = skills.find(skill); it != skills.end()) {
        dim = it->second.dim;
        attractor = it->second.attractor;
      }
    }
    if (dim && *dim != batch.demonstrations.dim()) {
      reject("dim = " + std::to_string(batch.demonstrations.dim()) + ": skill \"" + skill +
             "\" has dimension " + std::to_string(*dim) + " (its batches and models)");
      return;
    }
    if (attractor) {
      const double offset = (estimate - *attractor).norm();
      const double limit = config.learning.attractor_tolerance * Extent(batch.demonstrations);
      if (!(offset <= limit)) {
        reject("attractor: the trajectories end at " + Vec(estimate) + ", " + Num(offset) +
               " from skill \"" + skill + "\"'s attractor " + Vec(*attractor) +
               ": must be within " + Num(limit) + " (learning.attractor_tolerance = " +
               Num(config.learning.attractor_tolerance) + " of the batch's extent)");
        return;
      }
    }
  }
  const double validate_s = SecondsSince(t0);

  // Recorded before the insert: a worker may pick the batch up as soon as it is committed.
  {
    std::lock_guard lock(mu);
    skills[skill].ingest[label] = IngestTiming{validate_s, 0.0, SteadyClock::now()};
  }
  const auto t1 = SteadyClock::now();
  BatchKey key{batch.id.robot, static_cast<std::int64_t>(batch.id.epoch),
               static_cast<std::int64_t>(batch.id.sequence)};
  const InsertBatchResult result =
      store.InsertBatch(skill, key, core::SerializeDemonstrations(batch));
  const double persist_s = SecondsSince(t1);

  if (result.outcome == InsertOutcome::kDuplicate) {
    {
      std::lock_guard lock(mu);
      ++counters.batches_duplicate;
      ++skills[skill].duplicate;
      skills[skill].ingest.erase(label);
      status_dirty = true;
    }
    status_cv.notify_all();
    spdlog::info("batch {} duplicate of stored batch {} ({})", label, result.batch_id,
                 ToString(result.status));
    SendAck(msg, attractor_msg_BATCH_STATUS_DUPLICATE,
            "batch id already accepted (stored batch " + std::to_string(result.batch_id) + ", " +
                std::string(ToString(result.status)) + ")",
            result.model_version ? static_cast<std::uint64_t>(*result.model_version) : 0);
    return;
  }
  {
    std::lock_guard lock(mu);
    SkillRuntime& rt = skills[skill];
    if (!rt.dim) {
      rt.dim = batch.demonstrations.dim();
      rt.attractor = estimate;
    }
    ++rt.accepted;
    ++rt.queue_depth;
    ++counters.batches_accepted;
    if (auto it = rt.ingest.find(label); it != rt.ingest.end()) {
      it->second.persist_s = persist_s;
      it->second.acked_at = SteadyClock::now();
    }
    status_dirty = true;
  }
  // Acknowledge only now: the batch is committed.
  SendAck(msg, attractor_msg_BATCH_STATUS_ACCEPTED, "", 0);
  spdlog::info(
      "batch {} accepted as stored batch {} ({} trajectories, {} samples; validate "
      "{:.1f} ms, persist {:.1f} ms)",
      label, result.batch_id, batch.demonstrations.size(), batch.demonstrations.total_samples(),
      validate_s * 1e3, persist_s * 1e3);
  {
    std::lock_guard lock(mu);
    SkillRuntime& rt = skills[skill];
    rt.dirty = true;
    Schedule(skill);
  }
  status_cv.notify_all();
}

// ---- Learning --------------------------------------------------------------------------------

void Daemon::Impl::Schedule(const std::string& skill) {
  SkillRuntime& rt = skills[skill];
  if (rt.scheduled) return;
  rt.scheduled = true;
  ready.push_back(skill);
  work_cv.notify_one();
}

void Daemon::Impl::WorkerLoop() {
  for (;;) {
    std::string skill;
    {
      std::unique_lock lock(mu);
      work_cv.wait(lock, [&] { return stopping || !ready.empty(); });
      if (stopping) return;
      skill = std::move(ready.front());
      ready.pop_front();
    }
    ProcessSkill(skill);
  }
}

void Daemon::Impl::ProcessSkill(const std::string& skill) {
  for (;;) {
    {
      std::lock_guard lock(mu);
      if (stopping) return;
      skills[skill].dirty = false;
    }
    // Queued batches, oldest first, one version each.
    for (;;) {
      {
        std::lock_guard lock(mu);
        if (stopping) return;
      }
      std::vector<BatchRecord> pending;
      try {
        if (!store.GetSkill(skill)) break;  // deleted
        pending = store.PendingBatches(skill);
      } catch (const std::exception& e) {
        NoteError("learning " + skill + ": cannot read queued batches: " + e.what());
        std::lock_guard lock(mu);
        skills[skill].scheduled = false;
        return;
      }
      if (pending.empty()) break;
      try {
        LearnBatch(skill, pending.front());
      } catch (const std::exception& e) {
        const std::string reason = std::string("learning failed: ") + e.what();
        NoteError("batch " + std::to_string(pending.front().id) + " of " + skill + ": " + reason);
        try {
          store.MarkBatchFailed(pending.front().id, reason);
          std::lock_guard lock(mu);
          SkillRuntime& rt = skills[skill];
          if (rt.queue_depth > 0) --rt.queue_depth;
        } catch (const std::exception& e2) {
          NoteError("batch " + std::to_string(pending.front().id) + " of " + skill +
                    ": cannot mark it failed: " + e2.what());
          std::lock_guard lock(mu);
          skills[skill].scheduled = false;
          return;  // do not spin on a store that fails
        }
      }
    }
    std::optional<SkillJob> job;
    {
      std::lock_guard lock(mu);
      SkillRuntime& rt = skills[skill];
      if (!rt.jobs.empty()) {
        job = std::move(rt.jobs.front());
        rt.jobs.pop_front();
      } else if (!rt.dirty) {
        rt.scheduled = false;
        return;
      }
    }
    if (job) RunJob(skill, std::move(*job));
  }
}

std::optional<std::pair<std::int64_t, core::LearnerState>> Daemon::Impl::Head(
    const std::string& skill) {
  const std::vector<ModelVersionInfo> versions = store.ListVersions(skill);
  for (auto it = versions.rbegin(); it != versions.rend(); ++it) {
    if (it->status != VersionStatus::kOk) continue;
    if (std::optional<Bytes> state = store.GetLearnerState(skill, it->version)) {
      return std::make_pair(
          it->version,
          core::ParseLearnerState(*state, {}, skill + " v" + std::to_string(it->version)));
    }
    // An ok version without a state (not written by this daemon): rebuild it from the model.
    const std::optional<ModelVersion> v = store.GetVersion(skill, it->version);
    const core::ModelFile model = core::ParseModel(v->payload, {}, skill);
    const double n = std::max<double>(static_cast<double>(model.metadata.n_points),
                                      static_cast<double>(model.params.size()));
    return std::make_pair(it->version, core::StartLearner(model, n));
  }
  return std::nullopt;
}

AddVersionResult Daemon::Impl::StoreVersion(const std::string& skill, NewModelVersion version,
                                            VersionTiming* timing) {
  const auto t0 = SteadyClock::now();
  const bool ok = version.status == VersionStatus::kOk;
  const std::string reason = version.failure_reason;
  AddVersionResult result = store.AddModelVersion(skill, version);
  if (timing) timing->store_s = SecondsSince(t0);
  {
    // The batches it consumed are no longer queued: count that before anyone sees the model.
    std::lock_guard lock(mu);
    SkillRuntime& rt = skills[skill];
    rt.queue_depth -= std::min<std::uint32_t>(
        rt.queue_depth, static_cast<std::uint32_t>(version.learned_batches.size()));
    status_dirty = true;
  }
  spdlog::info("{} v{} stored ({}, K = {}, {}){}", skill, result.info.version, ok ? "ok" : "FAILED",
               result.info.k, ToString(result.activation), ok ? "" : ": " + reason);
  if (!ok) {
    {
      std::lock_guard lock(mu);
      ++counters.models_failed;
      ++skills[skill].failed;
    }
    NoteError(skill + " v" + std::to_string(result.info.version) + " failed its checks: " + reason);
    return result;
  }
  const auto t1 = SteadyClock::now();
  PublishActive(skill);
  if (timing) timing->publish_s = SecondsSince(t1);
  MarkStatusDirty();
  return result;
}

void Daemon::Impl::LearnBatch(const std::string& skill, const BatchRecord& record) {
  VersionTiming timing;
  timing.skill = skill;
  timing.batch =
      dds::BatchLabel(skill, record.key.robot, static_cast<std::uint64_t>(record.key.epoch),
                      static_cast<std::uint64_t>(record.key.sequence));
  {
    std::lock_guard lock(mu);
    SkillRuntime& rt = skills[skill];
    if (auto it = rt.ingest.find(timing.batch); it != rt.ingest.end()) {
      timing.validate_s = it->second.validate_s;
      timing.persist_s = it->second.persist_s;
      timing.queued_s = SecondsSince(it->second.acked_at);
      rt.ingest.erase(it);
    }
  }
  // consumed: a stored version took the batch off the queue (StoreVersion counted it).
  auto finish = [&](bool consumed) {
    std::lock_guard lock(mu);
    SkillRuntime& rt = skills[skill];
    if (!consumed && rt.queue_depth > 0) --rt.queue_depth;
    timings.push_back(timing);
    while (timings.size() > kMaxTimings) timings.pop_front();
    status_dirty = true;
    status_cv.notify_all();
  };

  const auto t0 = SteadyClock::now();
  const core::DemonstrationBatch batch =
      core::ParseDemonstrations(record.payload, {}, "stored batch " + std::to_string(record.id));
  const std::optional<SkillInfo> info = store.GetSkill(skill);
  const std::int64_t next = info && info->latest_version ? *info->latest_version + 1 : 1;
  auto head = Head(skill);

  NewModelVersion nv;
  nv.learned_batches = {record.id};
  core::ModelFile file;
  if (!head) {
    const core::FitOptions options = config.MakeFitOptions();
    const core::FitResult fit = core::FitModel(batch.demonstrations, options);
    timing.learn_s = SecondsSince(t0);
    if (fit.summary.termination == core::FitTermination::kFailed) {
      const std::string reason = "fit failed: " + fit.summary.message;
      store.MarkBatchFailed(record.id, reason);
      NoteError("batch " + timing.batch + ": " + reason);
      finish(false);
      return;
    }
    file = core::ModelFileFromFit(fit, options);
    Stamp(file.metadata, skill, next, std::nullopt);
    if (fit.summary.termination == core::FitTermination::kStable) {
      core::LearnerState state = core::StartLearner(fit, options);
      state.model = file;
      nv.learner_state = core::SerializeLearnerState(state);
      nv.stable = true;
    } else {
      nv.status = VersionStatus::kFailed;
      nv.failure_reason = "unstable: " + fit.summary.message;
    }
  } else {
    const auto& [head_version, state] = *head;
    nv.parent_version = head_version;
    core::UpdateResult r;
    try {
      r = core::Update(state, batch.demonstrations, config.MakeUpdateOptions());
    } catch (const core::InvalidArgument& e) {
      timing.learn_s = SecondsSince(t0);
      const std::string reason = std::string("update rejected the batch: ") + e.what();
      store.MarkBatchFailed(record.id, reason);
      NoteError("batch " + timing.batch + ": " + reason);
      finish(false);
      return;
    }
    timing.learn_s = SecondsSince(t0);
    switch (r.summary.termination) {
      case core::UpdateTermination::kUpdated: {
        core::LearnerState next_state = std::move(r.state);
        Stamp(next_state.model.metadata, skill, next, head_version);
        file = next_state.model;
        nv.learner_state = core::SerializeLearnerState(next_state);
        nv.stable = true;
        break;
      }
      case core::UpdateTermination::kUnstable:
        file.params = std::move(*r.rejected);
        file.metadata = state.model.metadata;
        file.metadata.metrics = {};
        Stamp(file.metadata, skill, next, head_version);
        nv.status = VersionStatus::kFailed;
        nv.failure_reason = "unstable: " + r.summary.message;
        break;
      case core::UpdateTermination::kFailed: {
        const std::string reason = "update failed: " + r.summary.message;
        store.MarkBatchFailed(record.id, reason);
        NoteError("batch " + timing.batch + ": " + reason);
        finish(false);
        return;
      }
    }
  }
  nv.k = file.params.size();
  nv.payload = core::SerializeModel(file);
  nv.created_at_ms = file.metadata.created_at_unix_ms;
  const AddVersionResult added = StoreVersion(skill, std::move(nv), &timing);
  if (added.info.version != next) {
    NoteError(skill + ": version numbering: stored v" + std::to_string(added.info.version) +
              " but its payload says v" + std::to_string(next));
  }
  timing.version = added.info.version;
  spdlog::info(
      "{} v{} learned from batch {}: K = {}, learn {:.3f} s, store {:.1f} ms, publish "
      "{:.1f} ms",
      skill, added.info.version, timing.batch, added.info.k, timing.learn_s, timing.store_s * 1e3,
      timing.publish_s * 1e3);
  finish(true);
}

// ---- Publishing ------------------------------------------------------------------------------

void Daemon::Impl::PublishActive(const std::string& skill, bool force) {
  std::lock_guard lock(publish_mu);
  const std::optional<SkillInfo> info = store.GetSkill(skill);
  const auto last = published.find(skill);
  if (!info || !info->active_version) {
    if (last != published.end()) {
      dds::Message<attractor_msg_Model> key;
      key->skill = dds::DupString(skill);
      key->header.frame_id = dds::DupString("");
      key->layout = dds::DupString("row-major");
      key->variant = dds::DupString("");
      key->clustering = dds::DupString("");
      model_writer.Dispose(key.get());
      published.erase(last);
      spdlog::info("{}: model instance disposed (no active version)", skill);
    }
    return;
  }
  if (!force && last != published.end() && last->second == *info->active_version) return;
  const std::optional<ModelVersion> version = store.GetVersion(skill, *info->active_version);
  if (!version) throw core::Error(skill + ": active version missing from the store");
  // The stored payload is checked again, stability included: never publish an unstable model.
  const core::ModelFile model =
      core::ParseModel(version->payload, {}, skill + " v" + std::to_string(*info->active_version));
  const dds::Message<attractor_msg_Model> msg = dds::ToWire(model);
  {
    // Counted before the write, so that a status asked for after the model arrives includes it.
    std::lock_guard state_lock(mu);
    ++counters.models_published;
    status_dirty = true;
  }
  model_writer.Write(msg.get());
  published[skill] = *info->active_version;
  status_cv.notify_all();
  spdlog::info("{} v{} published (K = {})", skill, *info->active_version, model.params.size());
}

// ---- Status ----------------------------------------------------------------------------------

void Daemon::Impl::StatusLoop() {
  const auto period = std::chrono::duration_cast<SteadyClock::duration>(
      std::chrono::duration<double>(config.status_period_s));
  auto next = SteadyClock::now();
  for (;;) {
    {
      std::unique_lock lock(mu);
      // Changes are reported at most every 50 ms; otherwise once per period.
      status_cv.wait_until(lock, next, [&] { return stopping || status_dirty; });
      if (stopping) return;
      status_dirty = false;
    }
    try {
      WriteStatus();
    } catch (const std::exception& e) {
      spdlog::error("status: {}", e.what());
    }
    next = SteadyClock::now() + period;
    std::unique_lock lock(mu);
    status_cv.wait_for(lock, std::chrono::milliseconds(50), [&] { return stopping; });
    if (stopping) return;
  }
}

void Daemon::Impl::WriteStatus() {
  // One snapshot: the store's view and the counters under the same lock (every path that
  // changes both changes the store first, then the counters under this lock).
  std::lock_guard lock(mu);
  const std::vector<SkillInfo> infos = store.ListSkills();
  dds::Message<attractor_msg_DaemonStatus> msg;
  attractor_msg_DaemonStatus& s = msg.get();
  s.header.stamp = dds::WireNow();
  s.header.frame_id = dds::DupString("");
  s.daemon_id = dds::DupString(config.daemon_id);
  s.started_at = dds::ToWireTime(started_at_ms);
  s.uptime_s = SecondsSince(started_steady);
  s.skills._buffer = static_cast<attractor_msg_SkillStatus*>(
      dds_alloc(std::max<std::size_t>(infos.size(), 1) * sizeof(attractor_msg_SkillStatus)));
  s.skills._maximum = static_cast<std::uint32_t>(infos.size());
  s.skills._length = 0;
  s.skills._release = true;
  std::uint32_t depth = 0;
  for (const SkillInfo& info : infos) {
    attractor_msg_SkillStatus& k = s.skills._buffer[s.skills._length++];
    k = attractor_msg_SkillStatus{};
    k.skill = dds::DupString(info.name);
    k.active_version = static_cast<std::uint64_t>(info.active_version.value_or(0));
    k.latest_version = static_cast<std::uint64_t>(info.latest_version.value_or(0));
    k.pinned = info.pinned;
    if (auto it = skills.find(info.name); it != skills.end()) {
      const SkillRuntime& rt = it->second;
      k.queue_depth = rt.queue_depth;
      k.batches_accepted = rt.accepted;
      k.batches_duplicate = rt.duplicate;
      k.batches_rejected = rt.rejected;
      k.models_failed = rt.failed;
      depth += rt.queue_depth;
    }
  }
  s.queue_depth = depth;
  s.batches_accepted = counters.batches_accepted;
  s.batches_duplicate = counters.batches_duplicate;
  s.batches_rejected = counters.batches_rejected;
  s.models_published = counters.models_published;
  s.models_failed = counters.models_failed;
  s.admin_requests = counters.admin_requests;
  s.last_error = dds::DupString(last_error);
  s.last_error_at = last_error_ms ? dds::ToWireTime(last_error_ms) : attractor_msg_Time{};
  status_writer.Write(s);
}

}  // namespace attractor::server
