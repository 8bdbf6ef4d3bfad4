// Demonstrations from CSV files: columns matched by name, every malformed input reported as
// file:line:column with what was expected; and the demo lists of the command line ("0-3,5").
#include <algorithm>
#include <array>
#include <cctype>
#include <cerrno>
#include <charconv>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <istream>
#include <limits>
#include <optional>
#include <string_view>
#include <system_error>
#include <unordered_map>
#include <unordered_set>
#include <utility>

#include "attractor/model/demonstrations.hpp"
#include "attractor/model/error.hpp"
#include "attractor/model/format.hpp"

namespace attractor::core {
namespace {

// Longest list ParseIndexList expands to, so that "0-2000000000" cannot exhaust memory.
constexpr std::int64_t kMaxIndexListSize = std::int64_t{1} << 20;
// Longest excerpt of offending input quoted in a message.
constexpr size_t kMaxQuoted = 40;
constexpr size_t kReadChunk = size_t{1} << 16;

// `text` in single quotes, truncated, with bytes that are not printable ASCII escaped.
std::string Quote(std::string_view text) {
  std::string out = "'";
  const size_t n = std::min(text.size(), kMaxQuoted);
  for (size_t i = 0; i < n; ++i) {
    const auto c = static_cast<unsigned char>(text[i]);
    if (c >= 0x20 && c < 0x7f && c != '\'' && c != '\\') {
      out += static_cast<char>(c);
    } else {
      constexpr std::string_view kHex = "0123456789abcdef";
      out += "\\x";
      out += kHex[c >> 4];
      out += kHex[c & 0xf];
    }
  }
  if (text.size() > kMaxQuoted) out += "...";
  out += "'";
  return out;
}

std::string_view Trim(std::string_view text) {
  const auto is_space = [](char c) { return c == ' ' || c == '\t'; };
  while (!text.empty() && is_space(text.front())) text.remove_prefix(1);
  while (!text.empty() && is_space(text.back())) text.remove_suffix(1);
  return text;
}

enum class ParseStatus { kOk, kMalformed, kOutOfRange };

ParseStatus ParseDouble(std::string_view text, double* value) {
  // from_chars rejects a leading '+'; accept it before a digit or a point.
  if (text.size() >= 2 && text[0] == '+' &&
      (text[1] == '.' || (text[1] >= '0' && text[1] <= '9'))) {
    text.remove_prefix(1);
  }
  if (text.empty()) return ParseStatus::kMalformed;
  const char* end = text.data() + text.size();
  const auto result = std::from_chars(text.data(), end, *value);
  if (result.ptr != end) return ParseStatus::kMalformed;
  if (result.ec == std::errc::result_out_of_range) return ParseStatus::kOutOfRange;
  if (result.ec != std::errc()) return ParseStatus::kMalformed;
  return ParseStatus::kOk;
}

// Digits only: no sign, no spaces.
ParseStatus ParseNonNegativeInt(std::string_view text, int* value) {
  if (text.empty()) return ParseStatus::kMalformed;
  for (const char c : text) {
    if (c < '0' || c > '9') return ParseStatus::kMalformed;
  }
  const char* end = text.data() + text.size();
  const auto result = std::from_chars(text.data(), end, *value);
  if (result.ec == std::errc::result_out_of_range) return ParseStatus::kOutOfRange;
  if (result.ec != std::errc() || result.ptr != end) return ParseStatus::kMalformed;
  return ParseStatus::kOk;
}

// ---------------------------------------------------------------------------------------------
// CSV parsing.

int ClampLine(std::int64_t line) {
  return static_cast<int>(std::min<std::int64_t>(line, std::numeric_limits<int>::max()));
}

// The columns of a file: the demo column (optional), the time column and the data columns,
// at their places in the header.
struct Header {
  std::vector<std::string> names;     // All columns, in header order.
  std::optional<size_t> demo_column;  // "demo"; none: the file is one demonstration (id 0)
  size_t time_column = 0;             // "t", "time" or "timestamp"
  int dim = 0;
  bool has_velocity = false;
  std::vector<size_t> position_columns;  // dim column indices, in header order
  std::vector<size_t> velocity_columns;  // dim column indices (has_velocity): of each position
};

// How fields are separated: one character, or runs of spaces and tabs.
enum class Separator { kComma, kTab, kSemicolon, kWhitespace };

std::string_view SeparatorName(Separator s) {
  switch (s) {
    case Separator::kComma:
      return "commas";
    case Separator::kTab:
      return "tabs";
    case Separator::kSemicolon:
      return "semicolons";
    case Separator::kWhitespace:
      return "spaces";
  }
  return "commas";
}

// The separator of a header line: the most frequent of comma, tab and semicolon; without any,
// runs of spaces (a header "t x y"); a header of one name is comma-separated.
Separator DetectSeparator(std::string_view header) {
  const auto count = [header](char c) { return std::count(header.begin(), header.end(), c); };
  const auto commas = count(',');
  const auto tabs = count('\t');
  const auto semicolons = count(';');
  if (commas == 0 && tabs == 0 && semicolons == 0) {
    return header.find(' ') != std::string_view::npos ? Separator::kWhitespace : Separator::kComma;
  }
  if (commas >= tabs && commas >= semicolons) return Separator::kComma;
  return tabs >= semicolons ? Separator::kTab : Separator::kSemicolon;
}

bool IsTimeName(std::string_view name) {
  const std::string lower = AsciiLower(name);
  return lower == "t" || lower == "time" || lower == "timestamp";
}

// The velocity column of position <s> may be named v<s>, v_<s>, vel_<s>, velocity_<s>, d<s>
// (an axis-like <s>), d_<s>, <s>dot, <s>_dot, <s>_vel or <s>_velocity; for a position p<s>,
// p_<s>, pos<s>, pos_<s> or position_<s> the same forms of <s> count too (px, py / vx, vy).
constexpr std::array<std::string_view, 6> kVelocityPrefixes{"v",         "v_", "vel_",
                                                            "velocity_", "d",  "d_"};
constexpr std::array<std::string_view, 4> kVelocitySuffixes{"_velocity", "_vel", "_dot",
                                                            "dot"};  // longest first
constexpr std::array<std::string_view, 5> kPositionPrefixes{"p", "p_", "pos", "pos_", "position_"};

std::string VelocityName(std::string_view position) {
  std::string out(1, 'v');  // appended, not "v" + ...: GCC 12's -Wrestrict misfires on that
  out.append(position);
  return out;
}

// An axis-like name: one letter, then digits (x, q1, j12), or p and one (px): only these take
// the bare prefix d for their velocity (dx, dq1, dpx; "depth" is not the velocity of "epth").
bool IsAxisName(std::string_view name) {
  if (name.empty() || std::isalpha(static_cast<unsigned char>(name[0])) == 0) return false;
  return std::all_of(name.begin() + 1, name.end(),
                     [](char c) { return std::isdigit(static_cast<unsigned char>(c)) != 0; });
}
bool IsAxisLike(std::string_view name) {
  return IsAxisName(name) || (name.size() >= 2 && name[0] == 'p' && IsAxisName(name.substr(1)));
}

// Every lower-case name a velocity column of position column `name` may have.
std::vector<std::string> VelocityNamesOf(std::string_view name) {
  const std::string lower = AsciiLower(name);
  std::vector<std::string> stems{lower};
  for (const std::string_view prefix : kPositionPrefixes) {
    if (lower.size() > prefix.size() && lower.starts_with(prefix)) {
      stems.push_back(lower.substr(prefix.size()));
    }
  }
  std::vector<std::string> out;
  for (const std::string& stem : stems) {
    for (const std::string_view prefix : kVelocityPrefixes) {
      if (prefix == "d" && !IsAxisLike(stem)) continue;
      std::string v(prefix);
      v.append(stem);
      out.push_back(std::move(v));
    }
    for (const std::string_view suffix : kVelocitySuffixes) {
      out.push_back(stem + std::string(suffix));
    }
  }
  return out;
}

// The position a column's name says it is the velocity of, when it reads as one: v<s> (any s),
// an explicit form (v_<s>, vel_<s>, velocity_<s>, d_<s>, <s>dot, <s>_dot, <s>_vel,
// <s>_velocity), or d<s> for an axis-like s (dx, dq1, dpx; not "depth"). Empty otherwise.
std::string VelocityStem(std::string_view name) {
  const std::string lower = AsciiLower(name);
  for (const std::string_view prefix : {"v_", "vel_", "velocity_", "d_"}) {
    if (lower.size() > prefix.size() && lower.starts_with(prefix)) {
      return std::string(name.substr(std::string_view(prefix).size()));
    }
  }
  for (const std::string_view suffix : kVelocitySuffixes) {
    if (lower.size() > suffix.size() && lower.ends_with(suffix)) {
      return std::string(name.substr(0, name.size() - suffix.size()));
    }
  }
  if (lower.size() >= 2 && lower[0] == 'v') return std::string(name.substr(1));
  if (lower.size() >= 2 && lower[0] == 'd' && IsAxisLike(std::string_view(lower).substr(1))) {
    return std::string(name.substr(1));
  }
  return {};
}

// A demo being read: its samples in file order, each with its line (rows of several demos may
// interleave, and a demo's rows may come in any time order: they are sorted when it is done).
struct PendingDemo {
  int id = 0;
  std::int64_t first_line = 0;
  std::vector<double> time;
  std::vector<std::int64_t> line;
  std::vector<double> position;  // dim values per sample, in file order
  std::vector<double> velocity;
};

constexpr std::string_view kLayoutExample =
    "e.g. demo,t,x,y,vx,vy; the demo column may be left out for one demonstration";

class CsvParser {
 public:
  CsvParser(std::string_view text, const std::string& source) : text_(text), source_(source) {}

