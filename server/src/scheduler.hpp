#pragma once
// The learning workers: a ready queue of skills, each taken by one worker at a time, which
// learns the skill's queued batches in order (one version each) and then runs the admin jobs
// queued to it (refit, import, delete), so that they are ordered with the batches.
#include <attractor.h>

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

#include "attractor/core/model_io.hpp"
#include "attractor/core/optimize.hpp"

namespace attractor::server {

/// Identity of an admin request: (requester, request id).
using RequestKey = std::pair<std::string, std::uint64_t>;

/// An admin verb queued to a skill's learning (it creates or removes versions).
struct SkillJob {
  RequestKey request;
  attractor_msg_AdminVerb verb = attractor_msg_ADMIN_VERB_REFIT;
  std::optional<core::StabilityVariant> variant;  ///< REFIT
  std::optional<core::ModelFile> model;           ///< IMPORT (validated, stable)
};

class Scheduler {
 public:
  struct Hooks {
    /// Learns the skill's queued batches; false to stop looking at the skill until it is woken
    /// again (e.g. the store failed).
    std::function<bool(const std::string& skill)> learn_queued;
    std::function<void(const std::string& skill, SkillJob job)> run_job;
  };

  Scheduler(int workers, Hooks hooks) : workers_(workers), hooks_(std::move(hooks)) {}
  ~Scheduler();

  /// Starts the workers.
  void Start();
  /// Asks the workers to finish (the job in progress completes first).
  void Stop();
  /// Joins the workers (after Stop()).
  void Join();
  bool stopping() const;

  /// New batches of `skill` to learn.
  void Wake(const std::string& skill);
  /// An admin job for `skill`, run after its queued batches.
  void Enqueue(const std::string& skill, SkillJob job);

 private:
  struct State {
    bool scheduled = false;  ///< In the ready queue or being processed by a worker.
    bool dirty = false;      ///< New work arrived since the worker last looked.
    std::deque<SkillJob> jobs;
  };

  void Schedule(const std::string& skill);  // requires mu_
  void WorkerLoop();
  void Process(const std::string& skill);

  const int workers_;
  const Hooks hooks_;
  mutable std::mutex mu_;
  std::condition_variable cv_;
  bool stopping_ = false;
  std::map<std::string, State> skills_;
  std::deque<std::string> ready_;
  std::vector<std::thread> threads_;
};

}  // namespace attractor::server
