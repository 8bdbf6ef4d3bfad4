#include "attractor/web/console.hpp"

#include <openssl/crypto.h>
#include <openssl/rand.h>
#include <spdlog/spdlog.h>

#include <algorithm>
#include <charconv>
#include <cstdint>
#include <deque>
#include <exception>
#include <list>
#include <map>
#include <mutex>
#include <optional>
#include <stdexcept>
#include <string>
#include <utility>
#include <vector>

#include "assets.hpp"
#include "attractor/client/admin_json.hpp"
#include "attractor/client/lineage.hpp"
#include "attractor/dds/admin_verbs.hpp"
#include "attractor/model/error.hpp"
#include "attractor/model/model_io.hpp"
#include "attractor/model/names.hpp"
#include "figure.hpp"
#include "html.hpp"
#include "pages.hpp"

// Last: <httplib.h> brings <resolv.h>, whose macro _res breaks Eigen headers included after it.
#include <httplib.h>

namespace attractor::web {
namespace {

using client::AdminCall;
using client::AdminStatus;
using client::AdminVerb;

constexpr const char* kCookie = "attractor_token";
constexpr const char* kSkillPattern = "([A-Za-z0-9_.-]{1,64})";
constexpr std::size_t kFlashes = 64;
constexpr std::size_t kFigureCache = 32;

// A request the console cannot answer with its page: the HTTP status and the reason.
struct Failure : std::runtime_error {
  Failure(int http, std::string status, const std::string& message)
      : std::runtime_error(message), http_status(http), code(std::move(status)) {}
  int http_status;
  std::string code;  // the daemon's status ("not_found"), or the console's ("forbidden")
};

int HttpStatusOf(AdminStatus status) {
  switch (status) {
    case AdminStatus::kOk:
      return 200;
    case AdminStatus::kInvalidArgument:
      return 400;
    case AdminStatus::kNotFound:
      return 404;
    case AdminStatus::kFailedPrecondition:
      return 409;
    case AdminStatus::kPermissionDenied:
      return 403;
    case AdminStatus::kUnimplemented:
      return 501;
    case AdminStatus::kInternal:
      return 502;
  }
  return 502;
}

bool SameSecret(const std::string& a, const std::string& b) {
  return !a.empty() && a.size() == b.size() && CRYPTO_memcmp(a.data(), b.data(), a.size()) == 0;
}

std::string CookieValue(const httplib::Request& req, const std::string& name) {
  const std::string header = req.get_header_value("Cookie");
  std::size_t pos = 0;
  while (pos < header.size()) {
    std::size_t end = header.find(';', pos);
    if (end == std::string::npos) end = header.size();
    std::string part = header.substr(pos, end - pos);
    const std::size_t first = part.find_first_not_of(' ');
    part = first == std::string::npos ? "" : part.substr(first);
    if (part.rfind(name + "=", 0) == 0) return part.substr(name.size() + 1);
    pos = end + 1;
  }
  return "";
}

std::uint64_t PositiveParam(const httplib::Request& req, const char* name, bool required) {
  if (!req.has_param(name) || req.get_param_value(name).empty()) {
    if (required) {
      throw Failure(400, "invalid_argument",
                    std::string(name) + ": missing; must be a version number >= 1");
    }
    return 0;
  }
  const std::string text = req.get_param_value(name);
  std::uint64_t value = 0;
  const auto [end, ec] = std::from_chars(text.data(), text.data() + text.size(), value);
  if (ec != std::errc() || end != text.data() + text.size() || value == 0) {
    throw Failure(
        400, "invalid_argument",
        std::string(name) + " = \"" + core::ShownName(text) + "\": must be a whole number >= 1");
  }
  return value;
}

// "3,7" or "3 7": batch ids, each >= 1.
std::string BatchIdsParam(const httplib::Request& req) {
  const std::string text = req.has_param("batches") ? req.get_param_value("batches") : "";
  std::string out;
  std::size_t pos = 0;
  while (pos <= text.size()) {
    std::size_t end = text.find_first_of(", ", pos);
    if (end == std::string::npos) end = text.size();
    const std::string part = text.substr(pos, end - pos);
    if (!part.empty()) {
      std::uint64_t id = 0;
      const auto [p, ec] = std::from_chars(part.data(), part.data() + part.size(), id);
      if (ec != std::errc() || p != part.data() + part.size() || id == 0) {
        throw Failure(400, "invalid_argument",
                      "batches = \"" + core::ShownName(text) +
                          "\": must be batch ids >= 1 separated by commas (3,7)");
      }
      out += (out.empty() ? "" : ",") + part;
    }
    pos = end + 1;
  }
  if (out.empty()) {
    throw Failure(400, "invalid_argument",
                  "batches: missing; give the batch ids separated by commas (3,7)");
  }
  return out;
}

std::string TextParam(const httplib::Request& req) {
  std::string text = req.has_param("text") ? req.get_param_value("text") : "";
  if (text.empty()) throw Failure(400, "invalid_argument", "text: missing; must not be empty");
  return text;
}

void SendJson(httplib::Response& res, const json& j, int status = 200) {
  res.status = status;
  res.set_content(j.dump(-1, ' ', false, json::error_handler_t::replace) + "\n",
                  "application/json");
}

}  // namespace

std::string NewToken() {
  unsigned char bytes[32];
  if (RAND_bytes(bytes, sizeof bytes) != 1) throw core::Error("NewToken: RAND_bytes failed");
  static constexpr char kHex[] = "0123456789abcdef";
  std::string out;
  for (const unsigned char b : bytes) {
    out += kHex[b >> 4];
    out += kHex[b & 15];
  }
  return out;
}

struct Console::Impl {
  Impl(AdminFn a, ConsoleOptions o) : admin(std::move(a)), options(std::move(o)), csrf(NewToken()) {
    ATTRACTOR_THROW_UNLESS(!options.actions || options.token.size() >= 32,
                           "token: " + std::to_string(options.token.size()) +
                               " characters: an operator console needs an access token of at "
                               "least 32 characters");
    ATTRACTOR_THROW_UNLESS(
        options.poll_seconds >= 0.2 && options.poll_seconds <= 600.0,
        "poll_seconds = " + std::to_string(options.poll_seconds) + ": must be in [0.2, 600]");
    ATTRACTOR_THROW_UNLESS(
        options.max_body_bytes >= 1024,
        "max_body_bytes = " + std::to_string(options.max_body_bytes) + ": must be >= 1024");
  }