  Demonstrations Parse() {
    // A UTF-8 byte order mark is not part of the header.
    if (text_.substr(0, 3) == "\xEF\xBB\xBF") text_.remove_prefix(3);
    std::string_view line;
    bool have_header = false;
    bool any_line = false;
    while (NextLine(&line)) {
      any_line = true;
      if (IsComment(line)) continue;
      if (Trim(line).empty()) {
        Fail(line_, 1,
             "line " + std::to_string(line_) +
                 ": header line is empty: expected a header naming the columns (" +
                 std::string(kLayoutExample) + ")");
      }
      have_header = true;
      break;
    }
    if (!have_header) {
      Fail(1, 1,
           std::string("line 1: file is ") + (any_line ? "only comments" : "empty") +
               ": expected a header line naming the columns (" + std::string(kLayoutExample) + ")");
    }
    header_line_ = line_;
    separator_ = DetectSeparator(line);
    ParseHeader(line);
    bool any_row = false;
    std::int64_t blank_line = 0;  // First blank line not yet followed by data, or 0.
    while (NextLine(&line)) {
      if (IsComment(line)) continue;
      if (Trim(line).empty()) {
        if (blank_line == 0) blank_line = line_;
        continue;
      }
      if (blank_line != 0) {
        Fail(blank_line, 1,
             "line " + std::to_string(blank_line) + ": empty row before more data: expected " +
                 std::to_string(header_.names.size()) + " fields");
      }
      ParseRow(line);
      any_row = true;
    }
    if (!any_row) {
      Fail(header_line_ + 1, 1,
           "line " + std::to_string(header_line_ + 1) +
               ": no data rows after the header: expected at least one demo of >= 2 rows");
    }
    for (PendingDemo& demo : demos_) FinishDemo(demo);
    try {
      return Demonstrations(std::move(trajectories_));
    } catch (const InvalidArgument& e) {
      // The checks above mirror the constructor's; this only keeps the promise of DataError.
      Fail(line_, 1, e.what());
    }
  }

