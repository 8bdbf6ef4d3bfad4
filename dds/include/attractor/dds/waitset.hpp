#pragma once
/// @file waitset.hpp
/// Blocking without sleeps: waitsets, read and guard conditions, and helpers that wait for data
/// or for matching with a timeout. A timeout is an expected outcome, returned as
/// WaitOutcome::kTimeout; only failing DDS calls throw (DdsError).

#include <dds/dds.h>

#include <chrono>
#include <cstdint>
#include <vector>

#include "attractor/dds/entity.hpp"

namespace attractor::dds {

enum class WaitOutcome {
  kTriggered,  ///< At least one attached condition triggered (or the awaited state was reached).
  kTimeout,    ///< The timeout passed first.
};

struct WaitResult {
  WaitOutcome outcome = WaitOutcome::kTimeout;
  std::vector<dds_attach_t> triggered;  ///< Attach tokens of the triggered conditions.
};

/// A read condition on a reader: triggers while the reader holds samples matching `mask`
/// (DDS_ANY_STATE by default, i.e. any sample).
class ReadCondition : public Entity {
 public:
  template <typename T>
  explicit ReadCondition(const Reader<T>& reader, std::uint32_t mask = DDS_ANY_STATE)
      : Entity(dds_create_readcondition(reader.handle(), mask),
               "dds_create_readcondition(" + reader.topic_name() + ")") {}
};

/// A condition triggered by hand, e.g. to wake a waiting thread on shutdown.
class GuardCondition : public Entity {
 public:
  explicit GuardCondition(const Participant& participant);
  void Trigger() const;  ///< Sets the trigger; waits on a waitset holding it return at once.
  void Reset() const;    ///< Clears the trigger.
};

/// A waitset on a participant. Attached entities must outlive their attachment (detach them or
/// destroy the waitset first); conditions delete themselves from the waitset when destroyed.
class WaitSet : public Entity {
 public:
  explicit WaitSet(const Participant& participant);

  /// Attaches `entity` (a condition, or a reader/writer whose status mask is set) with `token`.
  void Attach(const Entity& entity, dds_attach_t token) const;
  void Detach(const Entity& entity) const;

  /// Blocks until a condition triggers or `timeout` passes (negative: returns at once).
  WaitResult Wait(std::chrono::nanoseconds timeout) const;
};

/// Waits until `reader` holds at least one sample (any state), or `timeout`.
template <typename T>
WaitOutcome WaitForData(const Participant& participant, const Reader<T>& reader,
                        std::chrono::nanoseconds timeout) {
  WaitSet waitset(participant);
  ReadCondition condition(reader);
  waitset.Attach(condition, 0);
  return waitset.Wait(timeout).outcome;
}

namespace internal {
WaitOutcome WaitForMatched(dds_entity_t entity, std::uint32_t status, std::uint32_t count,
                           std::chrono::nanoseconds timeout);
}  // namespace internal

/// Waits until `writer` is matched with at least `count` readers, or `timeout`.
template <typename T>
WaitOutcome WaitForReaders(const Writer<T>& writer, std::uint32_t count,
                           std::chrono::nanoseconds timeout) {
  return internal::WaitForMatched(writer.handle(), DDS_PUBLICATION_MATCHED_STATUS, count, timeout);
}

/// Waits until `reader` is matched with at least `count` writers, or `timeout`. The reliable
/// way for a test or a client to know that a writer's next sample will reach this reader.
template <typename T>
WaitOutcome WaitForWriters(const Reader<T>& reader, std::uint32_t count,
                           std::chrono::nanoseconds timeout) {
  return internal::WaitForMatched(reader.handle(), DDS_SUBSCRIPTION_MATCHED_STATUS, count, timeout);
}

}  // namespace attractor::dds
