// attractord as a composition of parts, each with one job and its own lock (daemon.hpp lists
// the threads): the registry (in-memory facts and counts), ingest, the scheduler and its
// learning, the publisher, the version writer, the admin service and the status service. Each
// part is given what it needs by reference at construction; this file wires them and runs the
// threads.
#include "attractor/server/daemon.hpp"

#include <spdlog/spdlog.h>

#include <atomic>
#include <condition_variable>
#include <mutex>
#include <set>
#include <thread>
#include <tuple>

#include "acks.hpp"
#include "admin.hpp"
#include "attractor/dds/convert.hpp"
#include "attractor/dds/partitioned_writer.hpp"
#include "attractor/dds/waitset.hpp"
#include "attractor/model/error.hpp"
#include "attractor/model/model_io.hpp"
#include "attractor/model/names.hpp"
#include "ingest.hpp"
#include "learning.hpp"
#include "ownership.hpp"
#include "publisher.hpp"
#include "registry.hpp"
#include "scheduler.hpp"
#include "serve.hpp"
#include "status.hpp"
#include "versions.hpp"

namespace attractor::server {
namespace {

DaemonConfig Validated(DaemonConfig c) {
  c.Resolve();
  c.Validate();
  return c;
}

// The daemon's participant; with require_security, one that does not run DDS Security is
// refused before anything is served.
dds::Participant Secured(const DaemonConfig& config, dds_domainid_t domain) {
  if (config.require_security) dds::RequireSecurity("require_security is set");
  return dds::Participant(domain);
}

}  // namespace

struct Daemon::Impl {
  explicit Impl(DaemonConfig c)
      : config(Validated(std::move(c))),
        store(config.shared_store() ? Store::Connect(config.store)
                                    : Store::Open(config.store_path())),
        participant(Secured(config, static_cast<dds_domainid_t>(config.domain))),
        batch_topic(participant),
        ack_topic(participant),
        model_topic(participant),
        request_topic(participant),
        reply_topic(participant),
        status_topic(participant),
        batch_reader(participant, batch_topic, dds::BatchReaderQos()),
        ack_writer(participant, ack_topic,
                   [](std::string_view robot) { return dds::AckQos(robot); }),
        acks(ack_writer),
        request_reader(participant, request_topic, dds::AdminRequestReaderQos()),
        reply_writer(participant, reply_topic,
                     [](std::string_view name) { return dds::ReplyQos(name); }),
        status_writer(participant, status_topic),
        peer_status_reader(participant, status_topic),
        stop_guard(participant),
        registry(signal),
        ownership(config, store, registry,
                  Ownership::Hooks{[this](const std::string& skill) { Gained(skill); },
                                   [this](const std::string& skill) {
                                     publisher.Forget(skill);
                                     registry.Forget(skill);
                                   }}),
        publisher(store, participant, model_topic, registry, &ownership),
        versions(store, registry, publisher),
        learning(config, store, registry, versions, acks, core::StopToken(cancel), &ownership),
        scheduler(config.learning.workers,
                  Scheduler::Hooks{
                      [this](const std::string& skill) { return learning.LearnQueued(skill); },
                      [this](const std::string& skill, SkillJob job) {
                        admin.RunJob(skill, std::move(job));
                      }}),
        status(config, store, registry, signal, status_writer, participant.profile().secured),
        admin(config, store, registry, publisher, versions, scheduler, status, signal, reply_writer,
              core::StopToken(cancel)),
        ingest(config, store, registry, scheduler, publisher, acks, &ownership) {}

  void Start();
  void Stop();
  void Resume();
  void Gained(const std::string& skill);
  void QuarantineUnreadable(const std::string& skill, const std::exception& e) {
    registry.Quarantine(skill, std::string("its stored state cannot be read: ") + e.what() +
                                   " (delete the skill, or import a model, to lift it)");
  }
  void ResumeSkill(const SkillInfo& info, std::size_t& resumed, std::vector<std::string>& queued);
  void CheckPeer(const attractor_msg_DaemonStatus& peer);
  std::string Refusal() const {
    std::lock_guard lock(refusal_mu);
    return refusal;
  }
  /// How long Start() looks for the other daemons of the domain before it serves.
  static constexpr std::chrono::milliseconds kPeerLook{1000};