 private:
  [[noreturn]] void Fail(std::int64_t line, int column, const std::string& what) const {
    throw DataError(source_, ClampLine(line), column, what);
  }

  [[noreturn]] void FailAt(std::int64_t line, int column, const std::string& what) const {
    Fail(line, column,
         "line " + std::to_string(line) + ", column " + std::to_string(column) + " (" +
             header_.names[static_cast<size_t>(column - 1)] + "): " + what);
  }

  [[noreturn]] void FailField(int column, const std::string& what) const {
    FailAt(line_, column, what);
  }

  // A comment line: its first character other than spaces and tabs is '#'.
  static bool IsComment(std::string_view line) {
    const std::string_view t = Trim(line);
    return !t.empty() && t.front() == '#';
  }

  // The next line without its terminator (LF or CRLF); false at the end of the text.
  bool NextLine(std::string_view* line) {
    if (pos_ >= text_.size()) return false;
    const size_t end = text_.find('\n', pos_);
    const size_t stop = end == std::string_view::npos ? text_.size() : end;
    *line = text_.substr(pos_, stop - pos_);
    if (!line->empty() && line->back() == '\r') line->remove_suffix(1);
    pos_ = end == std::string_view::npos ? text_.size() : end + 1;
    ++line_;
    return true;
  }

