#pragma once
/// @file admin_client.hpp
/// Operator side: one request/reply exchange with a daemon over the admin topics.
///
/// A request carries (requester, request_id); the daemon answers every request exactly once and
/// re-sends the same reply when it sees a repeat of a request it has answered (it keeps recent
/// replies), so the client may re-send a request (same id) until the reply arrives: this covers
/// the window in which the daemon has not yet discovered the client's reply reader.

#include <attractor.h>

#include <chrono>
#include <cstdint>
#include <memory>
#include <string>

#include "attractor/dds/entity.hpp"

namespace attractor::client {

struct AdminCall {
  attractor_msg_AdminVerb verb = attractor_msg_ADMIN_VERB_STATUS;
  std::string skill;
  std::uint64_t version = 0;
  std::string variant;
  std::string payload;  ///< Bytes (IMPORT: a binary model file).
};

struct AdminResult {
  bool replied = false;  ///< false: no reply within the timeout.
  attractor_msg_AdminStatus status = attractor_msg_ADMIN_STATUS_INTERNAL;
  std::string message;
  std::string payload_json;
  std::string payload;
};
/// "ok", "invalid_argument", "not_found", "failed_precondition", "unimplemented", "internal".
std::string_view ToString(attractor_msg_AdminStatus status);

class AdminClient {
 public:
  /// requester: unique per process; default "attractorctl-<host>-<pid>".
  explicit AdminClient(const dds::Participant& participant, std::string requester = "");
  ~AdminClient();
  AdminClient(const AdminClient&) = delete;
  AdminClient& operator=(const AdminClient&) = delete;

  /// Sends the request (re-sending every resend_interval with the same id) and waits for its
  /// reply, without sleeping. Thread safe (calls are serialised).
  AdminResult Call(const AdminCall& call, std::chrono::nanoseconds timeout,
                   std::chrono::milliseconds resend_interval = std::chrono::milliseconds(500));

  const std::string& requester() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace attractor::client
