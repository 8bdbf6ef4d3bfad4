#include "html.hpp"

#include <cmath>
#include <cstdio>

namespace attractor::web {

std::string Escape(std::string_view text) {
  std::string out;
  out.reserve(text.size() + text.size() / 8);
  for (const char c : text) {
    switch (c) {
      case '&':
        out += "&amp;";
        break;
      case '<':
        out += "&lt;";
        break;
      case '>':
        out += "&gt;";
        break;
      case '"':
        out += "&quot;";
        break;
      case '\'':
        out += "&#39;";
        break;
      default:
        out += c;
    }
  }
  return out;
}

std::string Cell(const json& value) {
  if (value.is_null()) return "-";
  if (value.is_string()) return Escape(value.get<std::string>());
  if (value.is_number_float()) {
    const double v = value.get<double>();
    if (!std::isfinite(v)) return "-";
    char buf[32];
    std::snprintf(buf, sizeof buf, "%.4g", v);
    return buf;
  }
  if (value.is_boolean()) return value.get<bool>() ? "yes" : "no";
  return Escape(value.dump(-1, ' ', false, json::error_handler_t::replace));
}

std::string Cell(const json& j, const char* key) {
  if (!j.is_object()) return "-";
  const auto it = j.find(key);
  return it == j.end() ? "-" : Cell(*it);
}

std::string Text(const json& j, const char* key) {
  if (!j.is_object()) return "";
  const auto it = j.find(key);
  return it != j.end() && it->is_string() ? it->get<std::string>() : "";
}

long long Integer(const json& j, const char* key) {
  if (!j.is_object()) return 0;
  const auto it = j.find(key);
  return it != j.end() && it->is_number_integer() ? it->get<long long>() : 0;
}

bool Flag(const json& j, const char* key) {
  if (!j.is_object()) return false;
  const auto it = j.find(key);
  return it != j.end() && it->is_boolean() && it->get<bool>();
}

const json& Array(const json& j, const char* key) {
  static const json kEmpty = json::array();
  if (!j.is_object()) return kEmpty;
  const auto it = j.find(key);
  return it != j.end() && it->is_array() ? *it : kEmpty;
}

std::string Page(const PageChrome& chrome, const std::string& body) {
  std::string out;
  out.reserve(body.size() + 2048);
  out +=
      "<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">"
      "<meta name=\"viewport\" content=\"width=device-width, initial-scale=1\">"
      "<title>";
  out += Escape(chrome.title);
  out +=
      " - Attractor</title><link rel=\"stylesheet\" href=\"/static/console.css\">"
      "<script src=\"/static/console.js\" defer></script></head>\n<body";
  if (chrome.watch) {
    char poll[32];
    std::snprintf(poll, sizeof poll, "%g", chrome.poll_seconds);
    out += " data-watch=\"1\" data-revision=\"" + Escape(chrome.revision) +
           "\" data-revision-query=\"" + Escape(chrome.revision_query) + "\" data-poll=\"" + poll +
           "\"";
  }
  out +=
      "><header><a class=\"brand\" href=\"/\">Attractor</a><nav><a href=\"/\">Skills</a>"
      "<a href=\"/status\">Daemon</a></nav><span class=\"who\">";
  out += Escape(chrome.identity);
  if (chrome.actions) {
    out += chrome.authorized ? " &middot; operator"
                             : " &middot; operator console, read-only "
                               "until you sign in with the access token";
  } else {
    out += " &middot; viewer (read-only)";
  }
  out += "</span></header>\n<main>";
  out += body;
  out += "</main>\n<footer>attractor-web &middot; <a href=\"/api/skills\">JSON API</a></footer>";
  out += "</body></html>\n";
  return out;
}

}  // namespace attractor::web
