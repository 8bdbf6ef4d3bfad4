#pragma once
/// @file names.hpp
/// The names of the domain, checked and shown the same way everywhere (the daemon, the
/// clients, the wire conversions): skills, robot and requester ids, and batch labels; and the
/// project's one wall clock.

#include <cstdint>
#include <string>
#include <string_view>

namespace attractor::core {

/// Skill names: 1..64 characters from [A-Za-z0-9_.-].
/// @throws InvalidArgument "<field> = "<value>": must be ..." naming `field`.
void ValidateSkillName(std::string_view skill, std::string_view field = "skill");
/// Robot / requester / daemon ids: 1..128 printable ASCII characters (no spaces).
/// @throws InvalidArgument naming `field`.
void ValidateId(std::string_view id, std::string_view field);

/// A name as logs and messages show it: names longer than 128 bytes (never valid) are cut, with
/// their length, so that a hostile name cannot flood a log.
std::string ShownName(std::string_view name);

/// A name as an answer echoes it: unchanged up to 1024 bytes (every valid name and far more),
/// else cut, so that an answer to a hostile name is not as large as the name.
std::string EchoName(std::string_view name);

/// "skill robot/epoch/sequence" of a batch or an ack, for logs and messages (names as ShownName).
std::string BatchLabel(std::string_view skill, std::string_view robot, std::uint64_t epoch,
                       std::uint64_t sequence);

/// The system clock now, in milliseconds since 1970-01-01T00:00:00Z.
std::int64_t UnixMillisNow();

}  // namespace attractor::core