  // Splits at the file's separator into trimmed fields.
  void Split(std::string_view line, std::vector<std::string_view>* fields) const {
    fields->clear();
    if (separator_ == Separator::kWhitespace) {
      size_t i = 0;
      while (i < line.size()) {
        while (i < line.size() && (line[i] == ' ' || line[i] == '\t')) ++i;
        if (i >= line.size()) break;
        const size_t start = i;
        while (i < line.size() && line[i] != ' ' && line[i] != '\t') ++i;
        fields->push_back(line.substr(start, i - start));
      }
      if (fields->empty()) fields->push_back(std::string_view());
      return;
    }
    const char sep = separator_ == Separator::kTab         ? '\t'
                     : separator_ == Separator::kSemicolon ? ';'
                                                           : ',';
    size_t start = 0;
    while (true) {
      const size_t at = line.find(sep, start);
      if (at == std::string_view::npos) {
        fields->push_back(Trim(line.substr(start)));
        return;
      }
      fields->push_back(Trim(line.substr(start, at - start)));
      start = at + 1;
    }
  }

  void ParseHeader(std::string_view line) {
    Split(line, &fields_);
    const std::int64_t at = header_line_;
    const std::string where = "line " + std::to_string(at);
    std::unordered_map<std::string, size_t> seen;  // by lower-case name: "X" and "vx" go together
    std::optional<size_t> time_column;
    for (size_t i = 0; i < fields_.size(); ++i) {
      const std::string column = where + ", column " + std::to_string(i + 1);
      if (fields_[i].empty()) {
        Fail(at, static_cast<int>(i) + 1, column + ": header column name is empty");
      }
      double number = 0.0;
      if (ParseDouble(fields_[i], &number) == ParseStatus::kOk) {
        Fail(at, static_cast<int>(i) + 1,
             column + ": header column is " + Quote(fields_[i]) +
                 ", a number: the first line must be a header naming the columns (" +
                 std::string(kLayoutExample) + ")");
      }
      const auto [it, inserted] = seen.emplace(AsciiLower(fields_[i]), i);
      if (!inserted) {
        Fail(at, static_cast<int>(i) + 1,
             column + ": header column " + Quote(fields_[i]) + " repeats column " +
                 std::to_string(it->second + 1) +
                 (fields_[it->second] == fields_[i] ? "" : " (names are matched without case)"));
      }
      if (AsciiLower(fields_[i]) == "demo") header_.demo_column = i;
      if (IsTimeName(fields_[i])) {
        if (time_column) {
          Fail(at, static_cast<int>(i) + 1,
               column + ": header has two time columns, " + Quote(fields_[*time_column]) +
                   " (column " + std::to_string(*time_column + 1) + ") and " + Quote(fields_[i]) +
                   ": keep one named t, time or timestamp");
        }
        time_column = i;
      }
      header_.names.emplace_back(fields_[i]);
    }
    if (!time_column) {
      Fail(at, 1,
           where + ": header " + Quote(line) +
               " has no time column: expected a column named t, time or timestamp (" +
               std::string(kLayoutExample) + "; fields separated by " +
               std::string(SeparatorName(separator_)) + ")");
    }
    header_.time_column = *time_column;
    data_column_.assign(fields_.size(), true);
    data_column_[header_.time_column] = false;
    if (header_.demo_column) data_column_[*header_.demo_column] = false;
    if (std::count(data_column_.begin(), data_column_.end(), true) == 0) {
      Fail(at, static_cast<int>(fields_.size()) + 1,
           where + ": header has only " + Quote(line) +
               ": expected at least one position column besides the demo and time columns");
    }
    MatchColumns(line, seen);
  }

