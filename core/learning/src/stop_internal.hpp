#pragma once
// How the computations below FitModel and Update see their StopToken without passing it down
// every call: StopScope installs it for the current thread (the computations are single
// threaded), CheckStop() throws StopRequested at a check point when a stop is requested, and
// FitModel / Update catch it at their top and report the stop in their summary.
#include <cstdint>
#include <stdexcept>
#include <string>

#include "attractor/learning/stop.hpp"

namespace attractor::core::internal {

/// Thrown at a check point; never leaves FitModel or Update.
class StopRequested : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

/// Installs `token` for this thread until destroyed (scopes nest: the inner one wins).
class StopScope {
 public:
  explicit StopScope(const StopToken& token);
  ~StopScope();
  StopScope(const StopScope&) = delete;
  StopScope& operator=(const StopScope&) = delete;

 private:
  const StopToken* previous_;
};

/// Installs a progress callback for this thread until destroyed (null or empty: none).
class ProgressScope {
 public:
  explicit ProgressScope(const ProgressFn* progress);
  ~ProgressScope();
  ProgressScope(const ProgressScope&) = delete;
  ProgressScope& operator=(const ProgressScope&) = delete;

 private:
  const ProgressFn* previous_;
};

/// Calls this thread's progress callback, if any.
void ReportProgress(std::string_view stage, std::int64_t done, std::int64_t total);

/// Whether the token of this thread asks to stop (false without a scope).
bool StopPending();
/// Throws StopRequested(reason) when the token of this thread asks to stop.
void CheckStop();

}  // namespace attractor::core::internal