  // ---- the daemon ------------------------------------------------------------------------

  json Ask(const AdminCall& call, std::string* bytes = nullptr) {
    return Checked(call, admin(call), bytes);
  }

  // The payload of a reply, or a Failure with the daemon's reason.
  static json Checked(const AdminCall& call, const client::AdminResult& r,
                      std::string* bytes = nullptr) {
    const std::string verb(dds::SpecOf(call.verb).command);
    if (!r.replied) {
      throw Failure(504, "no_answer",
                    verb +
                        ": no reply from the daemon (is attractord running on this domain, "
                        "with credentials of the same CA?)");
    }
    if (r.status != AdminStatus::kOk) {
      throw Failure(HttpStatusOf(r.status), std::string(client::ToString(r.status)),
                    verb + ": " + r.message);
    }
    if (bytes != nullptr) *bytes = r.payload;
    if (r.payload_json.empty()) return json::object();
    try {
      return json::parse(r.payload_json);
    } catch (const json::exception& e) {
      throw Failure(502, "internal", verb + ": the daemon's payload_json is not JSON: " + e.what());
    }
  }

  static AdminCall Call(AdminVerb verb, const std::string& skill = "", std::uint64_t version = 0) {
    AdminCall c;
    c.verb = verb;
    c.skill = skill;
    c.version = version;
    return c;
  }

  json Skills() { return Ask(Call(AdminVerb::kListSkills)).value("skills", json::array()); }
  json Versions(const std::string& skill) {
    return client::RecordsWithSkill(Ask(Call(AdminVerb::kListVersions, skill)), "versions", skill);
  }
  json Batches(const std::string& skill) {
    return client::RecordsWithSkill(Ask(Call(AdminVerb::kListBatches, skill)), "batches", skill);
  }
  json Show(const std::string& skill, std::uint64_t version) {
    return Ask(Call(AdminVerb::kShow, skill, version));
  }

