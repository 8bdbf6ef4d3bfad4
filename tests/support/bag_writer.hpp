#pragma once
// ROS 2 bags written by the tests from the published formats: CDR (XCDR1, little-endian) by ROS
// 2's message layouts, rosbag2's sqlite3 storage (tables topics and messages), MCAP (magic,
// header, schemas, channels, messages in chunks uncompressed, zstd or lz4, data end, footer)
// and a bag folder with rosbag2's metadata.yaml. Written here, independently of the reader.
#include <lz4frame.h>
#include <sqlite3.h>
#include <zlib.h>
#include <zstd.h>

#include <cstdint>
#include <cstring>
#include <fstream>
#include <stdexcept>
#include <string>
#include <vector>

namespace attractor::testing {

// ---- CDR ------------------------------------------------------------------------------------

class CdrWriter {
 public:
  CdrWriter() { out_ = std::string("\x00\x01\x00\x00", 4); }
  CdrWriter& U32(std::uint32_t v) { return Put(v); }
  CdrWriter& I32(std::int32_t v) { return Put(static_cast<std::uint32_t>(v)); }
  CdrWriter& F64(double v) {
    std::uint64_t bits = 0;
    std::memcpy(&bits, &v, sizeof v);
    return Put(bits);
  }
  CdrWriter& Str(const std::string& s) {
    U32(static_cast<std::uint32_t>(s.size() + 1));
    out_ += s;
    out_ += '\0';
    return *this;
  }
  CdrWriter& Header(double stamp, const std::string& frame) {
    const auto sec = static_cast<std::int32_t>(stamp);
    I32(sec);
    U32(static_cast<std::uint32_t>((stamp - sec) * 1e9 + 0.5));
    return Str(frame);
  }
  const std::string& bytes() const { return out_; }

 private:
  template <typename T>
  CdrWriter& Put(T v) {
    while ((out_.size() - 4) % sizeof(T) != 0) out_ += '\0';
    for (std::size_t i = 0; i < sizeof(T); ++i) out_ += static_cast<char>((v >> (8 * i)) & 0xff);
    return *this;
  }
  std::string out_;
};

inline std::string PoseStamped(double t, const std::string& frame, double x, double y, double z) {
  CdrWriter w;
  w.Header(t, frame).F64(x).F64(y).F64(z).F64(0).F64(0).F64(0).F64(1);
  return w.bytes();
}

inline std::string PointStamped(double t, const std::string& frame, double x, double y, double z) {
  CdrWriter w;
  w.Header(t, frame).F64(x).F64(y).F64(z);
  return w.bytes();
}

struct Tf {
  double t;
  std::string parent, child;
  double x, y, z;
};

inline void PutTransform(CdrWriter& w, const Tf& tf) {
  w.Header(tf.t, tf.parent).Str(tf.child).F64(tf.x).F64(tf.y).F64(tf.z).F64(0).F64(0).F64(0).F64(1);
}

inline std::string TfMessage(const std::vector<Tf>& transforms) {
  CdrWriter w;
  w.U32(static_cast<std::uint32_t>(transforms.size()));
  for (const Tf& tf : transforms) PutTransform(w, tf);
  return w.bytes();
}

inline std::string JointState(double t, const std::vector<std::string>& names,
                              const std::vector<double>& positions) {
  CdrWriter w;
  w.Header(t, "");
  w.U32(static_cast<std::uint32_t>(names.size()));
  for (const std::string& n : names) w.Str(n);
  w.U32(static_cast<std::uint32_t>(positions.size()));
  for (const double p : positions) w.F64(p);
  w.U32(0);  // velocity
  w.U32(0);  // effort
  return w.bytes();
}

// ---- containers -------------------------------------------------------------------------------

struct BagMessage {
  std::string topic;
  std::string type;
  std::int64_t ns = 0;
  std::string data;
};

inline void WriteSqliteBag(const std::string& path, const std::vector<BagMessage>& messages) {
  sqlite3* db = nullptr;
  if (sqlite3_open(path.c_str(), &db) != SQLITE_OK) throw std::runtime_error("sqlite open");
  const auto exec = [db](const std::string& sql) {
    if (sqlite3_exec(db, sql.c_str(), nullptr, nullptr, nullptr) != SQLITE_OK) {
      throw std::runtime_error(std::string("sqlite: ") + sqlite3_errmsg(db));
    }
  };
  exec(
      "CREATE TABLE topics(id INTEGER PRIMARY KEY, name TEXT NOT NULL, type TEXT NOT NULL, "
      "serialization_format TEXT NOT NULL, offered_qos_profiles TEXT NOT NULL)");
  exec(
      "CREATE TABLE messages(id INTEGER PRIMARY KEY, topic_id INTEGER NOT NULL, timestamp "
      "INTEGER NOT NULL, data BLOB NOT NULL)");
  std::vector<std::string> topics;
  sqlite3_stmt* st = nullptr;
  sqlite3_prepare_v2(db, "INSERT INTO messages(topic_id, timestamp, data) VALUES (?1, ?2, ?3)", -1,
                     &st, nullptr);
  exec("BEGIN");
  for (const BagMessage& m : messages) {
    std::size_t id = 0;
    while (id < topics.size() && topics[id] != m.topic) ++id;
    if (id == topics.size()) {
      topics.push_back(m.topic);
      exec(
          "INSERT INTO topics(id, name, type, serialization_format, offered_qos_profiles) "
          "VALUES (" +
          std::to_string(id + 1) + ", '" + m.topic + "', '" + m.type + "', 'cdr', '')");
    }
    sqlite3_bind_int64(st, 1, static_cast<sqlite3_int64>(id + 1));
    sqlite3_bind_int64(st, 2, m.ns);
    sqlite3_bind_blob(st, 3, m.data.data(), static_cast<int>(m.data.size()), SQLITE_TRANSIENT);
    if (sqlite3_step(st) != SQLITE_DONE) throw std::runtime_error("sqlite insert");
    sqlite3_reset(st);
  }
  exec("COMMIT");
  sqlite3_finalize(st);
  sqlite3_close(db);
}

class McapWriter {
 public:
  static void U(std::string& out, std::uint64_t v, int bytes) {
    for (int i = 0; i < bytes; ++i) out += static_cast<char>((v >> (8 * i)) & 0xff);
  }
  static void S(std::string& out, const std::string& s) {
    U(out, s.size(), 4);
    out += s;
  }
  static void Record(std::string& out, int op, const std::string& body) {
    out += static_cast<char>(op);
    U(out, body.size(), 8);
    out += body;
  }

