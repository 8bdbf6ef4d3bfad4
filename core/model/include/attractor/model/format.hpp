#pragma once
/// @file format.hpp
/// How numbers, vectors and matrix shapes are written in messages: one way everywhere, so that
/// the same value reads the same in every error and log line; and elapsed time.

#include <Eigen/Core>
#include <chrono>
#include <string>
#include <string_view>

namespace attractor::core {

/// Up to 12 significant digits without trailing zeros, like printf's %.12g: 0.015, 1e-09,
/// 123456.789, nan, inf (enough to show a value as it was typed).
std::string FormatNumber(double value);

/// `text` with the ASCII letters in lower case (names compared without case: CSV columns, file
/// extensions, option values).
std::string AsciiLower(std::string_view text);

/// "(1, 2.5, -3)": the entries as FormatNumber writes them.
std::string FormatVector(const Eigen::Ref<const Eigen::VectorXd>& v);

/// "3x2": rows x columns.
std::string FormatShape(Eigen::Index rows, Eigen::Index cols);

/// Checks that `text` is UTF-8 (RFC 3629: no overlong forms, no surrogates, at most U+10FFFF), as
/// Protobuf string fields and JSON documents must be.
/// @throws InvalidArgument naming `field` and the offset of the first bad byte.
void CheckUtf8(const std::string& text, const std::string& field);

/// Seconds elapsed since `start` on the steady clock.
double SecondsSince(std::chrono::steady_clock::time_point start);
/// Seconds from `start` to `end`.
double SecondsBetween(std::chrono::steady_clock::time_point start,
                      std::chrono::steady_clock::time_point end);

}  // namespace attractor::core
