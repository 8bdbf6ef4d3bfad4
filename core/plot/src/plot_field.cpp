// The model's field on a panel: speed sampling and background, colour bar, streamlines.

#include <cairo.h>

#include <Eigen/Core>
#include <algorithm>
#include <array>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <utility>
#include <vector>

#include "plot_axes_internal.hpp"
#include "plot_cairo_internal.hpp"
#include "plot_field_internal.hpp"
#include "plot_internal.hpp"

namespace attractor::core::internal {
namespace {

constexpr int kSpeedGrid = 180;  // speed samples per axis of a panel

// Pale sequential map for the speed background: white (slow) to light blue (fast), light enough
// that grey streamlines and black dots stay readable on every shade.
Rgb SpeedColor(double t) {
  static constexpr std::array<Rgb, 4> kStops = {{
      {1.000, 1.000, 1.000},
      {0.925, 0.953, 0.984},
      {0.831, 0.894, 0.957},
      {0.690, 0.812, 0.910},
  }};
  t = std::clamp(t, 0.0, 1.0) * static_cast<double>(kStops.size() - 1);
  const size_t i = std::min(static_cast<size_t>(t), kStops.size() - 2);
  const double w = t - static_cast<double>(i);
  const Rgb& a = kStops[i];
  const Rgb& b = kStops[i + 1];
  return {a.r + w * (b.r - a.r), a.g + w * (b.g - a.g), a.b + w * (b.b - a.b)};
}

// The planar field of a panel: f on the panel's slice (in 3-D, the plane through the data at
// PlotPanel::slice; x*'s coordinate when unset), its in-plane components.
class SliceField {
 public:
  SliceField(const LpvDs& model, const internal::PlotPanel& p)
      : model_(model),
        ws_(model),
        x_(model.parameters().attractor),
        xdot_(model.dim()),
        dim_x_(p.dim_x),
        dim_y_(p.dim_y) {
    if (model.dim() == 3 && std::isfinite(p.slice)) x_(3 - p.dim_x - p.dim_y) = p.slice;
  }

  Eigen::Vector2d operator()(const Eigen::Vector2d& p) {
    x_(dim_x_) = p.x();
    x_(dim_y_) = p.y();
    model_.Evaluate(x_, ws_, xdot_);
    return {xdot_(dim_x_), xdot_(dim_y_)};
  }