  // compression: "", "zstd" or "lz4"; messages_per_chunk splits them into several chunks.
  static std::string Write(const std::vector<BagMessage>& messages, const std::string& compression,
                           std::size_t messages_per_chunk = 1000) {
    std::string out("\x89MCAP0\r\n", 8);
    std::string header;
    S(header, "ros2");
    S(header, "attractor-tests");
    Record(out, 0x01, header);
    std::vector<std::string> topics;
    std::string records;
    std::size_t in_chunk = 0;
    const auto flush = [&] {
      if (records.empty()) return;
      std::string compressed = records;
      if (compression == "zstd") {
        compressed.resize(ZSTD_compressBound(records.size()));
        compressed.resize(
            ZSTD_compress(compressed.data(), compressed.size(), records.data(), records.size(), 3));
      } else if (compression == "lz4") {
        compressed.resize(LZ4F_compressFrameBound(records.size(), nullptr));
        compressed.resize(LZ4F_compressFrame(compressed.data(), compressed.size(), records.data(),
                                             records.size(), nullptr));
      }
      std::string chunk;
      U(chunk, 0, 8);
      U(chunk, 0, 8);
      U(chunk, records.size(), 8);
      U(chunk,
        crc32(crc32(0L, Z_NULL, 0), reinterpret_cast<const Bytef*>(records.data()),
              static_cast<uInt>(records.size())),
        4);
      S(chunk, compression);
      U(chunk, compressed.size(), 8);
      chunk += compressed;
      Record(out, 0x06, chunk);
      records.clear();
      in_chunk = 0;
    };
    std::uint32_t sequence = 0;
    for (const BagMessage& m : messages) {
      std::size_t id = 0;
      while (id < topics.size() && topics[id] != m.topic) ++id;
      if (id == topics.size()) {
        topics.push_back(m.topic);
        std::string schema;
        U(schema, id + 1, 2);
        S(schema, m.type);
        S(schema, "ros2msg");
        S(schema, "");  // the .msg text (not needed to decode by type)
        Record(records, 0x03, schema);
        std::string channel;
        U(channel, id + 1, 2);
        U(channel, id + 1, 2);
        S(channel, m.topic);
        S(channel, "cdr");
        U(channel, 0, 4);  // empty metadata map
        Record(records, 0x04, channel);
      }
      std::string message;
      U(message, id + 1, 2);
      U(message, sequence++, 4);
      U(message, static_cast<std::uint64_t>(m.ns), 8);
      U(message, static_cast<std::uint64_t>(m.ns), 8);
      message += m.data;
      Record(records, 0x05, message);
      if (++in_chunk >= messages_per_chunk) flush();
    }
    flush();
    std::string data_end;
    U(data_end, 0, 4);
    Record(out, 0x0F, data_end);
    std::string footer;
    U(footer, 0, 8);
    U(footer, 0, 8);
    U(footer, 0, 4);
    Record(out, 0x02, footer);
    out += std::string("\x89MCAP0\r\n", 8);
    return out;
  }
};

inline void WriteFile(const std::string& path, const std::string& bytes) {
  std::ofstream(path, std::ios::binary) << bytes;
}

// A bag folder: the storage file and rosbag2's metadata.yaml naming it.
inline void WriteMetadata(const std::string& folder, const std::string& storage,
                          const std::string& file) {
  std::ofstream(folder + "/metadata.yaml")
      << "rosbag2_bagfile_information:\n  version: 5\n  storage_identifier: " << storage
      << "\n  relative_file_paths:\n    - " << file
      << "\n  duration:\n    nanoseconds: 0\n  starting_time:\n    nanoseconds_since_epoch: 0\n"
      << "  message_count: 0\n  topics_with_message_count: []\n";
}

}  // namespace attractor::testing
