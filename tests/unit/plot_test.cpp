#include "attractor/plot/plot.hpp"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <Eigen/Eigenvalues>
#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <filesystem>
#include <fstream>
#include <functional>
#include <iterator>
#include <limits>
#include <regex>
#include <string>
#include <vector>

#include "attractor/learning/metrics.hpp"
#include "attractor/model/error.hpp"
#include "exception_message.hpp"
#include "plot_internal.hpp"

namespace attractor::core {
namespace {

using ::testing::HasSubstr;
namespace fs = std::filesystem;

std::string ErrorOf(const std::function<void()>& f) {
  return attractor::testing::MessageOf<InvalidArgument>(f);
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
// Euclidean distance of a pixel from a colour, in 0..255 units per channel.
double ColourDistance(std::uint32_t px, std::uint32_t c) {
  const double dr = Red(px) - Red(c);
  const double dg = Green(px) - Green(c);
  const double db = Blue(px) - Blue(c);
  return std::sqrt(dr * dr + dg * dg + db * db);
}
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
  // Each reproduction starts with a dot in its demonstration's colour, and no other's.
  for (int i = 0; i < demos.size(); ++i) {
    const Eigen::Vector2d start = p.ToDevice(demos[i].position.col(0));
    for (int j = 0; j < demos.size(); ++j) {
      const int n = CountNear(img, start, 2, [j](std::uint32_t px) {
        return ColourDistance(px, internal::DemoColorArgb(j)) < 40.0;
      });
      if (i == j) {
        EXPECT_GE(n, 8) << "no colour of demo " << i << " at its reproduction's start";
      } else {
        EXPECT_EQ(n, 0) << "the colour of demo " << j << " at demo " << i << "'s start";
      }
    }
  }
}

TEST(PlotTest, TestDemosAreToldApartAndMustBeAmongTheDemosDrawn) {
  const LpvDs model = Model2d();
  const Demonstrations demos = Demos2d(model);
  PlotOptions options;
  options.test_demos = {2};
  const std::string path = OutPath("model2d_test_demos.png");
  PlotModel(model, &demos, options, path);
  const internal::PngImage with_test = internal::ReadPng(path);
  options.test_demos.clear();
  PlotModel(model, &demos, options, OutPath("model2d_train_only.png"));
  const internal::PngImage train_only = internal::ReadPng(OutPath("model2d_train_only.png"));
  // Demo 2 is drawn as rings and its reproduction dashed: at its samples (the centres of its
  // rings, on its reproduction) its colour shows only where a dash passes; as a training demo,
  // at every sample (a filled dot under a solid line).
  const internal::PlotPanel p = internal::ComputePlotLayout(model, &demos, options).panels[0];
  const auto coloured = [&p, &demos](const internal::PngImage& img, int demo) {
    const Trajectory& t = demos[demo];
    int n = 0;
    for (int i = 0; i < t.size(); ++i) {
      const Eigen::Vector2d d = p.ToDevice(t.position.col(i));
      const std::uint32_t px =
          img.At(static_cast<int>(std::lround(d.x())), static_cast<int>(std::lround(d.y())));
      if (ColourDistance(px, internal::DemoColorArgb(demo)) < 60.0) ++n;
    }
    return static_cast<double>(n) / t.size();
  };
  EXPECT_LT(coloured(with_test, 2), 0.8 * coloured(train_only, 2))
      << coloured(with_test, 2) << " vs " << coloured(train_only, 2);
  EXPECT_NEAR(coloured(with_test, 0), coloured(train_only, 0), 1e-12)
      << "the training demos are drawn as before";
  options.test_demos = {9};
  EXPECT_THAT(ErrorOf([&] { PlotModel(model, &demos, options, OutPath("x.png")); }),
              HasSubstr("plot: test demo 9 is not among the demonstrations drawn"));
  EXPECT_THAT(ErrorOf([&] { PlotModel(model, nullptr, options, OutPath("x.png")); }),
              HasSubstr("test demo 9"));
}

TEST(PlotTest, CrowdedComponentLabelsAreLeftOutRatherThanOverlap) {
  // 40 centres on a line 6 px apart, labels 14 x 11 px: they cannot all be labelled.
  std::vector<Eigen::Vector2d> centres;
  std::vector<Eigen::Vector2d> sizes;
  for (int k = 0; k < 40; ++k) {
    centres.emplace_back(100.0 + 6.0 * k, 200.0);
    sizes.emplace_back(14.0, 11.0);
  }
  // And four far apart: each gets its first place, to the upper right.
  for (int k = 0; k < 4; ++k) {
    centres.emplace_back(100.0 + 100.0 * k, 500.0);
    sizes.emplace_back(14.0, 11.0);
  }
  const auto places = internal::PlaceLabels(centres, sizes, 4.0, 3.6);
  ASSERT_EQ(places.size(), centres.size());
  int placed = 0;
  for (size_t a = 0; a < places.size(); ++a) {
    if (!places[a]) continue;
    ++placed;
    for (size_t b = a + 1; b < places.size(); ++b) {
      if (!places[b]) continue;
      const Eigen::Vector2d lo = places[a]->cwiseMax(*places[b]);
      const Eigen::Vector2d hi = (*places[a] + sizes[a]).cwiseMin(*places[b] + sizes[b]);
      EXPECT_FALSE(lo.x() < hi.x() && lo.y() < hi.y()) << "labels " << a << " and " << b;
    }
    for (size_t c = 0; c < centres.size(); ++c) {  // no label covers another centre's dot
      if (c == a) continue;
      const bool inside = centres[c].x() + 3.6 > places[a]->x() &&
                          centres[c].x() - 3.6 < places[a]->x() + sizes[a].x() &&
                          centres[c].y() + 3.6 > places[a]->y() &&
                          centres[c].y() - 3.6 < places[a]->y() + sizes[a].y();
      EXPECT_FALSE(inside) << "label " << a << " covers centre " << c;
    }
  }
  EXPECT_GE(placed, 10);
  EXPECT_LT(placed, 44);
  for (size_t k = 40; k < 44; ++k) {
    ASSERT_TRUE(places[k].has_value());
    EXPECT_NEAR(places[k]->x(), centres[k].x() + 4.0, 1e-12);
    EXPECT_NEAR(places[k]->y(), centres[k].y() - 4.0 - 11.0, 1e-12);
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

// Model2d with a P-QLF: P = [[2, 0.6], [0.6, 1]] (the level sets are tilted ellipses).
LpvDs PqlfModel2d() {
  LpvDsParameters p = Model2d().parameters();
  p.lyapunov = LyapunovType::kPqlf;
  p.p.resize(2, 2);
  p.p << 2.0, 0.6, 0.6, 1.0;
  return LpvDs(p);
}

bool IsLevelSetColour(std::uint32_t px) {
  // Violet, as kLevelSetColor (0.42, 0.24, 0.60) at 75 % over white and its anti-aliased edges:
  // blue above red above green.
  return Blue(px) - Green(px) >= 20 && Red(px) - Green(px) >= 8 && Blue(px) > Red(px);
}

// A P-QLF model's figure draws the level sets {V = c} of V = (x - x*)^T P (x - x*): dashed
// ellipses around x*, their sizes evenly spaced up to the panel's farthest corner; a QLF's only
// when asked.
TEST(PlotTest, LevelSetsOfTheLyapunovFunctionAreDrawnForAPqlf) {
  const LpvDs model = PqlfModel2d();
  PlotOptions options;
  options.show_speed = false;
  options.show_streamlines = false;
  options.show_ellipses = false;
  EXPECT_EQ(options.LyapunovLevels(LyapunovType::kPqlf), 8);
  EXPECT_EQ(options.LyapunovLevels(LyapunovType::kQlf), 0);
  const std::string path = OutPath("model2d_level_sets.png");
  PlotModel(model, nullptr, options, path);
  const internal::PngImage img = internal::ReadPng(path);
  const internal::PlotLayout layout = internal::ComputePlotLayout(model, nullptr, options);
  const internal::PlotPanel& p = layout.panels[0];
  const Eigen::Matrix2d pm = model.parameters().p;
  const Eigen::Vector2d x = model.parameters().attractor;
  double largest = 0.0;
  for (const double cx : {p.lo.x(), p.lo.x() + p.span}) {
    for (const double cy : {p.lo.y(), p.lo.y() + p.span}) {
      const Eigen::Vector2d d = Eigen::Vector2d(cx, cy) - x;
      largest = std::max(largest, d.dot(pm * d));
    }
  }
  // Points of the 2nd level set, where V = (2/8)^2 largest; half-way between the 2nd and the
  // 3rd, nothing.
  const Eigen::Matrix2d shape_l = Eigen::LLT<Eigen::Matrix2d>(pm.inverse()).matrixL();
  int on = 0;
  int inside = 0;
  int between = 0;
  const int angles = 72;
  for (int i = 0; i < angles; ++i) {
    const double t = 2.0 * M_PI * i / angles;
    const Eigen::Vector2d u(std::cos(t), std::sin(t));
    const Eigen::Vector2d at = x + std::sqrt(largest) * 2.0 / 8.0 * (shape_l * u);
    const Eigen::Vector2d mid = x + std::sqrt(largest) * 2.5 / 8.0 * (shape_l * u);
    const double v = (at - x).dot(pm * (at - x));
    EXPECT_NEAR(v, largest / 16.0, 1e-9 * largest);
    const Eigen::Vector2d dev = p.ToDevice(at);
    if (dev.x() < p.left + 3 || dev.x() > p.left + p.side - 3 || dev.y() < p.top + 3 ||
        dev.y() > p.top + p.side - 3) {
      continue;  // clipped by the panel
    }
    ++inside;
    if (CountNear(img, dev, 2, IsLevelSetColour) > 0) ++on;
    if (CountNear(img, p.ToDevice(mid), 1, IsLevelSetColour) > 0) ++between;
  }
  EXPECT_GE(inside, angles / 3);
  EXPECT_GE(on, inside / 2);  // dashed: most of the angles land on a dash
  EXPECT_LE(between, 2);

  // A QLF's level sets are circles: not drawn by default, drawn when asked.
  LpvDsParameters q = model.parameters();
  q.lyapunov = LyapunovType::kQlf;
  q.p = Eigen::Matrix2d::Identity();
  const auto violet = [](const std::string& file) {
    const internal::PngImage image = internal::ReadPng(file);
    int n = 0;
    for (const std::uint32_t px : image.argb) n += IsLevelSetColour(px) ? 1 : 0;
    return n;
  };
  PlotModel(LpvDs(q), nullptr, options, OutPath("model2d_qlf_no_level_sets.png"));
  EXPECT_EQ(violet(OutPath("model2d_qlf_no_level_sets.png")), 0);
  options.lyapunov_levels = 3;
  PlotModel(LpvDs(q), nullptr, options, OutPath("model2d_qlf_level_sets.png"));
  EXPECT_GT(violet(OutPath("model2d_qlf_level_sets.png")), 500);
  options.lyapunov_levels = 0;
  PlotModel(model, nullptr, options, OutPath("model2d_pqlf_no_level_sets.png"));
  EXPECT_EQ(violet(OutPath("model2d_pqlf_no_level_sets.png")), 0);
}

// On a 3-D panel V is taken on the panel's slice: every panel of a P-QLF model shows level sets.
TEST(PlotTest, LevelSetsOnEveryPlaneOfAThreeDimensionalPqlf) {
  LpvDsParameters p = Model3d().parameters();
  p.lyapunov = LyapunovType::kPqlf;
  p.p.resize(3, 3);
  p.p << 2.0, 0.3, 0.2, 0.3, 1.0, 0.1, 0.2, 0.1, 1.5;
  const LpvDs model(p);
  PlotOptions options;
  options.show_speed = false;
  options.show_streamlines = false;
  options.show_ellipses = false;
  const std::string path = OutPath("model3d_level_sets.png");
  PlotModel(model, nullptr, options, path);
  const internal::PngImage img = internal::ReadPng(path);
  const internal::PlotLayout layout = internal::ComputePlotLayout(model, nullptr, options);
  for (const internal::PlotPanel& panel : layout.panels) {
    int n = 0;
    for (int y = static_cast<int>(panel.top); y < static_cast<int>(panel.top + panel.side); ++y) {
      for (int xx = static_cast<int>(panel.left); xx < static_cast<int>(panel.left + panel.side);
           ++xx) {
        n += IsLevelSetColour(img.At(xx, y)) ? 1 : 0;
      }
    }
    EXPECT_GT(n, 500) << "panel x" << panel.dim_x + 1 << "-x" << panel.dim_y + 1;
  }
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

Demonstrations Demos3d(const LpvDs& model) {
  return DemosOf(model, {Eigen::Vector3d(-4.0, 3.0, 5.0), Eigen::Vector3d(-2.0, 3.5, 3.0)});
}

TEST(PlotTest, ThreeDimensionalModelHasThreePlanesAndAPerspective) {
  const LpvDs model = Model3d();
  const Demonstrations demos = Demos3d(model);
  PlotOptions options;
  options.title = "synthetic 3-D";
  const std::string path = OutPath("model3d_demos.png");
  PlotModel(model, &demos, options, path);
  const internal::PngImage img = internal::ReadPng(path);
  const internal::PlotLayout layout = internal::ComputePlotLayout(model, &demos, options);
  ASSERT_EQ(layout.panels.size(), 3u);
  ASSERT_TRUE(layout.perspective.has_value());
  EXPECT_EQ(img.width, layout.width);
  EXPECT_EQ(img.height, layout.height);
  // A 2 x 2 grid of cells: x1-x2 and x1-x3 above, x2-x3 and the perspective below, the colour bar
  // band on the right.
  const int size = options.panel_size;
  EXPECT_EQ(layout.width, 2 * size + 92);
  EXPECT_EQ(layout.height, 66 + 2 * size + 38);
  const int planes[3][2] = {{0, 1}, {0, 2}, {1, 2}};
  const std::array<std::array<int, 2>, 4> cells = {{{0, 0}, {1, 0}, {0, 1}, {1, 1}}};  // col, row
  const Eigen::Vector3d target = model.parameters().attractor;
  const auto in_cell = [size](double left, double top, double side,
                              const std::array<int, 2>& cell) {
    return left >= cell[0] * size && left + side <= (cell[0] + 1) * size &&
           top >= 66 + cell[1] * size && top + side <= 66 + (cell[1] + 1) * size;
  };
  for (size_t i = 0; i < 3; ++i) {
    const internal::PlotPanel& p = layout.panels[i];
    EXPECT_EQ(p.dim_x, planes[i][0]);
    EXPECT_EQ(p.dim_y, planes[i][1]);
    EXPECT_NEAR(p.side, size - 96.0, 1e-9);
    EXPECT_TRUE(in_cell(p.left, p.top, p.side, cells[i])) << "panel " << i;
    const Eigen::Vector2d star = p.ToDevice({target(p.dim_x), target(p.dim_y)});
    EXPECT_GE(CountNear(img, star, 2, IsDark), 20) << "panel " << i;
  }
  const internal::PerspectiveView& v = *layout.perspective;
  EXPECT_TRUE(in_cell(v.left, v.top, v.side, cells[3]));
  EXPECT_NEAR(v.side, size - 96.0, 1e-9);
  EXPECT_EQ(v.azimuth, -60.0);
  EXPECT_EQ(v.elevation, 30.0);
  // f is drawn on the plane through the data: the median of the demos' third coordinate.
  for (const internal::PlotPanel& p : layout.panels) {
    const int other = 3 - p.dim_x - p.dim_y;
    std::vector<double> values;
    for (const Trajectory& t : demos.trajectories()) {
      for (int c = 0; c < t.size(); ++c) values.push_back(t.position(other, c));
    }
    std::sort(values.begin(), values.end());
    EXPECT_DOUBLE_EQ(p.slice, values[values.size() / 2]) << "panel " << other;
    EXPECT_NE(p.slice, target(other)) << "not x*'s coordinate";
  }
  const internal::PlotLayout bare = internal::ComputePlotLayout(model, nullptr, options);
  for (const internal::PlotPanel& p : bare.panels) {
    EXPECT_EQ(p.slice, target(3 - p.dim_x - p.dim_y)) << "without data: the slice through x*";
  }
  PlotModel(model, nullptr, options, OutPath("model3d.svg"));
  EXPECT_EQ(ReadPrefix(OutPath("model3d.svg"), 5), "<?xml");
}

TEST(PlotTest, PerspectiveViewIsAPinholeCamera) {
  const Eigen::Vector3d lo(-1.0, -2.0, 0.0);
  const Eigen::Vector3d hi(3.0, 2.0, 4.0);
  const double left = 100.0;
  const double top = 50.0;
  const double side = 600.0;
  const internal::PerspectiveView v =
      internal::MakePerspectiveView(lo, hi, -60.0, 30.0, left, top, side);
  const Eigen::Vector3d centre(1.0, 0.0, 2.0);
  const Eigen::Vector2d mid(left + side / 2.0, top + side / 2.0);
  // The look-at point is the centre of the cube and lands on the centre of the plot area.
  EXPECT_LT((v.ToDevice(centre) - mid).norm(), 1e-9);
  // The camera: 2.5 cube diagonals from the centre towards azimuth -60, elevation 30 degrees.
  const double a = -M_PI / 3.0;
  const double e = M_PI / 6.0;
  const Eigen::Vector3d camera =
      centre +
      2.5 * std::sqrt(48.0) *
          Eigen::Vector3d(std::cos(e) * std::cos(a), std::cos(e) * std::sin(a), std::sin(e));
  EXPECT_LT((v.camera - camera).norm(), 1e-9);
  // The pinhole formula, written out: x3 up on the screen, lateral offsets over depth.
  const Eigen::Vector3d forward = (centre - camera).normalized();
  const Eigen::Vector3d right = forward.cross(Eigen::Vector3d::UnitZ()).normalized();
  const Eigen::Vector3d up = right.cross(forward);
  const auto pinhole = [&](const Eigen::Vector3d& x) -> Eigen::Vector2d {
    const Eigen::Vector3d d = x - camera;
    return {mid.x() + v.focal * d.dot(right) / d.dot(forward),
            mid.y() - v.focal * d.dot(up) / d.dot(forward)};
  };
  double reach = 0.0;
  for (int i = 0; i < 8; ++i) {
    const Eigen::Vector3d corner((i & 1) ? hi.x() : lo.x(), (i & 2) ? hi.y() : lo.y(),
                                 (i & 4) ? hi.z() : lo.z());
    const Eigen::Vector2d q = v.ToDevice(corner);
    EXPECT_LT((q - pinhole(corner)).norm(), 1e-9) << "corner " << i;
    reach = std::max(reach, (q - mid).cwiseAbs().maxCoeff());
  }
  // The cube fills 82 % of the half side at its farthest corner.
  EXPECT_NEAR(reach, 0.82 * side / 2.0, 1e-9);
  const Eigen::Vector3d x(2.5, -1.0, 3.5);
  EXPECT_LT((v.ToDevice(x) - pinhole(x)).norm(), 1e-9);
  // Orientation: x3 points up the screen; from azimuth -60, x1 points to the right.
  EXPECT_LT(v.ToDevice(centre + Eigen::Vector3d::UnitZ()).y(), mid.y() - 10.0);
  EXPECT_GT(v.ToDevice(centre + Eigen::Vector3d::UnitX()).x(), mid.x() + 10.0);
  // The same offset across the view lands farther from the centre nearer the camera.
  const Eigen::Vector3d offset = 1.5 * right;
  const Eigen::Vector2d near = v.ToDevice(centre + offset - 2.0 * forward);
  const Eigen::Vector2d far = v.ToDevice(centre + offset + 2.0 * forward);
  EXPECT_GT((near - mid).norm(), 1.1 * (far - mid).norm());
  EXPECT_GT(far.x(), mid.x());
  EXPECT_NEAR(near.y(), mid.y(), 1e-9);
  // The Jacobian is the derivative of ToDevice (central differences).
  const Eigen::Matrix<double, 2, 3> j = v.Jacobian(x);
  for (int c = 0; c < 3; ++c) {
    const Eigen::Vector3d h = 1e-5 * Eigen::Vector3d::Unit(c);
    const Eigen::Vector2d fd = (v.ToDevice(x + h) - v.ToDevice(x - h)) / 2e-5;
    EXPECT_LT((j.col(c) - fd).norm(), 1e-5 * j.norm()) << "column " << c;
  }
  // Deterministic: the same inputs give the same view, bit for bit.
  const internal::PerspectiveView w =
      internal::MakePerspectiveView(lo, hi, -60.0, 30.0, left, top, side);
  EXPECT_EQ(w.camera, v.camera);
  EXPECT_EQ(w.frame, v.frame);
  EXPECT_EQ(w.focal, v.focal);
}

TEST(PlotTest, PerspectivePanelShowsTheSceneWhereThePinholeProjectsIt) {
  const LpvDs model = Model3d();
  const Demonstrations demos = Demos3d(model);
  PlotOptions options;
  options.show_speed = false;
  options.show_streamlines = false;
  const std::string path = OutPath("model3d_perspective.png");
  PlotModel(model, &demos, options, path);
  const internal::PngImage img = internal::ReadPng(path);
  const internal::PlotLayout layout = internal::ComputePlotLayout(model, &demos, options);
  ASSERT_TRUE(layout.perspective.has_value());
  const internal::PerspectiveView& v = *layout.perspective;
  // The data cube holds every demonstration sample, every mean and x*.
  for (const Trajectory& t : demos.trajectories()) {
    for (int c = 0; c < t.size(); ++c) {
      const Eigen::Vector3d x = t.position.col(c);
      EXPECT_TRUE((x.array() >= v.lo.array()).all() && (x.array() <= v.hi.array()).all());
    }
  }
  EXPECT_NEAR((v.hi - v.lo).maxCoeff(), (v.hi - v.lo).minCoeff(), 1e-9) << "a cube";
  const auto in_panel = [&v](const Eigen::Vector2d& q) {
    return q.x() > v.left && q.x() < v.left + v.side && q.y() > v.top && q.y() < v.top + v.side;
  };
  // x*: a black star where the pinhole puts it.
  const Eigen::Vector2d star = v.ToDevice(model.parameters().attractor);
  ASSERT_TRUE(in_panel(star));
  EXPECT_GE(CountNear(img, star, 2, IsDark), 20);
  // Each demonstration's colour: at its reproduction's start, and along it in the panel.
  for (int i = 0; i < demos.size(); ++i) {
    const auto colour = [i](std::uint32_t px) {
      return ColourDistance(px, internal::DemoColorArgb(i)) < 40.0;
    };
    const Eigen::Vector2d start = v.ToDevice(demos[i].position.col(0));
    ASSERT_TRUE(in_panel(start));
    EXPECT_GE(CountNear(img, start, 2, colour), 8) << "demo " << i;
    int n = 0;
    for (int y = static_cast<int>(v.top); y < static_cast<int>(v.top + v.side); ++y) {
      for (int x = static_cast<int>(v.left); x < static_cast<int>(v.left + v.side); ++x) {
        if (colour(img.At(x, y))) ++n;
      }
    }
    EXPECT_GT(n, 300) << "demo " << i;
  }
  // Each component's centre: a dot in its colour.
  const Mixture& mix = model.parameters().mixture;
  for (int k = 0; k < mix.size(); ++k) {
    const Eigen::Vector2d c = v.ToDevice(mix.means[static_cast<size_t>(k)]);
    ASSERT_TRUE(in_panel(c));
    EXPECT_GE(CountNear(img, c, 2,
                        [k](std::uint32_t px) {
                          return ColourDistance(px, internal::ComponentColorArgb(k)) < 40.0;
                        }),
              8)
        << "component " << k;
  }
  // The cube's topmost corner on the screen (its top far corner from this elevation), where
  // solid back edges meet, is drawn in grey; the panel's corner, outside the cube's image, is left
  // white.
  Eigen::Vector2d top(0.0, std::numeric_limits<double>::infinity());
  for (int i = 0; i < 8; ++i) {
    const Eigen::Vector3d corner((i & 1) ? v.hi.x() : v.lo.x(), (i & 2) ? v.hi.y() : v.lo.y(),
                                 (i & 4) ? v.hi.z() : v.lo.z());
    if (v.ToDevice(corner).y() < top.y()) top = v.ToDevice(corner);
  }
  EXPECT_GE(
      CountNear(img, top, 1, [](std::uint32_t px) { return Chroma(px) < 12 && Red(px) < 190; }), 2);
  EXPECT_EQ(
      CountNear(img, {v.left + 6.0, v.top + 6.0}, 4, [](std::uint32_t px) { return !IsWhite(px); }),
      0);

  // Without the perspective panel: the three planes in a row, as before it existed.
  options.show_perspective = false;
  const internal::PlotLayout row = internal::ComputePlotLayout(model, &demos, options);
  EXPECT_FALSE(row.perspective.has_value());
  EXPECT_EQ(row.width, 3 * options.panel_size);
  EXPECT_EQ(row.height, 66 + options.panel_size + 38);
  for (size_t i = 0; i < 3; ++i) {
    EXPECT_NEAR(row.panels[i].left, i * options.panel_size + 74.0, 1e-9);
    EXPECT_NEAR(row.panels[i].top, 66.0 + 28.0, 1e-9);
  }
  PlotModel(model, &demos, options, OutPath("model3d_row.png"));
  EXPECT_EQ(internal::ReadPng(OutPath("model3d_row.png")).width, 3 * options.panel_size);
}

TEST(PlotTest, TwoDimensionalFiguresIgnoreThePerspectiveOptions) {
  const LpvDs model = Model2d();
  const Demonstrations demos = Demos2d(model);
  PlotOptions options;
  const internal::PlotLayout layout = internal::ComputePlotLayout(model, &demos, options);
  EXPECT_FALSE(layout.perspective.has_value());
  EXPECT_EQ(layout.width, options.panel_size + 92);
  EXPECT_EQ(layout.height, 66 + options.panel_size + 38);
  ASSERT_EQ(layout.panels.size(), 1u);
  EXPECT_NEAR(layout.panels[0].left, 74.0, 1e-9);
  EXPECT_NEAR(layout.panels[0].top, 94.0, 1e-9);
  EXPECT_NEAR(layout.panels[0].side, options.panel_size - 96.0, 1e-9);
  PlotModel(model, &demos, options, OutPath("model2d_a.png"));
  options.show_perspective = false;
  options.perspective_azimuth = 45.0;
  options.perspective_elevation = -10.0;
  PlotModel(model, &demos, options, OutPath("model2d_b.png"));
  EXPECT_EQ(ReadPrefix(OutPath("model2d_a.png"), 1u << 24),
            ReadPrefix(OutPath("model2d_b.png"), 1u << 24));
}

TEST(PlotTest, ThreeDimensionalFiguresAreByteIdenticalForTheSameInputs) {
  const LpvDs model = Model3d();
  const Demonstrations demos = Demos3d(model);
  PlotOptions options;
  options.panel_size = 400;
  options.test_demos = {1};
  PlotModel(model, &demos, options, OutPath("model3d_same_a.png"));
  PlotModel(model, &demos, options, OutPath("model3d_same_b.png"));
  const std::string a = ReadPrefix(OutPath("model3d_same_a.png"), 1u << 24);
  EXPECT_GT(a.size(), 10000u);
  EXPECT_EQ(a, ReadPrefix(OutPath("model3d_same_b.png"), 1u << 24));
  // Another viewpoint gives another picture.
  options.perspective_azimuth = 30.0;
  PlotModel(model, &demos, options, OutPath("model3d_same_c.png"));
  EXPECT_NE(a, ReadPrefix(OutPath("model3d_same_c.png"), 1u << 24));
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
      {[](PlotOptions& o) { o.perspective_azimuth = 400.0; },
       "PlotOptions.perspective_azimuth = 400: must be in [-360, 360] (degrees)"},
      {[](PlotOptions& o) { o.perspective_azimuth = NAN; },
       "PlotOptions.perspective_azimuth = nan"},
      {[](PlotOptions& o) { o.perspective_elevation = 90.0; },
       "PlotOptions.perspective_elevation = 90: must be in (-90, 90) (degrees)"},
      {[](PlotOptions& o) { o.perspective_elevation = -90.0; },
       "PlotOptions.perspective_elevation = -90: must be in (-90, 90)"},
      {[](PlotOptions& o) { o.simulation.dt = -1.0; }, "dt"},
      {[](PlotOptions& o) { o.lyapunov_levels = -2; },
       "PlotOptions.lyapunov_levels = -2: must be in [-1, 50]"},
      {[](PlotOptions& o) { o.lyapunov_levels = 51; }, "PlotOptions.lyapunov_levels = 51"},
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

// ---------------------------------------------------------------------------------------------
// PlotClustering.

// n points evenly spread over the disc of radius r around (cx, cy) (a golden-angle spiral: no
// randomness), as the first two rows; for dim 3 the third row spreads over cz +- r.
Eigen::MatrixXd Blob(const Eigen::VectorXd& centre, double r, int n) {
  const double golden = M_PI * (3.0 - std::sqrt(5.0));
  Eigen::MatrixXd x(centre.size(), n);
  for (int i = 0; i < n; ++i) {
    const double rho = r * std::sqrt((i + 0.5) / n);
    x(0, i) = centre(0) + rho * std::cos(i * golden);
    x(1, i) = centre(1) + rho * std::sin(i * golden);
    if (centre.size() == 3)
      x(2, i) = centre(2) + r * (2.0 * std::fmod(i * 0.6180339887, 1.0) - 1.0);
  }
  return x;
}

struct ClusteringCase {
  PointSet points;
  std::vector<int> labels;
  Mixture mixture;
};

constexpr double kBlobRadius = 1.5;
constexpr int kBlobPoints = 600;
constexpr int kDemosPerBlob = 3;

// One blob per centre, labelled with its index; each blob is kDemosPerBlob demonstrations of
// consecutive points, and the mixture has one component per blob with the blob's covariance.
ClusteringCase Blobs(const std::vector<Eigen::VectorXd>& centres) {
  ClusteringCase c;
  const int dim = static_cast<int>(centres.front().size());
  const int k = static_cast<int>(centres.size());
  const Eigen::Index n = Eigen::Index{k} * kBlobPoints;
  c.points.position.resize(dim, n);
  c.points.velocity = Eigen::MatrixXd::Zero(dim, n);
  const int per_demo = kBlobPoints / kDemosPerBlob;
  for (int b = 0; b < k; ++b) {
    c.points.position.middleCols(Eigen::Index{b} * kBlobPoints, kBlobPoints) =
        Blob(centres[static_cast<size_t>(b)], kBlobRadius, kBlobPoints);
    for (int i = 0; i < kBlobPoints; ++i) {
      c.labels.push_back(b);
      c.points.demo.push_back(b * kDemosPerBlob + i / per_demo);
      c.points.sample.push_back(i % per_demo);
    }
  }
  // Uniform disc: variance r^2 / 4 per axis; uniform on [-r, r]: r^2 / 3.
  Eigen::VectorXd var = Eigen::VectorXd::Constant(dim, kBlobRadius * kBlobRadius / 4.0);
  if (dim == 3) var(2) = kBlobRadius * kBlobRadius / 3.0;
  c.mixture.priors = Eigen::VectorXd::Constant(k, 1.0 / k);
  c.mixture.means = centres;
  c.mixture.covariances.assign(static_cast<size_t>(k), Eigen::MatrixXd(var.asDiagonal()));
  return c;
}

ClusteringCase TwoBlobs2d() {
  return Blobs({Eigen::Vector2d(-5.0, 1.0), Eigen::Vector2d(4.0, -2.0)});
}

ClusteringCase TwoBlobs3d() {
  return Blobs({Eigen::Vector3d(-5.0, 1.0, 3.0), Eigen::Vector3d(4.0, -2.0, -1.0)});
}

bool Near(std::uint32_t px, std::uint32_t want, int tolerance) {
  return std::abs(Red(px) - Red(want)) <= tolerance &&
         std::abs(Green(px) - Green(want)) <= tolerance &&
         std::abs(Blue(px) - Blue(want)) <= tolerance;
}

// Where to look at a blob's colour: below left of its centre, clear of the centre marker and the
// index label (above right), well inside the blob.
Eigen::Vector2d BlobProbe(const internal::PlotPanel& p, const Eigen::VectorXd& centre,
                          double offset) {
  return p.ToDevice({centre(p.dim_x), centre(p.dim_y)}) + Eigen::Vector2d(-offset, offset);
}

// Fraction of the (2r + 1)^2 pixels around `at` that have component k's colour.
double ColourFraction(const internal::PngImage& img, const Eigen::Vector2d& at, int r, int k) {
  const std::uint32_t want = internal::ComponentColorArgb(k);
  return CountNear(img, at, r, [want](std::uint32_t px) { return Near(px, want, 12); }) /
         static_cast<double>((2 * r + 1) * (2 * r + 1));
}

TEST(PlotTest, ClusteringPngColoursEachBlobByItsComponent) {
  const ClusteringCase c = TwoBlobs2d();
  ClusteringPlotOptions options;
  options.title = "two blobs";
  const std::string path = OutPath("clustering2d.png");
  fs::remove(path);
  PlotClustering(c.points, c.labels, {}, c.mixture, options, path);
  ASSERT_TRUE(fs::exists(path));
  EXPECT_EQ(ReadPrefix(path, 8), std::string("\x89PNG\r\n\x1a\n", 8));
  EXPECT_FALSE(fs::exists(path + ".tmp"));

  const internal::PlotLayout layout =
      internal::ComputeClusteringLayout(c.points, c.mixture, options);
  const internal::PngImage img = internal::ReadPng(path);
  // One panel, no colour bar; a title band (66) and a legend band (38).
  EXPECT_EQ(img.width, options.panel_size);
  EXPECT_EQ(img.height, options.panel_size + 66 + 38);
  EXPECT_EQ(img.width, layout.width);
  EXPECT_EQ(img.height, layout.height);
  ASSERT_EQ(layout.panels.size(), 1u);
  const internal::PlotPanel& p = layout.panels[0];
  for (int n = 0; n < c.points.size(); ++n) {
    const Eigen::Vector2d d = p.ToDevice(c.points.position.col(n));
    ASSERT_GE(d.x(), p.left);
    ASSERT_LE(d.x(), p.left + p.side);
    ASSERT_GE(d.y(), p.top);
    ASSERT_LE(d.y(), p.top + p.side);
  }
  // Inside each blob, most pixels have its component's colour and none the other's.
  for (int k = 0; k < 2; ++k) {
    const Eigen::Vector2d probe = BlobProbe(p, c.mixture.means[static_cast<size_t>(k)], 22.0);
    EXPECT_GT(ColourFraction(img, probe, 8, k), 0.4) << "component " << k;
    EXPECT_EQ(ColourFraction(img, probe, 8, 1 - k), 0.0) << "component " << k;
    // The centre marker is drawn in the component's colour too.
    const Eigen::Vector2d centre = p.ToDevice(c.mixture.means[static_cast<size_t>(k)]);
    EXPECT_GE(
        CountNear(img, centre, 1,
                  [k](std::uint32_t px) { return Near(px, internal::ComponentColorArgb(k), 12); }),
        5);
  }
  // Each ellipse's 2-sigma boundary, beyond the blob's edge along x, is drawn in its colour.
  for (int k = 0; k < 2; ++k) {
    const Eigen::Vector2d tip = c.mixture.means[static_cast<size_t>(k)] +
                                Eigen::Vector2d(options.sigma * kBlobRadius / 2.0 + 0.02, 0.0);
    EXPECT_GE(
        CountNear(img, p.ToDevice(tip), 2,
                  [k](std::uint32_t px) { return Near(px, internal::ComponentColorArgb(k), 40); }),
        3)
        << "component " << k;
  }
  // Far from the blobs (the top right corner of the plot area) nothing is drawn.
  EXPECT_EQ(CountNear(img, {p.left + p.side - 12.0, p.top + 12.0}, 6,
                      [](std::uint32_t px) { return !IsWhite(px); }),
            0);
}

TEST(PlotTest, ClusteringLeftOutPointsAreSmallerAndLighter) {
  const ClusteringCase c = TwoBlobs2d();
  // The budget kept blob 0 and every tenth point of blob 1.
  std::vector<bool> clustered(static_cast<size_t>(c.points.size()), true);
  for (size_t i = 0; i < kBlobPoints; ++i) clustered[kBlobPoints + i] = i % 10 == 0;
  ClusteringPlotOptions options;
  options.show_trajectories = false;  // only dots inside the blobs
  const std::string path = OutPath("clustering2d_budget.png");
  PlotClustering(c.points, c.labels, clustered, c.mixture, options, path);
  const internal::PngImage img = internal::ReadPng(path);
  const internal::PlotPanel p =
      internal::ComputeClusteringLayout(c.points, c.mixture, options).panels[0];

  const Eigen::Vector2d probe0 = BlobProbe(p, c.mixture.means[0], 22.0);
  const Eigen::Vector2d probe1 = BlobProbe(p, c.mixture.means[1], 22.0);
  EXPECT_GT(ColourFraction(img, probe0, 8, 0), 0.4);
  // Blob 1: few pixels of the full colour (the kept tenth), yet most of the blob is drawn, in a
  // lighter tint of that colour (orange: red stays high, blue rises towards white).
  EXPECT_LT(ColourFraction(img, probe1, 8, 1), 0.15);
  const std::uint32_t orange = internal::ComponentColorArgb(1);
  const int tinted = CountNear(img, probe1, 8, [orange](std::uint32_t px) {
    return !IsWhite(px) && !Near(px, orange, 12) && Red(px) > 230 && Blue(px) > Blue(orange) + 40 &&
           Chroma(px) > 40;
  });
  EXPECT_GT(tinted, 0.2 * 17 * 17);
}

TEST(PlotTest, ClusteringSubtitleCountsComponentsDemosAndPoints) {
  const ClusteringCase c = TwoBlobs2d();
  EXPECT_EQ(internal::ClusteringLine(c.points, {}, c.mixture),
            "K = 2, M = 2, 6 demos, all 1,200 points clustered");
  std::vector<bool> clustered(static_cast<size_t>(c.points.size()), false);
  for (size_t i = 0; i < clustered.size(); i += 2) clustered[i] = true;
  EXPECT_EQ(internal::ClusteringLine(c.points, clustered, c.mixture),
            "K = 2, M = 2, 6 demos, 600 of 1,200 points clustered");
  PointSet anonymous = c.points;  // no demo ids: no demo count
  anonymous.demo.clear();
  anonymous.sample.clear();
  EXPECT_EQ(internal::ClusteringLine(anonymous, {}, c.mixture),
            "K = 2, M = 2, all 1,200 points clustered");
}

TEST(PlotTest, ClusteringTrajectoriesJoinEachDemonstrationsPointsOnly) {
  // Two demonstrations of two points each: (0, 0) -> (10, 0) and (0, 10) -> (10, 10).
  PointSet points;
  points.position.resize(2, 4);
  points.position << 0.0, 10.0, 0.0, 10.0, 0.0, 0.0, 10.0, 10.0;
  points.velocity = Eigen::MatrixXd::Zero(2, 4);
  points.demo = {0, 0, 1, 1};
  points.sample = {0, 1, 0, 1};
  const std::vector<int> labels = {0, 0, 0, 0};
  Mixture mixture;
  mixture.priors = Eigen::VectorXd::Ones(1);
  mixture.means = {Eigen::Vector2d(5.0, 5.0)};
  mixture.covariances = {Eigen::MatrixXd::Identity(2, 2)};
  ClusteringPlotOptions options;
  options.show_ellipses = false;  // nothing but the points and the lines

  auto render = [&](const PointSet& pts, bool trajectories, const std::string& name) {
    options.show_trajectories = trajectories;
    const std::string path = OutPath(name);
    PlotClustering(pts, labels, {}, mixture, options, path);
    return internal::ReadPng(path);
  };
  auto grey = [](std::uint32_t px) { return !IsWhite(px) && Chroma(px) < 30; };
  const internal::PlotPanel p =
      internal::ComputeClusteringLayout(points, mixture, options).panels[0];
  const Eigen::Vector2d within = p.ToDevice({5.0, 0.0});  // on demo 0's line
  const Eigen::Vector2d across = p.ToDevice({5.0, 5.0});  // on a line from demo 0 to demo 1

  const internal::PngImage with = render(points, true, "clustering_lines.png");
  EXPECT_GE(CountNear(with, within, 2, grey), 2);
  EXPECT_EQ(CountNear(with, across, 3, [](std::uint32_t px) { return !IsWhite(px); }), 0);

  const internal::PngImage without = render(points, false, "clustering_nolines.png");
  EXPECT_EQ(CountNear(without, within, 3, [](std::uint32_t px) { return !IsWhite(px); }), 0);

  // Without demo and sample ids all points are one run, joined in order.
  PointSet anonymous = points;
  anonymous.demo.clear();
  anonymous.sample.clear();
  const internal::PngImage joined = render(anonymous, true, "clustering_lines_anonymous.png");
  EXPECT_GE(CountNear(joined, across, 2, grey), 2);
}

TEST(PlotTest, ClusteringSvgOutput) {
  const ClusteringCase c = TwoBlobs2d();
  const std::string path = OutPath("clustering2d.svg");
  fs::remove(path);
  PlotClustering(c.points, c.labels, {}, c.mixture, ClusteringPlotOptions{}, path);
  ASSERT_TRUE(fs::exists(path));
  EXPECT_FALSE(fs::exists(path + ".tmp"));
  EXPECT_EQ(ReadPrefix(path, 5), "<?xml");
  std::ifstream in(path);
  const std::string text((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  EXPECT_THAT(text, HasSubstr("<svg"));
  EXPECT_THAT(text, HasSubstr("</svg>"));
  EXPECT_GT(fs::file_size(path), 20000u);  // 1,200 dots, ellipses, text: not an empty page
}

TEST(PlotTest, ClusteringOfThreeDimensionalPointsHasThreePanels) {
  const ClusteringCase c = TwoBlobs3d();
  ClusteringPlotOptions options;
  options.panel_size = 480;
  const std::string path = OutPath("clustering3d.png");
  PlotClustering(c.points, c.labels, {}, c.mixture, options, path);
  const internal::PngImage img = internal::ReadPng(path);
  const internal::PlotLayout layout =
      internal::ComputeClusteringLayout(c.points, c.mixture, options);
  ASSERT_EQ(layout.panels.size(), 3u);
  EXPECT_EQ(img.width, 3 * options.panel_size);
  EXPECT_EQ(img.height, options.panel_size + 66 + 38);
  const std::array<std::array<int, 2>, 3> planes = {{{0, 1}, {0, 2}, {1, 2}}};
  for (size_t i = 0; i < 3; ++i) {
    const internal::PlotPanel& p = layout.panels[i];
    EXPECT_EQ(p.dim_x, planes[i][0]);
    EXPECT_EQ(p.dim_y, planes[i][1]);
    EXPECT_GE(p.left, i * options.panel_size);  // side by side, no overlap
    EXPECT_LE(p.left + p.side, (i + 1) * options.panel_size);
    for (int k = 0; k < 2; ++k) {
      const Eigen::Vector2d probe = BlobProbe(p, c.mixture.means[static_cast<size_t>(k)], 12.0);
      EXPECT_GT(ColourFraction(img, probe, 4, k), 0.3) << "panel " << i << ", component " << k;
      EXPECT_EQ(ColourFraction(img, probe, 4, 1 - k), 0.0) << "panel " << i << ", component " << k;
    }
  }
}

TEST(PlotTest, ClusteringColoursCycleAfterEightComponents) {
  EXPECT_EQ(internal::ComponentColorArgb(8), internal::ComponentColorArgb(0));
  EXPECT_EQ(internal::ComponentColorArgb(9), internal::ComponentColorArgb(1));
  for (int a = 0; a < 8; ++a) {
    for (int b = a + 1; b < 8; ++b) {
      EXPECT_NE(internal::ComponentColorArgb(a), internal::ComponentColorArgb(b));
    }
  }
  // Ten blobs on a 5 x 2 grid: blob 8 has component 0's colour.
  std::vector<Eigen::VectorXd> centres;
  centres.reserve(10);
  for (int k = 0; k < 10; ++k) {
    centres.emplace_back(Eigen::Vector2d(5.0 * (k % 5), k < 5 ? 0.0 : 5.0));
  }
  const ClusteringCase c = Blobs(centres);
  const ClusteringPlotOptions options;
  const std::string path = OutPath("clustering_k10.png");
  PlotClustering(c.points, c.labels, {}, c.mixture, options, path);
  const internal::PngImage img = internal::ReadPng(path);
  const internal::PlotPanel p =
      internal::ComputeClusteringLayout(c.points, c.mixture, options).panels[0];
  EXPECT_GT(ColourFraction(img, BlobProbe(p, centres[8], 12.0), 5, 0), 0.3);
  EXPECT_GT(ColourFraction(img, BlobProbe(p, centres[9], 12.0), 5, 1), 0.3);
  EXPECT_GT(ColourFraction(img, BlobProbe(p, centres[7], 12.0), 5, 7), 0.3);
}

TEST(PlotTest, ClusteringSameInputsGiveIdenticalFiles) {
  const ClusteringCase c = TwoBlobs3d();
  auto bytes = [](const std::string& path) {
    std::ifstream in(path, std::ios::binary);
    const std::string text((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
    // Cairo numbers the SVG surfaces of a process ("surface681"): the only part that may differ.
    return std::regex_replace(text, std::regex("id=\"surface[0-9]+\""), "id=\"surface\"");
  };
  for (const char* ext : {".png", ".svg"}) {
    const std::string a = OutPath(std::string("clustering_repeat_a") + ext);
    const std::string b = OutPath(std::string("clustering_repeat_b") + ext);
    PlotClustering(c.points, c.labels, {}, c.mixture, ClusteringPlotOptions{}, a);
    PlotClustering(c.points, c.labels, {}, c.mixture, ClusteringPlotOptions{}, b);
    const std::string first = bytes(a);
    EXPECT_GT(first.size(), 1000u) << ext;
    EXPECT_TRUE(first == bytes(b)) << ext << ": the two files differ";
  }
}

TEST(PlotTest, ClusteringRejectsBadInput) {
  struct Case {
    std::string what;
    std::function<void(ClusteringCase&, std::vector<bool>&, std::string&)> set;
    std::string message;
  };
  const std::vector<Case> cases = {
      {"extension", [](ClusteringCase&, std::vector<bool>&, std::string& path) { path = "c.jpg"; },
       "has extension '.jpg': extension must be .png or .svg"},
      {"no points",
       [](ClusteringCase& c, std::vector<bool>&, std::string&) {
         c.points.position.resize(2, 0);
         c.points.velocity.resize(2, 0);
         c.points.demo.clear();
         c.points.sample.clear();
         c.labels.clear();
       },
       "plot: points is empty (N = 0, points.position is 2 x 0): need at least one point"},
      {"M = 1",
       [](ClusteringCase& c, std::vector<bool>&, std::string&) {
         c.points.position = Eigen::MatrixXd(c.points.position.topRows(1));
       },
       "plot: points dimension M = 1: only 2-D and 3-D points can be plotted"},
      {"M = 4",
       [](ClusteringCase& c, std::vector<bool>&, std::string&) {
         c.points.position = Eigen::MatrixXd::Zero(4, c.points.size());
       },
       "plot: points dimension M = 4: only 2-D and 3-D points can be plotted"},
      {"demo ids",
       [](ClusteringCase& c, std::vector<bool>&, std::string&) { c.points.demo.resize(3); },
       "plot: points.demo has 3 entries for N = 1200 points: must be 0 or N"},
      {"sample ids",
       [](ClusteringCase& c, std::vector<bool>&, std::string&) { c.points.sample.resize(1201); },
       "plot: points.sample has 1201 entries for N = 1200 points: must be 0 or N"},
      {"non-finite",
       [](ClusteringCase& c, std::vector<bool>&, std::string&) {
         c.points.position(1, 5) = std::numeric_limits<double>::infinity();
       },
       "plot: points.position(1, 5) = inf: must be finite"},
      {"invalid mixture",
       [](ClusteringCase& c, std::vector<bool>&, std::string&) {
         c.mixture.covariances[1] = -Eigen::MatrixXd::Identity(2, 2);
       },
       "plot: mixture: Mixture.covariances[1] is not positive definite"},
      {"mixture dimension",
       [](ClusteringCase& c, std::vector<bool>&, std::string&) {
         c.mixture = TwoBlobs3d().mixture;
       },
       "plot: mixture dimension 3, points M = 2: they must be equal"},
      {"labels size",
       [](ClusteringCase& c, std::vector<bool>&, std::string&) { c.labels.resize(5); },
       "plot: labels has 5 entries for N = 1200 points: must be N (one per point)"},
      {"label too large",
       [](ClusteringCase& c, std::vector<bool>&, std::string&) { c.labels[7] = 2; },
       "plot: labels[7] = 2: must be in [0, K) with K = 2 (the mixture's components)"},
      {"negative label",
       [](ClusteringCase& c, std::vector<bool>&, std::string&) { c.labels[1199] = -1; },
       "plot: labels[1199] = -1: must be in [0, K) with K = 2"},
      {"clustered size",
       [](ClusteringCase&, std::vector<bool>& clustered, std::string&) { clustered.resize(3); },
       "plot: clustered has 3 entries for N = 1200 points: must be 0 (all clustered) or N"},
  };
  for (const Case& k : cases) {
    ClusteringCase c = TwoBlobs2d();
    std::vector<bool> clustered;
    std::string name = "never_clustering.png";
    k.set(c, clustered, name);
    const std::string path = OutPath(name);
    fs::remove(path);
    EXPECT_THAT(
        ErrorOf([&] { PlotClustering(c.points, c.labels, clustered, c.mixture, {}, path); }),
        HasSubstr(k.message))
        << k.what;
    EXPECT_FALSE(fs::exists(path)) << k.what;
    EXPECT_FALSE(fs::exists(path + ".tmp")) << k.what;
  }
}

TEST(PlotTest, ClusteringOptionsValidation) {
  EXPECT_NO_THROW(ClusteringPlotOptions{}.Validate());
  struct Case {
    std::function<void(ClusteringPlotOptions&)> set;
    std::string message;
  };
  const std::vector<Case> cases = {
      {[](ClusteringPlotOptions& o) { o.panel_size = 239; },
       "ClusteringPlotOptions.panel_size = 239: must be in [240, 4000]"},
      {[](ClusteringPlotOptions& o) { o.panel_size = 4001; },
       "ClusteringPlotOptions.panel_size = 4001"},
      {[](ClusteringPlotOptions& o) { o.sigma = 0.0; },
       "ClusteringPlotOptions.sigma = 0: must be in (0, 10]"},
      {[](ClusteringPlotOptions& o) { o.sigma = 11.0; }, "ClusteringPlotOptions.sigma = 11"},
      {[](ClusteringPlotOptions& o) { o.sigma = NAN; }, "ClusteringPlotOptions.sigma = nan"},
      {[](ClusteringPlotOptions& o) { o.margin = 1.5; },
       "ClusteringPlotOptions.margin = 1.5: must be in [0, 1]"},
  };
  const ClusteringCase c = TwoBlobs2d();
  for (const Case& k : cases) {
    ClusteringPlotOptions o;
    k.set(o);
    EXPECT_THAT(ErrorOf([&] { o.Validate(); }), HasSubstr(k.message));
    // PlotClustering validates too, before writing anything.
    const std::string path = OutPath("never_clustering_options.png");
    fs::remove(path);
    EXPECT_THAT(ErrorOf([&] { PlotClustering(c.points, c.labels, {}, c.mixture, o, path); }),
                HasSubstr(k.message));
    EXPECT_FALSE(fs::exists(path));
  }
}

TEST(PlotTest, ClusteringUnwritablePathIsAnError) {
  const ClusteringCase c = TwoBlobs2d();
  const std::string path = OutPath("no_such_dir/clustering.png");
  try {
    PlotClustering(c.points, c.labels, {}, c.mixture, ClusteringPlotOptions{}, path);
    FAIL() << "no exception";
  } catch (const InvalidArgument& e) {
    FAIL() << "InvalidArgument instead of Error: " << e.what();
  } catch (const Error& e) {
    EXPECT_THAT(std::string(e.what()), HasSubstr("plot: cannot write '" + path + "'"));
  }
}

}  // namespace
}  // namespace attractor::core
