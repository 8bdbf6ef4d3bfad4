// PlotClustering: the figure of a clustering (points by component, left-out points, Gaussians,
// trajectories).

#include <cairo.h>

#include <Eigen/Core>
#include <algorithm>
#include <cctype>
#include <cmath>
#include <string>
#include <utility>
#include <vector>

#include "attractor/model/error.hpp"
#include "attractor/model/format.hpp"
#include "attractor/plot/plot.hpp"
#include "plot_axes_internal.hpp"
#include "plot_cairo_internal.hpp"
#include "plot_internal.hpp"
#include "plot_layers_internal.hpp"

namespace attractor::core {
namespace internal {
namespace {

// A count with thousands separators: 7000 -> "7,000".
std::string Count(int n) {
  const std::string digits = std::to_string(n);
  std::string out;
  for (size_t i = 0; i < digits.size(); ++i) {
    if (i > 0 && std::isdigit(static_cast<unsigned char>(digits[i - 1])) &&
        (digits.size() - i) % 3 == 0) {
      out.push_back(',');
    }
    out.push_back(digits[i]);
  }
  return out;
}

// [begin, end) ranges of the demonstrations in a point set: runs of consecutive points with one
// demo id and increasing sample index (as far as these are given).
std::vector<std::pair<int, int>> TrajectoryRuns(const PointSet& points) {
  const int n = points.size();
  std::vector<std::pair<int, int>> runs;
  int begin = 0;
  for (int i = 1; i <= n; ++i) {
    const auto u = static_cast<size_t>(i);
    if (i == n || (!points.demo.empty() && points.demo[u] != points.demo[u - 1]) ||
        (!points.sample.empty() && points.sample[u] <= points.sample[u - 1])) {
      runs.emplace_back(begin, i);
      begin = i;
    }
  }
  return runs;
}

void DrawTrajectories(cairo_t* cr, const PointSet& points, const internal::PlotPanel& p,
                      double scale) {
  for (const auto& [begin, end] : TrajectoryRuns(points)) {
    if (end - begin < 2) continue;
    for (int n = begin; n < end; ++n) {
      const Eigen::Vector2d q = Clamp(p.ToDevice(Project(points.position.col(n), p)));
      if (n == begin) {
        cairo_move_to(cr, q.x(), q.y());
      } else {
        cairo_line_to(cr, q.x(), q.y());
      }
    }
  }
  SetColor(cr, kStreamline, 0.6);
  cairo_set_line_width(cr, 0.8 * scale);
  cairo_set_line_cap(cr, CAIRO_LINE_CAP_ROUND);
  cairo_set_line_join(cr, CAIRO_LINE_JOIN_ROUND);
  cairo_stroke(cr);
}

// One filled path per component: the points with clustered[n] == `of_clustered`.
void DrawClusterPoints(cairo_t* cr, const PointSet& points, const std::vector<int>& labels,
                       const std::vector<bool>& clustered, int n_components,
                       const internal::PlotPanel& p, bool of_clustered, double scale) {
  const double radius = (of_clustered ? 2.6 : 1.6) * scale;
  for (int k = 0; k < n_components; ++k) {
    bool any = false;
    for (int n = 0; n < points.size(); ++n) {
      const auto u = static_cast<size_t>(n);
      if (labels[u] != k) continue;
      if ((clustered.empty() || clustered[u]) != of_clustered) continue;
      const Eigen::Vector2d q = Clamp(p.ToDevice(Project(points.position.col(n), p)));
      cairo_new_sub_path(cr);
      cairo_arc(cr, q.x(), q.y(), radius, 0.0, 2.0 * M_PI);
      any = true;
    }
    if (!any) continue;
    const Rgb c = ComponentColor(k);
    SetColor(cr, of_clustered ? c : Lighten(c, 0.55));
    cairo_fill(cr);
  }
}

void RenderClustering(cairo_t* cr, const PointSet& points, const std::vector<int>& labels,
                      const std::vector<bool>& clustered, const Mixture& mixture,
                      const ClusteringPlotOptions& options, const internal::PlotLayout& layout) {
  const double scale = std::clamp(options.panel_size / 720.0, 0.75, 3.0);
  const bool any_left_out = std::find(clustered.begin(), clustered.end(), false) != clustered.end();
  const bool trajectories = options.show_trajectories && points.size() > 1;

  SetColor(cr, kWhite);
  cairo_paint(cr);

  for (const internal::PlotPanel& p : layout.panels) {
    cairo_save(cr);
    cairo_rectangle(cr, p.left, p.top, p.side, p.side);
    cairo_clip(cr);
    if (options.show_ellipses) {
      DrawEllipses(cr, mixture, p, options.sigma, 2.0 * scale, EllipsePart::kFill);
    }
    if (trajectories) DrawTrajectories(cr, points, p, scale);
    // Left out first: the clustered points, which the mixture is made of, stay on top.
    if (any_left_out) {
      DrawClusterPoints(cr, points, labels, clustered, mixture.size(), p, false, scale);
    }
    DrawClusterPoints(cr, points, labels, clustered, mixture.size(), p, true, scale);
    if (options.show_ellipses) {
      DrawEllipses(cr, mixture, p, options.sigma, 2.0 * scale, EllipsePart::kOutline);
      DrawComponentLabels(cr, mixture, p, scale, true);
    }
    cairo_restore(cr);
    DrawAxes(cr, p);
    if (layout.panels.size() > 1) {
      DrawText(cr, AxisName(p.dim_x) + "–" + AxisName(p.dim_y) + " plane", p.left + p.side / 2.0,
               p.top - 9.0, TextStyle{12.5, false, kText, 0.0}, HAlign::kCenter, VAlign::kBottom);
    }
  }

  std::vector<std::pair<LegendIcon, std::string>> items;
  items.emplace_back(LegendIcon::kClustered, "clustered points");
  if (any_left_out) items.emplace_back(LegendIcon::kLeftOut, "left out by the data budget");
  if (options.show_ellipses) {
    items.emplace_back(LegendIcon::kGaussian, "Gaussians (" + FormatNumber(options.sigma) + "σ)");
  }
  if (trajectories) items.emplace_back(LegendIcon::kTrajectory, "demonstrations");
  DrawLegendItems(cr, layout, items);

  const double left = layout.panels.front().left;
  DrawText(cr, options.title.empty() ? "Clustering" : options.title, left, 30.0,
           TextStyle{19.0, true, kText, 0.0}, HAlign::kLeft, VAlign::kBaseline);
  std::string second = internal::ClusteringLine(points, clustered, mixture);
  if (!options.subtitle.empty()) second += "  ·  " + options.subtitle;
  DrawText(cr, second, left, 53.0, TextStyle{13.0, false, kSubtleText, 0.0}, HAlign::kLeft,
           VAlign::kBaseline);
}

}  // namespace

PlotLayout ComputeClusteringLayout(const PointSet& points, const Mixture& mixture,
                                   const ClusteringPlotOptions& options) {
  const int n_panels = points.dim() == 3 ? 3 : 1;  // in a row
  PlotLayout layout = LayoutFrame(n_panels, n_panels, n_panels, options.panel_size, 0.0);
  for (PlotPanel& p : layout.panels) {
    // The data box: every point, clustered or not, and the components (their ellipses when
    // drawn).
    Bounds b;
    for (Eigen::Index n = 0; n < points.position.cols(); ++n) {
      b.Grow(Project(points.position.col(n), p));
    }
    GrowByMixture(b, mixture, p, options.show_ellipses, options.sigma);
    FitDataBox(p, b, mixture, options.margin);
  }
  return layout;
}

std::string ClusteringLine(const PointSet& points, const std::vector<bool>& clustered,
                           const Mixture& mixture) {
  const int n = points.size();
  std::string line =
      "K = " + std::to_string(mixture.size()) + ", M = " + std::to_string(points.dim());
  if (!points.demo.empty()) {
    std::vector<int> ids = points.demo;
    std::sort(ids.begin(), ids.end());
    const auto n_demos = std::unique(ids.begin(), ids.end()) - ids.begin();
    line += ", " + std::to_string(n_demos) + (n_demos == 1 ? " demo" : " demos");
  }
  const int n_clustered =
      clustered.empty() ? n
                        : static_cast<int>(std::count(clustered.begin(), clustered.end(), true));
  if (n_clustered == n) {
    line += n == 1 ? ", 1 point clustered" : ", all " + Count(n) + " points clustered";
  } else {
    line += ", " + Count(n_clustered) + " of " + Count(n) + " points clustered";
  }
  return line;
}

}  // namespace internal

using internal::FormatForPath;
using internal::ImageFormat;
using internal::kMaxPanelSize;
using internal::kMinPanelSize;
using internal::RenderClustering;
using internal::WriteFigure;

void ClusteringPlotOptions::Validate() const {
  ATTRACTOR_THROW_UNLESS(panel_size >= kMinPanelSize && panel_size <= kMaxPanelSize,
                         "ClusteringPlotOptions.panel_size = " + std::to_string(panel_size) +
                             ": must be in [" + std::to_string(kMinPanelSize) + ", " +
                             std::to_string(kMaxPanelSize) + "]");
  ATTRACTOR_THROW_UNLESS(
      std::isfinite(sigma) && sigma > 0.0 && sigma <= 10.0,
      "ClusteringPlotOptions.sigma = " + FormatNumber(sigma) + ": must be in (0, 10]");
  ATTRACTOR_THROW_UNLESS(
      std::isfinite(margin) && margin >= 0.0 && margin <= 1.0,
      "ClusteringPlotOptions.margin = " + FormatNumber(margin) + ": must be in [0, 1]");
}

void PlotClustering(const PointSet& points, const std::vector<int>& labels,
                    const std::vector<bool>& clustered, const Mixture& mixture,
                    const ClusteringPlotOptions& options, const std::string& path) {
  const ImageFormat format = FormatForPath(path);
  const int n = points.size();
  const int m = points.dim();
  ATTRACTOR_THROW_UNLESS(n > 0, "plot: points is empty (N = 0, points.position is " +
                                    std::to_string(m) + " x 0): need at least one point");
  ATTRACTOR_THROW_UNLESS(m == 2 || m == 3, "plot: points dimension M = " + std::to_string(m) +
                                               ": only 2-D and 3-D points can be plotted");
  ATTRACTOR_THROW_UNLESS(points.demo.empty() || static_cast<int>(points.demo.size()) == n,
                         "plot: points.demo has " + std::to_string(points.demo.size()) +
                             " entries for N = " + std::to_string(n) + " points: must be 0 or N");
  ATTRACTOR_THROW_UNLESS(points.sample.empty() || static_cast<int>(points.sample.size()) == n,
                         "plot: points.sample has " + std::to_string(points.sample.size()) +
                             " entries for N = " + std::to_string(n) + " points: must be 0 or N");
  for (int i = 0; i < n; ++i) {
    for (int d = 0; d < m; ++d) {
      ATTRACTOR_THROW_UNLESS(std::isfinite(points.position(d, i)),
                             "plot: points.position(" + std::to_string(d) + ", " +
                                 std::to_string(i) + ") = " + FormatNumber(points.position(d, i)) +
                                 ": must be finite");
    }
  }
  try {
    mixture.Validate();
  } catch (const InvalidArgument& e) {
    throw InvalidArgument(std::string("plot: mixture: ") + e.what());
  }
  const int k = mixture.size();
  ATTRACTOR_THROW_UNLESS(mixture.dim() == m,
                         "plot: mixture dimension " + std::to_string(mixture.dim()) +
                             ", points M = " + std::to_string(m) + ": they must be equal");
  ATTRACTOR_THROW_UNLESS(static_cast<int>(labels.size()) == n,
                         "plot: labels has " + std::to_string(labels.size()) + " entries for N = " +
                             std::to_string(n) + " points: must be N (one per point)");
  for (int i = 0; i < n; ++i) {
    const int label = labels[static_cast<size_t>(i)];
    ATTRACTOR_THROW_UNLESS(label >= 0 && label < k,
                           "plot: labels[" + std::to_string(i) + "] = " + std::to_string(label) +
                               ": must be in [0, K) with K = " + std::to_string(k) +
                               " (the mixture's components)");
  }
  ATTRACTOR_THROW_UNLESS(clustered.empty() || static_cast<int>(clustered.size()) == n,
                         "plot: clustered has " + std::to_string(clustered.size()) +
                             " entries for N = " + std::to_string(n) +
                             " points: must be 0 (all clustered) or N");
  options.Validate();

  const internal::PlotLayout layout = internal::ComputeClusteringLayout(points, mixture, options);
  WriteFigure(path, format, layout, [&](cairo_t* cr) {
    RenderClustering(cr, points, labels, clustered, mixture, options, layout);
  });
}

}  // namespace attractor::core
