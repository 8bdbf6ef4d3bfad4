#include "attractor/core/plot.hpp"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <Eigen/Eigenvalues>
#include <cmath>
#include <cstdint>
#include <filesystem>
#include <fstream>
#include <functional>
#include <iterator>
#include <string>
#include <vector>

#include "attractor/core/error.hpp"
#include "attractor/core/metrics.hpp"
#include "plot_internal.hpp"

namespace attractor::core {
namespace {

using ::testing::HasSubstr;
namespace fs = std::filesystem;

std::string ErrorOf(const std::function<void()>& f) {
  try {
    f();
  } catch (const InvalidArgument& e) {
    return e.what();
  }
  return "(no exception)";
}

// Images land in the build tree (kept, so that a person can look at them).
std::string OutPath(const std::string& name) {
  const fs::path dir = fs::path(ATTRACTOR_BINARY_DIR) / "plot_test_output";
  fs::create_directories(dir);
  return (dir / name).string();
}

Eigen::Vector2d Target2d() { return {1.0, -0.5}; }

// A = -I + w J with J skew: sym(A) = -I, so the QLF condition holds with margin 1 for any w.
Eigen::MatrixXd Spiral(double w, int dim) {
  Eigen::MatrixXd a = -Eigen::MatrixXd::Identity(dim, dim);
  a(0, 1) = w;
  a(1, 0) = -w;
  return a;
}

// K = 2, M = 2: one component turning anticlockwise near the first mean, one clockwise near the
// second, so the streamlines curve differently on each side.
LpvDs Model2d() {
  LpvDsParameters p;
  p.attractor = Target2d();
  p.mixture.priors = Eigen::Vector2d(0.45, 0.55);
  p.mixture.means = {Eigen::Vector2d(-4.0, 3.0), Eigen::Vector2d(-1.0, 0.5)};
  Eigen::Matrix2d c0;
  c0 << 2.0, 0.9, 0.9, 1.0;
  Eigen::Matrix2d c1;
  c1 << 0.8, -0.3, -0.3, 0.5;
  p.mixture.covariances = {c0, c1};
  p.a = {Spiral(-1.5, 2), Spiral(0.8, 2)};
  for (const Eigen::MatrixXd& a : p.a) p.b.push_back(-a * p.attractor);
  p.p = Eigen::MatrixXd::Identity(2, 2);
  return LpvDs(p);
}

// M = 3: the 2-D spiral in x1-x2 and a decay in x3, with some coupling.
LpvDs Model3d() {
  LpvDsParameters p;
  p.attractor = Eigen::Vector3d(0.5, -1.0, 2.0);
  p.mixture.priors = Eigen::Vector2d(0.5, 0.5);
  p.mixture.means = {Eigen::Vector3d(-3.0, 2.0, 4.0), Eigen::Vector3d(-0.5, 0.0, 2.5)};
  Eigen::Matrix3d c0;
  c0 << 1.5, 0.4, 0.2, 0.4, 1.0, 0.1, 0.2, 0.1, 0.8;
  p.mixture.covariances = {c0, 0.4 * Eigen::Matrix3d::Identity()};
  Eigen::MatrixXd a0 = Spiral(-1.2, 3);
  a0(0, 2) = 0.7;
  a0(2, 0) = -0.7;
  p.a = {a0, Spiral(0.6, 3)};
  for (const Eigen::MatrixXd& a : p.a) p.b.push_back(-a * p.attractor);
  p.p = Eigen::MatrixXd::Identity(3, 3);
  return LpvDs(p);
}

// Demonstrations that the model itself would produce: simulated from a few starts, every 10th
// state kept, with their exact velocities.
Demonstrations DemosOf(const LpvDs& model, const std::vector<Eigen::VectorXd>& starts) {
  std::vector<Trajectory> trajectories;
  SimulationOptions sim;
  sim.dt = 0.01;
  sim.tolerance = 1e-3;
  int id = 0;
  for (const Eigen::VectorXd& x0 : starts) {
    const Reproduction r = Simulate(model, x0, sim);
    const int keep = static_cast<int>(r.path.cols() + 9) / 10;
    Trajectory t;
    t.id = id++;
    t.time.resize(keep);
    t.position.resize(model.dim(), keep);
    for (int i = 0; i < keep; ++i) {
      const int c = std::min<int>(10 * i, static_cast<int>(r.path.cols()) - 1);
      t.time(i) = i * 10 * sim.dt;
      t.position.col(i) = r.path.col(c);
    }
    t.velocity = model.EvaluateAll(t.position);
    trajectories.push_back(std::move(t));
  }
  return Demonstrations(std::move(trajectories));
}

Demonstrations Demos2d(const LpvDs& model) {
  return DemosOf(
      model, {Eigen::Vector2d(-6.0, 4.0), Eigen::Vector2d(-5.0, 5.5), Eigen::Vector2d(-3.0, 5.0)});
}

std::string ReadPrefix(const std::string& path, size_t n) {
  std::ifstream in(path, std::ios::binary);
  std::string s(n, '\0');
  in.read(s.data(), static_cast<std::streamsize>(n));
  s.resize(static_cast<size_t>(in.gcount()));
  return s;
}

int Red(std::uint32_t px) { return static_cast<int>((px >> 16) & 0xff); }
int Green(std::uint32_t px) { return static_cast<int>((px >> 8) & 0xff); }
int Blue(std::uint32_t px) { return static_cast<int>(px & 0xff); }
bool IsWhite(std::uint32_t px) { return Red(px) > 250 && Green(px) > 250 && Blue(px) > 250; }
bool IsDark(std::uint32_t px) { return Red(px) < 70 && Green(px) < 70 && Blue(px) < 70; }
int Chroma(std::uint32_t px) {
  return std::max({Red(px), Green(px), Blue(px)}) - std::min({Red(px), Green(px), Blue(px)});
}

// Counts the pixels around (x, y), within radius r, that satisfy pred.
int CountNear(const internal::PngImage& img, const Eigen::Vector2d& at, int r,
              const std::function<bool(std::uint32_t)>& pred) {
  int count = 0;
  const int cx = static_cast<int>(std::lround(at.x()));
  const int cy = static_cast<int>(std::lround(at.y()));
  for (int y = std::max(0, cy - r); y <= std::min(img.height - 1, cy + r); ++y) {
    for (int x = std::max(0, cx - r); x <= std::min(img.width - 1, cx + r); ++x) {
      if (pred(img.At(x, y))) ++count;
    }
  }
  return count;
}

TEST(PlotTest, PngOfA2dModelWithDemonstrations) {
  const LpvDs model = Model2d();
  const Demonstrations demos = Demos2d(model);
  PlotOptions options;
  options.title = "synthetic spiral, O1";
  options.subtitle = "hand-built";
  const std::string path = OutPath("model2d_demos.png");
  fs::remove(path);
  PlotModel(model, &demos, options, path);
  ASSERT_TRUE(fs::exists(path));
  EXPECT_EQ(ReadPrefix(path, 8), std::string("\x89PNG\r\n\x1a\n", 8));
  EXPECT_FALSE(fs::exists(path + ".tmp"));

  const internal::PlotLayout layout = internal::ComputePlotLayout(model, &demos, options);
  const internal::PngImage img = internal::ReadPng(path);
  EXPECT_EQ(img.width, layout.width);
  EXPECT_EQ(img.height, layout.height);
  // One panel plus the colour bar band; a title and a legend band around a square panel.
  EXPECT_GT(img.width, options.panel_size);
  EXPECT_GT(img.height, options.panel_size);
  ASSERT_EQ(layout.panels.size(), 1u);
  const internal::PlotPanel& p = layout.panels[0];
  EXPECT_NEAR(p.side, options.panel_size - 96.0, 1e-9);

  // The data box holds every demonstration sample and every mean.
  for (const Trajectory& t : demos.trajectories()) {
    for (int i = 0; i < t.size(); ++i) {
      const Eigen::Vector2d d = p.ToDevice(t.position.col(i));
      EXPECT_GE(d.x(), p.left);
      EXPECT_LE(d.x(), p.left + p.side);
      EXPECT_GE(d.y(), p.top);
      EXPECT_LE(d.y(), p.top + p.side);
    }
  }
  // The attractor is a black star.
  const Eigen::Vector2d star = p.ToDevice(Target2d());
  EXPECT_GE(CountNear(img, star, 2, IsDark), 20);
  // Reproductions are red: some strongly red pixels around each demonstration's first point.
  for (const Trajectory& t : demos.trajectories()) {
    const Eigen::Vector2d start = p.ToDevice(t.position.col(0));
    EXPECT_GE(CountNear(img, start, 3,
                        [](std::uint32_t px) {
                          return Red(px) > 170 && Green(px) < 90 && Blue(px) < 90;
                        }),
              5)
        << "no red near the start of demo " << t.id;
  }
}

TEST(PlotTest, PngWithoutDemonstrationsDrawsEllipsesAndStreamlines) {
  const LpvDs model = Model2d();
  PlotOptions options;
  options.show_speed = false;  // white background: every non-white pixel was drawn
  const std::string path = OutPath("model2d_nodemos.png");
  PlotModel(model, nullptr, options, path);
  const internal::PngImage img = internal::ReadPng(path);
  const internal::PlotLayout layout = internal::ComputePlotLayout(model, nullptr, options);
  EXPECT_EQ(img.width, options.panel_size);  // no colour bar band
  EXPECT_EQ(img.height, layout.height);
  const internal::PlotPanel& p = layout.panels[0];

  // Inside the plot area, streamlines cover a fair share and white still dominates.
  int drawn = 0;
  int total = 0;
  for (int y = static_cast<int>(p.top) + 2; y < static_cast<int>(p.top + p.side) - 2; ++y) {
    for (int x = static_cast<int>(p.left) + 2; x < static_cast<int>(p.left + p.side) - 2; ++x) {
      ++total;
      if (!IsWhite(img.At(x, y))) ++drawn;
    }
  }
  const double fraction = static_cast<double>(drawn) / total;
  EXPECT_GT(fraction, 0.05);
  EXPECT_LT(fraction, 0.6);

  // Each ellipse's 2-sigma boundary, at the end of its major axis, is drawn in colour (the
  // streamlines are grey, so chroma can only come from the ellipses here).
  const Mixture& mix = model.parameters().mixture;
  for (int k = 0; k < mix.size(); ++k) {
    const Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> eig(
        mix.covariances[static_cast<size_t>(k)]);
    const Eigen::Vector2d tip =
        mix.means[static_cast<size_t>(k)] +
        options.sigma * std::sqrt(eig.eigenvalues()(1)) * eig.eigenvectors().col(1);
    EXPECT_GE(CountNear(img, p.ToDevice(tip), 2, [](std::uint32_t px) { return Chroma(px) > 60; }),
              3)
        << "component " << k;
  }
  // Far from every ellipse (a plot corner region away from the means), nothing is coloured.
  EXPECT_EQ(CountNear(img, {p.left + p.side - 12.0, p.top + p.side - 12.0}, 6,
                      [](std::uint32_t px) { return Chroma(px) > 60; }),
            0);
}

TEST(PlotTest, SvgOutput) {
  const LpvDs model = Model2d();
  const Demonstrations demos = Demos2d(model);
  for (const Demonstrations* d : {static_cast<const Demonstrations*>(nullptr), &demos}) {
    const std::string path = OutPath(d == nullptr ? "model2d_nodemos.svg" : "model2d_demos.svg");
    fs::remove(path);
    PlotModel(model, d, PlotOptions{}, path);
    ASSERT_TRUE(fs::exists(path));
    EXPECT_EQ(ReadPrefix(path, 5), "<?xml");
    std::ifstream in(path);
    const std::string text((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
    EXPECT_THAT(text, HasSubstr("<svg"));
    EXPECT_THAT(text, HasSubstr("</svg>"));
    EXPECT_GT(fs::file_size(path), 20000u);  // streamlines, ellipses, text: not an empty page
  }
}

TEST(PlotTest, UppercaseExtensionAccepted) {
  const std::string path = OutPath("model2d_upper.PNG");
  PlotOptions options;
  options.panel_size = 300;
  PlotModel(Model2d(), nullptr, options, path);
  EXPECT_EQ(internal::ReadPng(path).width, 300 + 92);
}

TEST(PlotTest, ThreeDimensionalModelHasThreePanels) {
  const LpvDs model = Model3d();
  const Demonstrations demos =
      DemosOf(model, {Eigen::Vector3d(-4.0, 3.0, 5.0), Eigen::Vector3d(-2.0, 3.5, 3.0)});
  PlotOptions options;
  options.title = "synthetic 3-D";
  const std::string path = OutPath("model3d_demos.png");
  PlotModel(model, &demos, options, path);
  const internal::PngImage img = internal::ReadPng(path);
  const internal::PlotLayout layout = internal::ComputePlotLayout(model, &demos, options);
  ASSERT_EQ(layout.panels.size(), 3u);
  EXPECT_EQ(img.width, layout.width);
  EXPECT_EQ(img.height, layout.height);
  EXPECT_GT(img.width, 2 * img.height);
  const int planes[3][2] = {{0, 1}, {0, 2}, {1, 2}};
  const Eigen::Vector3d target = model.parameters().attractor;
  for (size_t i = 0; i < 3; ++i) {
    const internal::PlotPanel& p = layout.panels[i];
    EXPECT_EQ(p.dim_x, planes[i][0]);
    EXPECT_EQ(p.dim_y, planes[i][1]);
    EXPECT_GE(p.left, i * options.panel_size);  // side by side, no overlap
    EXPECT_LE(p.left + p.side, (i + 1) * options.panel_size);
    const Eigen::Vector2d star = p.ToDevice({target(p.dim_x), target(p.dim_y)});
    EXPECT_GE(CountNear(img, star, 2, IsDark), 20) << "panel " << i;
  }
  PlotModel(model, nullptr, options, OutPath("model3d.svg"));
  EXPECT_EQ(ReadPrefix(OutPath("model3d.svg"), 5), "<?xml");
}

TEST(PlotTest, StreamlinesFollowTheFieldAndStayInTheBox) {
  const LpvDs model = Model2d();
  const Eigen::Vector2d lo(-8.0, -4.0);
  const double span = 12.0;
  const auto f = [&model](const Eigen::Vector2d& x) -> Eigen::Vector2d {
    return model.Evaluate(Eigen::VectorXd(x));
  };
  const auto lines = internal::ComputeStreamlines(f, lo, span, Target2d(), 1.0);
  EXPECT_GE(lines.size(), 20u);
  int segments = 0;
  for (const auto& line : lines) {
    ASSERT_GE(line.size(), 2u);
    double length = 0.0;
    for (size_t i = 0; i + 1 < line.size(); ++i) {
      for (const Eigen::Vector2d& q : {line[i], line[i + 1]}) {
        EXPECT_GE(q.x(), lo.x() - 1e-9);
        EXPECT_LE(q.x(), lo.x() + span + 1e-9);
        EXPECT_GE(q.y(), lo.y() - 1e-9);
        EXPECT_LE(q.y(), lo.y() + span + 1e-9);
      }
      const Eigen::Vector2d d = line[i + 1] - line[i];
      length += d.norm();
      if (d.norm() < 1e-12) continue;
      const Eigen::Vector2d v = f(0.5 * (line[i] + line[i + 1]));
      EXPECT_GT(d.dot(v) / (d.norm() * v.norm()), 0.95) << "segment against the field";
      ++segments;
    }
    EXPECT_GE(length, 0.1 * span - 1e-9);
  }
  EXPECT_GT(segments, 1000);
  // Evenly spaced: a denser setting gives more lines.
  EXPECT_GT(internal::ComputeStreamlines(f, lo, span, Target2d(), 2.0).size(), lines.size());
}

TEST(PlotTest, RejectsOneDimensionalModel) {
  LpvDsParameters p;
  p.attractor = Eigen::VectorXd::Constant(1, 0.5);
  p.mixture.priors = Eigen::VectorXd::Ones(1);
  p.mixture.means = {Eigen::VectorXd::Zero(1)};
  p.mixture.covariances = {Eigen::MatrixXd::Identity(1, 1)};
  p.a = {-Eigen::MatrixXd::Identity(1, 1)};
  p.b = {Eigen::VectorXd::Constant(1, 0.5)};
  p.p = Eigen::MatrixXd::Identity(1, 1);
  const LpvDs model(p);
  const std::string path = OutPath("never1d.png");
  fs::remove(path);
  EXPECT_THAT(ErrorOf([&] { PlotModel(model, nullptr, PlotOptions{}, path); }),
              HasSubstr("plot: model dimension M = 1: only 2-D and 3-D models can be plotted"));
  EXPECT_FALSE(fs::exists(path));
}

TEST(PlotTest, RejectsFourDimensionalModel) {
  LpvDsParameters p;
  p.attractor = Eigen::VectorXd::Zero(4);
  p.mixture.priors = Eigen::VectorXd::Ones(1);
  p.mixture.means = {Eigen::VectorXd::Ones(4)};
  p.mixture.covariances = {Eigen::MatrixXd::Identity(4, 4)};
  p.a = {-Eigen::MatrixXd::Identity(4, 4)};
  p.b = {Eigen::VectorXd::Zero(4)};
  p.p = Eigen::MatrixXd::Identity(4, 4);
  EXPECT_THAT(ErrorOf([&] { PlotModel(LpvDs(p), nullptr, PlotOptions{}, OutPath("never4d.png")); }),
              HasSubstr("model dimension M = 4"));
}

TEST(PlotTest, RejectsBadExtension) {
  const LpvDs model = Model2d();
  EXPECT_THAT(ErrorOf([&] { PlotModel(model, nullptr, PlotOptions{}, OutPath("fig.jpg")); }),
              HasSubstr("has extension '.jpg': extension must be .png or .svg"));
  EXPECT_THAT(ErrorOf([&] { PlotModel(model, nullptr, PlotOptions{}, OutPath("fig")); }),
              HasSubstr("has extension '': extension must be .png or .svg"));
  EXPECT_FALSE(fs::exists(OutPath("fig.jpg")));
}

TEST(PlotTest, RejectsDemonstrationsOfAnotherDimension) {
  const LpvDs model3 = Model3d();
  const Demonstrations demos3 = DemosOf(model3, {Eigen::Vector3d(-4.0, 3.0, 5.0)});
  EXPECT_THAT(ErrorOf([&] { PlotModel(Model2d(), &demos3, PlotOptions{}, OutPath("mix.png")); }),
              HasSubstr("plot: demonstrations have dimension 3, the model 2"));
}

TEST(PlotTest, OptionsValidation) {
  EXPECT_NO_THROW(PlotOptions{}.Validate());
  struct Case {
    std::function<void(PlotOptions&)> set;
    std::string message;
  };
  const std::vector<Case> cases = {
      {[](PlotOptions& o) { o.panel_size = 100; },
       "PlotOptions.panel_size = 100: must be in [240, 4000]"},
      {[](PlotOptions& o) { o.panel_size = 5000; }, "PlotOptions.panel_size = 5000"},
      {[](PlotOptions& o) { o.sigma = 0.0; }, "PlotOptions.sigma = 0: must be in (0, 10]"},
      {[](PlotOptions& o) { o.sigma = NAN; }, "PlotOptions.sigma = nan"},
      {[](PlotOptions& o) { o.streamline_density = 6.0; },
       "PlotOptions.streamline_density = 6: must be in (0, 5]"},
      {[](PlotOptions& o) { o.reproduction_tolerance_fraction = 0.0; },
       "PlotOptions.reproduction_tolerance_fraction = 0: must be in (0, 1]"},
      {[](PlotOptions& o) { o.margin = -0.1; }, "PlotOptions.margin = -0.1: must be in [0, 1]"},
      {[](PlotOptions& o) { o.simulation.dt = -1.0; }, "dt"},
  };
  for (const Case& c : cases) {
    PlotOptions o;
    c.set(o);
    EXPECT_THAT(ErrorOf([&] { o.Validate(); }), HasSubstr(c.message));
    // PlotModel validates too, before writing anything.
    const std::string path = OutPath("never_invalid.png");
    fs::remove(path);
    EXPECT_THAT(ErrorOf([&] { PlotModel(Model2d(), nullptr, o, path); }), HasSubstr(c.message));
    EXPECT_FALSE(fs::exists(path));
  }
}

TEST(PlotTest, UnwritablePathIsAnError) {
  const std::string path = OutPath("no_such_dir/fig.png");
  try {
    PlotModel(Model2d(), nullptr, PlotOptions{}, path);
    FAIL() << "no exception";
  } catch (const InvalidArgument& e) {
    FAIL() << "InvalidArgument instead of Error: " << e.what();
  } catch (const Error& e) {
    EXPECT_THAT(std::string(e.what()), HasSubstr("plot: cannot write '" + path + "'"));
  }
}

TEST(PlotTest, ReadPngRejectsNonPng) {
  const std::string path = OutPath("not_a_png.png");
  std::ofstream(path) << "hello";
  try {
    internal::ReadPng(path);
    FAIL() << "no exception";
  } catch (const Error& e) {
    EXPECT_THAT(std::string(e.what()), HasSubstr("cannot read PNG"));
  }
}

}  // namespace
}  // namespace attractor::core