  // What open pages compare to see whether to refresh: the skills' versions, batches, queue and
  // marks ("" = every skill).
  static std::string RevisionOf(const json& skills, const std::string& only) {
    std::string out;
    for (const json& k : skills) {
      if (!only.empty() && Text(k, "skill") != only) continue;
      out += Text(k, "skill") + ":" + std::to_string(Integer(k, "active_version")) + ":" +
             std::to_string(Integer(k, "latest_version")) + ":" +
             std::to_string(Integer(k, "batches")) + ":" +
             std::to_string(Integer(k, "queue_depth")) + ":" + (Flag(k, "pinned") ? "p" : "") +
             (Text(k, "quarantined").empty() ? "" : "q") + ";";
    }
    return out;
  }

  // ---- who asks ------------------------------------------------------------------------------

  bool BearerOk(const httplib::Request& req) const {
    if (!options.actions) return false;
    const std::string h = req.get_header_value("Authorization");
    return h.rfind("Bearer ", 0) == 0 && SameSecret(h.substr(7), options.token);
  }
  bool CookieOk(const httplib::Request& req) const {
    return options.actions && SameSecret(CookieValue(req, kCookie), options.token);
  }
  bool Authorized(const httplib::Request& req) const { return BearerOk(req) || CookieOk(req); }

  Controls ControlsFor(const httplib::Request& req) const {
    Controls c;
    c.on = CookieOk(req);
    if (c.on) c.csrf = csrf;
    return c;
  }

  // A form's action: the cookie, the page's CSRF value and, when sent, this host as Origin.
  void CheckForm(const httplib::Request& req) const {
    if (!options.actions) {
      throw Failure(403, "forbidden",
                    "this console is read-only: attractor-web runs with a viewer identity "
                    "(actions need an operator identity and the access token)");
    }
    if (!CookieOk(req)) {
      throw Failure(403, "forbidden",
                    "actions need the access token attractor-web printed at start (open "
                    "/login?token=... once, or send Authorization: Bearer TOKEN)");
    }
    const std::string sent = req.has_param("csrf") ? req.get_param_value("csrf") : "";
    if (!SameSecret(sent, csrf)) {
      throw Failure(403, "forbidden",
                    "csrf: missing or wrong; submit the action from a page of this console");
    }
    if (req.has_header("Origin")) {
      const std::string origin = req.get_header_value("Origin");
      const std::string host = req.get_header_value("Host");
      if (origin != "http://" + host && origin != "https://" + host) {
        throw Failure(403, "forbidden",
                      "Origin \"" + core::ShownName(origin) + "\" is not this console (" +
                          core::ShownName(host) + ")");
      }
    }
  }

  void CheckApi(const httplib::Request& req) const {
    if (!options.actions) {
      throw Failure(403, "forbidden",
                    "this console is read-only: attractor-web runs with a viewer identity");
    }
    if (!BearerOk(req)) {
      throw Failure(403, "forbidden",
                    "actions need the header Authorization: Bearer TOKEN (the access token "
                    "attractor-web printed at start or wrote to --token-file)");
    }
  }

  // ---- actions -------------------------------------------------------------------------------

