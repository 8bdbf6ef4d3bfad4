#pragma once
/// @file cli_checks.hpp
/// Checks of command-line values for the programs' CLI11 options, with messages that say the
/// rule in the user's terms ("--eps: -1 must be a number > 0"). CLI11's own PositiveNumber and
/// NonNegativeNumber print the largest double in full (a 300-digit bound).
#include <CLI/CLI.hpp>
#include <cmath>
#include <string>

namespace attractor::client {

namespace cli_checks_internal {
inline CLI::Validator NumberCheck(bool allow_zero) {
  const char* rule = allow_zero ? "a number >= 0" : "a number > 0";
  return CLI::Validator(
      [allow_zero, rule](std::string& text) -> std::string {
        double value = 0.0;
        std::size_t used = 0;
        try {
          value = std::stod(text, &used);
        } catch (const std::exception&) {
          used = 0;
        }
        const bool ok = used == text.size() && used > 0 && std::isfinite(value) &&
                        (allow_zero ? value >= 0.0 : value > 0.0);
        return ok ? std::string() : "\"" + text + "\" must be " + rule;
      },
      allow_zero ? "NUMBER >= 0" : "NUMBER > 0");
}
}  // namespace cli_checks_internal

/// A finite number > 0.
inline CLI::Validator Positive() { return cli_checks_internal::NumberCheck(false); }
/// A finite number >= 0.
inline CLI::Validator NonNegative() { return cli_checks_internal::NumberCheck(true); }

}  // namespace attractor::client
