// PlotModel: the figure of an LPV-DS model (field, components, demonstrations, reproductions).

#include <cairo.h>

#include <Eigen/Core>
#include <Eigen/LU>
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>
#include <string>
#include <utility>
#include <vector>

#include "attractor/model/error.hpp"
#include "attractor/model/format.hpp"
#include "attractor/plot/plot.hpp"
#include "plot_axes_internal.hpp"
#include "plot_cairo_internal.hpp"
#include "plot_field_internal.hpp"
#include "plot_internal.hpp"
#include "plot_layers_internal.hpp"
#include "plot_perspective_internal.hpp"

namespace attractor::core {
namespace internal {
namespace {

bool IsTest(const PlotOptions& options, int id) {
  return std::find(options.test_demos.begin(), options.test_demos.end(), id) !=
         options.test_demos.end();
}

// Each demonstration in its colour: dots for the training ones, rings for held-out test ones.
void DrawDemonstrations(cairo_t* cr, const Demonstrations& demos, const internal::PlotPanel& p,
                        double scale, const PlotOptions& options) {
  const double radius = 1.9 * scale;
  const double min_gap = 5.0 * scale;  // device units between drawn dots
  for (int i = 0; i < demos.size(); ++i) {
    const Trajectory& t = demos[i];
    const bool test = IsTest(options, t.id);
    const std::vector<Eigen::Vector2d> dev = PathToDevice(p, t.position);
    DrawDemoDots(cr, dev, std::vector<double>(dev.size(), radius), i, test, min_gap, scale);
  }
}

// Each reproduction in its demonstration's colour (dashed from a test demonstration), over a white
// halo that keeps it readable on the field; its start a dot, its end a red cross when it did not
// reach x*.
void DrawReproductions(cairo_t* cr, const std::vector<Reproduction>& reps,
                       const Demonstrations& demos, const internal::PlotPanel& p, double scale,
                       const PlotOptions& options) {
  cairo_set_line_cap(cr, CAIRO_LINE_CAP_ROUND);
  cairo_set_line_join(cr, CAIRO_LINE_JOIN_ROUND);
  for (size_t i = 0; i < reps.size(); ++i) {
    const Reproduction& r = reps[i];
    const Rgb color = DemoColor(static_cast<int>(i));
    const bool test = IsTest(options, demos[static_cast<int>(i)].id);
    const std::vector<Eigen::Vector2d> dev = PathToDevice(p, r.path);
    // Thinner than the dots are wide, so that demonstrations show on both sides of a close fit.
    PolylinePath(cr, dev);
    SetColor(cr, kWhite, 0.7);
    cairo_set_line_width(cr, 3.6 * scale);
    cairo_stroke_preserve(cr);
    SetColor(cr, color, 0.95);
    cairo_set_line_width(cr, 2.0 * scale);
    if (test) {
      const double dashes[] = {7.0 * scale, 4.0 * scale};
      cairo_set_dash(cr, dashes, 2, 0.0);
    }
    cairo_stroke(cr);
    cairo_set_dash(cr, nullptr, 0, 0.0);
    if (!dev.empty()) DrawDot(cr, dev.front(), 3.4 * scale, color, 1.0 * scale);
  }
  for (const Reproduction& r : reps) {
    if (r.converged || r.path.cols() == 0) continue;
    const Eigen::Vector2d end = Clamp(p.ToDevice(Project(r.path.col(r.path.cols() - 1), p)));
    DrawCross(cr, end.x(), end.y(), 5.0 * scale, kReproduction);
  }
}

// The level sets {V = c} of V(x) = (x - x*)^T P (x - x*) on panel p (for a 3-D model, on the
// panel's slice: with d_o = slice - x*_o fixed, V = (d - d0)^T P_pp (d - d0) + V_min, an ellipse
// family around d0 = -P_pp^-1 P_po d_o). `levels` of them, their sizes sqrt(c - V_min) evenly
// spaced up to the panel's farthest corner.
void DrawLevelSets(cairo_t* cr, const LpvDsParameters& params, const internal::PlotPanel& p,
                   int levels, double scale) {
  if (levels <= 0) return;
  const Eigen::MatrixXd& pm = params.p;  // LpvDs keeps it set (the identity for a QLF)
  Eigen::Matrix2d ppp;
  ppp << pm(p.dim_x, p.dim_x), pm(p.dim_x, p.dim_y), pm(p.dim_y, p.dim_x), pm(p.dim_y, p.dim_y);
  // {d : d^T P_pp d = s^2} is the s-sigma ellipse of the covariance P_pp^-1.
  const Eigen::Matrix2d shape = ppp.inverse();
  Eigen::Vector2d centre = Project(params.attractor, p);
  if (params.dim() == 3) {
    const int other = 3 - p.dim_x - p.dim_y;
    const Eigen::Vector2d ppo(pm(p.dim_x, other), pm(p.dim_y, other));
    centre -= shape * ppo * (p.slice - params.attractor(other));
  }
  // The largest size: V - V_min at the farthest corner of the data box.
  double largest = 0.0;
  for (const double cx : {p.lo.x(), p.lo.x() + p.span}) {
    for (const double cy : {p.lo.y(), p.lo.y() + p.span}) {
      const Eigen::Vector2d d = Eigen::Vector2d(cx, cy) - centre;
      largest = std::max(largest, d.dot(ppp * d));
    }
  }
  if (!(largest > 0.0) || !std::isfinite(largest)) return;
  const double dashes[] = {5.0 * scale, 3.5 * scale};
  SetColor(cr, kLevelSetColor, 0.75);
  cairo_set_line_width(cr, 1.1 * scale);
  cairo_set_dash(cr, dashes, 2, 0.0);
  for (int i = 1; i <= levels; ++i) {
    const double s = std::sqrt(largest) * i / levels;
    PolylinePath(cr, ToDevice(p, EllipsePoints(centre, shape, s, 200)));
    cairo_close_path(cr);
    cairo_stroke(cr);
  }
  cairo_set_dash(cr, nullptr, 0, 0.0);
}

struct LegendFlags {
  bool level_sets = false;
  bool streamlines = false;
  bool ellipses = false;
  bool demos = false;
  bool test_demos = false;
  bool reproductions = false;
  bool not_converged = false;
};

void DrawLegend(cairo_t* cr, const internal::PlotLayout& layout, const LegendFlags& flags,
                double sigma) {
  std::vector<std::pair<LegendIcon, std::string>> items;
  if (flags.streamlines) items.emplace_back(LegendIcon::kLine, "streamlines of f");
  if (flags.level_sets) items.emplace_back(LegendIcon::kLevelSet, "level sets of V (Lyapunov)");
  if (flags.ellipses)
    items.emplace_back(LegendIcon::kGaussian, "Gaussians (" + FormatNumber(sigma) + "σ)");
  if (flags.demos) {
    items.emplace_back(LegendIcon::kDots,
                       flags.test_demos ? "training demos" : "demonstrations, one colour each");
  }
  if (flags.demos && flags.test_demos) {
    items.emplace_back(LegendIcon::kRing, "test demos (held out; their reproductions dashed)");
  }
  if (flags.reproductions) items.emplace_back(LegendIcon::kRedLine, "reproductions");
  if (flags.not_converged) items.emplace_back(LegendIcon::kCross, "did not reach x*");
  items.emplace_back(LegendIcon::kStar, "attractor x*");
  DrawLegendItems(cr, layout, items);
}

// The slice's value with 4 significant digits: enough to place it, short enough for the title.
std::string SliceText(double v) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.4g", v);
  return buf;
}

std::string ModelLine(const LpvDs& model, const Demonstrations* demos) {
  const LpvDsParameters& params = model.parameters();
  std::string line = "K = " + std::to_string(model.size()) +
                     ", M = " + std::to_string(model.dim()) + ", " +
                     (params.lyapunov == LyapunovType::kQlf ? "QLF" : "P-QLF") + ", ε = " + [&] {
                       char eps[32];  // three significant digits: a title, not a record
                       std::snprintf(eps, sizeof eps, "%.3g", params.stability_margin);
                       return std::string(eps);
                     }();
  if (demos != nullptr && !demos->empty()) {
    line += ", " + std::to_string(demos->size()) +
            (demos->size() == 1 ? " demonstration" : " demonstrations");
  }
  const StabilityReport report = model.CheckStability();
  line += report.stable ? ", stable" : ", NOT STABLE";
  return line;
}

void Render(cairo_t* cr, const LpvDs& model, const Demonstrations* demos,
            const PlotOptions& options, const internal::PlotLayout& layout) {
  const bool have_demos = demos != nullptr && !demos->empty();
  const double scale = std::clamp(options.panel_size / 720.0, 0.75, 3.0);

  SetColor(cr, kWhite);
  cairo_paint(cr);

  std::vector<Reproduction> reps;
  LegendFlags flags;
  flags.streamlines = options.show_streamlines;
  const int levels = options.LyapunovLevels(model.parameters().lyapunov);
  flags.level_sets = levels > 0;
  flags.ellipses = options.show_ellipses && model.size() > 0;
  flags.demos = have_demos && options.show_demonstrations;
  flags.test_demos = have_demos && !options.test_demos.empty();
  if (have_demos && options.show_reproductions) {
    SimulationOptions sim = options.simulation;
    double side = std::numeric_limits<double>::infinity();
    for (const internal::PlotPanel& p : layout.panels) side = std::min(side, p.span);
    sim.tolerance = std::min(sim.tolerance, options.reproduction_tolerance_fraction * side);
    for (const Trajectory& t : demos->trajectories()) {
      reps.push_back(Simulate(model, t.position.col(0), sim));
      if (!reps.back().converged) flags.not_converged = true;
    }
    flags.reproductions = true;
  }

  SpeedMap speeds;
  if (options.show_speed) speeds = ComputeSpeeds(model, layout);

  for (size_t i = 0; i < layout.panels.size(); ++i) {
    const internal::PlotPanel& p = layout.panels[i];
    cairo_save(cr);
    cairo_rectangle(cr, p.left, p.top, p.side, p.side);
    cairo_clip(cr);
    if (options.show_speed) DrawSpeed(cr, p, speeds.per_panel[i], speeds.vmax);
    const Mixture& mixture = model.parameters().mixture;
    if (flags.ellipses) {
      DrawEllipses(cr, mixture, p, options.sigma, 2.0 * scale, EllipsePart::kFill);
    }
    if (options.show_streamlines) DrawStreamlines(cr, model, p, options.streamline_density);
    DrawLevelSets(cr, model.parameters(), p, levels, scale);
    if (flags.ellipses) {
      DrawEllipses(cr, mixture, p, options.sigma, 2.0 * scale, EllipsePart::kOutline);
    }
    if (flags.demos) DrawDemonstrations(cr, *demos, p, scale, options);
    if (flags.reproductions) DrawReproductions(cr, reps, *demos, p, scale, options);
    if (flags.ellipses) DrawComponentLabels(cr, mixture, p, scale);
    const Eigen::Vector2d star = p.ToDevice(Project(model.parameters().attractor, p));
    DrawAttractor(cr, star.x(), star.y(), scale);
    cairo_restore(cr);
    DrawAxes(cr, p);
    if (layout.panels.size() > 1) {
      const int other = 3 - p.dim_x - p.dim_y;
      const std::string label = AxisName(p.dim_x) + "–" + AxisName(p.dim_y) +
                                " plane   (f on the slice " + AxisName(other) + " = " +
                                SliceText(p.slice) + ")";
      DrawText(cr, label, p.left + p.side / 2.0, p.top - 9.0, TextStyle{12.5, false, kText, 0.0},
               HAlign::kCenter, VAlign::kBottom);
    }
  }
  if (layout.perspective) {
    PerspectiveScene scene;
    scene.attractor = model.parameters().attractor;
    if (flags.ellipses) scene.mixture = &model.parameters().mixture;
    scene.sigma = options.sigma;
    if (flags.demos) scene.demos = demos;
    if (flags.reproductions) scene.reproductions = &reps;
    if (have_demos) {
      for (const Trajectory& t : demos->trajectories()) scene.test.push_back(IsTest(options, t.id));
    }
    DrawPerspective(cr, *layout.perspective, scene, scale);
  }
  if (options.show_speed) DrawColorbar(cr, layout, speeds.vmax);
  DrawLegend(cr, layout, flags, options.sigma);

  const double left = layout.panels.front().left;
  DrawText(cr, options.title.empty() ? "LPV-DS" : options.title, left, 30.0,
           TextStyle{19.0, true, kText, 0.0}, HAlign::kLeft, VAlign::kBaseline);
  std::string second = ModelLine(model, demos);
  if (!options.subtitle.empty()) second += "  ·  " + options.subtitle;
  DrawText(cr, second, left, 53.0, TextStyle{13.0, false, kSubtleText, 0.0}, HAlign::kLeft,
           VAlign::kBaseline);
}

}  // namespace

PlotLayout ComputePlotLayout(const LpvDs& model, const Demonstrations* demos,
                             const PlotOptions& options) {
  const bool perspective = model.dim() == 3 && options.show_perspective;
  const double colorbar = options.show_speed ? kColorbarWidth : 0.0;
  const int n_panels = model.dim() == 3 ? 3 : 1;
  // With the perspective panel a 2 x 2 grid, else a row.
  PlotLayout layout = perspective
                          ? LayoutFrame(n_panels, 4, 2, options.panel_size, colorbar)
                          : LayoutFrame(n_panels, n_panels, n_panels, options.panel_size, colorbar);
  const LpvDsParameters& params = model.parameters();
  for (PlotPanel& p : layout.panels) {
    // The data box: demonstrations, components (their ellipses when drawn) and the attractor.
    Bounds b;
    b.Grow(Project(params.attractor, p));
    GrowByMixture(b, params.mixture, p, options.show_ellipses, options.sigma);
    if (demos != nullptr && !demos->empty()) {
      for (const Trajectory& t : demos->trajectories()) {
        for (Eigen::Index c = 0; c < t.position.cols(); ++c) b.Grow(Project(t.position.col(c), p));
      }
    }
    FitDataBox(p, b, params.mixture, options.margin);
  }
  if (model.dim() == 3) {
    // f is drawn on the plane through the data: the median of the demonstrations' third
    // coordinate (x*'s without demonstrations), so that the field shown is where the motion is.
    for (PlotPanel& p : layout.panels) {
      const int other = 3 - p.dim_x - p.dim_y;
      std::vector<double> values;
      if (demos != nullptr) {
        for (const Trajectory& t : demos->trajectories()) {
          for (Eigen::Index c = 0; c < t.position.cols(); ++c)
            values.push_back(t.position(other, c));
        }
      }
      if (values.empty()) {
        p.slice = params.attractor(other);
      } else {
        const auto mid = values.begin() + static_cast<std::ptrdiff_t>(values.size() / 2);
        std::nth_element(values.begin(), mid, values.end());
        p.slice = *mid;
      }
    }
  }
  if (perspective) {
    std::vector<Eigen::Vector3d> points = {params.attractor};
    if (demos != nullptr) {
      for (const Trajectory& t : demos->trajectories()) {
        for (Eigen::Index c = 0; c < t.position.cols(); ++c) points.emplace_back(t.position.col(c));
      }
    }
    Eigen::Vector3d lo;
    Eigen::Vector3d hi;
    FitDataCube(points, params.mixture, options.show_ellipses, options.sigma, options.margin, lo,
                hi);
    const PlotArea area = CellPlotArea(3, 2, options.panel_size);
    layout.perspective =
        MakePerspectiveView(lo, hi, options.perspective_azimuth, options.perspective_elevation,
                            area.left, area.top, area.side);
  }
  return layout;
}

}  // namespace internal