  // Runs ACTION on SKILL with the request's fields; the CLI's JSON (the reply's payload) and the
  // daemon's message.
  std::pair<json, std::string> Act(const std::string& skill, std::string action,
                                   const httplib::Request& req) {
    core::ValidateSkillName(skill, "skill");
    AdminCall call = Call(AdminVerb::kStatus, skill);
    if (action == "annotate") {
      action = req.has_param("what") ? req.get_param_value("what") : "";
      if (action != "tag" && action != "untag" && action != "note") {
        throw Failure(400, "invalid_argument",
                      "what = \"" + core::ShownName(action) + "\": must be tag, untag or note");
      }
    }
    if (action == "pin") {
      call.verb = AdminVerb::kPin;
      call.version = PositiveParam(req, "version", true);
    } else if (action == "unpin") {
      call.verb = AdminVerb::kUnpin;
    } else if (action == "rollback") {
      call.verb = AdminVerb::kRollback;
      call.version = PositiveParam(req, "version", false);
    } else if (action == "tag" || action == "untag" || action == "note") {
      call.verb = AdminVerb::kAnnotate;
      call.version = PositiveParam(req, "version", true);
      const bool remove = action == "tag" && req.has_param("remove") &&
                          req.get_param_value("remove") != "0" &&
                          req.get_param_value("remove") != "false";
      call.annotation = remove ? "untag" : action;
      call.payload = TextParam(req);
    } else if (action == "approve" || action == "reject") {
      call.verb = action == "approve" ? AdminVerb::kApprove : AdminVerb::kReject;
      call.version = PositiveParam(req, "version", true);
    } else if (action == "exclude" || action == "include") {
      call.verb = action == "exclude" ? AdminVerb::kExclude : AdminVerb::kInclude;
      call.payload = BatchIdsParam(req);
    } else {
      throw Failure(404, "not_found",
                    "action \"" + core::ShownName(action) +
                        "\": unknown; one of pin, unpin, rollback, tag, untag, note, approve, "
                        "reject, exclude, include");
    }
    const client::AdminResult r = admin(call);
    json payload = Checked(call, r);
    spdlog::info("{} {} ok: {}", action, skill, r.message);
    return {payload, action + " " + skill + ": " + r.message};
  }

  // ---- flash messages (post, redirect, get) ---------------------------------------------------

  std::string AddFlash(const std::string& text, bool error) {
    std::lock_guard<std::mutex> lock(flash_mutex);
    std::string id = NewToken().substr(0, 16);
    flashes.push_back({id, {text, error}});
    while (flashes.size() > kFlashes) flashes.pop_front();
    return id;
  }
  std::string TakeFlash(const httplib::Request& req) {
    if (!req.has_param("flash")) return "";
    const std::string id = req.get_param_value("flash");
    std::lock_guard<std::mutex> lock(flash_mutex);
    for (const auto& [key, value] : flashes) {
      if (key == id) return Flash(value.first, value.second);
    }
    return "";
  }

  // ---- figures ---------------------------------------------------------------------------------

  std::string Figure(const std::string& skill, std::uint64_t version) {
    const std::string key = skill + "\n" + std::to_string(version);
    {
      std::lock_guard<std::mutex> lock(figure_mutex);
      for (auto it = figures.begin(); it != figures.end(); ++it) {
        if (it->first == key) {
          figures.splice(figures.begin(), figures, it);
          return it->second;
        }
      }
    }
    AdminCall call = Call(AdminVerb::kExport, skill, version);
    call.format = "binary";
    std::string bytes;
    const json shown = Ask(call, &bytes);
    core::LoadOptions lenient;
    lenient.require_stable = false;  // a failed version is drawn too, and marked so
    const core::ModelFile model =
        core::ParseModel(bytes, lenient, skill + " v" + std::to_string(version));
    const std::string title = skill + " v" + std::to_string(version) +
                              (Text(shown, "variant").empty() ? "" : ", " + Text(shown, "variant"));
    // EXPORT's document is the version record; SHOW's adds the lineage.
    const core::Demonstrations demos = client::FetchBatchDemonstrations(
        admin, skill, FigureBatchIds(Show(skill, version)), model.params.dim(),
        [&skill](long long id, const std::string& why) {
          spdlog::warn("figure of {}: batch {} left out: {}", skill, id, why);
        });
    std::string svg = FigureSvg(model, demos.empty() ? nullptr : &demos, title);
    std::lock_guard<std::mutex> lock(figure_mutex);
    figures.emplace_front(key, svg);
    while (figures.size() > kFigureCache) figures.pop_back();
    return svg;
  }

  // The ids of the batches a version's figure draws: the newest figure_batches of its lineage.
  std::vector<long long> FigureBatchIds(const json& shown) const {
    return client::NewestLineage(shown, options.figure_batches);
  }

  std::string FigureNote(const json& shown) const {
    const std::vector<long long> ids = FigureBatchIds(shown);
    std::string note =
        "Streamlines of the learned field over its speed, each Gaussian's 2-sigma ellipse "
        "(hover for its prior and mean) and x*";
    if (ids.empty()) return note + ".";
    note += "; the demonstrations of batch" + std::string(ids.size() == 1 ? " " : "es ");
    for (std::size_t i = 0; i < ids.size(); ++i) {
      note += (i == 0 ? "" : ", ") + std::to_string(ids[i]);
    }
    const std::size_t all = Array(shown, "lineage").size();
    if (all > ids.size()) {
      note += " (the newest " + std::to_string(ids.size()) + " of " + std::to_string(all) + ")";
    }
    return note + " with the model's reproductions from their first points.";
  }

