#pragma once
// Deadlines and timeouts shared by the client's blocking calls.
#include <algorithm>
#include <chrono>

namespace attractor::client::internal {

/// A waitset timeout that never expires (Cyclone's DDS_INFINITY is INT64_MAX nanoseconds).
inline constexpr std::chrono::nanoseconds kForever = std::chrono::nanoseconds::max();

/// now + timeout on the steady clock, saturating instead of overflowing for huge timeouts;
/// negative timeouts give now.
inline std::chrono::steady_clock::time_point DeadlineAfter(std::chrono::nanoseconds timeout) {
  using Clock = std::chrono::steady_clock;
  const Clock::time_point now = Clock::now();
  const auto headroom = Clock::time_point::max() - now;
  if (timeout >= headroom) return Clock::time_point::max();
  return now + std::max(timeout, std::chrono::nanoseconds::zero());
}

/// Time left until `deadline` (zero when it has passed; kForever for time_point::max()).
inline std::chrono::nanoseconds Remaining(std::chrono::steady_clock::time_point deadline) {
  using Clock = std::chrono::steady_clock;
  if (deadline == Clock::time_point::max()) return kForever;
  return std::max(std::chrono::nanoseconds::zero(),
                  std::chrono::duration_cast<std::chrono::nanoseconds>(deadline - Clock::now()));
}

}  // namespace attractor::client::internal
