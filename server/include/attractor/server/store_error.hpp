#pragma once
/// @file store_error.hpp
/// The store's errors, apart from the store's API (store.hpp), so that its SQL engines (and
/// anything else that only reports or classifies store failures) need not include it.

#include <exception>
#include <string>
#include <utility>

#include "attractor/model/error.hpp"

namespace attractor::server {

/// A storage failure: the message names the store file, the operation and SQLite's reason.
class StoreError : public core::Error {
 public:
  /// Transient failures are conditions of the machine, not of the data: the disk or the
  /// filesystem is full, an I/O error, a lock held past the busy timeout, no memory, a store
  /// that became read-only. The same call may succeed once the cause is gone, so callers retry
  /// them (with backoff) and never turn the work into a permanent failure.
  enum class Kind { kPermanent, kTransient };

  explicit StoreError(const std::string& what, Kind kind = Kind::kPermanent)
      : core::Error(what), kind_(kind) {}
  Kind kind() const { return kind_; }
  bool transient() const { return kind_ == Kind::kTransient; }

 private:
  Kind kind_;
};

/// A write refused by fencing (Store::FenceWrites): the daemon no longer holds the lease of the
/// skill it wrote for (it expired and another daemon took the skill, or was taken with a newer
/// token). Nothing was written. Transient, so that callers never turn it into a failed batch:
/// the skill's new owner does the work.
class LeaseLost : public StoreError {
 public:
  LeaseLost(const std::string& what, std::string skill)
      : StoreError(what, Kind::kTransient), skill_(std::move(skill)) {}
  const std::string& skill() const { return skill_; }

 private:
  std::string skill_;
};

/// Whether `e` is a transient store failure (a StoreError of kind kTransient).
bool IsTransient(const std::exception& e);

}  // namespace attractor::server
