#include "attractor/core/gaussian.hpp"

#include <gtest/gtest.h>

namespace attractor::core {
namespace {

TEST(GaussianTest, LogSumExpBasic) {
  Eigen::VectorXd v(2);
  v << 1e6, 1e6;
  EXPECT_NEAR(LogSumExp(v), 1e6 + std::log(2.0), 1e-9);
}

}  // namespace
}  // namespace attractor::core