  DaemonConfig config;
  Store store;
  dds::Participant participant;
  dds::Topic<attractor_msg_DemonstrationBatch> batch_topic;
  dds::Topic<attractor_msg_BatchAck> ack_topic;
  dds::Topic<attractor_msg_Model> model_topic;
  dds::Topic<attractor_msg_AdminRequest> request_topic;
  dds::Topic<attractor_msg_AdminReply> reply_topic;
  dds::Topic<attractor_msg_DaemonStatus> status_topic;
  dds::Reader<attractor_msg_DemonstrationBatch> batch_reader;
  dds::PartitionedWriter<attractor_msg_BatchAck> ack_writer;  // one per robot
  Acknowledger acks;
  dds::Reader<attractor_msg_AdminRequest> request_reader;
  dds::PartitionedWriter<attractor_msg_AdminReply> reply_writer;  // one per requester
  dds::Writer<attractor_msg_DaemonStatus> status_writer;
  dds::Reader<attractor_msg_DaemonStatus> peer_status_reader;  // the other daemons of the domain
  dds::GuardCondition stop_guard;

  std::atomic<bool> stopping{false};
  /// Raised by Stop(): learning and refits in progress stop within a unit of work.
  std::shared_ptr<std::atomic<bool>> cancel = std::make_shared<std::atomic<bool>>(false);
  StatusSignal signal;
  SkillRegistry registry;
  Ownership ownership;
  Publisher publisher;
  VersionWriter versions;
  Learning learning;
  Scheduler scheduler;
  StatusService status;
  AdminService admin;
  Ingest ingest;

  mutable std::mutex refusal_mu;
  std::string refusal;
  std::set<std::string> warned_peers;  // peer thread only

  std::mutex lifecycle_mu;
  std::condition_variable stopped_cv;
  bool started = false;
  bool joined = false;
  std::vector<std::thread> threads;
};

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
    std::unique_lock lock(d.lifecycle_mu);
    d.stopped_cv.wait(lock, [&] { return d.stopping.load() || !d.started; });
    if (d.joined || !d.started) return;
    d.joined = true;
  }
  for (std::thread& t : d.threads) {
    if (t.joinable()) t.join();
  }
  d.scheduler.Join();
  d.ownership.Release();  // nothing is learned any more: the others may take the skills now
  spdlog::info("attractord {} stopped", d.config.daemon_id);
}

const DaemonConfig& Daemon::config() const { return impl_->config; }
const dds::SecurityProfile& Daemon::security_profile() const {
  return impl_->participant.profile();
}
DaemonCounters Daemon::counters() const { return impl_->registry.counters(); }
std::size_t Daemon::queue_depth() const { return impl_->registry.queue_depth(); }
std::vector<VersionTiming> Daemon::timings() const { return impl_->registry.timings(); }

std::string Daemon::refusal() const { return impl_->Refusal(); }

