// ROS 2 bags: the containers (rosbag2's sqlite3 storage, MCAP), the messages (CDR), the
// demonstrations and their velocities.
#include "attractor/bag/bag.hpp"

#include <lz4frame.h>
#include <sqlite3.h>
#include <yaml-cpp/yaml.h>
#include <zlib.h>
#include <zstd.h>

#include <Eigen/Dense>
#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <map>
#include <optional>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

#include "attractor/model/error.hpp"
#include "attractor/model/format.hpp"
#include "cdr.hpp"

namespace attractor::core {
namespace {

namespace fs = std::filesystem;
using bag::CdrError;
using bag::CdrReader;

constexpr std::string_view kPose = "geometry_msgs/msg/PoseStamped";
constexpr std::string_view kPoint = "geometry_msgs/msg/PointStamped";
constexpr std::string_view kTransform = "geometry_msgs/msg/TransformStamped";
constexpr std::string_view kTf = "tf2_msgs/msg/TFMessage";
constexpr std::string_view kJoints = "sensor_msgs/msg/JointState";
constexpr std::string_view kPath = "nav_msgs/msg/Path";

bool Supported(std::string_view type) {
  return type == kPose || type == kPoint || type == kTransform || type == kTf || type == kJoints ||
         type == kPath;
}

bool EndsWith(const std::string& s, std::string_view suffix) {
  return s.size() >= suffix.size() &&
         s.compare(s.size() - suffix.size(), suffix.size(), suffix) == 0;
}

// One recorded message.
struct RawMessage {
  std::string topic;
  std::int64_t receive_ns = 0;
  std::string data;
  std::string where;  // "file.mcap, record at byte 1234" / "file.db3, message id 7"
};

struct Contents {
  BagInfo info;
  std::map<std::string, std::string> types;  // topic -> type
  std::vector<RawMessage> messages;          // every message (of every topic)
};

void AddTopicStats(Contents* c, const std::string& topic, std::int64_t ns) {
  for (BagTopic& t : c->info.topics) {
    if (t.name != topic) continue;
    const double s = static_cast<double>(ns) * 1e-9;
    if (t.messages == 0 || s < t.first_s) t.first_s = s;
    if (t.messages == 0 || s > t.last_s) t.last_s = s;
    ++t.messages;
    return;
  }
}

void AddTopic(Contents* c, const std::string& name, const std::string& type) {
  if (c->types.count(name) != 0) return;
  c->types[name] = type;
  BagTopic t;
  t.name = name;
  t.type = type;
  t.supported = Supported(type);
  c->info.topics.push_back(t);
}

// ---- sqlite3 storage ---------------------------------------------------------------------

void ReadSqlite(const std::string& path, bool with_data, Contents* c) {
  sqlite3* db = nullptr;
  if (sqlite3_open_v2(path.c_str(), &db, SQLITE_OPEN_READONLY, nullptr) != SQLITE_OK) {
    const std::string why = db != nullptr ? sqlite3_errmsg(db) : "out of memory";
    sqlite3_close(db);
    throw DataError(path, 0, 0, "cannot open the sqlite3 bag: " + why);
  }
  const auto fail = [&](const std::string& what) {
    const std::string why = sqlite3_errmsg(db);
    sqlite3_close(db);
    throw DataError(path, 0, 0,
                    what + ": " + why +
                        " (expected rosbag2's sqlite3 storage: tables topics(id, name, type, "
                        "serialization_format, ...) and messages(id, topic_id, timestamp, data))");
  };
  std::map<std::int64_t, std::string> topic_of;
  sqlite3_stmt* st = nullptr;
  if (sqlite3_prepare_v2(db, "SELECT id, name, type, serialization_format FROM topics", -1, &st,
                         nullptr) != SQLITE_OK) {
    fail("cannot read its topics");
  }
  while (sqlite3_step(st) == SQLITE_ROW) {
    const std::int64_t id = sqlite3_column_int64(st, 0);
    const auto text = [st](int i) {
      const unsigned char* p = sqlite3_column_text(st, i);
      return p != nullptr ? std::string(reinterpret_cast<const char*>(p)) : std::string();
    };
    topic_of[id] = text(1);
    AddTopic(c, text(1), text(2));
    if (text(3) != "cdr") {
      const std::string format = text(3);
      sqlite3_finalize(st);
      sqlite3_close(db);
      throw DataError(path, 0, 0,
                      "topic " + topic_of[id] + ": serialization_format \"" + format +
                          "\": only \"cdr\" (ROS 2's) is read");
    }
  }
  sqlite3_finalize(st);
  const char* query = with_data ? "SELECT id, topic_id, timestamp, data FROM messages ORDER BY id"
                                : "SELECT id, topic_id, timestamp FROM messages ORDER BY id";
  if (sqlite3_prepare_v2(db, query, -1, &st, nullptr) != SQLITE_OK)
    fail("cannot read its messages");
  int rc = 0;
  while ((rc = sqlite3_step(st)) == SQLITE_ROW) {
    const std::int64_t id = sqlite3_column_int64(st, 0);
    const auto topic = topic_of.find(sqlite3_column_int64(st, 1));
    if (topic == topic_of.end()) {
      sqlite3_finalize(st);
      sqlite3_close(db);
      throw DataError(path, 0, 0,
                      "message id " + std::to_string(id) + " names topic_id " +
                          std::to_string(sqlite3_column_int64(st, 1)) + ", not in table topics");
    }
    const std::int64_t ns = sqlite3_column_int64(st, 2);
    AddTopicStats(c, topic->second, ns);
    ++c->info.messages;
    if (with_data) {
      RawMessage m;
      m.topic = topic->second;
      m.receive_ns = ns;
      const void* blob = sqlite3_column_blob(st, 3);
      m.data.assign(static_cast<const char*>(blob),
                    static_cast<std::size_t>(sqlite3_column_bytes(st, 3)));
      m.where = path + ", message id " + std::to_string(id);
      c->messages.push_back(std::move(m));
    }
  }
  if (rc != SQLITE_DONE) {
    sqlite3_finalize(st);
    fail("cannot read its messages");
  }
  sqlite3_finalize(st);
  sqlite3_close(db);
}

// ---- MCAP --------------------------------------------------------------------------------

constexpr char kMcapMagic[8] = {'\x89', 'M', 'C', 'A', 'P', '0', '\r', '\n'};

class McapBytes {
 public:
  McapBytes(std::string_view data, std::string where) : data_(data), where_(std::move(where)) {}

