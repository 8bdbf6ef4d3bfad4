// The layers both figures draw: components and legend.

#include <cairo.h>

#include <Eigen/Core>
#include <Eigen/Eigenvalues>
#include <algorithm>
#include <cmath>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "plot_axes_internal.hpp"
#include "plot_cairo_internal.hpp"
#include "plot_internal.hpp"
#include "plot_layers_internal.hpp"

namespace attractor::core::internal {
std::vector<Eigen::Vector2d> EllipsePoints(const Eigen::Vector2d& mean, const Eigen::Matrix2d& cov,
                                           double sigma, int n) {
  const Eigen::SelfAdjointEigenSolver<Eigen::Matrix2d> eig(0.5 * (cov + cov.transpose()));
  const Eigen::Vector2d radii = sigma * eig.eigenvalues().cwiseMax(0.0).cwiseSqrt();
  const Eigen::Matrix2d& axes = eig.eigenvectors();
  std::vector<Eigen::Vector2d> pts;
  pts.reserve(static_cast<size_t>(n));
  for (int i = 0; i < n; ++i) {
    const double a = 2.0 * M_PI * i / n;
    pts.emplace_back(mean + axes * Eigen::Vector2d(radii(0) * std::cos(a), radii(1) * std::sin(a)));
  }
  return pts;
}

void PaintEllipse(cairo_t* cr, const std::vector<Eigen::Vector2d>& device, const Rgb& color,
                  double line_width, EllipsePart part) {
  PolylinePath(cr, device);
  cairo_close_path(cr);
  if (part == EllipsePart::kFill) {
    SetColor(cr, color, 0.14);
    cairo_fill(cr);
  } else {
    SetColor(cr, color, 0.95);
    cairo_set_line_width(cr, line_width);
    cairo_stroke(cr);
  }
}

void DrawEllipses(cairo_t* cr, const Mixture& mixture, const internal::PlotPanel& p, double sigma,
                  double line_width, EllipsePart part) {
  for (int k = 0; k < mixture.size(); ++k) {
    const Eigen::VectorXd& mu = mixture.means[static_cast<size_t>(k)];
    const Eigen::MatrixXd& cov = mixture.covariances[static_cast<size_t>(k)];
    Eigen::Matrix2d sub;
    sub << cov(p.dim_x, p.dim_x), cov(p.dim_x, p.dim_y), cov(p.dim_y, p.dim_x),
        cov(p.dim_y, p.dim_y);
    PaintEllipse(cr, ToDevice(p, EllipsePoints(Project(mu, p), sub, sigma, 160)), ComponentColor(k),
                 line_width, part);
  }
}

std::vector<std::optional<Eigen::Vector2d>> PlaceLabels(const std::vector<Eigen::Vector2d>& centres,
                                                        const std::vector<Eigen::Vector2d>& label,
                                                        double gap, double dot) {
  struct Box {
    Eigen::Vector2d lo, hi;
  };
  const auto overlaps = [](const Box& a, const Box& b) {
    return a.lo.x() < b.hi.x() && b.lo.x() < a.hi.x() && a.lo.y() < b.hi.y() && b.lo.y() < a.hi.y();
  };
  std::vector<Box> taken;
  taken.reserve(2 * centres.size());  // every dot, and at most one label per centre
  for (const Eigen::Vector2d& c : centres) {
    taken.push_back({c.array() - dot, c.array() + dot});  // every centre's dot stays visible
  }
  std::vector<std::optional<Eigen::Vector2d>> out(centres.size());
  for (size_t k = 0; k < centres.size(); ++k) {
    const Eigen::Vector2d& c = centres[k];
    const Eigen::Vector2d& size = label[k];
    // Upper right, upper left, lower right, lower left of the centre.
    const Eigen::Vector2d corners[] = {{c.x() + gap, c.y() - gap - size.y()},
                                       {c.x() - gap - size.x(), c.y() - gap - size.y()},
                                       {c.x() + gap, c.y() + gap},
                                       {c.x() - gap - size.x(), c.y() + gap}};
    for (const Eigen::Vector2d& corner : corners) {
      const Box box{corner, corner + size};
      bool free = true;
      for (size_t j = 0; j < taken.size() && free; ++j) {
        // A label may touch its own centre's dot.
        if (j != k && overlaps(box, taken[j])) free = false;
      }
      if (free) {
        out[k] = corner;
        taken.push_back(box);
        break;
      }
    }
  }
  return out;
}

void DrawComponentLabels(cairo_t* cr, const Mixture& mixture, const internal::PlotPanel& p,
                         double scale, bool over_points) {
  std::vector<Eigen::Vector2d> device;
  device.reserve(mixture.means.size());
  for (const Eigen::VectorXd& mu : mixture.means) device.push_back(p.ToDevice(Project(mu, p)));
  DrawComponentLabelsAt(cr, device, {p.left, p.top, p.side}, scale, over_points);
}

void DrawComponentLabelsAt(cairo_t* cr, const std::vector<Eigen::Vector2d>& device,
                           const PlotArea& area, double scale, bool over_points) {
  const int n = static_cast<int>(device.size());
  const double font = (n > 12 ? 11.0 : 13.0) * scale;  // many labels: smaller
  std::vector<int> shown;                              // components whose centre is in the panel
  std::vector<Eigen::Vector2d> centres;
  std::vector<Eigen::Vector2d> sizes;
  for (int k = 0; k < n; ++k) {
    const Eigen::Vector2d& c = device[static_cast<size_t>(k)];
    if (!(c.x() >= area.left && c.x() <= area.left + area.side && c.y() >= area.top &&
          c.y() <= area.top + area.side)) {
      continue;
    }
    const TextStyle style{font, true, kText, 0.0};
    shown.push_back(k);
    centres.push_back(c);
    sizes.emplace_back(TextWidth(cr, std::to_string(k), style) + 2.0 * scale, font);
  }
  const std::vector<std::optional<Eigen::Vector2d>> places =
      PlaceLabels(centres, sizes, 4.0 * scale, 3.6 * scale);
  for (size_t i = 0; i < shown.size(); ++i) {
    const int k = shown[i];
    const Eigen::Vector2d& c = centres[i];
    const Rgb color = ComponentColor(k);
    DrawDot(cr, c, 3.6 * scale, color, 1.2 * scale);
    if (over_points) {
      cairo_arc(cr, c.x(), c.y(), 4.8 * scale, 0.0, 2.0 * M_PI);
      SetColor(cr, kText);
      cairo_set_line_width(cr, 1.2 * scale);
      cairo_stroke(cr);
    }
    if (!places[i]) continue;  // crowded: the ellipse's colour still tells the component
    DrawText(cr, std::to_string(k), places[i]->x() + 1.0 * scale, places[i]->y() + sizes[i].y(),
             TextStyle{font, true, over_points ? kText : color, 3.2 * scale}, HAlign::kLeft,
             VAlign::kBottom);
  }
}

void DrawLegendItems(cairo_t* cr, const internal::PlotLayout& layout,
                     const std::vector<std::pair<LegendIcon, std::string>>& items) {
  TextStyle style{12.5, false, kText, 0.0};
  const double icon_w = 26.0;
  const double gap = 22.0;
  auto text_width = [&] {
    double w = 0.0;
    for (const auto& item : items) w += TextWidth(cr, item.second, style);
    return w;
  };
  const double fixed = static_cast<double>(items.size()) * (icon_w + 6.0 + gap) - gap;
  const double available = layout.width - 16.0;
  if (const double w = text_width(); w > 0.0 && fixed + w > available) {
    style.size = std::max(8.0, style.size * std::max(0.0, available - fixed) / w);
  }
  const double total = fixed + text_width();
  double x = std::max(8.0, (layout.width - total) / 2.0);
  const double y = layout.legend_top + kLegendHeight / 2.0;
  for (const auto& [icon, text] : items) {
    const double cx = x + icon_w / 2.0;
    switch (icon) {
      case LegendIcon::kLine:
        SetColor(cr, kStreamline);
        cairo_set_line_width(cr, 1.2);
        cairo_move_to(cr, x, y);
        cairo_line_to(cr, x + icon_w, y);
        cairo_stroke(cr);
        DrawArrowhead(cr, {cx + 5.0, y}, {1.0, 0.0}, 8.0, 3.4);
        break;
      case LegendIcon::kGaussian:
        cairo_new_path(cr);
        cairo_save(cr);
        cairo_translate(cr, cx, y);
        cairo_scale(cr, 12.0, 7.0);
        cairo_arc(cr, 0.0, 0.0, 1.0, 0.0, 2.0 * M_PI);
        cairo_restore(cr);
        SetColor(cr, ComponentColor(0), 0.13);
        cairo_fill_preserve(cr);
        SetColor(cr, ComponentColor(0));
        cairo_set_line_width(cr, 2.0);
        cairo_stroke(cr);
        break;
      case LegendIcon::kDots:
        for (int i = 0; i < 4; ++i) {
          cairo_new_path(cr);
          cairo_arc(cr, x + 4.0 + i * 6.0, y, 1.9, 0.0, 2.0 * M_PI);
          SetColor(cr, DemoColor(i / 2), 0.9);
          cairo_fill(cr);
        }
        break;
      case LegendIcon::kRing:
        for (int i = 0; i < 3; ++i) {
          cairo_new_path(cr);
          cairo_arc(cr, x + 5.0 + i * 8.0, y, 2.7, 0.0, 2.0 * M_PI);
          SetColor(cr, DemoColor(i), 0.9);
          cairo_set_line_width(cr, 1.1);
          cairo_stroke(cr);
        }
        break;
      case LegendIcon::kRedLine:
        cairo_set_line_width(cr, 2.2);
        for (int i = 0; i < 2; ++i) {
          SetColor(cr, DemoColor(i));
          cairo_move_to(cr, x + i * icon_w / 2.0, y);
          cairo_line_to(cr, x + (i + 1) * icon_w / 2.0, y);
          cairo_stroke(cr);
        }
        break;
      case LegendIcon::kStar:
        DrawAttractor(cr, cx, y, 0.85);
        break;
      case LegendIcon::kCross:
        DrawCross(cr, cx, y, 5.0, kReproduction);
        break;
      case LegendIcon::kClustered:
      case LegendIcon::kLeftOut:
        for (int i = 0; i < 3; ++i) {
          const Rgb c = ComponentColor(i);
          cairo_new_path(cr);
          if (icon == LegendIcon::kClustered) {
            cairo_arc(cr, x + 4.0 + i * 9.0, y, 2.8, 0.0, 2.0 * M_PI);
            SetColor(cr, c);
          } else {
            cairo_arc(cr, x + 4.0 + i * 9.0, y, 1.8, 0.0, 2.0 * M_PI);
            SetColor(cr, Lighten(c, 0.55));
          }
          cairo_fill(cr);
        }
        break;
      case LegendIcon::kTrajectory:
        SetColor(cr, kStreamline, 0.6);
        cairo_set_line_width(cr, 1.0);
        cairo_move_to(cr, x, y + 3.0);
        cairo_line_to(cr, x + icon_w / 3.0, y - 3.0);
        cairo_line_to(cr, x + 2.0 * icon_w / 3.0, y + 2.0);
        cairo_line_to(cr, x + icon_w, y - 3.0);
        cairo_stroke(cr);
        break;
      case LegendIcon::kLevelSet: {
        const double dashes[] = {4.0, 3.0};
        SetColor(cr, kLevelSetColor, 0.8);
        cairo_set_line_width(cr, 1.2);
        cairo_set_dash(cr, dashes, 2, 0.0);
        cairo_new_path(cr);
        cairo_arc(cr, cx, y + 9.0, 12.0, -2.3, -0.84);  // an arc of a level set
        cairo_stroke(cr);
        cairo_set_dash(cr, nullptr, 0, 0.0);
        break;
      }
    }
    DrawText(cr, text, x + icon_w + 6.0, y, style, HAlign::kLeft, VAlign::kMiddle);
    x += icon_w + 6.0 + TextWidth(cr, text, style) + gap;
  }
}

}  // namespace attractor::core::internal