// Another daemon's status. Two daemons on one domain with separate stores would each
// acknowledge every batch into their own store and publish their own versions; two live daemons
// with one daemon_id (this process is known by its instance id) would do the same, or on one
// shared store both hold the same leases. The one that started later (then the larger id, then
// the larger instance id) refuses to serve, and stops.
void Daemon::Impl::CheckPeer(const attractor_msg_DaemonStatus& peer) {
  const std::string id(dds::View(peer.daemon_id));
  const std::string peer_store(dds::View(peer.store_id));
  const bool same_id = id == config.daemon_id;
  if (same_id && (peer.instance_id == status.instance_id() || peer.instance_id == 0)) {
    return;  // this daemon's own status (or, for instance 0, an earlier release's: unknown)
  }
  if (!same_id && (peer_store.empty() || peer_store == status.store_id())) return;
  const std::int64_t peer_ms = static_cast<std::int64_t>(peer.started_at.sec) * 1000 +
                               static_cast<std::int64_t>(peer.started_at.nanosec / 1'000'000);
  const std::int64_t own_ms = status.started_at_ms();
  const std::uint64_t own_instance = status.instance_id();
  const bool later =
      std::tie(own_ms, config.daemon_id, own_instance) > std::tie(peer_ms, id, peer.instance_id);
  const std::string facts =
      same_id ? "another live daemon has this daemon's id \"" + core::ShownName(id) + "\" (store " +
                    peer_store + ", started " + FormatTime(peer_ms) + ", instance " +
                    std::to_string(peer.instance_id) + ") on DDS domain " +
                    std::to_string(config.domain) + " (this one: store " + status.store_id() +
                    ", started " + FormatTime(own_ms) + ", instance " +
                    std::to_string(own_instance) + ")"
              : "daemon \"" + core::ShownName(id) + "\" (store " + peer_store + ", started " +
                    FormatTime(peer_ms) + ") serves DDS domain " + std::to_string(config.domain) +
                    " with another store than this one (" + status.store_id() + ", started " +
                    FormatTime(own_ms) + ")";
  if (!later) {
    if (warned_peers.insert(id + "#" + std::to_string(peer.instance_id)).second) {
      spdlog::warn("{}: it started later and must refuse to serve", facts);
    }
    return;
  }
  {
    std::lock_guard lock(refusal_mu);
    if (!refusal.empty()) return;
    refusal =
        facts + (same_id ? std::string(": two daemons with one id would split the acknowledged "
                                       "batches between their stores (or, on one store, both "
                                       "hold its leases); this one started later and refuses "
                                       "to serve (give each daemon its own --daemon-id)")
                         : std::string(": two daemons with separate stores would each acknowledge "
                                       "every batch and publish their own versions; this one "
                                       "started later and refuses to serve (stop one, give one "
                                       "another --domain, or let them share one store)"));
  }
  spdlog::critical("refusing to serve: {}", refusal);
  registry.NoteError("refusing to serve: " + refusal);
  Stop();
}

// A skill this daemon took (a shared store): its view from the store, its model republished,
// its queued batches learned.
void Daemon::Impl::Gained(const std::string& skill) {
  std::size_t resumed = 0;
  std::vector<std::string> queued;
  try {
    const std::optional<SkillInfo> info = store.GetSkill(skill);
    if (!info) return;  // a new skill: its first batch makes it
    ResumeSkill(*info, resumed, queued);
  } catch (const std::exception& e) {
    QuarantineUnreadable(skill, e);
  }
  for (const std::string& s : queued) scheduler.Wake(s);
  if (resumed > 0) spdlog::info("{}: {} queued batch(es) resumed", skill, resumed);
}

// Rebuilds the in-memory view of every skill from the store, republishes, resumes. With a
// shared store, only of the skills this daemon takes (Ownership::Look).
void Daemon::Impl::Resume() {
  if (ownership.shared()) {
    ownership.Look();
    spdlog::info("attractord {} serving domain {} on a shared store ({}): {} skill lease(s) held",
                 config.daemon_id, config.domain, config.store_label(), ownership.held());
    return;
  }
  std::size_t resumed = 0;
  std::vector<std::string> queued;
  const std::vector<SkillInfo> skills = store.ListSkills();
  for (const SkillInfo& info : skills) {
    try {
      ResumeSkill(info, resumed, queued);
    } catch (const std::exception& e) {
      // One unreadable skill does not stop the others from being served.
      QuarantineUnreadable(info.name, e);
    }
  }
  for (const std::string& skill : queued) scheduler.Wake(skill);
  spdlog::info("attractord {} serving domain {}: {} skill(s), {} queued batch(es) resumed",
               config.daemon_id, config.domain, skills.size(), resumed);
}

