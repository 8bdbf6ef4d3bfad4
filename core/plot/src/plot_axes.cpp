// Panel layout, data boxes and axes shared by both figures.

#include <cairo.h>

#include <Eigen/Core>
#include <algorithm>
#include <array>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <string>
#include <vector>

#include "plot_axes_internal.hpp"
#include "plot_cairo_internal.hpp"
#include "plot_internal.hpp"

namespace attractor::core::internal {

std::string AxisName(int dim) {
  static const std::array<const char*, 3> kNames = {"x₁", "x₂", "x₃"};
  return kNames[static_cast<size_t>(dim)];
}

Ticks NiceTicks(double lo, double hi, int target) {
  Ticks ticks;
  const double range = hi - lo;
  if (!(range > 0.0) || !std::isfinite(range)) return ticks;
  const double raw = range / std::max(target, 1);
  const double mag = std::pow(10.0, std::floor(std::log10(raw)));
  const double f = raw / mag;
  const double nice = f < 1.5 ? 1.0 : f < 2.25 ? 2.0 : f < 3.5 ? 2.5 : f < 7.5 ? 5.0 : 10.0;
  const double step = nice * mag;
  for (double v = std::ceil(lo / step - 1e-9) * step; v <= hi + 1e-9 * step; v += step) {
    ticks.values.push_back(std::abs(v) < 1e-9 * step ? 0.0 : v);
  }
  for (ticks.decimals = 0; ticks.decimals < 8; ++ticks.decimals) {
    const double scaled = step * std::pow(10.0, ticks.decimals);
    if (std::abs(scaled - std::round(scaled)) < 1e-6 * std::max(1.0, scaled)) break;
  }
  return ticks;
}

std::string TickLabel(double value, int decimals) {
  std::array<char, 64> buf{};
  std::snprintf(buf.data(), buf.size(), "%.*f", decimals, value);
  const char* text = buf.data();
  if (std::strspn(text, "-0.") == std::strlen(text)) return "0";  // no "-0"
  // A real minus sign reads better than a hyphen.
  if (text[0] == '-') return std::string("−") + (text + 1);
  return text;
}

void DrawAxes(cairo_t* cr, const internal::PlotPanel& p) {
  const TextStyle tick_style{12.0, false, kText, 0.0};
  const TextStyle label_style{15.0, false, kText, 0.0};
  cairo_set_line_cap(cr, CAIRO_LINE_CAP_SQUARE);
  SetColor(cr, kText);
  cairo_set_line_width(cr, 1.0);
  // Align the frame to the pixel grid.
  const double l = std::round(p.left) + 0.5;
  const double t = std::round(p.top) + 0.5;
  const double s = std::round(p.side);
  cairo_rectangle(cr, l, t, s, s);
  cairo_stroke(cr);

  const int target = std::max(3, static_cast<int>(p.side / 90.0));
  const Ticks tx = NiceTicks(p.lo.x(), p.lo.x() + p.span, target);
  for (double v : tx.values) {
    const double x = p.ToDevice({v, p.lo.y()}).x();
    cairo_move_to(cr, x, t + s);
    cairo_line_to(cr, x, t + s + 5.0);
    cairo_stroke(cr);
    DrawText(cr, TickLabel(v, tx.decimals), x, t + s + 9.0, tick_style, HAlign::kCenter,
             VAlign::kTop);
  }
  const Ticks ty = NiceTicks(p.lo.y(), p.lo.y() + p.span, target);
  for (double v : ty.values) {
    const double y = p.ToDevice({p.lo.x(), v}).y();
    cairo_move_to(cr, l, y);
    cairo_line_to(cr, l - 5.0, y);
    cairo_stroke(cr);
    DrawText(cr, TickLabel(v, ty.decimals), l - 8.0, y, tick_style, HAlign::kRight,
             VAlign::kMiddle);
  }
  DrawText(cr, AxisName(p.dim_x), p.left + p.side / 2.0, t + s + 30.0, label_style, HAlign::kCenter,
           VAlign::kTop);
  DrawText(cr, AxisName(p.dim_y), p.left - 58.0, p.top + p.side / 2.0, label_style, HAlign::kCenter,
           VAlign::kMiddle, -M_PI / 2.0);
}

Eigen::Vector2d Project(const Eigen::Ref<const Eigen::VectorXd>& x, const internal::PlotPanel& p) {
  return {x(p.dim_x), x(p.dim_y)};
}

std::vector<Eigen::Vector2d> ToDevice(const internal::PlotPanel& p,
                                      const std::vector<Eigen::Vector2d>& data) {
  std::vector<Eigen::Vector2d> out;
  out.reserve(data.size());
  for (const Eigen::Vector2d& q : data) out.push_back(Clamp(p.ToDevice(q)));
  return out;
}

std::vector<Eigen::Vector2d> PathToDevice(const internal::PlotPanel& p,
                                          const Eigen::MatrixXd& path) {
  std::vector<Eigen::Vector2d> out;
  out.reserve(static_cast<size_t>(path.cols()));
  for (Eigen::Index i = 0; i < path.cols(); ++i) {
    out.push_back(Clamp(p.ToDevice(Project(path.col(i), p))));
  }
  return out;
}

PlotArea CellPlotArea(int cell, int columns, double size) {
  const int row = cell / columns;
  const int column = cell % columns;
  return {column * size + kPanelLeft, kTitleHeight + row * size + kPanelTop,
          size - kPanelLeft - kPanelRight};
}

internal::PlotLayout LayoutFrame(int n_panels, int n_cells, int columns, double size,
                                 double extra_width) {
  static constexpr std::array<std::array<int, 2>, 3> kPlanes = {{{0, 1}, {0, 2}, {1, 2}}};
  const int rows = (n_cells + columns - 1) / columns;
  internal::PlotLayout layout;
  layout.title_height = kTitleHeight;
  layout.colorbar_left = columns * size;
  layout.width = static_cast<int>(columns * size + extra_width);
  layout.legend_top = kTitleHeight + rows * size;
  layout.height = static_cast<int>(kTitleHeight + rows * size + kLegendHeight);
  for (int i = 0; i < n_panels; ++i) {
    internal::PlotPanel p;
    p.dim_x = kPlanes[static_cast<size_t>(i)][0];
    p.dim_y = kPlanes[static_cast<size_t>(i)][1];
    const PlotArea area = CellPlotArea(i, columns, size);
    p.left = area.left;
    p.top = area.top;
    p.side = area.side;
    layout.panels.push_back(p);
  }
  return layout;
}

void GrowByMixture(Bounds& b, const Mixture& mixture, const internal::PlotPanel& p, bool ellipses,
                   double sigma) {
  for (int k = 0; k < mixture.size(); ++k) {
    const Eigen::Vector2d mu = Project(mixture.means[static_cast<size_t>(k)], p);
    b.Grow(mu);
    if (ellipses) {
      // The ellipse's bounding box: mean +- sigma * standard deviation on each axis.
      const Eigen::MatrixXd& cov = mixture.covariances[static_cast<size_t>(k)];
      const Eigen::Vector2d half =
          sigma * Eigen::Vector2d(cov(p.dim_x, p.dim_x), cov(p.dim_y, p.dim_y)).cwiseSqrt();
      b.Grow(mu - half);
      b.Grow(mu + half);
    }
  }
}

void FitDataBox(internal::PlotPanel& p, const Bounds& b, const Mixture& mixture, double margin) {
  const bool empty = !(b.lo.x() <= b.hi.x());
  double extent = empty ? 0.0 : (b.hi - b.lo).maxCoeff();
  if (!(extent > 0.0)) {
    // A single point: show a unit box, or the covariances' scale when there are any.
    extent = 1.0;
    for (const Eigen::MatrixXd& cov : mixture.covariances) {
      extent =
          std::max(extent, 4.0 * std::sqrt(std::max(cov(p.dim_x, p.dim_x), cov(p.dim_y, p.dim_y))));
    }
  }
  const Eigen::Vector2d centre =
      empty ? Eigen::Vector2d::Zero() : Eigen::Vector2d(0.5 * (b.lo + b.hi));
  p.span = extent * (1.0 + 2.0 * margin);
  p.lo = centre - Eigen::Vector2d::Constant(0.5 * p.span);
}

}  // namespace attractor::core::internal