  // Positions and velocities by name, in any order (never by place): a column with one of the
  // names VelocityNamesOf(<name>) is the velocity of column <name>. Either every position has
  // its velocity, or there is no velocity column at all and velocities are derived.
  void MatchColumns(std::string_view line, const std::unordered_map<std::string, size_t>& seen) {
    const size_t n = fields_.size();
    constexpr size_t kNone = std::numeric_limits<size_t>::max();
    std::vector<size_t> velocity_of(n, kNone);  // the position column a column is the velocity of
    for (size_t i = 0; i < n; ++i) {
      if (!data_column_[i]) continue;
      for (const std::string& v : VelocityNamesOf(fields_[i])) {
        const auto it = seen.find(v);
        if (it == seen.end() || !data_column_[it->second] || it->second == i) continue;
        if (velocity_of[it->second] != kNone && velocity_of[it->second] != i) {
          FailLayout(line, "column " + Quote(v) + " could be the velocity of " +
                               Quote(fields_[velocity_of[it->second]]) + " or of " +
                               Quote(fields_[i]));
        }
        velocity_of[it->second] = i;
      }
    }
    std::vector<size_t> velocity_column(n, kNone);
    for (size_t i = 0; i < n; ++i) {
      if (velocity_of[i] == kNone) continue;
      if (velocity_column[velocity_of[i]] != kNone) {
        FailLayout(line, "position column " + Quote(fields_[velocity_of[i]]) +
                             " has two velocity columns, " +
                             Quote(fields_[velocity_column[velocity_of[i]]]) + " and " +
                             Quote(fields_[i]));
      }
      velocity_column[velocity_of[i]] = i;
    }
    size_t data = 0;
    for (size_t i = 0; i < n; ++i) {
      if (!data_column_[i]) continue;
      ++data;
      if (velocity_of[i] != kNone && velocity_of[velocity_of[i]] != kNone) {
        FailLayout(line, "column " + Quote(fields_[i]) + " is the velocity of " +
                             Quote(fields_[velocity_of[i]]) + ", itself a velocity column");
      }
      if (velocity_of[i] == kNone) header_.position_columns.push_back(i);
    }
    const size_t velocities = data - header_.position_columns.size();
    header_.has_velocity = velocities > 0;
    header_.dim = static_cast<int>(header_.position_columns.size());
    for (const size_t i : header_.position_columns) {
      if (header_.has_velocity && velocity_column[i] == kNone) {
        FailLayout(line, "position column " + Quote(fields_[i]) + " has no velocity column " +
                             Quote(VelocityName(fields_[i])));
      }
      // A name like a velocity whose position is missing (vx without x) is not a position.
      if (const std::string stem = VelocityStem(fields_[i]);
          !header_.has_velocity && !stem.empty()) {
        FailLayout(line, "column " + Quote(fields_[i]) + " looks like a velocity, but no column " +
                             Quote(stem) + " holds its position");
      }
      header_.velocity_columns.push_back(velocity_column[i]);
    }
  }

