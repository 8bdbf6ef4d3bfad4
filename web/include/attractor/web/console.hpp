#pragma once
/// @file console.hpp
/// attractor-web's console: server-rendered pages of the daemon's skills, versions, batches and
/// vector fields, a JSON API under /api/ that returns the CLI's JSON, and the operators' actions.
/// It is a client of the daemon over the admin topics only (an AdminFn); it keeps no state of
/// its own beyond the access token and the CSRF secret.
///
/// Routes (skill names as the daemon takes them, [A-Za-z0-9_.-]{1,64}):
///   GET  /                                 the skills
///   GET  /status                           the daemon's status
///   GET  /skills/S                         versions, candidates, batches, diff form
///   GET  /skills/S/diff?a=A&b=B            two versions side by side
///   GET  /skills/S/versions/V              figure, eigenvalues, parameters, batches
///   GET  /skills/S/versions/V/figure.svg   the vector field (the plotting library's SVG)
///   GET  /api/status | /api/skills | /api/skills/S/versions | /api/skills/S/versions/V |
///        /api/skills/S/batches | /api/skills/S/diff?a=A&b=B | /api/revision[?skill=S]
///   POST /skills/S/ACTION, /api/skills/S/ACTION   ACTION: pin unpin rollback tag untag note
///                                                 approve reject exclude include
///   GET  /login?token=T                    sets the token cookie (operator consoles)
///
/// Actions run only when the console was made with actions allowed (an operator identity) AND
/// the request carries the access token: as "Authorization: Bearer T" (scripts), or as the
/// cookie /login sets plus the page's CSRF field (forms; the Origin, when sent, must be this
/// host). A viewer console shows no action controls and refuses every action with 403.
#include <chrono>
#include <cstddef>
#include <functional>
#include <memory>
#include <string>

#include "attractor/client/admin_client.hpp"

namespace httplib {
class Server;
}

namespace attractor::web {

/// One admin exchange with the daemon (AdminClient::Call with the console's timeout).
using AdminFn = std::function<client::AdminResult(const client::AdminCall&)>;

struct ConsoleOptions {
  /// Operator actions offered (the identity may send requests that change state).
  bool actions = false;
  /// The access token actions need (required, >= 32 characters, when actions is true).
  std::string token;
  /// Shown in every page's header: who the console is on the bus ("viewer1, secured").
  std::string identity;
  /// How often open pages ask whether something changed, seconds; in [0.2, 600].
  double poll_seconds = 2.0;
  /// Demonstrations drawn on a version's figure: from at most this many of its newest batches.
  std::size_t figure_batches = 8;
  /// Largest request body accepted, bytes (413 beyond).
  std::size_t max_body_bytes = std::size_t{64} * 1024;
};

/// A random access token: 32 bytes from the system's generator, hex.
std::string NewToken();

class Console {
 public:
  /// @throws core::InvalidArgument for invalid options (a short token with actions, a poll
  /// interval out of range), naming the field, the value and the rule.
  Console(AdminFn admin, ConsoleOptions options);
  ~Console();
  Console(const Console&) = delete;
  Console& operator=(const Console&) = delete;

  /// Routes, limits, security headers and error pages onto `server`.
  void Mount(httplib::Server& server);

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace attractor::web