 private:
  const LpvDs& model_;
  LpvDsWorkspace ws_;
  Eigen::VectorXd x_;
  Eigen::VectorXd xdot_;
  int dim_x_;
  int dim_y_;
};

}  // namespace

SpeedMap ComputeSpeeds(const LpvDs& model, const internal::PlotLayout& layout) {
  SpeedMap map;
  std::vector<double> all;
  for (const internal::PlotPanel& p : layout.panels) {
    SliceField field(model, p);
    std::vector<double> speeds(static_cast<size_t>(kSpeedGrid * kSpeedGrid));
    for (int row = 0; row < kSpeedGrid; ++row) {
      const double y = p.lo.y() + p.span * (1.0 - (row + 0.5) / kSpeedGrid);
      for (int col = 0; col < kSpeedGrid; ++col) {
        const double x = p.lo.x() + p.span * (col + 0.5) / kSpeedGrid;
        const double v = field({x, y}).norm();
        speeds[static_cast<size_t>(row) * kSpeedGrid + static_cast<size_t>(col)] =
            std::isfinite(v) ? v : 0.0;
      }
    }
    all.insert(all.end(), speeds.begin(), speeds.end());
    map.per_panel.push_back(std::move(speeds));
  }
  // Robust top of the scale: the 99th percentile, so one fast corner does not wash out the rest.
  if (!all.empty()) {
    const size_t q =
        std::min(all.size() - 1, static_cast<size_t>(0.99 * static_cast<double>(all.size())));
    std::nth_element(all.begin(), all.begin() + static_cast<std::ptrdiff_t>(q), all.end());
    map.vmax = all[q];
  }
  if (!(map.vmax > 0.0)) map.vmax = 1.0;
  return map;
}

void DrawSpeed(cairo_t* cr, const internal::PlotPanel& p, const std::vector<double>& speeds,
               double vmax) {
  SurfacePtr img(cairo_image_surface_create(CAIRO_FORMAT_RGB24, kSpeedGrid, kSpeedGrid));
  cairo_surface_flush(img.get());
  unsigned char* data = cairo_image_surface_get_data(img.get());
  const int stride = cairo_image_surface_get_stride(img.get());
  for (int row = 0; row < kSpeedGrid; ++row) {
    auto* line = reinterpret_cast<std::uint32_t*>(data + static_cast<std::ptrdiff_t>(row) * stride);
    for (int col = 0; col < kSpeedGrid; ++col) {
      const Rgb c = SpeedColor(
          speeds[static_cast<size_t>(row) * kSpeedGrid + static_cast<size_t>(col)] / vmax);
      const auto r = static_cast<std::uint32_t>(std::lround(255.0 * c.r));
      const auto g = static_cast<std::uint32_t>(std::lround(255.0 * c.g));
      const auto b = static_cast<std::uint32_t>(std::lround(255.0 * c.b));
      line[col] = 0xff000000u | (r << 16) | (g << 8) | b;
    }
  }
  cairo_surface_mark_dirty(img.get());
  cairo_save(cr);
  cairo_rectangle(cr, p.left, p.top, p.side, p.side);
  cairo_clip(cr);
  cairo_translate(cr, p.left, p.top);
  cairo_scale(cr, p.side / kSpeedGrid, p.side / kSpeedGrid);
  cairo_set_source_surface(cr, img.get(), 0.0, 0.0);
  cairo_pattern_set_filter(cairo_get_source(cr), CAIRO_FILTER_BILINEAR);
  cairo_pattern_set_extend(cairo_get_source(cr), CAIRO_EXTEND_PAD);
  cairo_paint(cr);
  cairo_restore(cr);
}

void DrawColorbar(cairo_t* cr, const internal::PlotLayout& layout, double vmax) {
  const internal::PlotPanel& p = layout.panels.front();  // beside the first row
  const double x = layout.colorbar_left + 12.0;
  const double w = 14.0;
  const double top = p.top;
  const double h = p.side;
  cairo_pattern_t* grad = cairo_pattern_create_linear(0.0, top + h, 0.0, top);
  for (int i = 0; i <= 16; ++i) {
    const double t = i / 16.0;
    const Rgb c = SpeedColor(t);
    cairo_pattern_add_color_stop_rgb(grad, t, c.r, c.g, c.b);
  }
  cairo_rectangle(cr, x, top, w, h);
  cairo_set_source(cr, grad);
  cairo_fill(cr);
  cairo_pattern_destroy(grad);
  SetColor(cr, kText);
  cairo_set_line_width(cr, 1.0);
  cairo_rectangle(cr, std::round(x) + 0.5, std::round(top) + 0.5, std::round(w), std::round(h));
  cairo_stroke(cr);
  const Ticks ticks = NiceTicks(0.0, vmax, 5);
  const TextStyle style{11.0, false, kText, 0.0};
  for (double v : ticks.values) {
    const double y = top + h * (1.0 - v / vmax);
    cairo_move_to(cr, x + w, y);
    cairo_line_to(cr, x + w + 4.0, y);
    cairo_stroke(cr);
    DrawText(cr, TickLabel(v, ticks.decimals), x + w + 7.0, y, style, HAlign::kLeft,
             VAlign::kMiddle);
  }
  DrawText(cr, "speed ‖f‖", x + w / 2.0 + 8.0, top - 9.0, TextStyle{12.0, false, kText, 0.0},
           HAlign::kCenter, VAlign::kBottom);
}

void DrawStreamlines(cairo_t* cr, const LpvDs& model, const internal::PlotPanel& p,
                     double density) {
  SliceField field(model, p);
  const Eigen::Vector2d attractor = Project(model.parameters().attractor, p);
  const auto lines = internal::ComputeStreamlines(
      [&field](const Eigen::Vector2d& q) { return field(q); }, p.lo, p.span, attractor, density);
  cairo_set_line_cap(cr, CAIRO_LINE_CAP_ROUND);
  cairo_set_line_join(cr, CAIRO_LINE_JOIN_ROUND);
  const double width = std::clamp(p.side / 620.0, 0.8, 2.5);
  const double arrow = 7.5 * width;
  const double arrow_spacing = p.side / 3.2;
  for (const auto& line : lines) {
    const std::vector<Eigen::Vector2d> dev = ToDevice(p, line);
    SetColor(cr, kStreamline, 0.85);
    cairo_set_line_width(cr, width);
    PolylinePath(cr, dev);
    cairo_stroke(cr);
    // Arrowheads: one at the middle of a short line, evenly spaced along a long one.
    std::vector<double> arc(dev.size(), 0.0);
    for (size_t i = 1; i < dev.size(); ++i) arc[i] = arc[i - 1] + (dev[i] - dev[i - 1]).norm();
    const double total = arc.back();
    if (total < 3.0 * arrow) continue;
    const int n_arrows = std::max(1, static_cast<int>(std::round(total / arrow_spacing)));
    SetColor(cr, kStreamline, 0.95);
    for (int a = 0; a < n_arrows; ++a) {
      const double target = total * (a + 0.5) / n_arrows + 0.5 * arrow;
      const auto it = std::lower_bound(arc.begin(), arc.end(), target);
      if (it == arc.end() || it == arc.begin()) continue;
      const auto i = static_cast<size_t>(it - arc.begin());
      // Tangent over a few device units around the tip, robust to tiny steps.
      size_t j = i;
      while (j > 0 && arc[i] - arc[j] < arrow) --j;
      const Eigen::Vector2d d = dev[i] - dev[j];
      if (d.norm() <= 1e-9) continue;
      DrawArrowhead(cr, dev[i], d.normalized(), arrow, 0.42 * arrow);
    }
  }
}

std::vector<std::vector<Eigen::Vector2d>> ComputeStreamlines(const PlaneField& field,
                                                             const Eigen::Vector2d& lo, double span,
                                                             const Eigen::Vector2d& attractor,
                                                             double density) {
  // Work in the unit box u = (x - lo) / span; directions are unchanged (equal scaling).
  const int n = std::max(4, static_cast<int>(std::round(30.0 * density)));
  const double h = 0.2 / n;            // integration step, a fifth of a cell
  const double max_length = 6.0;       // per direction, in box sides
  const double min_length = 0.1;       // shorter lines are dropped
  const double stop_radius = 0.6 / n;  // around the attractor
  const Eigen::Vector2d goal = (attractor - lo) / span;
  std::vector<int> owner(static_cast<size_t>(n * n), -1);

  auto cell_of = [n](const Eigen::Vector2d& u) {
    const int i = std::clamp(static_cast<int>(u.x() * n), 0, n - 1);
    const int j = std::clamp(static_cast<int>(u.y() * n), 0, n - 1);
    return j * n + i;
  };
  auto inside = [](const Eigen::Vector2d& u) {
    return u.x() >= 0.0 && u.x() <= 1.0 && u.y() >= 0.0 && u.y() <= 1.0;
  };
  // Unit direction of the field at u (times sign), or nothing where it vanishes.
  auto direction = [&](const Eigen::Vector2d& u, double sign, Eigen::Vector2d& d) {
    const Eigen::Vector2d v = field(lo + span * u);
    const double norm = v.norm();
    if (!std::isfinite(norm) || norm <= 1e-300) return false;
    d = sign * v / norm;
    return true;
  };

  // Traces from seed along sign * f; returns the points after the seed and the arc length.
  auto trace = [&](const Eigen::Vector2d& seed, double sign, int id, std::vector<int>& marked,
                   std::vector<Eigen::Vector2d>& out) {
    Eigen::Vector2d u = seed;
    int cell = cell_of(u);
    double length = 0.0;
    const int max_steps = static_cast<int>(max_length / h);
    for (int step = 0; step < max_steps; ++step) {
      Eigen::Vector2d d1, d2;
      if (!direction(u, sign, d1)) break;
      const Eigen::Vector2d mid = u + 0.5 * h * d1;
      if (!direction(mid, sign, d2)) break;
      if (d1.dot(d2) < 0.0) break;  // crossing an equilibrium
      Eigen::Vector2d next = u + h * d2;
      if (!inside(next)) {
        // End exactly on the border.
        double t = 1.0;
        for (int a = 0; a < 2; ++a) {
          const double delta = next(a) - u(a);
          if (next(a) < 0.0) t = std::min(t, -u(a) / delta);
          if (next(a) > 1.0) t = std::min(t, (1.0 - u(a)) / delta);
        }
        out.push_back(u + t * (next - u));
        length += t * h;
        break;
      }
      const int c = cell_of(next);
      if (c != cell) {
        if (owner[static_cast<size_t>(c)] != -1) break;
        owner[static_cast<size_t>(c)] = id;
        marked.push_back(c);
        cell = c;
      }
      out.push_back(next);
      length += h;
      u = next;
      if ((u - goal).norm() < stop_radius) break;
    }
    return length;
  };

  // Seed cells from the border inwards (ring by ring), so the long lines come first.
  std::vector<int> order(static_cast<size_t>(n * n));
  for (int c = 0; c < n * n; ++c) order[static_cast<size_t>(c)] = c;
  auto ring = [n](int c) {
    const int i = c % n;
    const int j = c / n;
    return std::min({i, j, n - 1 - i, n - 1 - j});
  };
  std::stable_sort(order.begin(), order.end(), [&](int a, int b) { return ring(a) < ring(b); });

  std::vector<std::vector<Eigen::Vector2d>> lines;
  int id = 0;
  for (int c : order) {
    if (owner[static_cast<size_t>(c)] != -1) continue;  // crossed by a line: no seed here
    const int cell_row = c / n;  // the cell's row and column in the n x n grid
    const int cell_col = c % n;
    const Eigen::Vector2d seed((cell_col + 0.5) / n, (cell_row + 0.5) / n);
    if ((seed - goal).norm() < stop_radius) continue;
    std::vector<int> marked = {c};
    owner[static_cast<size_t>(c)] = id;
    std::vector<Eigen::Vector2d> backward;
    std::vector<Eigen::Vector2d> forward;
    double length = trace(seed, -1.0, id, marked, backward);
    length += trace(seed, 1.0, id, marked, forward);
    if (length < min_length) {
      for (int m : marked) owner[static_cast<size_t>(m)] = -1;
      continue;
    }
    std::vector<Eigen::Vector2d> line;
    line.reserve(backward.size() + forward.size() + 1);
    for (auto it = backward.rbegin(); it != backward.rend(); ++it) line.push_back(lo + span * *it);
    line.push_back(lo + span * seed);
    for (const Eigen::Vector2d& u : forward) line.push_back(lo + span * u);
    lines.push_back(std::move(line));
    ++id;
  }
  return lines;
}

}  // namespace attractor::core::internal