  [[noreturn]] void FailLayout(std::string_view line, const std::string& problem) const {
    Fail(header_line_, 1,
         "line " + std::to_string(header_line_) + ": header " + Quote(line.substr(0, 256)) +
             (line.size() > 256 ? "..." : "") + ": " + problem +
             ". Expected a time column (t, time or timestamp), optionally a demo column, the "
             "position columns, then optionally one velocity column per position <p> named "
             "v<p>, v_<p>, vel_<p>, d<p>, <p>_dot or <p>_vel (case aside; v<s> also for a "
             "position p<s>), in any order: e.g. demo,t,x,y,vx,vy or demo,t,px,py,vx,vy (t,x,y for "
             "one "
             "demonstration); without "
             "velocity columns they are derived from the positions");
  }

  void ParseRow(std::string_view line) {
    Split(line, &fields_);
    const size_t n = header_.names.size();
    if (fields_.size() != n) {
      const int column = static_cast<int>(std::min(fields_.size(), n)) + 1;
      Fail(line_, column,
           "line " + std::to_string(line_) + ": row has " + std::to_string(fields_.size()) +
               " fields, header has " + std::to_string(n) + " (fields separated by " +
               std::string(SeparatorName(separator_)) + ")");
    }
    int id = 0;
    if (header_.demo_column) {
      const size_t c = *header_.demo_column;
      const int column = static_cast<int>(c) + 1;
      switch (ParseNonNegativeInt(fields_[c], &id)) {
        case ParseStatus::kOk:
          break;
        case ParseStatus::kOutOfRange:
          FailField(column, Quote(fields_[c]) + " is out of range for a demo id");
        case ParseStatus::kMalformed:
          FailField(column, Quote(fields_[c]) + " is not a non-negative integer");
      }
    }
    const auto [it, inserted] = demo_index_.emplace(id, demos_.size());
    if (inserted) {
      demos_.emplace_back();
      demos_.back().id = id;
      demos_.back().first_line = line_;
    }
    PendingDemo& demo = demos_[it->second];
    demo.time.push_back(Value(header_.time_column));
    demo.line.push_back(line_);
    const size_t m = static_cast<size_t>(header_.dim);
    for (size_t i = 0; i < m; ++i) demo.position.push_back(Value(header_.position_columns[i]));
    if (header_.has_velocity) {
      for (size_t i = 0; i < m; ++i) demo.velocity.push_back(Value(header_.velocity_columns[i]));
    }
  }

  double Value(size_t index) const {
    const int column = static_cast<int>(index) + 1;
    double value = 0.0;
    switch (ParseDouble(fields_[index], &value)) {
      case ParseStatus::kOk:
        break;
      case ParseStatus::kOutOfRange:
        FailField(column, Quote(fields_[index]) + " is out of range for a double");
      case ParseStatus::kMalformed:
        FailField(column, fields_[index].empty() ? std::string("empty field is not a number")
                                                 : Quote(fields_[index]) + " is not a number");
    }
    if (!std::isfinite(value)) FailField(column, "value " + FormatNumber(value) + " is not finite");
    return value;
  }

