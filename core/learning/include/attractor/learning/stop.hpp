#pragma once
/// @file stop.hpp
/// Stopping a long computation early: a flag that another thread raises (e.g. on SIGTERM), a
/// time budget, or both. FitModel and Update check it between units of work (a Gibbs sweep, an
/// EM or Ipopt iteration, one reproduction of the metrics), so a stop takes effect within one
/// unit, and report a stopped computation as failed with the reason (FitSummary::stopped,
/// UpdateSummary::stopped): an expected outcome, never an exception.
#include <atomic>
#include <chrono>
#include <cstdint>
#include <functional>
#include <memory>
#include <optional>
#include <string>
#include <string_view>

namespace attractor::core {

/// Where a long computation is, for a progress display: the stage ("clustering",
/// "optimization", "metrics"), the units of work done in it (Gibbs sweeps, EM or Ipopt
/// iterations, reproductions) and the units planned (0 when not known in advance, as for the
/// solver's iterations).
struct Progress {
  std::string_view stage;
  std::int64_t done = 0;
  std::int64_t total = 0;
};
/// Called on the computing thread after each unit of work (also from inside the solver's
/// callbacks): keep it cheap (rate-limit any output), and it must not throw.
using ProgressFn = std::function<void(const Progress&)>;

class StopToken {
 public:
  using Clock = std::chrono::steady_clock;

  /// Never stops.
  StopToken() = default;
  /// Stops when `flag` is raised; copies share it. `flag` may be null (never raised).
  explicit StopToken(std::shared_ptr<const std::atomic<bool>> flag) : flag_(std::move(flag)) {}

  /// This token with a time budget of `seconds` from now (> 0), keeping its flag.
  /// @throws InvalidArgument for a budget that is not finite and > 0.
  StopToken WithBudget(double seconds) const;

  /// The flag was raised.
  bool cancelled() const { return flag_ != nullptr && flag_->load(std::memory_order_relaxed); }
  /// The time budget is spent.
  bool expired() const { return deadline_ && Clock::now() >= *deadline_; }
  bool stop_requested() const { return cancelled() || expired(); }
  /// "cancelled" or "time budget of <seconds> s exceeded"; "" when no stop is requested.
  std::string reason() const;

 private:
  std::shared_ptr<const std::atomic<bool>> flag_;
  std::optional<Clock::time_point> deadline_;
  double budget_s_ = 0.0;
};

}  // namespace attractor::core
