#pragma once
// The daemon's state shared by its translation units: daemon.cpp (threads, ingest, learning,
// publishing, status) and admin.cpp (admin verbs and their JSON documents).
#include <attractor.h>

#include <Eigen/Core>
#include <chrono>
#include <condition_variable>
#include <cstdint>
#include <deque>
#include <map>
#include <mutex>
#include <optional>
#include <set>
#include <string>
#include <thread>
#include <utility>
#include <vector>

#include <nlohmann/json.hpp>

#include "attractor/core/incremental.hpp"
#include "attractor/dds/convert.hpp"
#include "attractor/dds/entity.hpp"
#include "attractor/dds/waitset.hpp"
#include "attractor/server/daemon.hpp"
#include "attractor/server/store.hpp"

namespace attractor::server {

using SteadyClock = std::chrono::steady_clock;

/// Identity of an admin request.
using RequestKey = std::pair<std::string, std::uint64_t>;

/// The outcome of an admin request.
struct ReplyData {
  attractor_msg_AdminStatus status = attractor_msg_ADMIN_STATUS_OK;
  std::string message;
  std::string payload_json;
  std::string payload;
};

/// An admin verb queued to a skill's learning (it creates or removes versions).
struct SkillJob {
  RequestKey request;
  attractor_msg_AdminVerb verb = attractor_msg_ADMIN_VERB_REFIT;
  std::optional<core::StabilityVariant> variant;  ///< REFIT
  std::optional<core::ModelFile> model;           ///< IMPORT (validated, stable)
};

/// Ingest timings of an accepted batch, until it is learned.
struct IngestTiming {
  double validate_s = 0.0;
  double persist_s = 0.0;
  SteadyClock::time_point acked_at;
};

/// What the daemon keeps in memory per skill (the store is the truth; this is derived).
struct SkillRuntime {
  std::optional<int> dim;                    ///< M of the skill's batches and models.
  std::optional<Eigen::VectorXd> attractor;  ///< x* batches must agree with.
  bool scheduled = false;  ///< In the ready queue or being processed by a worker.
  bool dirty = false;      ///< New work arrived since the worker last looked.
  std::deque<SkillJob> jobs;
  std::uint32_t queue_depth = 0;
  std::uint64_t accepted = 0;
  std::uint64_t duplicate = 0;
  std::uint64_t rejected = 0;
  std::uint64_t failed = 0;
  std::map<std::string, IngestTiming> ingest;  ///< By dds::BatchLabel.
};

/// A reply kept to answer a repeated request.
struct CachedReply {
  ReplyData data;
};

struct Daemon::Impl {
  explicit Impl(DaemonConfig c);

  // ---- daemon.cpp ----
  void Start();
  void Stop();
  void IngestLoop();
  void IngestSample(const attractor_msg_DemonstrationBatch& msg);
  void SendAck(const attractor_msg_DemonstrationBatch& msg, attractor_msg_BatchStatus status,
               const std::string& reason, std::uint64_t model_version);
  void Schedule(const std::string& skill);  // requires mu
  void WorkerLoop();
  void ProcessSkill(const std::string& skill);
  void LearnBatch(const std::string& skill, const BatchRecord& record);
  void RunJob(const std::string& skill, SkillJob job);
  /// The newest ok version and its learner state, if any.
  std::optional<std::pair<std::int64_t, core::LearnerState>> Head(const std::string& skill);
  /// Stores a new version of `skill` and publishes it if it became active. Returns the info.
  AddVersionResult StoreVersion(const std::string& skill, NewModelVersion version,
                                VersionTiming* timing);
  /// Publishes the store's active version of `skill` if it is not what was published last
  /// (always when force); disposes the instance of a skill without one.
  void PublishActive(const std::string& skill, bool force = false);
  void StatusLoop();
  void WriteStatus();
  void NoteError(const std::string& error);
  void MarkStatusDirty();

  /// Serves `reader` until Stop(): waits on its data and the stop guard, takes samples in
  /// groups of 16 and passes each valid one to `handle`; exceptions of `handle` go to
  /// `on_error(sample, what)`, DDS failures to NoteError. The ingest and admin threads run it.
  template <typename T, typename Handle, typename OnError>
  void Serve(const dds::Reader<T>& reader, const char* what, Handle handle, OnError on_error) {
    dds::WaitSet waitset(participant);
    dds::ReadCondition data(reader);
    waitset.Attach(data, 1);
    waitset.Attach(stop_guard, 2);
    for (;;) {
      {
        std::lock_guard lock(mu);
        if (stopping) break;
      }
      waitset.Wait(std::chrono::seconds(10));
      for (;;) {
        std::vector<dds::Sample<T>> samples;
        try {
          samples = reader.Take(16);
        } catch (const std::exception& e) {
          NoteError(std::string(what) + ": " + e.what());
          break;
        }
        if (samples.empty()) break;
        for (const auto& sample : samples) {
          if (!sample.valid_data()) continue;
          try {
            handle(sample.data());
          } catch (const std::exception& e) {
            on_error(sample.data(), e.what());
          }
        }
      }
    }
    waitset.Detach(data);
    waitset.Detach(stop_guard);
  }

  // ---- admin.cpp ----
  void AdminLoop();
  void HandleRequest(const attractor_msg_AdminRequest& request);
  /// The reply, or none when the request was queued to a skill's learning.
  std::optional<ReplyData> Dispatch(const attractor_msg_AdminRequest& request,
                                    const RequestKey& key);
  void Reply(const RequestKey& key, ReplyData data);
  nlohmann::json StatusJson();
  nlohmann::json VersionJson(const ModelVersionInfo& info);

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
  dds::Writer<attractor_msg_BatchAck> ack_writer;
  dds::Writer<attractor_msg_Model> model_writer;
  dds::Reader<attractor_msg_AdminRequest> request_reader;
  dds::Writer<attractor_msg_AdminReply> reply_writer;
  dds::Writer<attractor_msg_DaemonStatus> status_writer;
  dds::GuardCondition stop_guard;

  std::int64_t started_at_ms = 0;
  SteadyClock::time_point started_steady;

  mutable std::mutex mu;  // guards everything below up to the publishing state
  std::condition_variable work_cv;
  std::condition_variable status_cv;
  std::condition_variable stopped_cv;
  bool started = false;
  bool stopping = false;
  bool joined = false;
  bool status_dirty = true;
  std::map<std::string, SkillRuntime> skills;
  std::deque<std::string> ready;
  DaemonCounters counters;
  std::string last_error;
  std::int64_t last_error_ms = 0;
  std::deque<VersionTiming> timings;

  std::mutex publish_mu;  // serialises PublishActive
  std::map<std::string, std::int64_t> published;

  std::mutex reply_mu;  // guards the reply cache
  std::map<RequestKey, CachedReply> replies;
  std::deque<RequestKey> reply_order;
  std::set<RequestKey> in_progress;

  std::vector<std::thread> threads;
};

/// RFC 3339 UTC with milliseconds, e.g. "2026-12-14T23:10:00.123Z".
std::string FormatTime(std::int64_t unix_ms);
double SecondsSince(SteadyClock::time_point t0);

}  // namespace attractor::server
