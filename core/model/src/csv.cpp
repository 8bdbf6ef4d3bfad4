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

struct Header {
  std::vector<std::string> names;  // All columns, names[0] = "demo", names[1] = "t".
  int dim = 0;
  bool has_velocity = false;
  std::vector<size_t> position_columns;  // dim column indices, in header order
  std::vector<size_t> velocity_columns;  // dim column indices (has_velocity): of each position
};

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

// A demo being read: values appended sample by sample, so each sample is contiguous.
struct PendingDemo {
  int id = 0;
  std::int64_t first_line = 0;
  std::int64_t last_line = 0;
  std::vector<double> time;
  std::vector<double> position;
  std::vector<double> velocity;
};

class CsvParser {
 public:
  CsvParser(std::string_view text, const std::string& source) : text_(text), source_(source) {}

  Demonstrations Parse() {
    // A UTF-8 byte order mark is not part of the header.
    if (text_.substr(0, 3) == "\xEF\xBB\xBF") text_.remove_prefix(3);
    std::string_view line;
    if (!NextLine(&line)) {
      Fail(1, 1, "line 1: file is empty: expected a header line starting with 'demo,t'");
    }
    if (Trim(line).empty()) {
      Fail(1, 1, "line 1: header line is empty: expected a header starting with 'demo,t'");
    }
    ParseHeader(line);
    bool any_row = false;
    std::int64_t blank_line = 0;  // First blank line not yet followed by data, or 0.
    while (NextLine(&line)) {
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
      Fail(2, 1, "line 2: no data rows after the header: expected at least one demo of >= 2 rows");
    }
    FinishDemo();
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

  [[noreturn]] void FailField(int column, const std::string& what) const {
    Fail(line_, column,
         "line " + std::to_string(line_) + ", column " + std::to_string(column) + " (" +
             header_.names[static_cast<size_t>(column - 1)] + "): " + what);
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

  // Splits at commas into trimmed fields.
  static void Split(std::string_view line, std::vector<std::string_view>* fields) {
    fields->clear();
    size_t start = 0;
    while (true) {
      const size_t comma = line.find(',', start);
      if (comma == std::string_view::npos) {
        fields->push_back(Trim(line.substr(start)));
        return;
      }
      fields->push_back(Trim(line.substr(start, comma - start)));
      start = comma + 1;
    }
  }

  void ParseHeader(std::string_view line) {
    Split(line, &fields_);
    const auto expect = [&](size_t index, std::string_view name) {
      if (index >= fields_.size()) {
        Fail(1, static_cast<int>(index) + 1,
             "line 1: header has " + std::to_string(fields_.size()) + " column(s): expected '" +
                 std::string(name) + "' as column " + std::to_string(index + 1) +
                 " (header must start with 'demo,t' followed by position columns)");
      }
      if (fields_[index] != name) {
        Fail(1, static_cast<int>(index) + 1,
             "line 1, column " + std::to_string(index + 1) + ": header column is " +
                 Quote(fields_[index]) + ", expected '" + std::string(name) +
                 "' (header must start with 'demo,t')");
      }
    };
    expect(0, "demo");
    expect(1, "t");
    if (fields_.size() < 3) {
      Fail(1, 3,
           "line 1: header has only 'demo,t': expected at least one position column after 't'");
    }
    std::unordered_map<std::string, size_t> seen;  // by lower-case name: "X" and "vx" go together
    for (size_t i = 0; i < fields_.size(); ++i) {
      if (fields_[i].empty()) {
        Fail(1, static_cast<int>(i) + 1,
             "line 1, column " + std::to_string(i + 1) + ": header column name is empty");
      }
      const auto [it, inserted] = seen.emplace(AsciiLower(fields_[i]), i);
      if (!inserted) {
        Fail(1, static_cast<int>(i) + 1,
             "line 1, column " + std::to_string(i + 1) + ": header column " + Quote(fields_[i]) +
                 " repeats column " + std::to_string(it->second + 1) +
                 (fields_[it->second] == fields_[i] ? "" : " (names are matched without case)"));
      }
      header_.names.emplace_back(fields_[i]);
    }
    MatchColumns(line, seen);
  }

  // Positions and velocities by name, in any order (never by place): a column with one of the
  // names VelocityNamesOf(<name>) is the velocity of column <name>. Either every position has
  // its velocity, or there is no velocity column at all and velocities are derived.
  void MatchColumns(std::string_view line, const std::unordered_map<std::string, size_t>& seen) {
    std::vector<size_t> velocity_of(fields_.size(), 0);  // 0: not a velocity
    for (size_t i = 2; i < fields_.size(); ++i) {
      for (const std::string& v : VelocityNamesOf(fields_[i])) {
        const auto it = seen.find(v);
        if (it == seen.end() || it->second < 2) continue;
        if (velocity_of[it->second] != 0 && velocity_of[it->second] != i) {
          FailLayout(line, "column " + Quote(v) + " could be the velocity of " +
                               Quote(fields_[velocity_of[it->second]]) + " or of " +
                               Quote(fields_[i]));
        }
        velocity_of[it->second] = i;
      }
    }
    std::vector<size_t> velocity_column(fields_.size(), 0);
    for (size_t i = 2; i < fields_.size(); ++i) {
      if (velocity_of[i] == 0) continue;
      if (velocity_column[velocity_of[i]] != 0) {
        FailLayout(line, "position column " + Quote(fields_[velocity_of[i]]) +
                             " has two velocity columns, " +
                             Quote(fields_[velocity_column[velocity_of[i]]]) + " and " +
                             Quote(fields_[i]));
      }
      velocity_column[velocity_of[i]] = i;
    }
    for (size_t i = 2; i < fields_.size(); ++i) {
      if (velocity_of[i] != 0 && velocity_of[velocity_of[i]] != 0) {
        FailLayout(line, "column " + Quote(fields_[i]) + " is the velocity of " +
                             Quote(fields_[velocity_of[i]]) + ", itself a velocity column");
      }
      if (velocity_of[i] == 0) header_.position_columns.push_back(i);
    }
    const size_t velocities = fields_.size() - 2 - header_.position_columns.size();
    header_.has_velocity = velocities > 0;
    header_.dim = static_cast<int>(header_.position_columns.size());
    for (const size_t i : header_.position_columns) {
      if (header_.has_velocity && velocity_column[i] == 0) {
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
    Fail(1, 1,
         "line 1: header " + Quote(line.substr(0, 256)) + (line.size() > 256 ? "..." : "") + ": " +
             problem +
             ". Expected demo,t, the position columns, then optionally one velocity column per "
             "position <p> named v<p>, v_<p>, vel_<p>, d<p>, <p>_dot or <p>_vel (case aside; "
             "v<s> also for a position p<s>), in any order: e.g. demo,t,x,y,vx,vy or "
             "demo,t,px,py,vx,vy; without velocity columns they are derived from the positions");
  }

  void ParseRow(std::string_view line) {
    Split(line, &fields_);
    const size_t n = header_.names.size();
    if (fields_.size() != n) {
      const int column = static_cast<int>(std::min(fields_.size(), n)) + 1;
      Fail(line_, column,
           "line " + std::to_string(line_) + ": row has " + std::to_string(fields_.size()) +
               " fields, header has " + std::to_string(n));
    }
    int id = 0;
    switch (ParseNonNegativeInt(fields_[0], &id)) {
      case ParseStatus::kOk:
        break;
      case ParseStatus::kOutOfRange:
        FailField(1, Quote(fields_[0]) + " is out of range for a demo id");
      case ParseStatus::kMalformed:
        FailField(1, Quote(fields_[0]) + " is not a non-negative integer");
    }
    if (!current_.has_value() || current_->id != id) {
      if (finished_ids_.count(id) != 0) {
        FailField(1, "demo " + std::to_string(id) + " reappears after demo " +
                         std::to_string(current_->id) + ": rows must be grouped by demo");
      }
      FinishDemo();
      current_.emplace();
      current_->id = id;
      current_->first_line = line_;
    }
    PendingDemo& demo = *current_;
    const double t = Value(1);
    if (!demo.time.empty() && !(t > demo.time.back())) {
      FailField(2, "t = " + FormatNumber(t) + " does not increase (previous " +
                       FormatNumber(demo.time.back()) + ") within demo " + std::to_string(id));
    }
    demo.time.push_back(t);
    const size_t m = static_cast<size_t>(header_.dim);
    for (size_t i = 0; i < m; ++i) demo.position.push_back(Value(header_.position_columns[i]));
    if (header_.has_velocity) {
      for (size_t i = 0; i < m; ++i) demo.velocity.push_back(Value(header_.velocity_columns[i]));
    }
    demo.last_line = line_;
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

  void FinishDemo() {
    if (!current_.has_value()) return;
    PendingDemo& demo = *current_;
    const Eigen::Index t = static_cast<Eigen::Index>(demo.time.size());
    if (t < 2) {
      Fail(demo.first_line, 1,
           "line " + std::to_string(demo.first_line) + ", column 1 (demo): demo " +
               std::to_string(demo.id) + " has a single sample: needs >= 2");
    }
    const Eigen::Index m = header_.dim;
    Trajectory trajectory;
    trajectory.id = demo.id;
    trajectory.time = Eigen::Map<const Eigen::VectorXd>(demo.time.data(), t);
    trajectory.position = Eigen::Map<const Eigen::MatrixXd>(demo.position.data(), m, t);
    if (header_.has_velocity) {
      trajectory.velocity = Eigen::Map<const Eigen::MatrixXd>(demo.velocity.data(), m, t);
    } else {
      trajectory.velocity = DeriveVelocities(trajectory.position, trajectory.time);
      for (Eigen::Index j = 0; j < t; ++j) {
        if (!trajectory.velocity.col(j).allFinite()) {
          const std::int64_t line = demo.first_line + static_cast<std::int64_t>(j);
          Fail(line, 2,
               "line " + std::to_string(line) + ": demo " + std::to_string(demo.id) +
                   ": velocity derived at sample " + std::to_string(j) +
                   " is not finite (time steps too small or positions too large)");
        }
      }
    }
    finished_ids_.insert(demo.id);
    trajectories_.push_back(std::move(trajectory));
    current_.reset();
  }

  std::string_view text_;
  const std::string& source_;
  size_t pos_ = 0;
  std::int64_t line_ = 0;
  Header header_;
  std::vector<std::string_view> fields_;
  std::optional<PendingDemo> current_;
  std::unordered_set<int> finished_ids_;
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
