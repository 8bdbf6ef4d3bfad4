#pragma once
/// @file admin_client.hpp
/// Operator side: one request/reply exchange with a daemon over the admin topics.
///
/// A request carries (requester, request_id); the daemon answers every request exactly once and
/// re-sends the same reply when it sees a repeat of a request it has answered (it keeps recent
/// replies), so the client may re-send a request (same id) until the reply arrives: this covers
/// the window in which the daemon has not yet discovered the client's reply reader.
///
/// The API speaks C++ types only: AdminVerb and AdminStatus mirror the IDL's enums
/// (idl/attractor.idl, where each verb's fields and reply documents are described) and are
/// converted to and from the wire in admin_client.cpp.

#include <chrono>
#include <cstdint>
#include <memory>
#include <string>
#include <string_view>

#include "attractor/dds/admin_verbs.hpp"
#include "attractor/dds/entity.hpp"

namespace attractor::client {

/// What a request asks the daemon to do: the verbs of the one verb table (dds/admin_verbs.hpp:
/// the IDL's AdminVerb, in its order, with what each reads and whether it changes state).
using AdminVerb = dds::AdminVerb;

/// How the daemon answered: the IDL's AdminStatus, one value each, in its order. A wire value
/// outside the IDL's (a newer daemon) keeps its number; ToString() calls it "unknown".
enum class AdminStatus {
  kOk,
  kInvalidArgument,     ///< The request is malformed; the message says what to fix.
  kNotFound,            ///< Unknown skill or version.
  kFailedPrecondition,  ///< Valid, but not now (e.g. a version that failed checks).
  kUnimplemented,       ///< Unknown verb.
  kInternal,            ///< The daemon failed; the message carries the error.
  kPermissionDenied,    ///< The sender may not make this request (e.g. a read-only operator).
};

struct AdminCall {
  AdminVerb verb = AdminVerb::kStatus;
  std::string skill;
  std::uint64_t version = 0;
  std::string variant;     ///< kRefit: "O1" | "O3" ("" = the daemon's).
  std::string format;      ///< kExport, kImport: "binary" | "json" ("" = binary).
  std::string annotation;  ///< kAnnotate: "tag" | "untag" | "note"; kGc: "dry-run" | "".
  std::string payload;     ///< Bytes (kImport: a binary model file; kAnnotate: the text).
};

struct AdminResult {
  bool replied = false;  ///< false: no reply within the timeout.
  AdminStatus status = AdminStatus::kInternal;
  std::string message;
  std::string payload_json;
  std::string payload;
};
/// "ok", "invalid_argument", "not_found", "failed_precondition", "unimplemented", "internal".
/// "unknown" for a value outside the enum.
std::string_view ToString(AdminStatus status);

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

  /// Whether this identity may send requests that change state (pin, tag, approve, ...): an
  /// operator's permissions grant the writer of those requests, a viewer's refuse it. Makes the
  /// writer when they grant it (as the first such request would).
  bool MayChangeState();

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace attractor::client