  [[noreturn]] void Fail(std::size_t at, const std::string& what) const {
    throw DataError(where_, 0, 0, "byte " + std::to_string(at) + ": " + what);
  }
  bool AtEnd() const { return pos_ >= data_.size(); }
  std::size_t pos() const { return pos_; }
  void Need(std::uint64_t n, const char* what) const {
    if (n > data_.size() - pos_) {
      Fail(pos_, std::string(what) + " of " + std::to_string(n) + " bytes runs past the end (" +
                     std::to_string(data_.size() - pos_) + " left)");
    }
  }
  std::uint64_t Uint(int bytes, const char* what) {
    Need(static_cast<std::uint64_t>(bytes), what);
    std::uint64_t v = 0;
    for (int i = 0; i < bytes; ++i) {
      v |= static_cast<std::uint64_t>(
               static_cast<unsigned char>(data_[pos_ + static_cast<std::size_t>(i)]))
           << (8 * i);
    }
    pos_ += static_cast<std::size_t>(bytes);
    return v;
  }
  std::string_view Take(std::uint64_t n, const char* what) {
    Need(n, what);
    const std::string_view s = data_.substr(pos_, n);
    pos_ += n;
    return s;
  }
  std::string String(const char* what) { return std::string(Take(Uint(4, what), what)); }