  // The demo's samples sorted by time (rows may come in any order), checked and turned into a
  // trajectory.
  void FinishDemo(PendingDemo& demo) {
    const size_t count = demo.time.size();
    const Eigen::Index t = static_cast<Eigen::Index>(count);
    if (t < 2) {
      const int column = header_.demo_column ? static_cast<int>(*header_.demo_column) + 1 : 1;
      Fail(demo.first_line, column,
           "line " + std::to_string(demo.first_line) + ", column " + std::to_string(column) +
               (header_.demo_column ? " (" + header_.names[*header_.demo_column] + ")" : "") +
               ": demo " + std::to_string(demo.id) + " has a single sample: needs >= 2");
    }
    std::vector<size_t> order(count);
    for (size_t i = 0; i < count; ++i) order[i] = i;
    std::stable_sort(order.begin(), order.end(),
                     [&demo](size_t a, size_t b) { return demo.time[a] < demo.time[b]; });
    const int time_column = static_cast<int>(header_.time_column) + 1;
    for (size_t k = 1; k < count; ++k) {
      const size_t a = order[k - 1];
      const size_t b = order[k];
      if (demo.time[a] == demo.time[b]) {
        const std::int64_t first = std::min(demo.line[a], demo.line[b]);
        const std::int64_t second = std::max(demo.line[a], demo.line[b]);
        FailAt(second, time_column,
               header_.names[header_.time_column] + " = " + FormatNumber(demo.time[b]) +
                   " repeats line " + std::to_string(first) + " in demo " +
                   std::to_string(demo.id) + ": times must differ within a demo");
      }
    }
    const Eigen::Index m = header_.dim;
    Trajectory trajectory;
    trajectory.id = demo.id;
    trajectory.time.resize(t);
    trajectory.position.resize(m, t);
    if (header_.has_velocity) trajectory.velocity.resize(m, t);
    for (Eigen::Index j = 0; j < t; ++j) {
      const size_t s = order[static_cast<size_t>(j)];
      trajectory.time(j) = demo.time[s];
      for (Eigen::Index i = 0; i < m; ++i) {
        trajectory.position(i, j) =
            demo.position[s * static_cast<size_t>(m) + static_cast<size_t>(i)];
        if (header_.has_velocity) {
          trajectory.velocity(i, j) =
              demo.velocity[s * static_cast<size_t>(m) + static_cast<size_t>(i)];
        }
      }
    }
    if (!header_.has_velocity) {
      trajectory.velocity = DeriveVelocities(trajectory.position, trajectory.time);
      for (Eigen::Index j = 0; j < t; ++j) {
        if (!trajectory.velocity.col(j).allFinite()) {
          const std::int64_t line = demo.line[order[static_cast<size_t>(j)]];
          Fail(line, time_column,
               "line " + std::to_string(line) + ": demo " + std::to_string(demo.id) +
                   ": velocity derived at sample " + std::to_string(j) +
                   " is not finite (time steps too small or positions too large)");
        }
      }
    }
    trajectories_.push_back(std::move(trajectory));
  }