  // ---- pages -----------------------------------------------------------------------------------

  void SendPage(const httplib::Request& req, httplib::Response& res, const std::string& title,
                const std::string& body, const json* skills = nullptr,
                const std::string& watch_skill = "", int status = 200) {
    PageChrome chrome;
    chrome.title = title;
    chrome.identity = options.identity;
    chrome.actions = options.actions;
    chrome.authorized = CookieOk(req);
    chrome.poll_seconds = options.poll_seconds;
    if (skills != nullptr) {
      chrome.watch = true;
      chrome.revision = RevisionOf(*skills, watch_skill);
      chrome.revision_query = watch_skill.empty() ? "" : "skill=" + watch_skill;
    }
    std::string top = TakeFlash(req);
    if (options.actions && !chrome.authorized) {
      top +=
          "<form class=\"panel\" method=\"post\" action=\"/login\" id=\"login\">Operator "
          "actions: <input type=\"password\" name=\"token\" placeholder=\"access token\" "
          "autocomplete=\"off\" required><button type=\"submit\">Sign in</button></form>";
    }
    res.status = status;
    res.set_content(Page(chrome, top + body), "text/html; charset=utf-8");
  }

  void SendError(const httplib::Request& req, httplib::Response& res, const Failure& f) {
    if (req.path.rfind("/api/", 0) == 0) {
      SendJson(res, json{{"error", f.what()}, {"status", f.code}}, f.http_status);
      return;
    }
    SendPage(req, res, "Error", ErrorBody(f.http_status, "Could not do that", f.what()), nullptr,
             "", f.http_status);
  }

  // Runs `handler`, answering a Failure or another error with its reason (the program goes on).
  template <typename Handler>
  httplib::Server::Handler Guard(Handler handler) {
    return [this, handler](const httplib::Request& req, httplib::Response& res) {
      try {
        handler(req, res);
      } catch (const Failure& f) {
        SendError(req, res, f);
      } catch (const core::InvalidArgument& e) {
        SendError(req, res, Failure(400, "invalid_argument", e.what()));
      } catch (const std::exception& e) {
        spdlog::warn("{} {}: {}", req.method, req.path, e.what());
        SendError(req, res, Failure(500, "internal", e.what()));
      }
    };
  }

