#include "attractor/model/names.hpp"

#include <cctype>
#include <chrono>

#include "attractor/model/error.hpp"

namespace attractor::core {

std::int64_t UnixMillisNow() {
  return std::chrono::duration_cast<std::chrono::milliseconds>(
             std::chrono::system_clock::now().time_since_epoch())
      .count();
}

void ValidateSkillName(std::string_view skill, std::string_view field) {
  const std::string shown = std::string(field) + " = \"" + std::string(skill.substr(0, 80)) +
                            (skill.size() > 80 ? "..." : "") + "\"";
  ATTRACTOR_THROW_UNLESS(
      !skill.empty() && skill.size() <= 64,
      shown + ": must have 1..64 characters (has " + std::to_string(skill.size()) + ")");
  for (const char ch : skill) {
    const bool ok =
        std::isalnum(static_cast<unsigned char>(ch)) != 0 || ch == '_' || ch == '.' || ch == '-';
    ATTRACTOR_THROW_UNLESS(ok, shown + ": must use only the characters [A-Za-z0-9_.-]");
  }
}

void ValidateId(std::string_view id, std::string_view field) {
  const std::string shown = std::string(field) + " = \"" + std::string(id.substr(0, 80)) +
                            (id.size() > 80 ? "..." : "") + "\"";
  ATTRACTOR_THROW_UNLESS(
      !id.empty() && id.size() <= 128,
      shown + ": must have 1..128 characters (has " + std::to_string(id.size()) + ")");
  for (const char ch : id) {
    ATTRACTOR_THROW_UNLESS(ch > ' ' && ch < 127,
                           shown + ": must use only printable ASCII characters without spaces");
  }
}

std::string ShownName(std::string_view name) {
  constexpr std::size_t kShown = 128;  // the longest valid id
  if (name.size() <= kShown) return std::string(name);
  return std::string(name.substr(0, kShown)) + "...(" + std::to_string(name.size()) + " bytes)";
}

std::string EchoName(std::string_view name) {
  constexpr std::size_t kEchoed = 1024;
  return std::string(name.substr(0, kEchoed));
}

std::string BatchLabel(std::string_view skill, std::string_view robot, std::uint64_t epoch,
                       std::uint64_t sequence) {
  return ShownName(skill) + " " + ShownName(robot) + "/" + std::to_string(epoch) + "/" +
         std::to_string(sequence);
}

}  // namespace attractor::core
