// The perspective panel of a 3-D model's figure: a pinhole view of the data cube and the scene.

#include <cairo.h>

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <algorithm>
#include <array>
#include <cmath>
#include <limits>
#include <string>
#include <vector>

#include "attractor/model/format.hpp"
#include "plot_axes_internal.hpp"
#include "plot_cairo_internal.hpp"
#include "plot_internal.hpp"
#include "plot_layers_internal.hpp"
#include "plot_perspective_internal.hpp"

namespace attractor::core::internal {
namespace {

constexpr Rgb kPane{0.953, 0.957, 0.965};
constexpr Rgb kGrid{0.850, 0.855, 0.870};
constexpr Rgb kEdge{0.45, 0.46, 0.48};

// Points nearer the camera than this fraction of the centre's depth are not drawn.
constexpr double kNearFraction = 0.05;

double Radians(double degrees) { return degrees * M_PI / 180.0; }

// Corner i of the cube: bit a of i set takes hi(a), else lo(a).
Eigen::Vector3d Corner(const PerspectiveView& v, int i) {
  Eigen::Vector3d c;
  for (int a = 0; a < 3; ++a) c(a) = ((i >> a) & 1) != 0 ? v.hi(a) : v.lo(a);
  return c;
}

// The face of the cube at side s (0: lo, 1: hi) of axis a, seen from inside: behind the scene.
bool IsBackFace(const PerspectiveView& v, int a, int s) {
  return s == 1 ? v.camera(a) < v.hi(a) : v.camera(a) > v.lo(a);
}

// An edge of the cube: along `axis`, at the corner `base` (whose bit `axis` is 0).
struct Edge {
  int axis = 0;
  int base = 0;
};

std::array<Edge, 12> Edges() {
  std::array<Edge, 12> edges;
  size_t n = 0;
  for (int a = 0; a < 3; ++a) {
    for (int i = 0; i < 8; ++i) {
      if (((i >> a) & 1) == 0) edges[n++] = {a, i};
    }
  }
  return edges;
}

// An edge lies on a back face when either face through it is one.
bool IsBackEdge(const PerspectiveView& v, const Edge& e) {
  for (int a = 0; a < 3; ++a) {
    if (a != e.axis && IsBackFace(v, a, (e.base >> a) & 1)) return true;
  }
  return false;
}

void Line(cairo_t* cr, const PerspectiveView& v, const Eigen::Vector3d& a,
          const Eigen::Vector3d& b) {
  const Eigen::Vector2d p = v.ToDevice(a);
  const Eigen::Vector2d q = v.ToDevice(b);
  cairo_move_to(cr, p.x(), p.y());
  cairo_line_to(cr, q.x(), q.y());
}

// The back faces, pale, with grid lines at the ticks, and the cube's edges: those on a back face
// solid, the others (in front of the scene) dashed.
void DrawCubeBack(cairo_t* cr, const PerspectiveView& v, const std::array<Ticks, 3>& ticks) {
  for (int a = 0; a < 3; ++a) {
    for (int s = 0; s < 2; ++s) {
      if (!IsBackFace(v, a, s)) continue;
      const int b = (a + 1) % 3;
      const int c = (a + 2) % 3;
      const int face = s << a;
      const std::array<int, 4> corners = {face, face | (1 << b), face | (1 << b) | (1 << c),
                                          face | (1 << c)};
      cairo_new_path(cr);
      for (const int i : corners) {
        const Eigen::Vector2d q = v.ToDevice(Corner(v, i));
        cairo_line_to(cr, q.x(), q.y());
      }
      cairo_close_path(cr);
      SetColor(cr, kPane);
      cairo_fill(cr);
      for (const int along : {b, c}) {
        const int across = along == b ? c : b;
        for (const double t : ticks[static_cast<size_t>(along)].values) {
          Eigen::Vector3d p = Corner(v, face);
          p(along) = t;
          Eigen::Vector3d q = p;
          q(across) = v.hi(across);
          Line(cr, v, p, q);
        }
      }
      SetColor(cr, kGrid);
      cairo_set_line_width(cr, 0.9);
      cairo_stroke(cr);
    }
  }
  cairo_set_line_width(cr, 1.0);
  for (const Edge& e : Edges()) {
    if (!IsBackEdge(v, e)) continue;
    Line(cr, v, Corner(v, e.base), Corner(v, e.base | (1 << e.axis)));
  }
  SetColor(cr, kEdge);
  cairo_stroke(cr);
}

void DrawCubeFront(cairo_t* cr, const PerspectiveView& v) {
  for (const Edge& e : Edges()) {
    if (IsBackEdge(v, e)) continue;
    Line(cr, v, Corner(v, e.base), Corner(v, e.base | (1 << e.axis)));
  }
  const std::array<double, 2> dashes = {4.0, 4.0};
  cairo_set_dash(cr, dashes.data(), 2, 0.0);
  SetColor(cr, kEdge, 0.6);
  cairo_set_line_width(cr, 1.0);
  cairo_stroke(cr);
  cairo_set_dash(cr, nullptr, 0, 0.0);
}

// The edge that carries an axis's ticks and name: for x1 and x2 the lowest on the screen, for x3
// the leftmost (the first of equals, so that the choice is deterministic).
Edge LabelledEdge(const PerspectiveView& v, int axis) {
  Edge best;
  double best_score = -std::numeric_limits<double>::infinity();
  for (const Edge& e : Edges()) {
    if (e.axis != axis) continue;
    const Eigen::Vector2d mid =
        0.5 * (v.ToDevice(Corner(v, e.base)) + v.ToDevice(Corner(v, e.base | (1 << axis))));
    const double score = axis == 2 ? -mid.x() : mid.y();
    if (score > best_score + 1e-9) {
      best = e;
      best_score = score;
    }
  }
  return best;
}

// Each axis's ticks, tick labels and name along its labelled edge, on the side away from the
// cube's centre.
void DrawCubeAxes(cairo_t* cr, const PerspectiveView& v, const std::array<Ticks, 3>& ticks) {
  const TextStyle tick_style{11.0, false, kText, 0.0};
  const TextStyle name_style{15.0, false, kText, 0.0};
  const Eigen::Vector2d centre = v.ToDevice(v.centre());
  for (int a = 0; a < 3; ++a) {
    const Edge e = LabelledEdge(v, a);
    const Eigen::Vector3d from = Corner(v, e.base);
    const Eigen::Vector3d to = Corner(v, e.base | (1 << a));
    const Eigen::Vector2d p = v.ToDevice(from);
    const Eigen::Vector2d q = v.ToDevice(to);
    // Away from the centre, across the edge on the screen.
    Eigen::Vector2d out = 0.5 * (p + q) - centre;
    if ((q - p).norm() > 1e-9) {
      const Eigen::Vector2d d = (q - p).normalized();
      out -= out.dot(d) * d;
    }
    out = out.norm() > 1e-9 ? Eigen::Vector2d(out.normalized()) : Eigen::Vector2d(0.0, 1.0);
    const auto offset = [&out](double w, double h) {
      return 0.5 * (w * std::abs(out.x()) + h * std::abs(out.y()));
    };
    double reach = 0.0;  // how far the tick labels stand out
    SetColor(cr, kText);
    cairo_set_line_width(cr, 1.0);
    for (const double t : ticks[static_cast<size_t>(a)].values) {
      Eigen::Vector3d x = from;
      x(a) = t;
      const Eigen::Vector2d at = v.ToDevice(x);
      cairo_move_to(cr, at.x(), at.y());
      cairo_line_to(cr, at.x() + 5.0 * out.x(), at.y() + 5.0 * out.y());
      cairo_stroke(cr);
      const std::string label = TickLabel(t, ticks[static_cast<size_t>(a)].decimals);
      const double gap = 9.0 + offset(TextWidth(cr, label, tick_style), tick_style.size);
      reach = std::max(reach, gap + offset(TextWidth(cr, label, tick_style), tick_style.size));
      const Eigen::Vector2d text = at + gap * out;
      DrawText(cr, label, text.x(), text.y(), tick_style, HAlign::kCenter, VAlign::kMiddle);
    }
    const std::string name = AxisName(a);
    const Eigen::Vector2d text =
        0.5 * (p + q) +
        (reach + 8.0 + offset(TextWidth(cr, name, name_style), name_style.size)) * out;
    DrawText(cr, name, text.x(), text.y(), name_style, HAlign::kCenter, VAlign::kMiddle);
  }
}

bool InFront(const PerspectiveView& v, const Eigen::Vector3d& x, double near) {
  return x.allFinite() && v.Depth(x) > near;
}

// The columns of path as device polylines, broken where they come nearer than `near`.
std::vector<std::vector<Eigen::Vector2d>> PathPieces(const PerspectiveView& v,
                                                     const Eigen::MatrixXd& path, double near) {
  std::vector<std::vector<Eigen::Vector2d>> pieces(1);
  for (Eigen::Index c = 0; c < path.cols(); ++c) {
    const Eigen::Vector3d x = path.col(c);
    if (InFront(v, x, near)) {
      pieces.back().push_back(Clamp(v.ToDevice(x)));
    } else if (!pieces.back().empty()) {
      pieces.emplace_back();
    }
  }
  if (pieces.back().empty()) pieces.pop_back();
  return pieces;
}

void DrawEllipsoids(cairo_t* cr, const PerspectiveView& v, const Mixture& mixture, double sigma,
                    double line_width, double near, EllipsePart part) {
  for (int k = 0; k < mixture.size(); ++k) {
    const Eigen::Vector3d mu = mixture.means[static_cast<size_t>(k)];
    if (!InFront(v, mu, near)) continue;
    // The outline of the ellipsoid, linearised at its centre: the ellipse of J S J^T.
    const Eigen::Matrix<double, 2, 3> j = v.Jacobian(mu);
    const Eigen::Matrix2d cov = j * mixture.covariances[static_cast<size_t>(k)] * j.transpose();
    std::vector<Eigen::Vector2d> dev = EllipsePoints(v.ToDevice(mu), cov, sigma, 160);
    for (Eigen::Vector2d& q : dev) q = Clamp(q);
    PaintEllipse(cr, dev, ComponentColor(k), line_width, part);
  }
}

void DrawScene(cairo_t* cr, const PerspectiveView& v, const PerspectiveScene& scene, double scale) {
  const double reference = v.Depth(v.centre());
  const double near = kNearFraction * reference;
  // Dots a little larger nearer the camera, smaller farther away.
  const auto size_at = [&v, reference](const Eigen::Vector3d& x) {
    return std::clamp(reference / v.Depth(x), 0.75, 1.35);
  };
  if (scene.mixture != nullptr) {
    DrawEllipsoids(cr, v, *scene.mixture, scene.sigma, 2.0 * scale, near, EllipsePart::kFill);
    DrawEllipsoids(cr, v, *scene.mixture, scene.sigma, 2.0 * scale, near, EllipsePart::kOutline);
  }
  if (scene.demos != nullptr) {
    const double radius = 1.9 * scale;
    const double min_gap = 5.0 * scale;
    for (int i = 0; i < scene.demos->size(); ++i) {
      const Eigen::MatrixXd& pos = (*scene.demos)[i].position;
      const bool test = scene.test[static_cast<size_t>(i)];
      std::vector<Eigen::Vector2d> device;
      std::vector<double> radii;
      for (Eigen::Index c = 0; c < pos.cols(); ++c) {
        const Eigen::Vector3d x = pos.col(c);
        if (!InFront(v, x, near)) continue;
        device.push_back(Clamp(v.ToDevice(x)));
        radii.push_back(radius * size_at(x));
      }
      DrawDemoDots(cr, device, radii, i, test, min_gap, scale);
    }
  }
  if (scene.reproductions != nullptr) {
    cairo_set_line_cap(cr, CAIRO_LINE_CAP_ROUND);
    cairo_set_line_join(cr, CAIRO_LINE_JOIN_ROUND);
    const std::vector<Reproduction>& reps = *scene.reproductions;
    for (size_t i = 0; i < reps.size(); ++i) {
      const Rgb color = DemoColor(static_cast<int>(i));
      const auto pieces = PathPieces(v, reps[i].path, near);
      cairo_new_path(cr);
      for (const auto& piece : pieces) PolylinePath(cr, piece);
      SetColor(cr, kWhite, 0.7);
      cairo_set_line_width(cr, 3.6 * scale);
      cairo_stroke_preserve(cr);
      SetColor(cr, color, 0.95);
      cairo_set_line_width(cr, 2.0 * scale);
      if (scene.test[i]) {
        const std::array<double, 2> dashes = {7.0 * scale, 4.0 * scale};
        cairo_set_dash(cr, dashes.data(), 2, 0.0);
      }
      cairo_stroke(cr);
      cairo_set_dash(cr, nullptr, 0, 0.0);
      if (reps[i].path.cols() > 0 && InFront(v, reps[i].path.col(0), near)) {
        DrawDot(cr, Clamp(v.ToDevice(reps[i].path.col(0))), 3.4 * scale, color, 1.0 * scale);
      }
    }
    for (const Reproduction& r : reps) {
      if (r.converged || r.path.cols() == 0) continue;
      const Eigen::Vector3d x = r.path.col(r.path.cols() - 1);
      if (!InFront(v, x, near)) continue;
      const Eigen::Vector2d end = Clamp(v.ToDevice(x));
      DrawCross(cr, end.x(), end.y(), 5.0 * scale, kReproduction);
    }
  }
  DrawCubeFront(cr, v);
  if (scene.mixture != nullptr) {
    std::vector<Eigen::Vector2d> centres;
    for (const Eigen::VectorXd& mu : scene.mixture->means) {
      const Eigen::Vector3d x = mu;
      centres.push_back(InFront(v, x, near)
                            ? Clamp(v.ToDevice(x))
                            : Eigen::Vector2d::Constant(std::numeric_limits<double>::quiet_NaN()));
    }
    DrawComponentLabelsAt(cr, centres, {v.left, v.top, v.side}, scale);
  }
  if (InFront(v, scene.attractor, near)) {
    const Eigen::Vector2d star = Clamp(v.ToDevice(scene.attractor));
    DrawAttractor(cr, star.x(), star.y(), scale);
  }
}

// "−60" for -60: a real minus sign, as the tick labels have.
std::string Degrees(double value) {
  std::string text = FormatNumber(value);
  if (!text.empty() && text[0] == '-') {
    std::string minus = "−";
    minus.append(text, 1, std::string::npos);
    return minus;
  }
  return text;
}

}  // namespace

Eigen::Matrix<double, 2, 3> PerspectiveView::Jacobian(const Eigen::Vector3d& x) const {
  const Eigen::Vector3d c = frame * (x - camera);
  Eigen::Matrix<double, 2, 3> j;
  j.row(0) = focal / c.z() * (frame.row(0) - c.x() / c.z() * frame.row(2));
  j.row(1) = -focal / c.z() * (frame.row(1) - c.y() / c.z() * frame.row(2));
  return j;
}

PerspectiveView MakePerspectiveView(const Eigen::Vector3d& lo, const Eigen::Vector3d& hi,
                                    double azimuth, double elevation, double left, double top,
                                    double side) {
  PerspectiveView v;
  v.left = left;
  v.top = top;
  v.side = side;
  v.lo = lo;
  v.hi = hi;
  v.azimuth = azimuth;
  v.elevation = elevation;
  const double a = Radians(azimuth);
  const double e = Radians(elevation);
  // From the centre towards the camera.
  const Eigen::Vector3d towards(std::cos(e) * std::cos(a), std::cos(e) * std::sin(a), std::sin(e));
  const double diagonal = (hi - lo).norm() > 0.0 ? (hi - lo).norm() : 1.0;
  v.camera = v.centre() + kCameraDistance * diagonal * towards;
  const Eigen::Vector3d forward = -towards;
  const Eigen::Vector3d right = forward.cross(Eigen::Vector3d::UnitZ()).normalized();
  const Eigen::Vector3d up = right.cross(forward);
  v.frame.row(0) = right.transpose();
  v.frame.row(1) = up.transpose();
  v.frame.row(2) = forward.transpose();
  // Scale so that the farthest corner from the centre of the image lands at kPerspectiveFill of
  // the half side.
  double extent = 0.0;
  for (int i = 0; i < 8; ++i) {
    const Eigen::Vector3d c = v.frame * (Corner(v, i) - v.camera);
    extent = std::max({extent, std::abs(c.x() / c.z()), std::abs(c.y() / c.z())});
  }
  v.focal = kPerspectiveFill * 0.5 * side / (extent > 0.0 ? extent : 1.0);
  return v;
}

void FitDataCube(const std::vector<Eigen::Vector3d>& points, const Mixture& mixture, bool ellipses,
                 double sigma, double margin, Eigen::Vector3d& lo, Eigen::Vector3d& hi) {
  Eigen::Vector3d b_lo = Eigen::Vector3d::Constant(std::numeric_limits<double>::infinity());
  Eigen::Vector3d b_hi = -b_lo;
  const auto grow = [&b_lo, &b_hi](const Eigen::Vector3d& q) {
    if (!q.allFinite()) return;
    b_lo = b_lo.cwiseMin(q);
    b_hi = b_hi.cwiseMax(q);
  };
  for (const Eigen::Vector3d& q : points) grow(q);
  for (int k = 0; k < mixture.size(); ++k) {
    const Eigen::Vector3d mu = mixture.means[static_cast<size_t>(k)];
    grow(mu);
    if (ellipses) {
      const Eigen::Vector3d half =
          sigma * mixture.covariances[static_cast<size_t>(k)].diagonal().cwiseMax(0.0).cwiseSqrt();
      grow(mu - half);
      grow(mu + half);
    }
  }
  const bool empty = !(b_lo.x() <= b_hi.x());
  double extent = empty ? 0.0 : (b_hi - b_lo).maxCoeff();
  if (!(extent > 0.0)) {
    extent = 1.0;
    for (const Eigen::MatrixXd& cov : mixture.covariances) {
      extent = std::max(extent, 4.0 * std::sqrt(std::max(0.0, cov.diagonal().maxCoeff())));
    }
  }
  const Eigen::Vector3d centre =
      empty ? Eigen::Vector3d::Zero() : Eigen::Vector3d(0.5 * (b_lo + b_hi));
  const double span = extent * (1.0 + 2.0 * margin);
  lo = centre - Eigen::Vector3d::Constant(0.5 * span);
  hi = centre + Eigen::Vector3d::Constant(0.5 * span);
}

void DrawPerspective(cairo_t* cr, const PerspectiveView& view, const PerspectiveScene& scene,
                     double scale) {
  std::array<Ticks, 3> ticks;
  for (int a = 0; a < 3; ++a) {
    ticks[static_cast<size_t>(a)] = NiceTicks(view.lo(a), view.hi(a), 4);
  }
  cairo_save(cr);
  cairo_rectangle(cr, view.left, view.top, view.side, view.side);
  cairo_clip(cr);
  DrawCubeBack(cr, view, ticks);
  DrawScene(cr, view, scene, scale);
  DrawCubeAxes(cr, view, ticks);
  cairo_restore(cr);
  std::string title = "perspective (azimuth ";
  title.append(Degrees(view.azimuth)).append("°, elevation ").append(Degrees(view.elevation));
  title.append("°)");
  DrawText(cr, title, view.left + view.side / 2.0, view.top - 9.0,
           TextStyle{12.5, false, kText, 0.0}, HAlign::kCenter, VAlign::kBottom);
}

}  // namespace attractor::core::internal
