#include "attractor/client/batch_ids.hpp"

#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <exception>

#include "attractor/dds/security.hpp"
#include "attractor/model/error.hpp"

namespace attractor::client {
namespace {

std::string HostName() {
  char host[256] = {};
  if (gethostname(host, sizeof(host) - 1) != 0 || host[0] == '\0') return "unknown";
  std::string h(host);
  std::replace_if(
      h.begin(), h.end(), [](char c) { return c <= ' ' || c > '~'; }, '_');
  return h.substr(0, 64);
}

std::uint64_t ParseUnsigned(const std::string& text, const std::string& what) {
  ATTRACTOR_THROW_UNLESS(
      !text.empty() && text.size() <= 20 &&
          std::all_of(text.begin(), text.end(), [](char c) { return c >= '0' && c <= '9'; }),
      what + ": must be an unsigned integer");
  try {
    return std::stoull(text);
  } catch (const std::exception&) {
    throw core::InvalidArgument(what + ": must be an unsigned integer below 2^64");
  }
}

}  // namespace

std::uint64_t EpochOfLabel(std::string_view text) {
  std::uint64_t h = 14695981039346656037ULL;
  for (const char c : text) {
    h ^= static_cast<unsigned char>(c);
    h *= 1099511628211ULL;
  }
  return (h >> 2) | (std::uint64_t{1} << 62);
}

std::string DefaultRobotName(std::string_view program) {
  const dds::SecurityProfile profile = dds::ReadSecurityProfile();
  return profile.secured && !profile.name.empty() ? profile.name
                                                  : std::string(program) + "-" + HostName();
}

core::BatchId MakeBatchId(const std::optional<std::string>& text, const std::string& robot,
                          bool robot_given, std::string_view field) {
  const auto now_ns = std::chrono::duration_cast<std::chrono::nanoseconds>(
                          std::chrono::system_clock::now().time_since_epoch())
                          .count();
  core::BatchId id{robot, static_cast<std::uint64_t>(now_ns), 1};
  if (!text) return id;
  const std::string& t = *text;
  const std::string shown =
      std::string(field) + " = \"" +
      (t.size() > 72 ? t.substr(0, 64) + "...\" (" + std::to_string(t.size()) + " characters)"
                     : t + "\"");
  ATTRACTOR_THROW_UNLESS(!t.empty(), shown +
                                         ": is empty; give TEXT (e.g. b45), a number, or "
                                         "ROBOT/EPOCH/SEQUENCE, or leave " +
                                         std::string(field) + " out for a new batch");
  const std::size_t last = t.rfind('/');
  if (last == std::string::npos) {
    if (t.find_first_not_of("0123456789") == std::string::npos) {
      id.epoch = 0;
      id.sequence = ParseUnsigned(t, shown + " (a sequence number)");
      return id;
    }
    const bool label_ok =
        t.size() <= 64 && t.find_first_not_of(
                              "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz"
                              "0123456789_.:-") == std::string::npos;
    ATTRACTOR_THROW_UNLESS(label_ok, shown +
                                         ": must be 1..64 characters of A-Z a-z 0-9 _ . : - "
                                         "(e.g. b45), a number, or ROBOT/EPOCH/SEQUENCE");
    id.epoch = EpochOfLabel(t);
    id.sequence = 1;
    return id;
  }
  const std::size_t middle = last == 0 ? std::string::npos : t.rfind('/', last - 1);
  ATTRACTOR_THROW_UNLESS(middle != std::string::npos && middle > 0,
                         shown + ": must be TEXT (e.g. b45), a number, or ROBOT/EPOCH/SEQUENCE");
  const std::string named = t.substr(0, middle);
  ATTRACTOR_THROW_UNLESS(
      !robot_given || robot == named,
      shown + ": its robot \"" + named + "\" differs from the robot \"" + robot + "\" given");
  id.robot = named;
  id.epoch = ParseUnsigned(t.substr(middle + 1, last - middle - 1), shown + " (the epoch)");
  id.sequence = ParseUnsigned(t.substr(last + 1), shown + " (the sequence number)");
  return id;
}

}  // namespace attractor::client
