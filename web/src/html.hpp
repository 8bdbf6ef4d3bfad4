#pragma once
// Building HTML text: every piece of text that did not come from this program goes through
// Escape (skill names, tags, notes, reasons, robot names: all of it is from the bus).
#include <nlohmann/json.hpp>
#include <string>
#include <string_view>

namespace attractor::web {

using nlohmann::json;

/// &, <, >, " and ' as character references: safe in text and in quoted attribute values.
std::string Escape(std::string_view text);

/// A JSON value as text for a table cell: strings as they are, numbers with %.4g, null and
/// absent as "-", the rest as compact JSON; escaped.
std::string Cell(const json& value);
/// Cell of j[key] ("-" when j is not an object or has no key).
std::string Cell(const json& j, const char* key);
/// j[key] as a string ("" when absent or not a string).
std::string Text(const json& j, const char* key);
/// j[key] as an integer (0 when absent or not an integer).
long long Integer(const json& j, const char* key);
bool Flag(const json& j, const char* key);
/// j[key] when it is an array, else an empty one.
const json& Array(const json& j, const char* key);

/// The whole document: header with the navigation and `identity`, `body` (HTML), the script
/// that follows changes when `revision_query` is not null ("" = every skill, "skill=S" = one).
struct PageChrome {
  std::string title;
  std::string identity;
  bool actions = false;        // operator console (the header says so)
  bool authorized = false;     // this request carries the token
  std::string revision;        // the revision the page was rendered at
  std::string revision_query;  // what /api/revision is asked ("" or "skill=S")
  bool watch = false;
  double poll_seconds = 2.0;
};
std::string Page(const PageChrome& chrome, const std::string& body);

}  // namespace attractor::web
