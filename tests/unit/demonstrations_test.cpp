#include "attractor/model/demonstrations.hpp"

#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <rapidcheck.h>
#include <rapidcheck/gtest.h>

#include <chrono>
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <functional>
#include <sstream>
#include <string>
#include <vector>

#include "attractor/model/error.hpp"
#include "datasets.hpp"

namespace attractor::core {
namespace {

using ::testing::HasSubstr;

// A fixed rapidcheck seed unless RC_PARAMS is set: runs are repeatable (rapidcheck reads RC_PARAMS
// on first use, after static initialisation).
const bool kRapidcheckSeeded = [] {
  return setenv("RC_PARAMS", "seed=20180529 max_success=300", 0) == 0;
}();

// ---------------------------------------------------------------------------------------------
// Helpers.

Trajectory MakeTrajectory(int id, int m, int t, double offset = 0.0) {
  Trajectory trajectory;
  trajectory.id = id;
  trajectory.time = Eigen::VectorXd::LinSpaced(t, 0.0, 0.1 * (t - 1));
  trajectory.position.resize(m, t);
  trajectory.velocity.resize(m, t);
  for (int j = 0; j < t; ++j) {
    for (int i = 0; i < m; ++i) {
      trajectory.position(i, j) = offset + (i + 1) * (t - 1 - j);
      trajectory.velocity(i, j) = -(i + 1) / 0.1;
    }
  }
  return trajectory;
}

Demonstrations Parse(const std::string& text, const CsvOptions& options = {}) {
  std::istringstream in(text);
  return ParseCsv(in, "mem.csv", options);
}

// Parses `text`, expects a DataError and returns it.
DataError ParseError(const std::string& text, const CsvOptions& options = {}) {
  try {
    Parse(text, options);
  } catch (const DataError& e) {
    return e;
  }
  ADD_FAILURE() << "no DataError for:\n" << text;
  return DataError("", -1, -1, "none");
}

std::string InvalidArgumentMessage(const std::function<void()>& f) {
  try {
    f();
  } catch (const InvalidArgument& e) {
    return e.what();
  }
  ADD_FAILURE() << "no InvalidArgument";
  return "";
}

constexpr char kHeader2d[] = "demo,t,x,y,vx,vy\n";

// ---------------------------------------------------------------------------------------------
// Demonstrations construction and validation.

TEST(DemonstrationsTest, AcceptsValidTrajectoriesAndReportsSizes) {
  const Demonstrations demos({MakeTrajectory(4, 2, 5), MakeTrajectory(1, 2, 3)});
  EXPECT_EQ(demos.dim(), 2);
  EXPECT_EQ(demos.size(), 2);
  EXPECT_FALSE(demos.empty());
  EXPECT_EQ(demos.total_samples(), 8);
  EXPECT_EQ(demos.ids(), (std::vector<int>{4, 1}));
  EXPECT_EQ(demos[1].id, 1);
  EXPECT_THROW(demos[2], std::out_of_range);
}

TEST(DemonstrationsTest, DefaultIsEmpty) {
  const Demonstrations demos;
  EXPECT_TRUE(demos.empty());
  EXPECT_EQ(demos.dim(), 0);
  EXPECT_EQ(demos.total_samples(), 0);
}

TEST(DemonstrationsTest, RejectsDimensionMismatch) {
  std::vector<Trajectory> t = {MakeTrajectory(0, 2, 4), MakeTrajectory(1, 2, 4),
                               MakeTrajectory(5, 3, 4)};
  const std::string msg = InvalidArgumentMessage([&] { Demonstrations d(t); });
  EXPECT_THAT(msg, HasSubstr("trajectory 2 (id 5): dimension 3, expected 2"));
}

TEST(DemonstrationsTest, RejectsZeroDimension) {
  Trajectory t = MakeTrajectory(0, 2, 4);
  t.position.resize(0, 4);
  t.velocity.resize(0, 4);
  const std::string msg = InvalidArgumentMessage([&] { Demonstrations d({t}); });
  EXPECT_THAT(msg, HasSubstr("trajectory 0 (id 0): dimension 0: must be >= 1"));
}

TEST(DemonstrationsTest, RejectsSingleSample) {
  const std::string msg = InvalidArgumentMessage([] {
    Demonstrations d({MakeTrajectory(0, 2, 3), MakeTrajectory(7, 2, 1)});
  });
  EXPECT_THAT(msg, HasSubstr("trajectory 1 (id 7): 1 samples: must be >= 2"));
}

TEST(DemonstrationsTest, RejectsTimeSizeMismatch) {
  Trajectory t = MakeTrajectory(3, 2, 4);
  t.time.resize(3);
  t.time << 0, 1, 2;
  const std::string msg = InvalidArgumentMessage([&] { Demonstrations d({t}); });
  EXPECT_THAT(msg, HasSubstr("trajectory 0 (id 3): time has 3 entries, position has 4 columns"));
}

TEST(DemonstrationsTest, RejectsVelocitySizeMismatch) {
  Trajectory t = MakeTrajectory(3, 2, 4);
  t.velocity.resize(2, 3);
  t.velocity.setZero();
  const std::string msg = InvalidArgumentMessage([&] { Demonstrations d({t}); });
  EXPECT_THAT(msg, HasSubstr("velocity is 2 x 3, position is 2 x 4"));
}

TEST(DemonstrationsTest, RejectsNonFiniteValues) {
  Trajectory a = MakeTrajectory(0, 2, 4);
  a.position(1, 2) = std::nan("");
  EXPECT_THAT(InvalidArgumentMessage([&] { Demonstrations d({a}); }),
              HasSubstr("trajectory 0 (id 0): position(1, 2) = nan: must be finite"));
  Trajectory b = MakeTrajectory(0, 2, 4);
  b.velocity(0, 3) = INFINITY;
  EXPECT_THAT(InvalidArgumentMessage([&] { Demonstrations d({b}); }),
              HasSubstr("velocity(0, 3) = inf: must be finite"));
  Trajectory c = MakeTrajectory(0, 2, 4);
  c.time[3] = -INFINITY;
  EXPECT_THAT(InvalidArgumentMessage([&] { Demonstrations d({c}); }),
              HasSubstr("time(3) = -inf: must be finite"));
}

TEST(DemonstrationsTest, RejectsNonIncreasingTime) {
  Trajectory t = MakeTrajectory(2, 2, 4);
  t.time << 0.0, 0.5, 0.5, 1.0;
  EXPECT_THAT(InvalidArgumentMessage([&] { Demonstrations d({t}); }),
              HasSubstr("trajectory 0 (id 2): time(2) = 0.5 does not increase (time(1) = 0.5)"));
}

TEST(DemonstrationsTest, RejectsDuplicateIds) {
  EXPECT_THAT(InvalidArgumentMessage([] {
                Demonstrations d(
                    {MakeTrajectory(3, 2, 4), MakeTrajectory(1, 2, 4), MakeTrajectory(3, 2, 4)});
              }),
              HasSubstr("trajectory 2 (id 3): id 3 repeats trajectory 0"));
}

// ---------------------------------------------------------------------------------------------
// Select, Subsample, EstimateAttractor, AlignEndpoints, Flatten.

TEST(DemonstrationsTest, SelectKeepsListedOrder) {
  const Demonstrations demos(
      {MakeTrajectory(0, 2, 3), MakeTrajectory(1, 2, 4), MakeTrajectory(2, 2, 5)});
  const std::vector<int> ids = {2, 0};
  const Demonstrations selected = demos.Select(ids);
  EXPECT_EQ(selected.ids(), ids);
  EXPECT_EQ(selected[0].size(), 5);
  EXPECT_EQ(selected[1].size(), 3);
  EXPECT_EQ(selected.dim(), 2);
}

TEST(DemonstrationsTest, SelectRejectsEmptyUnknownAndRepeated) {
  const Demonstrations demos({MakeTrajectory(0, 2, 3), MakeTrajectory(1, 2, 4)});
  EXPECT_THAT(InvalidArgumentMessage([&] { demos.Select({}); }), HasSubstr("Select: ids is empty"));
  const std::vector<int> unknown = {1, 9};
  EXPECT_THAT(InvalidArgumentMessage([&] { demos.Select(unknown); }),
              HasSubstr("Select: unknown demo id 9 (ids are 0, 1)"));
  const std::vector<int> repeated = {1, 0, 1};
  EXPECT_THAT(InvalidArgumentMessage([&] { demos.Select(repeated); }),
              HasSubstr("Select: demo id 1 is listed twice"));
}

TEST(DemonstrationsTest, SubsampleKeepsEveryStepAndTheFinalSample) {
  // T = 10, step 3: 0 3 6 9 (final already on the grid) -> 4.
  // T = 11, step 3: 0 3 6 9 + 10 -> 5. T = 2, step 5: 0 + 1 -> 2.
  const Demonstrations demos(
      {MakeTrajectory(0, 2, 10), MakeTrajectory(1, 2, 11), MakeTrajectory(2, 2, 2)});
  const Demonstrations sub = demos.Subsample(3);
  ASSERT_EQ(sub.size(), 3);
  EXPECT_EQ(sub[0].size(), 4);
  EXPECT_EQ(sub[1].size(), 5);
  EXPECT_EQ(sub[2].size(), 2);
  const std::vector<int> expected = {0, 3, 6, 9, 10};
  for (int k = 0; k < 5; ++k) {
    const int j = expected[static_cast<size_t>(k)];
    EXPECT_EQ(sub[1].time[k], demos[1].time[j]) << k;
    EXPECT_EQ(sub[1].position.col(k), demos[1].position.col(j)) << k;
    EXPECT_EQ(sub[1].velocity.col(k), demos[1].velocity.col(j)) << k;
  }
  EXPECT_EQ(demos.Subsample(5)[2].size(), 2);
  EXPECT_EQ(demos.Subsample(100)[1].size(), 2);
  EXPECT_EQ(demos.Subsample(1).total_samples(), demos.total_samples());
  EXPECT_EQ(demos.Subsample(2)[0].size(), 6);  // 0 2 4 6 8 + 9.
}

TEST(DemonstrationsTest, SubsampleRejectsStepBelowOne) {
  const Demonstrations demos({MakeTrajectory(0, 2, 4)});
  EXPECT_THAT(InvalidArgumentMessage([&] { demos.Subsample(0); }),
              HasSubstr("Subsample: step = 0: must be >= 1"));
  EXPECT_THAT(InvalidArgumentMessage([&] { demos.Subsample(-2); }),
              HasSubstr("Subsample: step = -2: must be >= 1"));
}

TEST(DemonstrationsTest, EstimateAttractorIsMeanOfFinalPoints) {
  // MakeTrajectory ends at (offset, offset).
  const Demonstrations demos(
      {MakeTrajectory(0, 2, 4, 1.0), MakeTrajectory(1, 2, 6, 2.0), MakeTrajectory(2, 2, 3, 6.0)});
  const Eigen::VectorXd attractor = demos.EstimateAttractor();
  ASSERT_EQ(attractor.size(), 2);
  EXPECT_NEAR(attractor[0], 3.0, 1e-12);
  EXPECT_NEAR(attractor[1], 3.0, 1e-12);
  EXPECT_THAT(InvalidArgumentMessage([] { Demonstrations().EstimateAttractor(); }),
              HasSubstr("EstimateAttractor: no trajectories"));
}

TEST(DemonstrationsTest, AlignEndpointsTranslatesOntoTheAttractor) {
  const Demonstrations demos({MakeTrajectory(0, 2, 4, 1.0), MakeTrajectory(1, 2, 6, -2.5)});
  Eigen::VectorXd target(2);
  target << 0.1, -0.3;
  const Demonstrations aligned = demos.AlignEndpoints(target);
  for (int k = 0; k < aligned.size(); ++k) {
    const Trajectory& a = aligned[k];
    const Trajectory& d = demos[k];
    EXPECT_EQ(a.position.col(a.size() - 1), target) << k;  // Exactly.
    const Eigen::VectorXd shift = target - d.position.col(d.size() - 1);
    for (int j = 0; j < a.size(); ++j) {
      EXPECT_TRUE(a.position.col(j).isApprox(d.position.col(j) + shift, 1e-12)) << k << "," << j;
    }
    EXPECT_EQ(a.velocity, d.velocity);
    EXPECT_EQ(a.time, d.time);
  }
  EXPECT_TRUE(aligned.EstimateAttractor().isApprox(target, 1e-15));
}

TEST(DemonstrationsTest, AlignEndpointsRejectsWrongSizeAndNonFinite) {
  const Demonstrations demos({MakeTrajectory(0, 2, 4)});
  EXPECT_THAT(InvalidArgumentMessage([&] { demos.AlignEndpoints(Eigen::VectorXd::Zero(3)); }),
              HasSubstr("AlignEndpoints: attractor has size 3, expected dim() = 2"));
  Eigen::VectorXd bad(2);
  bad << 0.0, std::nan("");
  EXPECT_THAT(InvalidArgumentMessage([&] { demos.AlignEndpoints(bad); }),
              HasSubstr("AlignEndpoints: attractor(1) = nan: must be finite"));
}

TEST(DemonstrationsTest, FlattenConcatenatesInOrder) {
  const Demonstrations demos({MakeTrajectory(7, 2, 3, 1.0), MakeTrajectory(2, 2, 2, 5.0)});
  const PointSet points = Flatten(demos);
  ASSERT_EQ(points.size(), 5);
  ASSERT_EQ(points.dim(), 2);
  EXPECT_EQ(points.demo, (std::vector<int>{7, 7, 7, 2, 2}));
  EXPECT_EQ(points.sample, (std::vector<int>{0, 1, 2, 0, 1}));
  EXPECT_EQ(points.position.col(3), demos[1].position.col(0));
  EXPECT_EQ(points.velocity.col(2), demos[0].velocity.col(2));
  EXPECT_EQ(points.velocity.rows(), 2);
  EXPECT_EQ(Flatten(Demonstrations()).size(), 0);
}

// ---------------------------------------------------------------------------------------------
// DeriveVelocities.

TEST(DeriveVelocitiesTest, ExactForQuadraticInsideOnUnevenSteps) {
  // p(t) = (3 t^2 - 2 t + 1, -t^2 + 4), derivative (6 t - 2, -2 t).
  Eigen::VectorXd time(7);
  time << 0.0, 0.1, 0.35, 0.4, 0.9, 1.0, 1.7;
  Eigen::MatrixXd position(2, 7);
  for (int j = 0; j < 7; ++j) {
    const double t = time[j];
    position(0, j) = 3 * t * t - 2 * t + 1;
    position(1, j) = -t * t + 4;
  }
  const Eigen::MatrixXd velocity = DeriveVelocities(position, time);
  ASSERT_EQ(velocity.rows(), 2);
  ASSERT_EQ(velocity.cols(), 7);
  for (int j = 1; j < 6; ++j) {
    EXPECT_NEAR(velocity(0, j), 6 * time[j] - 2, 1e-12) << j;
    EXPECT_NEAR(velocity(1, j), -2 * time[j], 1e-12) << j;
  }
  // Ends: one-sided first differences.
  EXPECT_NEAR(velocity(0, 0), (position(0, 1) - position(0, 0)) / 0.1, 1e-12);
  EXPECT_NEAR(velocity(1, 6), (position(1, 6) - position(1, 5)) / 0.7, 1e-12);
}

TEST(DeriveVelocitiesTest, TwoSamplesGiveTheSlope) {
  Eigen::VectorXd time(2);
  time << 1.0, 1.5;
  Eigen::MatrixXd position(1, 2);
  position << 2.0, 3.0;
  const Eigen::MatrixXd velocity = DeriveVelocities(position, time);
  EXPECT_DOUBLE_EQ(velocity(0, 0), 2.0);
  EXPECT_DOUBLE_EQ(velocity(0, 1), 2.0);
}

TEST(DeriveVelocitiesTest, RejectsBadInput) {
  Eigen::MatrixXd position = Eigen::MatrixXd::Zero(2, 3);
  Eigen::VectorXd time(2);
  time << 0, 1;
  EXPECT_THAT(InvalidArgumentMessage([&] { DeriveVelocities(position, time); }),
              HasSubstr("time has 2 entries, position has 3 columns"));
  EXPECT_THAT(InvalidArgumentMessage(
                  [&] { DeriveVelocities(Eigen::MatrixXd::Zero(2, 1), Eigen::VectorXd::Zero(1)); }),
              HasSubstr("1 samples: must be >= 2"));
  Eigen::VectorXd flat(3);
  flat << 0, 1, 1;
  EXPECT_THAT(InvalidArgumentMessage([&] { DeriveVelocities(position, flat); }),
              HasSubstr("time(2) = 1 does not increase (time(1) = 1)"));
}

// ---------------------------------------------------------------------------------------------
// CSV: round trips and format tolerance.

TEST(CsvTest, ParsesVelocityColumnsAndGroups) {
  const Demonstrations demos = Parse(std::string(kHeader2d) +
                                     "3,0,1,2,0.5,-0.5\n"
                                     "3,0.1,1.5,2.5,1e-3,2E2\n"
                                     "3,0.2,-1,+2,0,0\n"
                                     "0,0,10,20,1,1\n"
                                     "0,1,11,21,1,1\n");
  ASSERT_EQ(demos.size(), 2);
  EXPECT_EQ(demos.dim(), 2);
  EXPECT_EQ(demos.ids(), (std::vector<int>{3, 0}));
  const Trajectory& a = demos[0];
  ASSERT_EQ(a.size(), 3);
  EXPECT_EQ(a.time, (Eigen::VectorXd(3) << 0, 0.1, 0.2).finished());
  EXPECT_EQ(a.position, (Eigen::MatrixXd(2, 3) << 1, 1.5, -1, 2, 2.5, 2).finished());
  EXPECT_EQ(a.velocity, (Eigen::MatrixXd(2, 3) << 0.5, 1e-3, 0, -0.5, 200, 0).finished());
  EXPECT_EQ(demos[1].position(1, 1), 21.0);
}

TEST(CsvTest, RoundTripThroughAFile) {
  const Demonstrations original({MakeTrajectory(0, 3, 5, 0.25), MakeTrajectory(4, 3, 7, -1.5)});
  const std::string path = ::testing::TempDir() + "/demonstrations_test_round_trip.csv";
  {
    std::ofstream out(path);
    out << "demo,t,x,y,z,vx,vy,vz\n";
    out.precision(17);
    for (const Trajectory& t : original.trajectories()) {
      for (int j = 0; j < t.size(); ++j) {
        out << t.id << ',' << t.time[j];
        for (int i = 0; i < 3; ++i) out << ',' << t.position(i, j);
        for (int i = 0; i < 3; ++i) out << ',' << t.velocity(i, j);
        out << '\n';
      }
    }
  }
  const Demonstrations loaded = LoadCsv(path);
  std::filesystem::remove(path);
  ASSERT_EQ(loaded.size(), 2);
  EXPECT_EQ(loaded.dim(), 3);
  for (int k = 0; k < 2; ++k) {
    EXPECT_EQ(loaded[k].id, original[k].id);
    EXPECT_EQ(loaded[k].time, original[k].time);
    EXPECT_EQ(loaded[k].position, original[k].position);
    EXPECT_EQ(loaded[k].velocity, original[k].velocity);
  }
}

TEST(CsvTest, ToleratesCrlfSpacesBomAndTrailingNewlines) {
  const Demonstrations demos = Parse(
      "\xEF\xBB\xBF demo , t ,x, y ,vx,vy\r\n"
      " 1 , 0 , 1 , 2 , 3 , 4 \r\n"
      "1,\t0.5,5,6,7,8\r\n"
      "\r\n"
      "\n");
  ASSERT_EQ(demos.size(), 1);
  EXPECT_EQ(demos[0].id, 1);
  EXPECT_EQ(demos[0].position, (Eigen::MatrixXd(2, 2) << 1, 5, 2, 6).finished());
  EXPECT_EQ(demos[0].velocity, (Eigen::MatrixXd(2, 2) << 3, 7, 4, 8).finished());
  // No final newline at all.
  EXPECT_EQ(Parse("demo,t,x\n0,0,1\n0,1,2").total_samples(), 2);
}

TEST(CsvTest, PositionsOnlyDeriveVelocities) {
  // Header demo,t,x,y: no velocity columns, M = 2; x = t^2, y = 3 t.
  std::string text = "demo,t,x,y\n";
  const std::vector<double> times = {0.0, 0.5, 0.75, 1.5, 2.0};
  for (const double t : times) {
    text +=
        "0," + std::to_string(t) + "," + std::to_string(t * t) + "," + std::to_string(3 * t) + "\n";
  }
  const Demonstrations demos = Parse(text);
  ASSERT_EQ(demos.dim(), 2);
  const Trajectory& d = demos[0];
  for (int j = 1; j + 1 < d.size(); ++j) {
    EXPECT_NEAR(d.velocity(0, j), 2 * times[static_cast<size_t>(j)], 1e-9) << j;
    EXPECT_NEAR(d.velocity(1, j), 3.0, 1e-9) << j;
  }
  EXPECT_EQ(d.velocity, DeriveVelocities(d.position, d.time));
}

TEST(CsvTest, InfersDimensionFromHeader) {
  // demo,t,x,vx: M = 1 with velocity.
  EXPECT_EQ(Parse("demo,t,x,vx\n0,0,1,9\n0,1,2,9\n")[0].velocity(0, 0), 9.0);
  // demo,t,a,b,c,va,vb,vc: M = 3 with velocity.
  EXPECT_EQ(Parse("demo,t,a,b,c,va,vb,vc\n0,0,1,2,3,4,5,6\n0,1,1,2,3,4,5,6\n").dim(), 3);
  // No velocity columns: positions only.
  EXPECT_EQ(Parse("demo,t,x,y,z\n0,0,1,2,3\n0,1,1,2,3\n").dim(), 3);
}

TEST(CsvTest, MatchesVelocitiesToPositionsByNameInAnyOrder) {
  // Velocities in the other order: still vx of x and vy of y.
  const Demonstrations swapped = Parse("demo,t,x,y,vy,vx\n0,0,1,2,3,4\n0,1,1,2,3,4\n");
  ASSERT_EQ(swapped.dim(), 2);
  EXPECT_EQ(swapped[0].position.col(0), Eigen::Vector2d(1.0, 2.0));
  EXPECT_EQ(swapped[0].velocity.col(0), Eigen::Vector2d(4.0, 3.0));
  // px,py with vx,vy.
  const Demonstrations pv = Parse("demo,t,px,py,vx,vy\n0,0,1,2,3,4\n0,1,1,2,3,4\n");
  ASSERT_EQ(pv.dim(), 2);
  EXPECT_EQ(pv[0].velocity.col(1), Eigen::Vector2d(3.0, 4.0));
  // Interleaved: x,vx,y,vy.
  const Demonstrations mixed = Parse("demo,t,x,vx,y,vy\n0,0,1,2,3,4\n0,1,1,2,3,4\n");
  ASSERT_EQ(mixed.dim(), 2);
  EXPECT_EQ(mixed[0].position.col(0), Eigen::Vector2d(1.0, 3.0));
  EXPECT_EQ(mixed[0].velocity.col(0), Eigen::Vector2d(2.0, 4.0));
}

TEST(CsvTest, MatchesTheCommonVelocityNamesWithoutRegardToCase) {
  // Each header has velocities (3, 4) for positions (1, 2), whatever their names' form.
  for (const std::string header :
       {"demo,t,x,y,dx,dy", "demo,t,x,y,xdot,ydot", "demo,t,x,y,x_dot,y_dot",
        "demo,t,x,y,vel_x,vel_y", "demo,t,x,y,x_vel,y_vel", "demo,t,X,Y,VX,VY", "demo,t,x,y,Vx,Vy",
        "demo,t,pos_x,pos_y,vel_x,vel_y", "demo,t,px,py,v_x,v_y", "demo,t,q1,q2,dq1,dq2",
        "demo,t,x,y,velocity_x,velocity_y", "demo,t,x,y,d_x,d_y"}) {
    const Demonstrations d = Parse(header + "\n0,0,1,2,3,4\n0,1,1,2,3,4\n");
    ASSERT_EQ(d.dim(), 2) << header;
    EXPECT_EQ(d[0].position.col(0), Eigen::Vector2d(1.0, 2.0)) << header;
    EXPECT_EQ(d[0].velocity.col(0), Eigen::Vector2d(3.0, 4.0)) << header;
  }
  // In the other order too.
  const Demonstrations swapped = Parse("demo,t,x,y,dy,dx\n0,0,1,2,3,4\n0,1,1,2,3,4\n");
  EXPECT_EQ(swapped[0].velocity.col(0), Eigen::Vector2d(4.0, 3.0));
  // A name that merely starts with d is a position ("depth" is not the velocity of "epth").
  EXPECT_EQ(Parse("demo,t,x,depth\n0,0,1,2\n0,1,1,2\n").dim(), 2);
}

TEST(CsvErrorTest, UnmatchedColumnsAreRefusedWithTheExpectedLayout) {
  const auto refused = [](const std::string& header, const std::string& problem) {
    const DataError e = ParseError(header + "\n0,0,1,2,3\n0,1,1,2,3\n");
    EXPECT_EQ(e.line(), 1) << header;
    EXPECT_THAT(e.what(), HasSubstr(problem)) << header;
    EXPECT_THAT(e.what(), HasSubstr("e.g. demo,t,x,y,vx,vy or demo,t,px,py,vx,vy")) << header;
  };
  refused("demo,t,x,y,vx", "position column 'y' has no velocity column 'vy'");
  refused("demo,t,x,y,vz", "column 'vz' looks like a velocity, but no column 'z'");
  refused("demo,t,px,vpx,vx", "position column 'px' has two velocity columns, 'vpx' and 'vx'");
  refused("demo,t,x,vx,vvx", "column 'vvx' is the velocity of 'vx', itself a velocity column");
  // The other velocity forms, which M = 4 positions would otherwise have swallowed.
  refused("demo,t,x,y,dx", "position column 'y' has no velocity column 'vy'");
  refused("demo,t,x,y,dz", "column 'dz' looks like a velocity, but no column 'z'");
  refused("demo,t,x,y,z_dot", "column 'z_dot' looks like a velocity, but no column 'z'");
  refused("demo,t,x,y,vel_z", "column 'vel_z' looks like a velocity, but no column 'z'");
  refused("demo,t,x,dx,vx", "position column 'x' has two velocity columns, 'dx' and 'vx'");
}

TEST(CsvErrorTest, NamesThatDifferOnlyInCaseRepeatAColumn) {
  const DataError e = ParseError("demo,t,x,X\n0,0,1,2\n0,1,1,2\n");
  EXPECT_EQ(e.column(), 4);
  EXPECT_THAT(e.what(),
              HasSubstr("header column 'X' repeats column 3 (names are matched without case)"));
}

// ---------------------------------------------------------------------------------------------
// CSV: every error path names file, line and column.

TEST(CsvErrorTest, NonNumberNamesLineColumnAndName) {
  std::string text = kHeader2d;
  for (int i = 0; i < 15; ++i) text += "0," + std::to_string(i) + ",1,2,3,4\n";
  text += "0,15,1,abc,3,4\n";  // Line 17.
  const DataError e = ParseError(text);
  EXPECT_EQ(e.file(), "mem.csv");
  EXPECT_EQ(e.line(), 17);
  EXPECT_EQ(e.column(), 4);
  EXPECT_THAT(e.what(), HasSubstr("mem.csv:17:4:"));
  EXPECT_THAT(e.what(), HasSubstr("line 17, column 4 (y): 'abc' is not a number"));
}

TEST(CsvErrorTest, TrailingGarbageAndEmptyFieldsAreNotNumbers) {
  const DataError a = ParseError(std::string(kHeader2d) + "0,0,1.5x,2,3,4\n0,1,1,2,3,4\n");
  EXPECT_EQ(a.column(), 3);
  EXPECT_THAT(a.what(), HasSubstr("column 3 (x): '1.5x' is not a number"));
  const DataError b = ParseError(std::string(kHeader2d) + "0,0,1,2,,4\n0,1,1,2,3,4\n");
  EXPECT_THAT(b.what(), HasSubstr("line 2, column 5 (vx): empty field is not a number"));
  const DataError c = ParseError(std::string(kHeader2d) + "0,0,1,2,3,4\n0,1,1,2 3,3,4\n");
  EXPECT_THAT(c.what(), HasSubstr("line 3, column 4 (y): '2 3' is not a number"));
}

TEST(CsvErrorTest, NonFiniteAndOutOfRange) {
  const DataError a = ParseError(std::string(kHeader2d) + "0,0,1,2,3,4\n0,1,nan,2,3,4\n");
  EXPECT_EQ(a.line(), 3);
  EXPECT_EQ(a.column(), 3);
  EXPECT_THAT(a.what(), HasSubstr("column 3 (x): value nan is not finite"));
  const DataError b = ParseError(std::string(kHeader2d) + "0,0,1,2,3,-inf\n0,1,1,2,3,4\n");
  EXPECT_THAT(b.what(), HasSubstr("line 2, column 6 (vy): value -inf is not finite"));
  const DataError c = ParseError(std::string(kHeader2d) + "0,0,1,2,3,4\n0,1e999,1,2,3,4\n");
  EXPECT_THAT(c.what(), HasSubstr("line 3, column 2 (t): '1e999' is out of range"));
}

TEST(CsvErrorTest, RaggedRows) {
  const DataError shorter = ParseError(std::string(kHeader2d) + "0,0,1,2,3,4\n0,1,1,2,3\n");
  EXPECT_EQ(shorter.line(), 3);
  EXPECT_EQ(shorter.column(), 6);
  EXPECT_THAT(shorter.what(), HasSubstr("line 3: row has 5 fields, header has 6"));
  const DataError longer = ParseError(std::string(kHeader2d) + "0,0,1,2,3,4,5\n0,1,1,2,3,4\n");
  EXPECT_EQ(longer.column(), 7);
  EXPECT_THAT(longer.what(), HasSubstr("line 2: row has 7 fields, header has 6"));
}

TEST(CsvErrorTest, BlankLineBeforeMoreData) {
  const DataError e = ParseError(std::string(kHeader2d) + "0,0,1,2,3,4\n\n0,1,1,2,3,4\n");
  EXPECT_EQ(e.line(), 3);
  EXPECT_THAT(e.what(), HasSubstr("line 3: empty row before more data: expected 6 fields"));
}

TEST(CsvErrorTest, BadDemoIds) {
  const DataError negative = ParseError(std::string(kHeader2d) + "-1,0,1,2,3,4\n-1,1,1,2,3,4\n");
  EXPECT_EQ(negative.column(), 1);
  EXPECT_THAT(negative.what(),
              HasSubstr("line 2, column 1 (demo): '-1' is not a non-negative integer"));
  const DataError fraction = ParseError(std::string(kHeader2d) + "1.5,0,1,2,3,4\n");
  EXPECT_THAT(fraction.what(), HasSubstr("'1.5' is not a non-negative integer"));
  const DataError huge = ParseError(std::string(kHeader2d) + "99999999999,0,1,2,3,4\n");
  EXPECT_THAT(huge.what(), HasSubstr("'99999999999' is out of range for a demo id"));
}

TEST(CsvErrorTest, SingleSampleDemo) {
  const DataError middle = ParseError(std::string(kHeader2d) +
                                      "1,0,1,2,3,4\n1,1,1,2,3,4\n"
                                      "3,0,1,2,3,4\n"
                                      "4,0,1,2,3,4\n4,1,1,2,3,4\n");
  EXPECT_EQ(middle.line(), 4);
  EXPECT_EQ(middle.column(), 1);
  EXPECT_THAT(middle.what(), HasSubstr("demo 3 has a single sample: needs >= 2"));
  const DataError last =
      ParseError(std::string(kHeader2d) + "0,0,1,2,3,4\n0,1,1,2,3,4\n3,0,1,2,3,4\n");
  EXPECT_EQ(last.line(), 4);
  EXPECT_THAT(last.what(), HasSubstr("demo 3 has a single sample: needs >= 2"));
}

TEST(CsvErrorTest, EqualTimesAreRefusedWithBothRows) {
  const DataError equal =
      ParseError(std::string(kHeader2d) + "0,0,1,2,3,4\n0,0.5,1,2,3,4\n0,0.5,1,2,3,4\n");
  EXPECT_EQ(equal.line(), 4);
  EXPECT_EQ(equal.column(), 2);
  EXPECT_THAT(equal.what(),
              HasSubstr("line 4, column 2 (t): t = 0.5 repeats line 3 in demo 0: times must "
                        "differ within a demo"));
  // Also when the rows are apart and out of order.
  const DataError apart = ParseError("time,demo,x\n0.5,1,1\n0,1,2\n9,2,1\n8,2,1\n0.5,1,3\n");
  EXPECT_EQ(apart.line(), 6);
  EXPECT_EQ(apart.column(), 1);
  EXPECT_THAT(apart.what(), HasSubstr("(time): time = 0.5 repeats line 2 in demo 1"));
}

TEST(CsvTest, RowsAreGroupedByDemoAndSortedByTime) {
  // Two demos interleaved by time, one of them in reversed time order.
  const Demonstrations d = Parse(
      "demo,t,x,y\n"
      "0,0,0,0\n1,2,9,9\n0,1,1,1\n1,1,8,8\n0,2,2,2\n1,0,7,7\n");
  ASSERT_EQ(d.size(), 2u);
  EXPECT_EQ(d.trajectories()[0].id, 0);
  EXPECT_EQ(d.trajectories()[1].id, 1);
  EXPECT_EQ(d.trajectories()[0].time, Eigen::Vector3d(0, 1, 2));
  EXPECT_EQ(d.trajectories()[1].time, Eigen::Vector3d(0, 1, 2));
  EXPECT_EQ(d.trajectories()[1].position.row(0), Eigen::RowVector3d(7, 8, 9));
  EXPECT_EQ(d.trajectories()[0].position.row(1), Eigen::RowVector3d(0, 1, 2));
}

TEST(CsvErrorTest, EmptyAndHeaderOnly) {
  const DataError empty = ParseError("");
  EXPECT_EQ(empty.line(), 1);
  EXPECT_THAT(empty.what(), HasSubstr("file is empty"));
  EXPECT_THAT(ParseError("# a comment\n# another\n").what(), HasSubstr("file is only comments"));
  EXPECT_THAT(ParseError("\n\n").what(), HasSubstr("line 1: header line is empty"));
  const DataError header_only = ParseError(kHeader2d);
  EXPECT_EQ(header_only.line(), 2);
  EXPECT_THAT(header_only.what(), HasSubstr("no data rows after the header"));
  EXPECT_THAT(ParseError("demo,t,x,y,vx,vy").what(), HasSubstr("no data rows after the header"));
  EXPECT_THAT(ParseError("demo,t,x\r\n\r\n").what(), HasSubstr("no data rows after the header"));
}

TEST(CsvErrorTest, HeaderNeedsATimeColumnAndAPosition) {
  const DataError no_time = ParseError("demo,x,y\n0,0,1\n0,1,1\n");
  EXPECT_EQ(no_time.line(), 1);
  EXPECT_EQ(no_time.column(), 1);
  EXPECT_THAT(no_time.what(),
              HasSubstr("has no time column: expected a column named t, time or timestamp"));
  const DataError two_times = ParseError("t,x,time\n0,1,0\n1,1,1\n");
  EXPECT_EQ(two_times.column(), 3);
  EXPECT_THAT(two_times.what(),
              HasSubstr("header has two time columns, 't' (column 1) and 'time'"));
  const DataError no_position = ParseError("demo,t\n0,0\n0,1\n");
  EXPECT_EQ(no_position.column(), 3);
  EXPECT_THAT(no_position.what(), HasSubstr("expected at least one position column"));
  // Numbers where the header should be.
  const DataError numbers = ParseError("0,0,1,2,3,4\n");
  EXPECT_EQ(numbers.column(), 1);
  EXPECT_THAT(numbers.what(), HasSubstr("header column is '0', a number: the first line must be "
                                        "a header naming the columns"));
}

TEST(CsvTest, TimeAndDemoColumnsGoAnywhereUnderTheirNames) {
  const std::string rows = "0,0,1,2\n0,1,2,3\n0,2,3,4\n";
  const Demonstrations a = Parse("demo,t,x,y\n" + rows);
  for (const std::string& header : {std::string("demo,time,x,y"), std::string("demo,timestamp,x,y"),
                                    std::string("Demo,T,x,y")}) {
    const Demonstrations b = Parse(header + "\n" + rows);
    EXPECT_EQ(b.trajectories()[0].time, a.trajectories()[0].time) << header;
    EXPECT_EQ(b.trajectories()[0].position, a.trajectories()[0].position) << header;
  }
  // t first, demo last.
  const Demonstrations c = Parse("t,x,y,demo\n0,1,2,0\n1,2,3,0\n2,3,4,0\n");
  EXPECT_EQ(c.trajectories()[0].position, a.trajectories()[0].position);
  EXPECT_EQ(c.trajectories()[0].time, a.trajectories()[0].time);
  // No demo column: one demonstration, id 0.
  const Demonstrations one = Parse("t,x,y\n0,1,2\n1,2,3\n2,3,4\n");
  ASSERT_EQ(one.size(), 1u);
  EXPECT_EQ(one.trajectories()[0].id, 0);
  EXPECT_EQ(one.trajectories()[0].position, a.trajectories()[0].position);
  // Velocities matched by name with the time column first.
  const Demonstrations v = Parse("time,x,vx\n0,1,5\n1,2,6\n");
  EXPECT_EQ(v.trajectories()[0].velocity, Eigen::RowVector2d(5, 6));
}

TEST(CsvTest, SeparatorsAreDetectedAndCommentsSkipped) {
  const Demonstrations a = Parse("demo,t,x,y\n0,0,1,2\n0,1,2,3\n");
  for (const std::string& text :
       {std::string("demo\tt\tx\ty\n0\t0\t1\t2\n0\t1\t2\t3\n"),
        std::string("demo;t;x;y\n0;0;1;2\n0;1;2;3\n"),
        std::string("demo t  x y\n0 0 1   2\n 0\t1 2 3 \n"),
        std::string("# recorded on r2\n# units: m\ndemo,t,x,y\n0,0,1,2\n  # a pause\n0,1,2,3\n")}) {
    const Demonstrations b = Parse(text);
    EXPECT_EQ(b.trajectories()[0].position, a.trajectories()[0].position) << text;
    EXPECT_EQ(b.trajectories()[0].time, a.trajectories()[0].time) << text;
  }
  // A row with another separator than the header's is a ragged row, said with the separator.
  const DataError mixed = ParseError("demo;t;x\n0,0,1\n");
  EXPECT_EQ(mixed.line(), 2);
  EXPECT_THAT(mixed.what(),
              HasSubstr("row has 1 fields, header has 3 (fields separated by semicolons)"));
  // Line numbers count the comments.
  const DataError late = ParseError("# c\ndemo,t,x\n0,0,1\n0,1,nan\n");
  EXPECT_EQ(late.line(), 4);
  EXPECT_EQ(late.column(), 3);
}

TEST(CsvErrorTest, HeaderNamesMustBeNonEmptyAndDistinct) {
  const DataError empty = ParseError("demo,t,x,,vx\n");
  EXPECT_EQ(empty.column(), 4);
  EXPECT_THAT(empty.what(), HasSubstr("column 4: header column name is empty"));
  const DataError repeated = ParseError("demo,t,x,y,x\n");
  EXPECT_EQ(repeated.column(), 5);
  EXPECT_THAT(repeated.what(), HasSubstr("header column 'x' repeats column 3"));
}

TEST(CsvErrorTest, QuotesAndEscapesOffendingBytes) {
  const DataError e = ParseError(std::string(kHeader2d) + "0,0,\x01\xff,2,3,4\n");
  EXPECT_THAT(e.what(), HasSubstr("'\\x01\\xff' is not a number"));
  const DataError longer =
      ParseError(std::string(kHeader2d) + "0,0," + std::string(100, 'z') + ",2,3,4\n");
  EXPECT_THAT(longer.what(), HasSubstr("'" + std::string(40, 'z') + "...' is not a number"));
}

TEST(CsvErrorTest, DerivedVelocityOverflow) {
  const DataError e = ParseError("demo,t,x\n0,0,-1e308\n0,1e-300,1e308\n");
  EXPECT_EQ(e.line(), 2);
  EXPECT_THAT(e.what(), HasSubstr("demo 0: velocity derived at sample 0 is not finite"));
}

TEST(CsvErrorTest, TooLarge) {
  CsvOptions options;
  options.max_bytes = 20;
  const DataError e = ParseError(std::string(kHeader2d) + "0,0,1,2,3,4\n0,1,1,2,3,4\n", options);
  EXPECT_EQ(e.line(), 0);
  EXPECT_THAT(e.what(), HasSubstr("larger than CsvOptions.max_bytes = 20"));

  const std::string path = ::testing::TempDir() + "/demonstrations_test_large.csv";
  {
    std::ofstream out(path);
    out << kHeader2d << "0,0,1,2,3,4\n0,1,1,2,3,4\n";
  }
  try {
    LoadCsv(path, options);
    ADD_FAILURE() << "no DataError";
  } catch (const DataError& error) {
    EXPECT_EQ(error.file(), path);
    EXPECT_THAT(error.what(), HasSubstr("larger than CsvOptions.max_bytes = 20"));
  }
  std::filesystem::remove(path);
}

TEST(CsvErrorTest, RejectsBadOptions) {
  CsvOptions options;
  options.max_bytes = 0;
  EXPECT_THAT(InvalidArgumentMessage([&] { Parse("demo,t,x\n0,0,1\n0,1,1\n", options); }),
              HasSubstr("CsvOptions.max_bytes = 0: must be > 0"));
}

TEST(CsvErrorTest, CannotOpen) {
  const std::string missing = ::testing::TempDir() + "/demonstrations_test_no_such_file.csv";
  try {
    LoadCsv(missing);
    ADD_FAILURE() << "no DataError";
  } catch (const DataError& e) {
    EXPECT_EQ(e.file(), missing);
    EXPECT_THAT(e.what(), HasSubstr(missing + ": cannot open file"));  // file-level: no line:column
    EXPECT_EQ(e.line(), 0);
  }
  try {
    LoadCsv(::testing::TempDir());
    ADD_FAILURE() << "no DataError";
  } catch (const DataError& e) {
    EXPECT_THAT(e.what(), HasSubstr("cannot open file: it is a directory"));
  }
}

// Whatever the bytes, ParseCsv either returns valid demonstrations or throws DataError.
void CheckParsesOrDataError(const std::string& text) {
  std::istringstream in(text);
  try {
    const Demonstrations demos = ParseCsv(in, "fuzz.csv");
    RC_ASSERT(!demos.empty());
    RC_ASSERT(demos.dim() >= 1);
  } catch (const DataError& e) {
    RC_ASSERT(e.file() == std::string("fuzz.csv"));
    RC_ASSERT(e.line() >= 1);
    RC_ASSERT(e.column() >= 1);
  }
}

RC_GTEST_PROP(CsvFuzzTest, ArbitraryBytesParseOrThrowDataError, (const std::string& text)) {
  CheckParsesOrDataError(text);
}

RC_GTEST_PROP(CsvFuzzTest, CsvLikeTextParsesOrThrowsDataError, ()) {
  // Text made of CSV-ish tokens after a valid or nearly valid header, so the parser gets past the
  // header and exercises the row, number, grouping and time checks.
  static const std::vector<std::string> kTokens = {
      "0", "1", "2", "9",  "-",  "+",    ".", "e",  "E", "5e-324", "1e308", "nan",  "inf",
      ",", ",", ",", "\n", "\n", "\r\n", " ", "\t", "x", "0.5",    "-0.25", "\xff", ""};
  static const std::vector<std::string> kHeaders = {
      "demo,t,x,y,vx,vy\n", "demo,t,x\n", "demo,t,x,y\n", "demo,t,x,vx\n", "demo,t\n", ""};
  const std::string header = *rc::gen::elementOf(kHeaders);
  const std::vector<std::string> tokens =
      *rc::gen::container<std::vector<std::string>>(rc::gen::elementOf(kTokens));
  std::string text = header;
  for (const std::string& token : tokens) text += token;
  CheckParsesOrDataError(text);
}

RC_GTEST_PROP(CsvFuzzTest, WellFormedRowsParse, ()) {
  // Random valid files: ParseCsv must accept them and return what was written.
  const int demos = *rc::gen::inRange(1, 5);
  std::string text = "demo,t,x,y\n";
  std::vector<int> sizes;
  for (int d = 0; d < demos; ++d) {
    const int t = *rc::gen::inRange(2, 20);
    sizes.push_back(t);
    for (int j = 0; j < t; ++j) {
      const int x = *rc::gen::inRange(-1000, 1000);
      text += std::to_string(d) + "," + std::to_string(j) + "e-2," + std::to_string(x) + ",0\n";
    }
  }
  std::istringstream in(text);
  const Demonstrations parsed = ParseCsv(in, "gen.csv");
  RC_ASSERT(parsed.size() == demos);
  for (int d = 0; d < demos; ++d) RC_ASSERT(parsed[d].size() == sizes[static_cast<size_t>(d)]);
}

// ---------------------------------------------------------------------------------------------
// ParseIndexList.

TEST(ParseIndexListTest, ParsesIdsAndRanges) {
  EXPECT_EQ(ParseIndexList("0,1,2"), (std::vector<int>{0, 1, 2}));
  EXPECT_EQ(ParseIndexList("0-3,5"), (std::vector<int>{0, 1, 2, 3, 5}));
  EXPECT_EQ(ParseIndexList(" 4 , 2 - 3 ,7 "), (std::vector<int>{4, 2, 3, 7}));
  EXPECT_EQ(ParseIndexList("6-6"), (std::vector<int>{6}));
}

TEST(ParseIndexListTest, RejectsMalformedTokens) {
  EXPECT_THAT(InvalidArgumentMessage([] { ParseIndexList(""); }),
              HasSubstr("demo list '' is empty"));
  EXPECT_THAT(InvalidArgumentMessage([] { ParseIndexList("  "); }), HasSubstr("is empty"));
  EXPECT_THAT(InvalidArgumentMessage([] { ParseIndexList("a"); }),
              HasSubstr("entry 1: 'a' is not a non-negative integer or a range a-b"));
  EXPECT_THAT(InvalidArgumentMessage([] { ParseIndexList("0,3-1"); }),
              HasSubstr("entry 2: range '3-1' decreases (3 > 1)"));
  EXPECT_THAT(InvalidArgumentMessage([] { ParseIndexList("-1"); }),
              HasSubstr("'-1' is not a non-negative integer"));
  EXPECT_THAT(InvalidArgumentMessage([] { ParseIndexList("1,,2"); }),
              HasSubstr("demo list '1,,2', entry 2 is empty"));
  EXPECT_THAT(InvalidArgumentMessage([] { ParseIndexList("1,2,"); }),
              HasSubstr("entry 3 is empty"));
  EXPECT_THAT(InvalidArgumentMessage([] { ParseIndexList("1-2-3"); }),
              HasSubstr("'1-2-3' is not a non-negative integer"));
  EXPECT_THAT(InvalidArgumentMessage([] { ParseIndexList("1.5"); }),
              HasSubstr("'1.5' is not a non-negative integer"));
  EXPECT_THAT(InvalidArgumentMessage([] { ParseIndexList("3000000000"); }),
              HasSubstr("'3000000000' is out of range"));
  EXPECT_THAT(InvalidArgumentMessage([] { ParseIndexList("0-2000000000"); }),
              HasSubstr("makes the list longer than"));
}

// ---------------------------------------------------------------------------------------------
// The shared datasets.

TEST(DatasetTest, LoadsLasaAngle) {
  ATTRACTOR_REQUIRE_DATASET(path, "lasa/Angle.csv");
  const auto start = std::chrono::steady_clock::now();
  const Demonstrations demos = LoadCsv(path);
  const double seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  RecordProperty("load_seconds", std::to_string(seconds));
  ASSERT_EQ(demos.size(), 7);
  EXPECT_EQ(demos.dim(), 2);
  EXPECT_EQ(demos.total_samples(), 7000);
  EXPECT_EQ(demos.ids(), (std::vector<int>{0, 1, 2, 3, 4, 5, 6}));
  for (const Trajectory& t : demos.trajectories()) {
    EXPECT_EQ(t.size(), 1000) << t.id;
    EXPECT_EQ(t.position.col(t.size() - 1), Eigen::Vector2d::Zero()) << t.id;
    EXPECT_EQ(t.velocity.col(t.size() - 1), Eigen::Vector2d::Zero()) << t.id;
    EXPECT_EQ(t.time[0], 0.0) << t.id;
  }
  EXPECT_TRUE(demos.EstimateAttractor().isZero(0.0));
  EXPECT_EQ(demos.Subsample(2)[0].size(), 501);  // 0, 2, ..., 998 and 999.
}

TEST(DatasetTest, LoadsPcgmmOpposing) {
  ATTRACTOR_REQUIRE_DATASET(path, "pcgmm-2d/2D_opposing.csv");
  const Demonstrations demos = LoadCsv(path);
  ASSERT_EQ(demos.size(), 8);
  EXPECT_EQ(demos.dim(), 2);
  const std::vector<int> sizes = {190, 174, 168, 161, 129, 116, 101, 90};
  for (int k = 0; k < 8; ++k) EXPECT_EQ(demos[k].size(), sizes[static_cast<size_t>(k)]) << k;
  // Two targets: demos 0-3 end near (-1.05, 3.27), demos 4-7 near (1.44, -2.65).
  const std::vector<int> first = ParseIndexList("0-3");
  const Eigen::VectorXd a = demos.Select(first).EstimateAttractor();
  EXPECT_NEAR(a[0], -1.05, 0.4);
  EXPECT_NEAR(a[1], 3.27, 0.4);
  const std::vector<int> second = ParseIndexList("4-7");
  const Eigen::VectorXd b = demos.Select(second).EstimateAttractor();
  EXPECT_NEAR(b[0], 1.44, 0.4);
  EXPECT_NEAR(b[1], -2.65, 0.4);
}

}  // namespace
}  // namespace attractor::core
