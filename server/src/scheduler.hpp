#pragma once
// The learning workers: a ready queue of skills, each taken by one worker at a time, which
// learns the skill's queued batches in order (one version each) and then runs the admin jobs
// queued to it (refit, import, delete), so that they are ordered with the batches. A skill whose
// learning failed transiently is looked at again after a backoff, by itself.
#include <attractor.h>

#include <chrono>
#include <condition_variable>
#include <cstdint>
#include <deque>
#include <functional>
#include <map>
#include <mutex>
#include <optional>
#include <string>
#include <thread>
#include <utility>
#include <vector>

#include "attractor/learning/optimize.hpp"
#include "attractor/model/model_io.hpp"

namespace attractor::server {

/// Identity of an admin request: its sender (the participant its writer's partition names:
/// with DDS Security the authenticated one, never a name the request claims), the requester id
/// and the request id the sender chose. The reply goes to the sender's reply partition; the
/// reply cache is keyed by all three, so nobody can occupy or answer another's request ids.
struct RequestKey {
  std::string sender;
  std::string requester;
  std::uint64_t id = 0;
  auto operator<=>(const RequestKey&) const = default;
};

/// An admin verb queued to a skill's learning (it creates or removes versions).
struct SkillJob {
  RequestKey request;
  attractor_msg_AdminVerb verb = attractor_msg_ADMIN_VERB_REFIT;
  std::optional<core::StabilityVariant> variant;  ///< REFIT
  std::optional<core::ModelFile> model;           ///< IMPORT (validated, stable)
  std::int64_t version = 0;                       ///< APPROVE, REJECT
  std::vector<std::int64_t> batches;              ///< EXCLUDE, INCLUDE (the store's batch ids)
  bool dry_run = false;                           ///< GC
};

/// What a look at a skill's queued batches came to.
enum class LearnProgress {
  kDone,        ///< Nothing is left to learn (or the daemon stops).
  kRetryLater,  ///< A transient failure (e.g. a full disk): look again after a backoff.
};

/// Backoff between looks at a skill whose learning failed transiently: `initial`, doubled at
/// every failure up to `max`, back to `initial` after a success.
struct RetryPolicy {
  std::chrono::milliseconds initial{250};
  std::chrono::milliseconds max{30'000};
};

class Scheduler {
 public:
  struct Hooks {
    /// Learns the skill's queued batches.
    std::function<LearnProgress(const std::string& skill)> learn_queued;
    std::function<void(const std::string& skill, SkillJob job)> run_job;
  };

  Scheduler(int workers, Hooks hooks, RetryPolicy retry = {})
      : workers_(workers), hooks_(std::move(hooks)), retry_(retry) {}
  ~Scheduler();

  /// Starts the workers.
  void Start();
  /// Asks the workers to finish (the job in progress completes first).
  void Stop();
  /// Joins the workers (after Stop()).
  void Join();
  bool stopping() const;

  /// New batches of `skill` to learn (also ends a backoff: the store just took a batch).
  void Wake(const std::string& skill);
  /// Skills waiting for a retry after a transient failure.
  std::size_t retrying() const;
  /// An admin job for `skill`, run after its queued batches.
  void Enqueue(const std::string& skill, SkillJob job);

 private:
  struct State {
    bool scheduled = false;  ///< In the ready queue or being processed by a worker.
    bool dirty = false;      ///< New work arrived since the worker last looked.
    std::deque<SkillJob> jobs;
    /// Set while the skill waits out a backoff after a transient failure.
    std::optional<std::chrono::steady_clock::time_point> retry_at;
    std::chrono::milliseconds backoff{0};
  };

  void Schedule(const std::string& skill);  // requires mu_
  /// Schedules the skills whose backoff is over; returns the earliest pending retry time.
  std::optional<std::chrono::steady_clock::time_point> ScheduleDue();  // requires mu_
  void WorkerLoop();
  void Process(const std::string& skill);

  const int workers_;
  const Hooks hooks_;
  const RetryPolicy retry_;
  mutable std::mutex mu_;
  std::condition_variable cv_;
  bool stopping_ = false;
  std::map<std::string, State> skills_;
  std::deque<std::string> ready_;
  std::vector<std::thread> threads_;
};

}  // namespace attractor::server
