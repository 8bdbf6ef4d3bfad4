#pragma once
// Reading CDR (XCDR1) as ROS 2 serializes its messages: a 4-byte encapsulation header (0x00,
// 0x00 big-endian or 0x00, 0x01 little-endian, then two option bytes), then the fields, each
// primitive aligned to its size (at most 8) from the end of the header; strings as a uint32
// length that counts the terminating NUL, then the bytes; sequences as a uint32 count, then the
// elements.
#include <cstdint>
#include <cstring>
#include <string>
#include <string_view>

#include "attractor/model/error.hpp"

namespace attractor::core::bag {

// What a decoding failure says: "<what> at byte <offset>: <problem>" is added by the caller.
class CdrError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

class CdrReader {
 public:
  explicit CdrReader(std::string_view data) : data_(data) {
    if (data_.size() < 4) {
      throw CdrError("the message has " + std::to_string(data_.size()) +
                     " bytes: shorter than the 4-byte CDR encapsulation header");
    }
    if (data_[0] != 0 || (data_[1] != 0 && data_[1] != 1)) {
      throw CdrError("encapsulation kind " + std::to_string(static_cast<unsigned char>(data_[0])) +
                     "," + std::to_string(static_cast<unsigned char>(data_[1])) +
                     ": expected plain CDR (0,0 big-endian or 0,1 little-endian)");
    }
    little_ = data_[1] == 1;
    pos_ = 4;
  }

  std::size_t offset() const { return pos_; }

  std::uint32_t U32() { return Read<std::uint32_t>(); }
  std::int32_t I32() { return static_cast<std::int32_t>(Read<std::uint32_t>()); }
  double F64() {
    const std::uint64_t bits = Read<std::uint64_t>();
    double v = 0;
    std::memcpy(&v, &bits, sizeof v);
    return v;
  }

  std::string String() {
    const std::uint32_t n = U32();
    if (n == 0) return "";  // some writers send 0 for an empty string
    Need(n, "a string of " + std::to_string(n) + " bytes");
    std::string s(data_.substr(pos_, n - 1));
    pos_ += n;
    return s;
  }

  // A sequence's element count, checked against the bytes left (each element at least
  // `min_bytes`).
  std::uint32_t Count(std::size_t min_bytes) {
    const std::uint32_t n = U32();
    if (min_bytes > 0 && static_cast<std::uint64_t>(n) * min_bytes > data_.size() - pos_) {
      throw CdrError("a sequence of " + std::to_string(n) + " elements at byte " +
                     std::to_string(pos_) + " does not fit in the " +
                     std::to_string(data_.size() - pos_) + " bytes left");
    }
    return n;
  }

  void SkipF64(std::size_t n) {
    for (std::size_t i = 0; i < n; ++i) F64();
  }

 private:
  void Need(std::size_t n, const std::string& what) const {
    if (n > data_.size() - pos_) {
      throw CdrError(what + " at byte " + std::to_string(pos_) + " runs past the end (" +
                     std::to_string(data_.size()) + " bytes)");
    }
  }

  template <typename T>
  T Read() {
    const std::size_t align = sizeof(T);
    pos_ = 4 + ((pos_ - 4 + align - 1) / align) * align;
    Need(sizeof(T), "a " + std::to_string(8 * sizeof(T)) + "-bit field");
    T v = 0;
    for (std::size_t i = 0; i < sizeof(T); ++i) {
      const auto byte = static_cast<T>(static_cast<unsigned char>(data_[pos_ + i]));
      v |= little_ ? static_cast<T>(byte << (8 * i))
                   : static_cast<T>(byte << (8 * (sizeof(T) - 1 - i)));
    }
    pos_ += sizeof(T);
    return v;
  }

  std::string_view data_;
  std::size_t pos_ = 0;
  bool little_ = true;
};

}  // namespace attractor::core::bag
