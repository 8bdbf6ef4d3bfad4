#include "attractor/learning/stop.hpp"

#include <cmath>

#include "attractor/model/error.hpp"
#include "attractor/model/format.hpp"
#include "stop_internal.hpp"

namespace attractor::core {

StopToken StopToken::WithBudget(double seconds) const {
  ATTRACTOR_THROW_UNLESS(
      std::isfinite(seconds) && seconds > 0.0,
      "StopToken budget = " + FormatNumber(seconds) + " s: must be finite and > 0");
  StopToken t = *this;
  t.deadline_ = Clock::now() +
                std::chrono::duration_cast<Clock::duration>(std::chrono::duration<double>(seconds));
  t.budget_s_ = seconds;
  return t;
}

std::string StopToken::reason() const {
  if (cancelled()) return "cancelled";
  if (expired()) return "time budget of " + FormatNumber(budget_s_) + " s exceeded";
  return "";
}

namespace internal {
namespace {
thread_local const StopToken* current = nullptr;
thread_local const ProgressFn* current_progress = nullptr;
}  // namespace

ProgressScope::ProgressScope(const ProgressFn* progress) : previous_(current_progress) {
  current_progress = progress != nullptr && *progress ? progress : nullptr;
}
ProgressScope::~ProgressScope() { current_progress = previous_; }

void ReportProgress(std::string_view stage, std::int64_t done, std::int64_t total) {
  if (current_progress != nullptr) (*current_progress)(Progress{stage, done, total});
}

StopScope::StopScope(const StopToken& token) : previous_(current) { current = &token; }
StopScope::~StopScope() { current = previous_; }

bool StopPending() { return current != nullptr && current->stop_requested(); }

void CheckStop() {
  if (current != nullptr && current->stop_requested()) throw StopRequested(current->reason());
}

}  // namespace internal
}  // namespace attractor::core
