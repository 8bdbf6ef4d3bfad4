#pragma once
/// @file sequence.hpp
/// Views between idlc's C sequences / strings and C++ containers, without copies, and owned
/// sequences for messages that free what they hold.
///
/// For WRITING: BorrowSequence / BorrowString make message fields that point into caller-owned
/// memory (_release = false), valid while that memory lives and unchanged; dds_write only reads
/// them. Never pass such a message to dds_sample_free. OwnedSequence / CopySequence allocate
/// with dds_alloc (_release = true): for a Message<T> (convert.hpp), which frees them.
/// For READING: AsSpan views a received sample's sequence (owned by its Sample<T>).

#include <dds/dds.h>

#include <algorithm>
#include <new>
#include <span>
#include <string>
#include <string_view>
#include <type_traits>

namespace attractor::dds {

/// Element type of an idlc sequence struct (dds_sequence_double -> double).
template <typename Seq>
using SequenceElement = std::remove_pointer_t<decltype(Seq::_buffer)>;

/// A sequence of Seq's type over `values` (not copied, not owned).
template <typename Seq>
Seq BorrowSequence(std::span<const SequenceElement<Seq>> values) {
  Seq seq{};
  seq._maximum = static_cast<decltype(seq._maximum)>(values.size());
  seq._length = seq._maximum;
  seq._buffer = const_cast<SequenceElement<Seq>*>(values.data());
  seq._release = false;
  return seq;
}

/// A sequence of `n` zero-filled elements allocated with dds_alloc, owned by the message it is
/// stored in (freed by dds_sample_free). Throws std::bad_alloc.
template <typename Seq>
Seq OwnedSequence(std::size_t n) {
  Seq seq{};
  using Element = SequenceElement<Seq>;
  if (n > 0) {
    seq._buffer = static_cast<Element*>(dds_alloc(n * sizeof(Element)));
    if (seq._buffer == nullptr) throw std::bad_alloc();
  }
  seq._maximum = static_cast<decltype(seq._maximum)>(n);
  seq._length = seq._maximum;
  seq._release = true;
  return seq;
}

/// OwnedSequence holding a copy of `values` (plain elements: numbers, octets).
template <typename Seq>
Seq CopySequence(std::span<const SequenceElement<Seq>> values) {
  Seq seq = OwnedSequence<Seq>(values.size());
  std::copy(values.begin(), values.end(), seq._buffer);
  return seq;
}

/// A read-only view of a sequence's elements.
template <typename Seq>
std::span<const SequenceElement<Seq>> AsSpan(const Seq& seq) {
  return {seq._buffer, seq._length};
}

/// A char* field value over `s` (not copied, not owned). dds_write only reads it.
inline char* BorrowString(const std::string& s) { return const_cast<char*>(s.c_str()); }

/// A received string field as a view; "" for a null pointer.
inline std::string_view AsStringView(const char* s) {
  return s == nullptr ? std::string_view() : s;
}

}  // namespace attractor::dds
