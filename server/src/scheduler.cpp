#include "scheduler.hpp"

#include <algorithm>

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
  State& s = skills_[skill];
  s.dirty = true;
  s.retry_at.reset();
  Schedule(skill);
}

std::size_t Scheduler::retrying() const {
  std::lock_guard lock(mu_);
  std::size_t n = 0;
  for (const auto& [name, s] : skills_) n += s.retry_at.has_value() ? 1 : 0;
  return n;
}

std::optional<std::chrono::steady_clock::time_point> Scheduler::ScheduleDue() {
  const auto now = std::chrono::steady_clock::now();
  std::optional<std::chrono::steady_clock::time_point> earliest;
  for (auto& [name, s] : skills_) {
    if (!s.retry_at) continue;
    if (*s.retry_at <= now) {
      s.retry_at.reset();
      Schedule(name);
    } else if (!earliest || *s.retry_at < *earliest) {
      earliest = s.retry_at;
    }
  }
  return earliest;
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
      for (;;) {
        const auto earliest = ScheduleDue();
        if (stopping_ || !ready_.empty()) break;
        if (earliest) {
          cv_.wait_until(lock, *earliest);
        } else {
          cv_.wait(lock);
        }
      }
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
    if (hooks_.learn_queued(skill) == LearnProgress::kRetryLater) {
      {
        std::lock_guard lock(mu_);
        State& s = skills_[skill];
        s.scheduled = false;
        s.backoff = s.backoff.count() == 0 ? retry_.initial : std::min(2 * s.backoff, retry_.max);
        s.retry_at = std::chrono::steady_clock::now() + s.backoff;
      }
      cv_.notify_all();  // a waiting worker recomputes its deadline
      return;
    }
    {
      std::lock_guard lock(mu_);
      skills_[skill].backoff = std::chrono::milliseconds(0);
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