using internal::FormatForPath;
using internal::ImageFormat;
using internal::kMaxPanelSize;
using internal::kMinPanelSize;
using internal::Render;
using internal::WriteFigure;

void PlotOptions::Validate() const {
  ATTRACTOR_THROW_UNLESS(panel_size >= kMinPanelSize && panel_size <= kMaxPanelSize,
                         "PlotOptions.panel_size = " + std::to_string(panel_size) +
                             ": must be in [" + std::to_string(kMinPanelSize) + ", " +
                             std::to_string(kMaxPanelSize) + "]");
  ATTRACTOR_THROW_UNLESS(std::isfinite(sigma) && sigma > 0.0 && sigma <= 10.0,
                         "PlotOptions.sigma = " + FormatNumber(sigma) + ": must be in (0, 10]");
  ATTRACTOR_THROW_UNLESS(
      std::isfinite(streamline_density) && streamline_density > 0.0 && streamline_density <= 5.0,
      "PlotOptions.streamline_density = " + FormatNumber(streamline_density) +
          ": must be in (0, 5]");
  ATTRACTOR_THROW_UNLESS(std::isfinite(reproduction_tolerance_fraction) &&
                             reproduction_tolerance_fraction > 0.0 &&
                             reproduction_tolerance_fraction <= 1.0,
                         "PlotOptions.reproduction_tolerance_fraction = " +
                             FormatNumber(reproduction_tolerance_fraction) + ": must be in (0, 1]");
  ATTRACTOR_THROW_UNLESS(std::isfinite(margin) && margin >= 0.0 && margin <= 1.0,
                         "PlotOptions.margin = " + FormatNumber(margin) + ": must be in [0, 1]");
  ATTRACTOR_THROW_UNLESS(
      std::isfinite(perspective_azimuth) && std::abs(perspective_azimuth) <= 360.0,
      "PlotOptions.perspective_azimuth = " + FormatNumber(perspective_azimuth) +
          ": must be in [-360, 360] (degrees)");
  ATTRACTOR_THROW_UNLESS(
      std::isfinite(perspective_elevation) && std::abs(perspective_elevation) < 90.0,
      "PlotOptions.perspective_elevation = " + FormatNumber(perspective_elevation) +
          ": must be in (-90, 90) (degrees)");
  ATTRACTOR_THROW_UNLESS(lyapunov_levels >= -1 && lyapunov_levels <= 50,
                         "PlotOptions.lyapunov_levels = " + std::to_string(lyapunov_levels) +
                             ": must be in [-1, 50] (-1: 8 for a P-QLF model, none for a QLF)");
  simulation.Validate();
}