  void Mount(httplib::Server& s) {
    s.set_payload_max_length(options.max_body_bytes);
    s.set_read_timeout(10);
    s.set_write_timeout(10);
    s.set_post_routing_handler([](const httplib::Request&, httplib::Response& res) {
      res.set_header("Content-Security-Policy",
                     "default-src 'self'; script-src 'self'; style-src 'self' 'unsafe-inline'; "
                     "img-src 'self' data:; object-src 'self'; frame-ancestors 'self'; "
                     "form-action 'self'; base-uri 'none'");
      res.set_header("X-Content-Type-Options", "nosniff");
      // SAMEORIGIN: a version page embeds its figure (an <object>); nothing else may.
      res.set_header("X-Frame-Options", "SAMEORIGIN");
      // same-origin: forms send their Origin (no-referrer would make it "null").
      res.set_header("Referrer-Policy", "same-origin");
      if (!res.has_header("Cache-Control")) res.set_header("Cache-Control", "no-store");
    });
    s.set_error_handler([this](const httplib::Request& req, httplib::Response& res) {
      if (!res.body.empty()) return;
      const int status = res.status;
      const std::string reason =
          status == 404 ? "no such page: " + core::ShownName(req.path)
          : status == 413
              ? "the request is larger than " + std::to_string(options.max_body_bytes) + " bytes"
              : "HTTP " + std::to_string(status);
      SendError(req, res, Failure(status, status == 404 ? "not_found" : "invalid", reason));
      res.status = status;
    });
    s.set_exception_handler(
        [this](const httplib::Request& req, httplib::Response& res, std::exception_ptr ep) {
          std::string what = "unknown error";
          try {
            if (ep) std::rethrow_exception(ep);
          } catch (const std::exception& e) {
            what = e.what();
          } catch (...) {
          }
          SendError(req, res, Failure(500, "internal", what));
        });

    s.Get("/static/console.css", [](const httplib::Request&, httplib::Response& res) {
      res.set_header("Cache-Control", "max-age=3600");
      res.set_content(kConsoleCss, "text/css; charset=utf-8");
    });
    s.Get("/static/console.js", [](const httplib::Request&, httplib::Response& res) {
      res.set_header("Cache-Control", "max-age=3600");
      res.set_content(kConsoleJs, "text/javascript; charset=utf-8");
    });

    // ---- sign-in ----
    const auto login = [this](const httplib::Request& req, httplib::Response& res) {
      if (!options.actions) {
        throw Failure(403, "forbidden",
                      "this console is read-only (a viewer identity): there is nothing to sign "
                      "in to");
      }
      const std::string token = req.has_param("token") ? req.get_param_value("token") : "";
      if (!SameSecret(token, options.token)) {
        spdlog::warn("sign-in refused from {}: wrong access token", req.remote_addr);
        throw Failure(403, "forbidden", "token: wrong access token");
      }
      res.set_header("Set-Cookie", std::string(kCookie) + "=" + options.token +
                                       "; HttpOnly; SameSite=Strict; Path=/");
      res.set_redirect("/", 303);
    };
    s.Get("/login", Guard(login));
    s.Post("/login", Guard(login));
    s.Post("/logout", Guard([](const httplib::Request&, httplib::Response& res) {
             res.set_header("Set-Cookie", std::string(kCookie) + "=; Max-Age=0; Path=/");
             res.set_redirect("/", 303);
           }));

    // ---- pages ----
    s.Get("/", Guard([this](const httplib::Request& req, httplib::Response& res) {
            const json skills = Skills();
            json status;
            try {
              status = Ask(Call(AdminVerb::kStatus));
            } catch (const Failure&) {
              status = json();  // the list stands without the counters
            }
            std::map<std::string, json> active;
            for (const json& k : skills) {
              if (Integer(k, "active_version") <= 0) continue;
              try {
                active[Text(k, "skill")] = Show(Text(k, "skill"), 0);
              } catch (const Failure&) {
              }
            }
            SendPage(req, res, "Skills", SkillsBody(skills, status, active), &skills);
          }));
    s.Get("/status", Guard([this](const httplib::Request& req, httplib::Response& res) {
            const json status = Ask(Call(AdminVerb::kStatus));
            const json skills = Skills();
            SendPage(req, res, "Daemon", StatusBody(status), &skills);
          }));
    s.Get(std::string("/skills/") + kSkillPattern,
          Guard([this](const httplib::Request& req, httplib::Response& res) {
            const std::string skill = req.matches[1];
            const json versions = Versions(skill);
            const json batches = Batches(skill);
            const json skills = Skills();
            json line;
            for (const json& k : skills) {
              if (Text(k, "skill") == skill) line = k;
            }
            SendPage(req, res, skill, SkillBody(skill, line, versions, batches, ControlsFor(req)),
                     &skills, skill);
          }));
    s.Get(std::string("/skills/") + kSkillPattern + "/diff",
          Guard([this](const httplib::Request& req, httplib::Response& res) {
            const std::string skill = req.matches[1];
            const std::uint64_t a = PositiveParam(req, "a", true);
            const std::uint64_t b = PositiveParam(req, "b", true);
            const json diff = client::DiffVersions(skill, Show(skill, a), Show(skill, b));
            SendPage(req, res, skill + " diff", DiffBody(skill, diff, json::array()));
          }));
    s.Get(std::string("/skills/") + kSkillPattern + "/versions/([0-9]{1,19})",
          Guard([this](const httplib::Request& req, httplib::Response& res) {
            const std::string skill = req.matches[1];
            const std::uint64_t version = std::stoull(req.matches[2]);
            if (version == 0) throw Failure(404, "not_found", "version 0: versions start at 1");
            const json shown = Show(skill, version);
            const json batches = Batches(skill);
            const json skills = Skills();
            SendPage(req, res, skill + " v" + std::to_string(version),
                     VersionBody(skill, shown, batches, FigureNote(shown), ControlsFor(req)),
                     &skills, skill);
          }));
    s.Get(std::string("/skills/") + kSkillPattern + "/versions/([0-9]{1,19})/figure.svg",
          Guard([this](const httplib::Request& req, httplib::Response& res) {
            const std::string skill = req.matches[1];
            const std::uint64_t version = std::stoull(req.matches[2]);
            if (version == 0) throw Failure(404, "not_found", "version 0: versions start at 1");
            res.set_header("Cache-Control", "private, max-age=86400");  // a version never changes
            res.set_content(Figure(skill, version), "image/svg+xml");
          }));
    s.Post(std::string("/skills/") + kSkillPattern + "/([a-z]{1,16})",
           Guard([this](const httplib::Request& req, httplib::Response& res) {
             const std::string skill = req.matches[1];
             CheckForm(req);
             std::string id;
             try {
               id = AddFlash(Act(skill, req.matches[2], req).second, false);
             } catch (const Failure& f) {
               if (f.http_status == 403) throw;
               id = AddFlash(f.what(), true);
             }
             res.set_redirect("/skills/" + skill + "?flash=" + id, 303);
           }));

    // ---- the JSON API: the CLI's JSON ----
    s.Get("/api/status", Guard([this](const httplib::Request&, httplib::Response& res) {
            SendJson(res, Ask(Call(AdminVerb::kStatus)));
          }));
    s.Get("/api/skills", Guard([this](const httplib::Request&, httplib::Response& res) {
            SendJson(res, Skills());
          }));
    s.Get("/api/revision", Guard([this](const httplib::Request& req, httplib::Response& res) {
            const std::string skill = req.has_param("skill") ? req.get_param_value("skill") : "";
            if (!skill.empty()) core::ValidateSkillName(skill, "skill");
            SendJson(res, json{{"revision", RevisionOf(Skills(), skill)}});
          }));
    s.Get(std::string("/api/skills/") + kSkillPattern + "/versions",
          Guard([this](const httplib::Request& req, httplib::Response& res) {
            SendJson(res, Versions(req.matches[1]));
          }));
    s.Get(std::string("/api/skills/") + kSkillPattern + "/versions/([0-9]{1,19})",
          Guard([this](const httplib::Request& req, httplib::Response& res) {
            const std::uint64_t version = std::stoull(req.matches[2]);
            if (version == 0) throw Failure(404, "not_found", "version 0: versions start at 1");
            SendJson(res, Show(req.matches[1], version));
          }));
    s.Get(std::string("/api/skills/") + kSkillPattern + "/batches",
          Guard([this](const httplib::Request& req, httplib::Response& res) {
            SendJson(res, Batches(req.matches[1]));
          }));
    s.Get(std::string("/api/skills/") + kSkillPattern + "/diff",
          Guard([this](const httplib::Request& req, httplib::Response& res) {
            const std::string skill = req.matches[1];
            const std::uint64_t a = PositiveParam(req, "a", true);
            const std::uint64_t b = PositiveParam(req, "b", true);
            SendJson(res, client::DiffVersions(skill, Show(skill, a), Show(skill, b)));
          }));
    s.Post(std::string("/api/skills/") + kSkillPattern + "/([a-z]{1,16})",
           Guard([this](const httplib::Request& req, httplib::Response& res) {
             CheckApi(req);
             SendJson(res, Act(req.matches[1], req.matches[2], req).first);
           }));
  }

  AdminFn admin;
  ConsoleOptions options;
  const std::string csrf;
  std::mutex flash_mutex;
  std::deque<std::pair<std::string, std::pair<std::string, bool>>> flashes;
  std::mutex figure_mutex;
  std::list<std::pair<std::string, std::string>> figures;  // most recent first
};

Console::Console(AdminFn admin, ConsoleOptions options)
    : impl_(std::make_unique<Impl>(std::move(admin), std::move(options))) {}

Console::~Console() = default;

void Console::Mount(httplib::Server& server) { impl_->Mount(server); }

}  // namespace attractor::web
