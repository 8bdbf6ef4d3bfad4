#pragma once
// The message of an expected exception, for tests that check what a rejection says.
#include <gtest/gtest.h>

#include <exception>
#include <string>

namespace attractor::testing {

/// The message of the `Exception` that fn() throws. Adds a test failure (and returns "") when fn
/// throws another type or nothing.
template <typename Exception, typename Fn>
std::string MessageOf(Fn&& fn) {
  try {
    fn();
  } catch (const Exception& e) {
    return e.what();
  } catch (const std::exception& e) {
    ADD_FAILURE() << "another exception type: " << e.what();
    return {};
  }
  ADD_FAILURE() << "nothing thrown";
  return {};
}

}  // namespace attractor::testing
