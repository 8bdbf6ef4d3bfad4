#pragma once
// The loop of the daemon's reader threads (ingest, admin): wait on the reader's data and the
// stop guard, take the samples that are there (in groups) and pass the valid ones on, as a group
// (ServeGroups: ingest commits them together) or one by one (Serve: admin); an exception of the
// handler goes to `on_error`, a DDS failure to `on_dds_error(what)`. Nothing escapes: a DDS
// callback never throws.
#include <chrono>
#include <cstddef>
#include <exception>
#include <optional>
#include <span>
#include <string>
#include <vector>

#include "attractor/dds/entity.hpp"
#include "attractor/dds/waitset.hpp"

namespace attractor::server {

/// A valid sample and the partition of its writer (Reader::WriterPartition: nullopt when the
/// writer left before the sample was taken). The daemon checks the partition against the
/// content: with DDS Security it is what the sender's permissions allowed it to write.
template <typename T>
struct Received {
  const T* data;
  std::optional<std::string> partition;
  /// When the writer wrote it: ns since 1970 on the writer's clock (DDS source timestamp).
  std::int64_t source_timestamp = 0;
};

/// The loop with groups: `handle_group(std::span<const Received<T>>)` gets every valid sample
/// of one take (up to `group` of them) at once, e.g. to commit them together; an exception of
/// it goes to `on_error(what)`.
template <typename T, typename Stopping, typename HandleGroup, typename OnError,
          typename OnDdsError>
void ServeGroups(const dds::Participant& participant, const dds::GuardCondition& stop_guard,
                 const dds::Reader<T>& reader, std::size_t group, Stopping stopping,
                 HandleGroup handle_group, OnError on_error, OnDdsError on_dds_error) {
  dds::WaitSet waitset(participant);
  dds::ReadCondition data(reader);
  waitset.Attach(data, 1);
  waitset.Attach(stop_guard, 2);
  while (!stopping()) {
    waitset.Wait(std::chrono::seconds(10));
    for (;;) {
      std::vector<dds::Sample<T>> samples;
      try {
        samples = reader.Take(group);
      } catch (const std::exception& e) {
        on_dds_error(e.what());
        break;
      }
      if (samples.empty()) break;
      std::vector<Received<T>> valid;
      for (const auto& sample : samples) {
        if (sample.valid_data()) {
          valid.push_back(
              {&sample.data(), reader.WriterPartition(sample), sample.info().source_timestamp});
        }
      }
      try {
        if (!valid.empty()) handle_group(std::span<const Received<T>>(valid));
      } catch (const std::exception& e) {
        on_error(e.what());
      }
    }
  }
  waitset.Detach(data);
  waitset.Detach(stop_guard);
}

/// The loop one sample at a time (groups of 16 taken together): `handle(sample, partition)`,
/// an exception of which goes to `on_error(sample, what)`.
template <typename T, typename Stopping, typename Handle, typename OnError, typename OnDdsError>
void Serve(const dds::Participant& participant, const dds::GuardCondition& stop_guard,
           const dds::Reader<T>& reader, Stopping stopping, Handle handle, OnError on_error,
           OnDdsError on_dds_error) {
  ServeGroups(
      participant, stop_guard, reader, 16, stopping,
      [&](std::span<const Received<T>> group) {
        for (const Received<T>& sample : group) {
          try {
            handle(*sample.data, sample.partition);
          } catch (const std::exception& e) {
            on_error(*sample.data, e.what());
          }
        }
      },
      [](const char*) {},  // never called: every sample's exception is caught above
      on_dds_error);
}

}  // namespace attractor::server