int PlotOptions::LyapunovLevels(LyapunovType lyapunov) const {
  if (lyapunov_levels >= 0) return lyapunov_levels;
  return lyapunov == LyapunovType::kPqlf ? 8 : 0;
}

namespace {

// PlotModel's checks of its inputs (the path's extension aside).
void CheckPlotInputs(const LpvDs& model, const Demonstrations* demos, const PlotOptions& options) {
  ATTRACTOR_THROW_UNLESS(model.dim() == 2 || model.dim() == 3,
                         "plot: model dimension M = " + std::to_string(model.dim()) +
                             ": only 2-D and 3-D models can be plotted");
  const std::vector<int> ids = demos != nullptr ? demos->ids() : std::vector<int>();
  for (const int id : options.test_demos) {
    const bool known = std::find(ids.begin(), ids.end(), id) != ids.end();
    ATTRACTOR_THROW_UNLESS(
        known, "plot: test demo " + std::to_string(id) + " is not among the demonstrations drawn");
  }
  if (demos != nullptr && !demos->empty()) {
    ATTRACTOR_THROW_UNLESS(demos->dim() == model.dim(),
                           "plot: demonstrations have dimension " + std::to_string(demos->dim()) +
                               ", the model " + std::to_string(model.dim()) +
                               ": they must be equal");
  }
  options.Validate();
}

}  // namespace

void PlotModel(const LpvDs& model, const Demonstrations* demos, const PlotOptions& options,
               const std::string& path) {
  const ImageFormat format = FormatForPath(path);
  CheckPlotInputs(model, demos, options);
  const internal::PlotLayout layout = internal::ComputePlotLayout(model, demos, options);
  WriteFigure(path, format, layout,
              [&](cairo_t* cr) { Render(cr, model, demos, options, layout); });
}

SvgFigure PlotModelSvg(const LpvDs& model, const Demonstrations* demos,
                       const PlotOptions& options) {
  CheckPlotInputs(model, demos, options);
  const internal::PlotLayout layout = internal::ComputePlotLayout(model, demos, options);
  SvgFigure figure;
  figure.svg =
      internal::RenderSvg(layout, [&](cairo_t* cr) { Render(cr, model, demos, options, layout); });
  figure.width = layout.width;
  figure.height = layout.height;
  for (const internal::PlotPanel& p : layout.panels) {
    figure.panels.push_back(
        FigurePanel{p.dim_x, p.dim_y, p.left, p.top, p.side, p.lo.x(), p.lo.y(), p.span});
  }
  return figure;
}

}  // namespace attractor::core
