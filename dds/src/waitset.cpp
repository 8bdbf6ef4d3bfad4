#include "attractor/dds/waitset.hpp"

#include <algorithm>

namespace attractor::dds {
namespace {

dds_duration_t ToDuration(std::chrono::nanoseconds d) {
  return std::max<dds_duration_t>(0, static_cast<dds_duration_t>(d.count()));
}

}  // namespace

GuardCondition::GuardCondition(const Participant& participant)
    : Entity(dds_create_guardcondition(participant.handle()), "dds_create_guardcondition") {}

void GuardCondition::Trigger() const {
  Check(dds_set_guardcondition(handle(), true), "dds_set_guardcondition");
}

void GuardCondition::Reset() const {
  Check(dds_set_guardcondition(handle(), false), "dds_set_guardcondition");
}

WaitSet::WaitSet(const Participant& participant)
    : Entity(dds_create_waitset(participant.handle()), "dds_create_waitset") {}

void WaitSet::Attach(const Entity& entity, dds_attach_t token) const {
  Check(dds_waitset_attach(handle(), entity.handle(), token), "dds_waitset_attach");
}

void WaitSet::Detach(const Entity& entity) const {
  Check(dds_waitset_detach(handle(), entity.handle()), "dds_waitset_detach");
}

WaitResult WaitSet::Wait(std::chrono::nanoseconds timeout) const {
  // Enough slots for any waitset we build; more triggered conditions than slots still count.
  std::vector<dds_attach_t> tokens(16);
  const dds_return_t n =
      Check(dds_waitset_wait(handle(), tokens.data(), tokens.size(), ToDuration(timeout)),
            "dds_waitset_wait");
  WaitResult result;
  if (n > 0) {
    result.outcome = WaitOutcome::kTriggered;
    tokens.resize(std::min<std::size_t>(tokens.size(), static_cast<std::size_t>(n)));
    result.triggered = std::move(tokens);
  }
  return result;
}

namespace internal {

WaitOutcome WaitForMatched(dds_entity_t entity, std::uint32_t status, std::uint32_t count,
                           std::chrono::nanoseconds timeout) {
  const auto deadline = std::chrono::steady_clock::now() + timeout;
  const auto current = [&] {
    return status == DDS_PUBLICATION_MATCHED_STATUS ? MatchedReaders(entity)
                                                    : MatchedWriters(entity);
  };
  std::uint32_t old_mask = 0;
  Check(dds_get_status_mask(entity, &old_mask), "dds_get_status_mask");
  Check(dds_set_status_mask(entity, old_mask | status), "dds_set_status_mask");
  const dds_entity_t waitset =
      Check(dds_create_waitset(Check(dds_get_participant(entity), "dds_get_participant")),
            "dds_create_waitset");
  WaitOutcome outcome = WaitOutcome::kTimeout;
  try {
    Check(dds_waitset_attach(waitset, entity, 0), "dds_waitset_attach");
    // Reading the matched status clears its "changed" flag, so a match that happens after the
    // check triggers the wait: no lost wake-ups, no polling.
    while (true) {
      if (current() >= count) {
        outcome = WaitOutcome::kTriggered;
        break;
      }
      const auto left = deadline - std::chrono::steady_clock::now();
      if (left <= std::chrono::nanoseconds::zero()) break;
      Check(dds_waitset_wait(waitset, nullptr, 0, ToDuration(left)), "dds_waitset_wait");
    }
  } catch (...) {
    dds_delete(waitset);
    dds_set_status_mask(entity, old_mask);
    throw;
  }
  dds_delete(waitset);
  Check(dds_set_status_mask(entity, old_mask), "dds_set_status_mask");
  return outcome;
}

}  // namespace internal
}  // namespace attractor::dds