void Daemon::Impl::ResumeSkill(const SkillInfo& info, std::size_t& resumed,
                               std::vector<std::string>& queued) {
  {
    SkillFacts facts;
    if (const std::optional<core::ModelFile> model = versions.NewestGood(info.name)) {
      facts.dim = model->params.dim();
      facts.attractor = model->params.attractor;
    }
    // Only the oldest queued batch is read (for the facts of a skill without a model).
    const auto depth = static_cast<std::size_t>(store.Counts(info.name).batches_queued);
    if (!facts.dim && depth > 0) {
      const std::vector<BatchRecord> oldest = store.PendingBatches(info.name, 1, 1);
      const core::DemonstrationBatch first = core::ParseDemonstrations(oldest.front().payload);
      facts.dim = first.demonstrations.dim();
      facts.attractor = first.demonstrations.EstimateAttractor();
    }
    registry.SetFacts(info.name, std::move(facts));
    registry.SetQueued(info.name, static_cast<std::uint32_t>(depth));
    resumed += depth;
    if (depth > 0) queued.push_back(info.name);
    publisher.PublishActive(info.name, /*force=*/true);
  }
}

void Daemon::Impl::Start() {
  {
    std::lock_guard lock(lifecycle_mu);
    ATTRACTOR_THROW_UNLESS(!started, "Daemon::Start: already started");
    started = true;
  }
  // Before anything is published or acknowledged: the status of the domain's other daemons
  // (latched) arrives within discovery; one with another store that started first means this
  // daemon must not serve (CheckPeer). Later arrivals are checked by the peer thread.
  const auto look_until = SteadyClock::now() + kPeerLook;
  while (SteadyClock::now() < look_until && Refusal().empty()) {
    dds::WaitForData(participant, peer_status_reader, look_until - SteadyClock::now());
    for (const auto& sample : peer_status_reader.Take(16)) {
      if (sample.valid_data()) CheckPeer(sample.data());
    }
  }
  if (!Refusal().empty()) return;  // stopped by CheckPeer; Wait() returns
  Resume();
  const auto is_stopping = [this] { return stopping.load(); };
  const auto dds_error = [this](const char* what) {
    registry.NoteError(std::string("dds: ") + what);
  };
  threads.emplace_back([this, is_stopping, dds_error] {
    // Batches that arrived together are committed together (up to 64 per commit).
    ServeGroups(
        participant, stop_guard, batch_reader, 64, is_stopping,
        [this](std::span<const Received<attractor_msg_DemonstrationBatch>> group) {
          ingest.HandleGroup(group);
        },
        [this](const char* error) {
          // Not acknowledged, so their producers re-send them.
          registry.NoteError(
              std::string("ingest of a group of batches failed, not acknowledged: ") + error);
        },
        dds_error);
  });
  threads.emplace_back([this, is_stopping, dds_error] {
    Serve(
        participant, stop_guard, request_reader, is_stopping,
        [this](const attractor_msg_AdminRequest& request,
               const std::optional<std::string>& partition) {
          // With a shared store, the skill's owner answers (and the holder of "" the requests
          // naming no skill): every request is answered once.
          if (!ownership.Serves(std::string(dds::View(request.skill)))) return;
          admin.Handle(request, partition);
        },
        [this](const attractor_msg_AdminRequest&, const char* error) {
          registry.NoteError(std::string("admin: ") + error);
        },
        dds_error);
  });
  threads.emplace_back([this, is_stopping] { status.Loop(is_stopping); });
  threads.emplace_back([this, is_stopping] { ownership.Loop(is_stopping); });
  threads.emplace_back([this, is_stopping, dds_error] {
    Serve(
        participant, stop_guard, peer_status_reader, is_stopping,
        [this](const attractor_msg_DaemonStatus& peer, const std::optional<std::string>&) {
          CheckPeer(peer);
        },
        [](const attractor_msg_DaemonStatus&, const char*) {}, dds_error);
  });
  scheduler.Start();
}

void Daemon::Impl::Stop() {
  if (stopping.exchange(true)) return;
  cancel->store(true);
  spdlog::info("attractord {} stopping", config.daemon_id);
  try {
    stop_guard.Trigger();
  } catch (const std::exception& e) {
    spdlog::error("stop: {}", e.what());
  }
  scheduler.Stop();
  ownership.Wake();
  signal.Notify();
  { std::lock_guard lock(lifecycle_mu); }
  stopped_cv.notify_all();
}

}  // namespace attractor::server