  std::string_view text_;
  const std::string& source_;
  size_t pos_ = 0;
  std::int64_t line_ = 0;
  std::int64_t header_line_ = 1;
  Separator separator_ = Separator::kComma;
  Header header_;
  std::vector<bool> data_column_;
  std::vector<std::string_view> fields_;
  std::vector<PendingDemo> demos_;              // in order of first appearance
  std::unordered_map<int, size_t> demo_index_;  // id -> index in demos_
  std::vector<Trajectory> trajectories_;
};

void ValidateCsvOptions(const CsvOptions& options) {
  ATTRACTOR_THROW_UNLESS(
      options.max_bytes > 0,
      "CsvOptions.max_bytes = " + std::to_string(options.max_bytes) + ": must be > 0");
}

}  // namespace

// ---------------------------------------------------------------------------------------------
// CSV.

Demonstrations ParseCsv(std::istream& in, const std::string& source_name,
                        const CsvOptions& options) {
  ValidateCsvOptions(options);
  std::string text;
  std::vector<char> chunk(kReadChunk);
  while (in) {
    in.read(chunk.data(), static_cast<std::streamsize>(chunk.size()));
    const std::streamsize got = in.gcount();
    if (got <= 0) break;
    if (static_cast<std::int64_t>(text.size()) + got > options.max_bytes) {
      throw DataError(source_name, 0, 0,
                      "file is larger than CsvOptions.max_bytes = " +
                          std::to_string(options.max_bytes) + " bytes");
    }
    text.append(chunk.data(), static_cast<size_t>(got));
  }
  if (in.bad())
    throw DataError(source_name, 0, 0,
                    "read error after " + std::to_string(text.size()) + " bytes");
  return CsvParser(text, source_name).Parse();
}

Demonstrations LoadCsv(const std::string& path, const CsvOptions& options) {
  ValidateCsvOptions(options);
  std::error_code ec;
  const auto status = std::filesystem::status(path, ec);
  if (ec || !std::filesystem::exists(status)) {
    throw DataError(path, 0, 0,
                    "cannot open file: " + (ec ? ec.message() : std::string("no such file")));
  }
  if (std::filesystem::is_directory(status)) {
    throw DataError(path, 0, 0, "cannot open file: it is a directory, expected a CSV file");
  }
  if (std::filesystem::is_regular_file(status)) {
    const auto size = std::filesystem::file_size(path, ec);
    if (!ec && static_cast<std::int64_t>(size) > options.max_bytes) {
      throw DataError(
          path, 0, 0,
          "file has " + std::to_string(size) +
              " bytes, larger than CsvOptions.max_bytes = " + std::to_string(options.max_bytes));
    }
  }
  std::ifstream in(path, std::ios::binary);
  if (!in.is_open()) {
    throw DataError(path, 0, 0, std::string("cannot open file: ") + std::strerror(errno));
  }
  return ParseCsv(in, path, options);
}

std::vector<int> ParseIndexList(const std::string& text) {
  const std::string_view whole = Trim(text);
  ATTRACTOR_THROW_UNLESS(!whole.empty(),
                         "demo list " + Quote(text) +
                             " is empty: expected ids such as '0,1,2' or ranges such as '0-3,5'");
  std::vector<int> out;
  size_t start = 0;
  int entry = 0;
  while (true) {
    ++entry;
    const size_t comma = whole.find(',', start);
    const std::string_view token =
        Trim(whole.substr(start, comma == std::string_view::npos ? whole.npos : comma - start));
    const std::string where = "demo list " + Quote(text) + ", entry " + std::to_string(entry);
    ATTRACTOR_THROW_UNLESS(!token.empty(),
                           where + " is empty: expected a non-negative integer or a range a-b");
    const auto parse = [&](std::string_view part, int* value) {
      switch (ParseNonNegativeInt(Trim(part), value)) {
        case ParseStatus::kOk:
          return;
        case ParseStatus::kOutOfRange:
          throw InvalidArgument(where + ": " + Quote(token) + " is out of range for an int");
        case ParseStatus::kMalformed:
          break;
      }
      throw InvalidArgument(where + ": " + Quote(token) +
                            " is not a non-negative integer or a range a-b");
    };
    const size_t dash = token.find('-');
    if (dash == std::string_view::npos) {
      int value = 0;
      parse(token, &value);
      out.push_back(value);
    } else {
      int lo = 0;
      int hi = 0;
      parse(token.substr(0, dash), &lo);
      parse(token.substr(dash + 1), &hi);
      ATTRACTOR_THROW_UNLESS(lo <= hi, where + ": range " + Quote(token) + " decreases (" +
                                           std::to_string(lo) + " > " + std::to_string(hi) + ")");
      const std::int64_t count = static_cast<std::int64_t>(hi) - lo + 1;
      ATTRACTOR_THROW_UNLESS(static_cast<std::int64_t>(out.size()) + count <= kMaxIndexListSize,
                             where + ": range " + Quote(token) + " makes the list longer than " +
                                 std::to_string(kMaxIndexListSize) + " ids");
      for (std::int64_t v = lo; v <= hi; ++v) out.push_back(static_cast<int>(v));
    }
    if (comma == std::string_view::npos) break;
    start = comma + 1;
  }
  return out;
}

}  // namespace attractor::core