 private:
  std::string_view data_;
  std::string where_;
  std::size_t pos_ = 0;
};

std::string Decompress(const std::string& compression, std::string_view in, std::uint64_t size,
                       const McapBytes& at, std::size_t offset, std::int64_t max_bytes) {
  if (static_cast<std::int64_t>(size) > max_bytes) {
    at.Fail(offset, "a chunk of " + std::to_string(size) + " uncompressed bytes is larger than " +
                        std::to_string(max_bytes));
  }
  if (compression.empty()) {
    if (in.size() != size) {
      at.Fail(offset, "an uncompressed chunk of " + std::to_string(in.size()) +
                          " bytes says uncompressed_size " + std::to_string(size));
    }
    return std::string(in);
  }
  std::string out(size, '\0');
  if (compression == "zstd") {
    const std::size_t got = ZSTD_decompress(out.data(), out.size(), in.data(), in.size());
    if (ZSTD_isError(got) != 0U || got != size) {
      at.Fail(offset, std::string("a zstd chunk does not decompress to its uncompressed_size ") +
                          std::to_string(size) + ": " +
                          (ZSTD_isError(got) != 0U ? ZSTD_getErrorName(got) : "size differs"));
    }
    return out;
  }
  if (compression == "lz4") {
    LZ4F_dctx* ctx = nullptr;
    if (LZ4F_isError(LZ4F_createDecompressionContext(&ctx, LZ4F_VERSION)) != 0U) {
      at.Fail(offset, "lz4: cannot make a decompression context");
    }
    std::size_t written = 0;
    std::size_t read = 0;
    std::size_t result = 1;
    while (result != 0 && read < in.size()) {
      std::size_t dst = out.size() - written;
      std::size_t src = in.size() - read;
      result = LZ4F_decompress(ctx, out.data() + written, &dst, in.data() + read, &src, nullptr);
      if (LZ4F_isError(result) != 0U) {
        const std::string why = LZ4F_getErrorName(result);
        LZ4F_freeDecompressionContext(ctx);
        at.Fail(offset, "an lz4 chunk does not decompress: " + why);
      }
      written += dst;
      read += src;
      if (dst == 0 && src == 0) break;
    }
    LZ4F_freeDecompressionContext(ctx);
    if (written != size || result != 0) {
      at.Fail(offset, "an lz4 chunk decompresses to " + std::to_string(written) +
                          " bytes, not its uncompressed_size " + std::to_string(size));
    }
    return out;
  }
  at.Fail(offset, "compression \"" + compression + "\": expected \"\", \"zstd\" or \"lz4\"");
}

struct McapState {
  std::map<std::uint64_t, std::string> schema_names;  // schema id -> type name
  std::map<std::uint64_t, std::string> channel_topic;
};

void ReadMcapRecords(std::string_view data, const std::string& where, std::size_t base,
                     bool in_chunk, bool with_data, std::int64_t max_bytes, McapState* s,
                     Contents* c) {
  McapBytes r(data, where);
  while (!r.AtEnd()) {
    const std::size_t at = r.pos();
    const auto op = static_cast<int>(r.Uint(1, "a record's opcode"));
    const std::uint64_t length = r.Uint(8, "a record's length");
    McapBytes rec(r.Take(length, "a record"), where);
    const std::size_t offset = base + at;
    const auto inner_fail = [&](const std::exception& e) {
      throw DataError(where, 0, 0,
                      "record at byte " + std::to_string(offset) + " (opcode " +
                          std::to_string(op) + "): " + e.what());
    };
    try {
      switch (op) {
        case 0x03: {  // Schema
          const std::uint64_t id = rec.Uint(2, "schema id");
          s->schema_names[id] = rec.String("schema name");
          break;
        }
        case 0x04: {  // Channel
          const std::uint64_t id = rec.Uint(2, "channel id");
          const std::uint64_t schema = rec.Uint(2, "schema_id");
          const std::string topic = rec.String("topic");
          const std::string encoding = rec.String("message_encoding");
          if (encoding != "cdr") {
            throw DataError(where, 0, 0,
                            "byte " + std::to_string(offset) + ": channel " + topic +
                                " has message_encoding \"" + encoding +
                                "\": only \"cdr\" (ROS 2's) is read");
          }
          const auto name = s->schema_names.find(schema);
          if (name == s->schema_names.end()) {
            throw DataError(where, 0, 0,
                            "byte " + std::to_string(offset) + ": channel " + topic +
                                " names schema " + std::to_string(schema) +
                                ", not defined before it");
          }
          s->channel_topic[id] = topic;
          AddTopic(c, topic, name->second);
          break;
        }
        case 0x05: {  // Message
          const std::uint64_t channel = rec.Uint(2, "channel_id");
          rec.Uint(4, "sequence");
          const std::uint64_t log_time = rec.Uint(8, "log_time");
          rec.Uint(8, "publish_time");
          const auto topic = s->channel_topic.find(channel);
          if (topic == s->channel_topic.end()) {
            throw DataError(where, 0, 0,
                            "byte " + std::to_string(offset) + ": a message on channel " +
                                std::to_string(channel) + ", not defined before it");
          }
          const auto ns = static_cast<std::int64_t>(log_time);
          AddTopicStats(c, topic->second, ns);
          ++c->info.messages;
          if (with_data) {
            RawMessage m;
            m.topic = topic->second;
            m.receive_ns = ns;
            m.data = std::string(rec.Take(length - 22, "message data"));
            m.where = where + ", message record at byte " + std::to_string(offset);
            c->messages.push_back(std::move(m));
          }
          break;
        }
        case 0x06: {  // Chunk
          if (in_chunk)
            throw DataError(where, 0, 0,
                            "byte " + std::to_string(offset) + ": a chunk inside a chunk");
          rec.Uint(8, "message_start_time");
          rec.Uint(8, "message_end_time");
          const std::uint64_t size = rec.Uint(8, "uncompressed_size");
          const std::uint64_t crc = rec.Uint(4, "uncompressed_crc");
          const std::string compression = rec.String("compression");
          const std::uint64_t n = rec.Uint(8, "records length");
          const std::string_view records = rec.Take(n, "chunk records");
          const std::string plain = Decompress(compression, records, size, r, at, max_bytes);
          if (crc != 0) {
            const uLong actual =
                crc32(crc32(0L, Z_NULL, 0), reinterpret_cast<const Bytef*>(plain.data()),
                      static_cast<uInt>(plain.size()));
            if (actual != crc) {
              r.Fail(at, "the chunk's records have CRC-32 " + std::to_string(actual) +
                             ", its uncompressed_crc says " + std::to_string(crc) +
                             ": the file is corrupt");
            }
          }
          ReadMcapRecords(plain, where + ", chunk at byte " + std::to_string(offset), 0, true,
                          with_data, max_bytes, s, c);
          break;
        }
        case 0x02:  // Footer: the end of the records (the magic follows)
          if (!in_chunk) return;
          break;
        case 0x00:
          throw DataError(where, 0, 0,
                          "byte " + std::to_string(offset) + ": opcode 0 is not a record");
        default:  // Header, indexes, attachments, metadata, statistics, data end: not needed
          break;
      }
    } catch (const DataError&) {
      throw;
    } catch (const std::exception& e) {
      inner_fail(e);
    }
  }
  if (!in_chunk) {
    throw DataError(where, 0, 0, "the file ends without a footer record: truncated MCAP?");
  }
}

void ReadMcap(const std::string& path, const std::string& data, bool with_data,
              std::int64_t max_bytes, Contents* c) {
  if (data.size() < 16 || data.compare(0, 8, kMcapMagic, 8) != 0) {
    throw DataError(path, 0, 0,
                    "byte 0: not an MCAP file (it must start with the magic \\x89MCAP0\\r\\n)");
  }
  McapState s;
  ReadMcapRecords(std::string_view(data).substr(8), path, 8, false, with_data, max_bytes, &s, c);
}

// ---- the bag's files -----------------------------------------------------------------------

std::string ReadFile(const std::string& path, std::int64_t max_bytes) {
  std::error_code ec;
  const auto size = fs::file_size(path, ec);
  if (ec) throw DataError(path, 0, 0, "cannot read the bag file: " + ec.message());
  if (static_cast<std::int64_t>(size) > max_bytes) {
    throw DataError(path, 0, 0,
                    "the bag file has " + std::to_string(size) + " bytes, more than " +
                        std::to_string(max_bytes));
  }
  std::ifstream in(path, std::ios::binary);
  std::string data(size, '\0');
  if (!in.read(data.data(), static_cast<std::streamsize>(size))) {
    throw DataError(path, 0, 0, "cannot read the bag file");
  }
  return data;
}

Contents ReadContents(const std::string& path, bool with_data, std::int64_t max_bytes) {
  Contents c;
  c.info.path = path;
  std::error_code ec;
  std::vector<std::string> files;
  if (fs::is_directory(path, ec)) {
    const std::string meta = (fs::path(path) / "metadata.yaml").string();
    if (!fs::exists(meta, ec)) {
      throw DataError(path, 0, 0, "a folder without metadata.yaml: not a rosbag2 bag");
    }
    try {
      const YAML::Node info = YAML::LoadFile(meta)["rosbag2_bagfile_information"];
      if (!info) throw DataError(meta, 0, 0, "no key rosbag2_bagfile_information");
      c.info.storage = info["storage_identifier"].as<std::string>("");
      for (const YAML::Node& f : info["relative_file_paths"]) {
        files.push_back((fs::path(path) / f.as<std::string>()).string());
      }
    } catch (const YAML::Exception& e) {
      throw DataError(meta, e.mark.line + 1, e.mark.column + 1,
                      std::string("not rosbag2 metadata: ") + e.what());
    }
    if (files.empty()) {
      throw DataError(meta, 0, 0, "relative_file_paths lists no file: an empty bag");
    }
  } else {
    files.push_back(path);
    c.info.storage = EndsWith(AsciiLower(path), ".mcap") ? "mcap" : "sqlite3";
  }
  for (const std::string& f : files) {
    if (!fs::exists(f, ec)) throw DataError(f, 0, 0, "the bag's file is missing");
    const bool mcap = c.info.storage == "mcap" || EndsWith(AsciiLower(f), ".mcap");
    if (mcap) {
      ReadMcap(f, ReadFile(f, max_bytes), with_data, max_bytes, &c);
    } else if (c.info.storage == "sqlite3" || EndsWith(AsciiLower(f), ".db3")) {
      ReadSqlite(f, with_data, &c);
    } else {
      throw DataError(f, 0, 0,
                      "storage_identifier \"" + c.info.storage + "\": expected sqlite3 or mcap");
    }
    c.info.files.push_back(f);
  }
  double first = 0;
  double last = 0;
  bool any = false;
  for (const BagTopic& t : c.info.topics) {
    if (t.messages == 0) continue;
    first = any ? std::min(first, t.first_s) : t.first_s;
    last = any ? std::max(last, t.last_s) : t.last_s;
    any = true;
  }
  c.info.duration_s = any ? last - first : 0.0;
  return c;
}

// ---- messages -------------------------------------------------------------------------------

struct Sample {
  double t = 0;
  std::vector<double> x;
};

double Stamp(CdrReader& r) {
  const std::int32_t sec = r.I32();
  const std::uint32_t nsec = r.U32();
  return static_cast<double>(sec) + 1e-9 * static_cast<double>(nsec);
}

std::string Frame(std::string f) {
  while (!f.empty() && f.front() == '/') f.erase(f.begin());
  return f;
}

std::vector<double> Point(CdrReader& r) {
  std::vector<double> p(3);
  for (double& v : p) v = r.F64();
  return p;
}

// A TransformStamped's translation, when it is the frames' (or no frames are asked for).
std::optional<Sample> Transform(CdrReader& r, const BagOptions& o, std::vector<std::string>* seen) {
  Sample s;
  s.t = Stamp(r);
  const std::string parent = Frame(r.String());
  const std::string child = Frame(r.String());
  s.x = Point(r);
  r.SkipF64(4);  // rotation
  const std::string pair = parent + "->" + child;
  if (std::find(seen->begin(), seen->end(), pair) == seen->end()) seen->push_back(pair);
  if (!o.frames.empty() && (parent != Frame(o.frames[0]) || child != Frame(o.frames[1]))) {
    return std::nullopt;
  }
  return s;
}

}  // namespace

void BagOptions::Validate() const {
  ATTRACTOR_THROW_UNLESS(frames.empty() || frames.size() == 2,
                         "frames: " + std::to_string(frames.size()) +
                             " names: give two, PARENT,CHILD (e.g. base_link,tool0)");
  ATTRACTOR_THROW_UNLESS(std::isfinite(split_gap) && split_gap >= 0.0,
                         "split_gap = " + FormatNumber(split_gap) + ": must be >= 0 seconds");
  ATTRACTOR_THROW_UNLESS(
      std::isfinite(smoothing_window) && smoothing_window >= 0.0,
      "smoothing_window = " + FormatNumber(smoothing_window) + ": must be >= 0 seconds");
  ATTRACTOR_THROW_UNLESS(max_bytes > 0,
                         "max_bytes = " + std::to_string(max_bytes) + ": must be > 0");
}

bool IsBagPath(const std::string& path) {
  std::error_code ec;
  if (fs::is_directory(path, ec)) return fs::exists(fs::path(path) / "metadata.yaml", ec);
  const std::string lower = AsciiLower(path);
  return EndsWith(lower, ".db3") || EndsWith(lower, ".mcap");
}

BagInfo ReadBagInfo(const std::string& path) {
  return ReadContents(path, false, BagOptions{}.max_bytes).info;
}

Eigen::MatrixXd SmoothVelocities(const Eigen::MatrixXd& position, const Eigen::VectorXd& time,
                                 double window) {
  ATTRACTOR_THROW_UNLESS(position.cols() == time.size(),
                         "SmoothVelocities: " + std::to_string(position.cols()) +
                             " positions and " + std::to_string(time.size()) +
                             " times: must be equal");
  ATTRACTOR_THROW_UNLESS(std::isfinite(window) && window >= 0.0,
                         "smoothing window = " + FormatNumber(window) + ": must be >= 0 seconds");
  const Eigen::Index n = time.size();
  const Eigen::Index m = position.rows();
  Eigen::MatrixXd v = Eigen::MatrixXd::Zero(m, n);
  if (n < 2) return v;
  if (window == 0.0 || n < 3) return DeriveVelocities(position, time);
  Eigen::Index lo = 0;
  Eigen::Index hi = 0;
  for (Eigen::Index j = 0; j < n; ++j) {
    while (time(lo) < time(j) - window / 2) ++lo;
    while (hi + 1 < n && time(hi + 1) <= time(j) + window / 2) ++hi;
    // At least two neighbours on each side where there are (three points in all at the ends).
    Eigen::Index a = std::min(lo, std::max<Eigen::Index>(0, j - 2));
    Eigen::Index b = std::max(hi, std::min<Eigen::Index>(n - 1, j + 2));
    if (b - a < 2) {
      if (a > 0) --a;
      if (b - a < 2 && b < n - 1) ++b;
    }
    const Eigen::Index k = b - a + 1;
    // x(t) ~ c0 + c1 (t - t_j) + c2 (t - t_j)^2, times scaled by the span for conditioning.
    const double scale = std::max(time(b) - time(a), 1e-12);
    Eigen::MatrixXd design(k, 3);
    for (Eigen::Index i = 0; i < k; ++i) {
      const double u = (time(a + i) - time(j)) / scale;
      design(i, 0) = 1.0;
      design(i, 1) = u;
      design(i, 2) = u * u;
    }
    const Eigen::MatrixXd coef =
        design.colPivHouseholderQr().solve(position.middleCols(a, k).transpose());
    v.col(j) = coef.row(1).transpose() / scale;
  }
  return v;
}

Demonstrations LoadBag(const std::string& path, const BagOptions& options) {
  options.Validate();
  Contents c = ReadContents(path, true, options.max_bytes);
  // The topic: the one asked for, or the only supported one.
  std::string topic = options.topic;
  std::string list;
  for (const BagTopic& t : c.info.topics) {
    list += (list.empty() ? "" : ", ") + t.name + " (" + t.type + ", " +
            std::to_string(t.messages) + " messages" + (t.supported ? "" : ", not read") + ")";
  }
  if (topic.empty()) {
    std::vector<std::string> candidates;
    for (const BagTopic& t : c.info.topics) {
      if (t.supported && t.messages > 0) candidates.push_back(t.name);
    }
    if (candidates.size() != 1) {
      throw InvalidArgument(
          "--topic: " + path + " has " +
          (candidates.empty() ? std::string("no topic of a type that is read")
                              : std::to_string(candidates.size()) + " topics that could be read") +
          ": name one with --topic (the bag's topics: " + (list.empty() ? "none" : list) + ")");
    }
    topic = candidates.front();
  }
  const auto type_it = c.types.find(topic);
  if (type_it == c.types.end()) {
    throw InvalidArgument("--topic " + topic + ": not in " + path +
                          " (its topics: " + (list.empty() ? "none" : list) + ")");
  }
  const std::string type = type_it->second;
  if (!Supported(type)) {
    throw InvalidArgument("--topic " + topic + ": type " + type +
                          " is not read; one of PoseStamped, PointStamped, TransformStamped, "
                          "TFMessage, JointState or Path");
  }
  if (type == kTf && options.frames.empty()) {
    throw InvalidArgument("--frames: topic " + topic +
                          " is tf2_msgs/msg/TFMessage: name the transform with --frames "
                          "PARENT,CHILD (e.g. base_link,tool0)");
  }

  std::vector<std::vector<Sample>> runs(1);  // one per demonstration before splitting
  std::vector<std::string> joints = options.joints;
  std::vector<std::string> pairs_seen;
  for (const RawMessage& m : c.messages) {
    if (m.topic != topic) continue;
    try {
      CdrReader r(m.data);
      if (type == kPose || type == kPoint) {
        Sample s;
        s.t = Stamp(r);
        r.String();  // frame_id
        s.x = Point(r);
        runs.front().push_back(std::move(s));
      } else if (type == kTransform) {
        if (auto s = Transform(r, options, &pairs_seen)) runs.front().push_back(std::move(*s));
      } else if (type == kTf) {
        const std::uint32_t n = r.Count(8);
        for (std::uint32_t i = 0; i < n; ++i) {
          if (auto s = Transform(r, options, &pairs_seen)) runs.front().push_back(std::move(*s));
        }
      } else if (type == kJoints) {
        Sample s;
        s.t = Stamp(r);
        r.String();
        const std::uint32_t names = r.Count(4);
        std::vector<std::string> name(names);
        for (std::string& nm : name) nm = r.String();
        const std::uint32_t count = r.Count(8);
        if (count != names) {
          throw CdrError(std::to_string(names) + " joint names but " + std::to_string(count) +
                         " positions");
        }
        std::vector<double> position(count);
        for (double& p : position) p = r.F64();
        if (joints.empty()) joints = name;
        for (const std::string& j : joints) {
          const auto at = std::find(name.begin(), name.end(), j);
          if (at == name.end()) {
            throw CdrError("joint \"" + j + "\" is not in this message (it has " +
                           std::to_string(names) + " joints)");
          }
          s.x.push_back(position[static_cast<std::size_t>(at - name.begin())]);
        }
        runs.front().push_back(std::move(s));
      } else if (type == kPath) {
        Stamp(r);
        r.String();
        const std::uint32_t n = r.Count(8);
        std::vector<Sample> path_run;
        for (std::uint32_t i = 0; i < n; ++i) {
          Sample s;
          s.t = Stamp(r);
          r.String();
          s.x = Point(r);
          r.SkipF64(4);
          path_run.push_back(std::move(s));
        }
        if (!runs.back().empty()) runs.emplace_back();
        runs.back() = std::move(path_run);
        runs.emplace_back();
      }
    } catch (const CdrError& e) {
      throw DataError(m.where, 0, 0, "topic " + topic + " (" + type + "): " + e.what());
    }
  }
  while (!runs.empty() && runs.back().empty()) runs.pop_back();
  if (runs.empty()) {
    std::string why = "topic " + topic + " has no samples";
    if (!options.frames.empty()) {
      std::string pairs;
      for (const std::string& p : pairs_seen) pairs += (pairs.empty() ? "" : ", ") + p;
      why += " of the transform " + options.frames[0] + "->" + options.frames[1] +
             " (its transforms: " + (pairs.empty() ? "none" : pairs) + ")";
    }
    throw DataError(path, 0, 0, why);
  }

  std::vector<Trajectory> trajectories;
  for (std::vector<Sample>& run : runs) {
    std::stable_sort(run.begin(), run.end(),
                     [](const Sample& a, const Sample& b) { return a.t < b.t; });
    // Equal stamps (a transform re-sent): the first is kept.
    run.erase(std::unique(run.begin(), run.end(),
                          [](const Sample& a, const Sample& b) { return a.t == b.t; }),
              run.end());
    std::size_t start = 0;
    for (std::size_t i = 1; i <= run.size(); ++i) {
      const bool cut =
          i == run.size() || (options.split_gap > 0 && run[i].t - run[i - 1].t > options.split_gap);
      if (!cut) continue;
      const std::size_t count = i - start;
      const int id = static_cast<int>(trajectories.size());
      if (count < 2) {
        throw DataError(path, 0, 0,
                        "topic " + topic + ": demonstration " + std::to_string(id) +
                            " (from stamp " + FormatNumber(run[start].t) + " s) has " +
                            std::to_string(count) +
                            " sample: needs >= 2 (a smaller --split-gap cuts too often?)");
      }
      const Eigen::Index m = static_cast<Eigen::Index>(run[start].x.size());
      Trajectory t;
      t.id = id;
      t.time.resize(static_cast<Eigen::Index>(count));
      t.position.resize(m, static_cast<Eigen::Index>(count));
      for (std::size_t k = 0; k < count; ++k) {
        const Sample& s = run[start + k];
        t.time(static_cast<Eigen::Index>(k)) = s.t - run[start].t;
        for (Eigen::Index d = 0; d < m; ++d) {
          if (!std::isfinite(s.x[static_cast<std::size_t>(d)])) {
            throw DataError(path, 0, 0,
                            "topic " + topic + ": the sample at stamp " + FormatNumber(s.t) +
                                " s has a value that is not finite");
          }
          t.position(d, static_cast<Eigen::Index>(k)) = s.x[static_cast<std::size_t>(d)];
        }
      }
      t.velocity = SmoothVelocities(t.position, t.time, options.smoothing_window);
      trajectories.push_back(std::move(t));
      start = i;
    }
  }
  try {
    return Demonstrations(std::move(trajectories));
  } catch (const InvalidArgument& e) {
    throw DataError(path, 0, 0, "topic " + topic + ": " + e.what());
  }
}

}  // namespace attractor::core
