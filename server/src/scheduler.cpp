#include "scheduler.hpp"

namespace attractor::server {

Scheduler::~Scheduler() {
  Stop();
  Join();
}

void Scheduler::Start() {
  for (int i = 0; i < workers_; ++i) threads_.emplace_back([this] { WorkerLoop(); });
}

void Scheduler::Stop() {
  {
    std::lock_guard lock(mu_);
    stopping_ = true;
  }
  cv_.notify_all();
}

void Scheduler::Join() {
  for (std::thread& t : threads_) {
    if (t.joinable()) t.join();
  }
  threads_.clear();
}

bool Scheduler::stopping() const {
  std::lock_guard lock(mu_);
  return stopping_;
}

void Scheduler::Schedule(const std::string& skill) {
  State& s = skills_[skill];
  if (s.scheduled) return;
  s.scheduled = true;
  ready_.push_back(skill);
  cv_.notify_one();
}

void Scheduler::Wake(const std::string& skill) {
  std::lock_guard lock(mu_);
  skills_[skill].dirty = true;
  Schedule(skill);
}

void Scheduler::Enqueue(const std::string& skill, SkillJob job) {
  std::lock_guard lock(mu_);
  skills_[skill].jobs.push_back(std::move(job));
  Schedule(skill);
}

void Scheduler::WorkerLoop() {
  for (;;) {
    std::string skill;
    {
      std::unique_lock lock(mu_);
      cv_.wait(lock, [&] { return stopping_ || !ready_.empty(); });
      if (stopping_) return;
      skill = std::move(ready_.front());
      ready_.pop_front();
    }
    Process(skill);
  }
}

void Scheduler::Process(const std::string& skill) {
  for (;;) {
    {
      std::lock_guard lock(mu_);
      if (stopping_) return;
      skills_[skill].dirty = false;
    }
    if (!hooks_.learn_queued(skill)) {
      std::lock_guard lock(mu_);
      skills_[skill].scheduled = false;
      return;
    }
    std::optional<SkillJob> job;
    {
      std::lock_guard lock(mu_);
      if (stopping_) return;
      State& s = skills_[skill];
      if (!s.jobs.empty()) {
        job = std::move(s.jobs.front());
        s.jobs.pop_front();
      } else if (!s.dirty) {
        s.scheduled = false;
        return;
      }
    }
    if (job) hooks_.run_job(skill, std::move(*job));
  }
}

}  // namespace attractor::server
