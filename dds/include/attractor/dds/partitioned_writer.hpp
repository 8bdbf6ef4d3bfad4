#pragma once
/// @file partitioned_writer.hpp
/// A writer of T per partition, for answers that must reach one participant only (the daemon's
/// acknowledgements to one robot, its replies to one operator): with DDS Security, each
/// participant's permissions grant it the reader of its own partition alone, so nobody reads
/// another's answers.
///
/// A writer is made on the first answer to a partition and kept (at most `max_writers`, the
/// least recently used deleted first). A fresh writer waits up to `match_wait` for a reader
/// before its first write: a VOLATILE sample written before any reader matched it would be lost
/// (under DDS Security the match waits for the endpoints' key exchange too). The peer that asks
/// has made its reader before asking, so the wait is one discovery round trip; a peer that never
/// reads costs at most one `match_wait` (the requesters re-send, which then finds the writer).
///
/// Thread safety: Write() may be called from any thread; writers are made and written under
/// one lock.

#include <chrono>
#include <cstddef>
#include <functional>
#include <list>
#include <map>
#include <mutex>
#include <string>
#include <string_view>
#include <utility>

#include "attractor/dds/entity.hpp"
#include "attractor/dds/waitset.hpp"

namespace attractor::dds {

template <typename T>
class PartitionedWriter {
 public:
  /// `qos_of(name)`: the writer QoS of partition `name` (e.g. AckQos). The participant and topic
  /// must outlive this object.
  PartitionedWriter(const Participant& participant, const Topic<T>& topic,
                    std::function<Qos(std::string_view)> qos_of, std::size_t max_writers = 256,
                    std::chrono::milliseconds match_wait = std::chrono::milliseconds(3000))
      : participant_(participant),
        topic_(topic),
        qos_of_(std::move(qos_of)),
        max_writers_(max_writers < 1 ? 1 : max_writers),
        match_wait_(match_wait) {}

  /// Writes `sample` in `name`'s partition; a writer made for it waits for a reader first
  /// unless `wait_for_reader` is false (a notice nobody awaits). Throws DdsError (code
  /// NOT_ALLOWED_BY_SECURITY when this participant may not write there).
  void Write(std::string_view name, const T& sample, bool wait_for_reader = true) {
    std::lock_guard lock(mu_);
    WriterFor(name, wait_for_reader).Write(sample);
  }

  /// Writers kept now.
  std::size_t size() const {
    std::lock_guard lock(mu_);
    return writers_.size();
  }

 private:
  struct Entry {
    Writer<T> writer;
    typename std::list<std::string>::iterator use;
  };

  const Writer<T>& WriterFor(std::string_view name, bool wait_for_reader) {
    const std::string key(name);
    if (auto it = writers_.find(key); it != writers_.end()) {
      uses_.splice(uses_.end(), uses_, it->second.use);  // most recently used last
      return it->second.writer;
    }
    while (writers_.size() >= max_writers_) {
      writers_.erase(uses_.front());
      uses_.pop_front();
    }
    Writer<T> writer(participant_, topic_, qos_of_(name));
    if (wait_for_reader) WaitForReaders(writer, 1, match_wait_);
    uses_.push_back(key);
    auto [it, inserted] = writers_.emplace(key, Entry{std::move(writer), std::prev(uses_.end())});
    return it->second.writer;
  }

  const Participant& participant_;
  const Topic<T>& topic_;
  std::function<Qos(std::string_view)> qos_of_;
  std::size_t max_writers_;
  std::chrono::milliseconds match_wait_;
  mutable std::mutex mu_;
  std::map<std::string, Entry> writers_;
  std::list<std::string> uses_;  ///< partition names, least recently used first
};

}  // namespace attractor::dds
