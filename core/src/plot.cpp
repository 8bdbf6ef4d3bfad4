#include "attractor/core/plot.hpp"

#include <cairo-svg.h>
#include <cairo.h>

#include <Eigen/Eigenvalues>
#include <algorithm>
#include <array>
#include <cctype>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <functional>
#include <limits>
#include <memory>
#include <sstream>
#include <string>
#include <system_error>
#include <utility>
#include <vector>

#include "attractor/core/error.hpp"
#include "plot_internal.hpp"

namespace attractor::core {
namespace {

// Canvas geometry (device units: pixels for PNG, points for SVG).
constexpr double kTitleHeight = 66.0;
constexpr double kLegendHeight = 38.0;
constexpr double kColorbarWidth = 92.0;
constexpr double kPanelLeft = 74.0;  // room for the y tick labels and axis label
constexpr double kPanelRight = 22.0;
constexpr double kPanelTop = 28.0;                                     // room for a panel label
constexpr double kPanelBottom = kPanelLeft + kPanelRight - kPanelTop;  // square plot area

constexpr int kMinPanelSize = 240;
constexpr int kMaxPanelSize = 4000;
constexpr int kSpeedGrid = 180;     // speed samples per axis of a panel
constexpr double kMaxDevice = 1e5;  // clamp for far-away points (Cairo uses fixed point)
constexpr const char* kFont = "DejaVu Sans";

struct Rgb {
  double r = 0.0;
  double g = 0.0;
  double b = 0.0;
};

constexpr Rgb kBlack{0.0, 0.0, 0.0};
constexpr Rgb kWhite{1.0, 1.0, 1.0};
constexpr Rgb kText{0.12, 0.12, 0.12};
constexpr Rgb kSubtleText{0.33, 0.33, 0.33};
constexpr Rgb kStreamline{0.38, 0.40, 0.44};
constexpr Rgb kReproduction{0.84, 0.11, 0.11};

// Component colours: the Tableau 10 palette without its red (reproductions) and grey
// (streamlines), so that every colour on the figure means one thing.
constexpr std::array<Rgb, 8> kComponentColors = {{
    {0.122, 0.467, 0.706},  // blue
    {1.000, 0.498, 0.055},  // orange
    {0.173, 0.627, 0.173},  // green
    {0.580, 0.404, 0.741},  // purple
    {0.549, 0.337, 0.294},  // brown
    {0.890, 0.467, 0.761},  // pink
    {0.737, 0.741, 0.133},  // olive
    {0.090, 0.745, 0.812},  // cyan
}};

Rgb ComponentColor(int k) {
  return kComponentColors[static_cast<size_t>(k) % kComponentColors.size()];
}

// The colour mixed with white: fraction 0 gives the colour, 1 white.
Rgb Lighten(const Rgb& c, double fraction) {
  return {c.r + fraction * (1.0 - c.r), c.g + fraction * (1.0 - c.g), c.b + fraction * (1.0 - c.b)};
}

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

std::string Num(double value) {
  std::ostringstream out;
  out << value;
  return out.str();
}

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

std::string Lower(std::string s) {
  for (char& c : s) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return s;
}

enum class ImageFormat { kPng, kSvg };

ImageFormat FormatForPath(const std::string& path) {
  const std::string ext = Lower(std::filesystem::path(path).extension().string());
  if (ext == ".png") return ImageFormat::kPng;
  if (ext == ".svg") return ImageFormat::kSvg;
  throw InvalidArgument("plot: path '" + path + "' has extension '" + ext +
                        "': extension must be .png or .svg");
}

// Subscript digits for axis names: x₁, x₂, x₃.
std::string AxisName(int dim) {
  static const std::array<const char*, 3> kNames = {"x₁", "x₂", "x₃"};
  return kNames[static_cast<size_t>(dim)];
}

// ---------------------------------------------------------------------------------------------
// Cairo helpers.

struct SurfaceDeleter {
  void operator()(cairo_surface_t* s) const { cairo_surface_destroy(s); }
};
struct ContextDeleter {
  void operator()(cairo_t* c) const { cairo_destroy(c); }
};
using SurfacePtr = std::unique_ptr<cairo_surface_t, SurfaceDeleter>;
using ContextPtr = std::unique_ptr<cairo_t, ContextDeleter>;

void SetColor(cairo_t* cr, const Rgb& c, double alpha = 1.0) {
  cairo_set_source_rgba(cr, c.r, c.g, c.b, alpha);
}

enum class HAlign { kLeft, kCenter, kRight };
enum class VAlign { kTop, kMiddle, kBaseline, kBottom };

struct TextStyle {
  double size = 12.0;
  bool bold = false;
  Rgb color = kText;
  double halo = 0.0;  // white outline width, 0 for none
};

double TextWidth(cairo_t* cr, const std::string& text, const TextStyle& style) {
  cairo_select_font_face(cr, kFont, CAIRO_FONT_SLANT_NORMAL,
                         style.bold ? CAIRO_FONT_WEIGHT_BOLD : CAIRO_FONT_WEIGHT_NORMAL);
  cairo_set_font_size(cr, style.size);
  cairo_text_extents_t ext;
  cairo_text_extents(cr, text.c_str(), &ext);
  return ext.x_advance;
}

// Draws text anchored at (x, y), rotated by angle (radians, about the anchor).
void DrawText(cairo_t* cr, const std::string& text, double x, double y, const TextStyle& style,
              HAlign h, VAlign v, double angle = 0.0) {
  cairo_save(cr);
  cairo_select_font_face(cr, kFont, CAIRO_FONT_SLANT_NORMAL,
                         style.bold ? CAIRO_FONT_WEIGHT_BOLD : CAIRO_FONT_WEIGHT_NORMAL);
  cairo_set_font_size(cr, style.size);
  cairo_text_extents_t ext;
  cairo_text_extents(cr, text.c_str(), &ext);
  cairo_font_extents_t font;
  cairo_font_extents(cr, &font);
  double dx = 0.0;
  if (h == HAlign::kCenter) dx = -ext.x_advance / 2.0;
  if (h == HAlign::kRight) dx = -ext.x_advance;
  double dy = 0.0;
  switch (v) {
    case VAlign::kTop:
      dy = font.ascent * 0.78;
      break;
    case VAlign::kMiddle:
      dy = font.ascent * 0.39;
      break;
    case VAlign::kBaseline:
      dy = 0.0;
      break;
    case VAlign::kBottom:
      dy = -font.descent * 0.5;
      break;
  }
  cairo_translate(cr, x, y);
  cairo_rotate(cr, angle);
  cairo_move_to(cr, dx, dy);
  if (style.halo > 0.0) {
    cairo_text_path(cr, text.c_str());
    SetColor(cr, kWhite, 0.9);
    cairo_set_line_width(cr, style.halo);
    cairo_set_line_join(cr, CAIRO_LINE_JOIN_ROUND);
    cairo_stroke(cr);
    cairo_move_to(cr, dx, dy);
  }
  SetColor(cr, style.color);
  cairo_show_text(cr, text.c_str());
  cairo_restore(cr);
  cairo_new_path(cr);  // show_text leaves a current point; the next shape must not join it
}

Eigen::Vector2d Clamp(const Eigen::Vector2d& p) {
  return p.cwiseMax(-kMaxDevice).cwiseMin(kMaxDevice);
}

void PolylinePath(cairo_t* cr, const std::vector<Eigen::Vector2d>& device) {
  if (device.empty()) return;
  cairo_move_to(cr, device[0].x(), device[0].y());
  for (size_t i = 1; i < device.size(); ++i) cairo_line_to(cr, device[i].x(), device[i].y());
}

void StarPath(cairo_t* cr, double x, double y, double outer, double inner) {
  for (int i = 0; i < 10; ++i) {
    const double r = (i % 2 == 0) ? outer : inner;
    const double a = -M_PI / 2.0 + i * M_PI / 5.0;
    if (i == 0) {
      cairo_move_to(cr, x + r * std::cos(a), y + r * std::sin(a));
    } else {
      cairo_line_to(cr, x + r * std::cos(a), y + r * std::sin(a));
    }
  }
  cairo_close_path(cr);
}

void DrawAttractor(cairo_t* cr, double x, double y, double scale = 1.0) {
  StarPath(cr, x, y, 11.0 * scale, 4.6 * scale);
  SetColor(cr, kBlack);
  cairo_fill_preserve(cr);
  SetColor(cr, kWhite);
  cairo_set_line_width(cr, 1.4 * scale);
  cairo_set_line_join(cr, CAIRO_LINE_JOIN_MITER);
  cairo_stroke(cr);
}

void DrawCross(cairo_t* cr, double x, double y, double r, const Rgb& color) {
  cairo_move_to(cr, x - r, y - r);
  cairo_line_to(cr, x + r, y + r);
  cairo_move_to(cr, x - r, y + r);
  cairo_line_to(cr, x + r, y - r);
  SetColor(cr, kWhite);
  cairo_set_line_width(cr, 4.0);
  cairo_set_line_cap(cr, CAIRO_LINE_CAP_ROUND);
  cairo_stroke_preserve(cr);
  SetColor(cr, color);
  cairo_set_line_width(cr, 2.2);
  cairo_stroke(cr);
}

// Filled arrowhead with its tip at `tip`, pointing along the unit vector `dir` (device units).
void DrawArrowhead(cairo_t* cr, const Eigen::Vector2d& tip, const Eigen::Vector2d& dir,
                   double length, double half_width) {
  const Eigen::Vector2d normal(-dir.y(), dir.x());
  const Eigen::Vector2d base = tip - length * dir;
  const Eigen::Vector2d notch = tip - 0.72 * length * dir;
  cairo_move_to(cr, tip.x(), tip.y());
  cairo_line_to(cr, base.x() + half_width * normal.x(), base.y() + half_width * normal.y());
  cairo_line_to(cr, notch.x(), notch.y());
  cairo_line_to(cr, base.x() - half_width * normal.x(), base.y() - half_width * normal.y());
  cairo_close_path(cr);
  cairo_fill(cr);
}

// ---------------------------------------------------------------------------------------------
// Axes.

struct Ticks {
  std::vector<double> values;
  int decimals = 0;
};

// "Nice" tick positions (1, 2, 2.5 or 5 times a power of ten) inside [lo, hi].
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

// ---------------------------------------------------------------------------------------------
// Model geometry.

// The planar field of a panel: f on the slice through x*, its in-plane components.
class SliceField {
 public:
  SliceField(const LpvDs& model, int dim_x, int dim_y)
      : model_(model),
        ws_(model),
        x_(model.parameters().attractor),
        xdot_(model.dim()),
        dim_x_(dim_x),
        dim_y_(dim_y) {}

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

// The n-sigma ellipse of a 2 x 2 covariance around mean, as a closed polygon in data units.
std::vector<Eigen::Vector2d> EllipsePoints(const Eigen::Vector2d& mean, const Eigen::Matrix2d& cov,
                                           double sigma, int n) {
  const Eigen::SelfAdjointEigenSolver<Eigen::Matrix2d> eig(0.5 * (cov + cov.transpose()));
  const Eigen::Vector2d radii = sigma * eig.eigenvalues().cwiseMax(0.0).cwiseSqrt();
  const Eigen::Matrix2d axes = eig.eigenvectors();
  std::vector<Eigen::Vector2d> pts;
  pts.reserve(static_cast<size_t>(n));
  for (int i = 0; i < n; ++i) {
    const double a = 2.0 * M_PI * i / n;
    pts.emplace_back(mean + axes * Eigen::Vector2d(radii(0) * std::cos(a), radii(1) * std::sin(a)));
  }
  return pts;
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

// ---------------------------------------------------------------------------------------------
// Layout.

// A row of n_panels square panels of `size` below the title band, then the legend band, plus
// extra_width on the right (the colour bar); the panels' data boxes are left to FitDataBox.
internal::PlotLayout LayoutFrame(int n_panels, double size, double extra_width) {
  static constexpr std::array<std::array<int, 2>, 3> kPlanes = {{{0, 1}, {0, 2}, {1, 2}}};
  internal::PlotLayout layout;
  layout.title_height = kTitleHeight;
  layout.colorbar_left = n_panels * size;
  layout.width = static_cast<int>(n_panels * size + extra_width);
  layout.legend_top = kTitleHeight + size;
  layout.height = static_cast<int>(kTitleHeight + size + kLegendHeight);
  for (int i = 0; i < n_panels; ++i) {
    internal::PlotPanel p;
    p.dim_x = kPlanes[static_cast<size_t>(i)][0];
    p.dim_y = kPlanes[static_cast<size_t>(i)][1];
    p.left = i * size + kPanelLeft;
    p.top = kTitleHeight + kPanelTop;
    p.side = size - kPanelLeft - kPanelRight;
    layout.panels.push_back(p);
  }
  return layout;
}

// The bounding box of what a panel shows, in data units; empty until a finite point is added.
struct Bounds {
  Eigen::Vector2d lo = Eigen::Vector2d::Constant(std::numeric_limits<double>::infinity());
  Eigen::Vector2d hi = Eigen::Vector2d::Constant(-std::numeric_limits<double>::infinity());

  void Grow(const Eigen::Vector2d& q) {
    if (!q.allFinite()) return;
    lo = lo.cwiseMin(q);
    hi = hi.cwiseMax(q);
  }
};

// Adds the components' means and, with `ellipses`, their ellipses' bounding boxes.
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

// Sets the panel's data box: the square around b, plus the margin (a fraction of its side).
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

// ---------------------------------------------------------------------------------------------
// Layers.

struct SpeedMap {
  std::vector<std::vector<double>> per_panel;  // kSpeedGrid^2 samples, row 0 at the top
  double vmax = 0.0;
};

SpeedMap ComputeSpeeds(const LpvDs& model, const internal::PlotLayout& layout) {
  SpeedMap map;
  std::vector<double> all;
  for (const internal::PlotPanel& p : layout.panels) {
    SliceField field(model, p.dim_x, p.dim_y);
    std::vector<double> speeds(static_cast<size_t>(kSpeedGrid * kSpeedGrid));
    for (int row = 0; row < kSpeedGrid; ++row) {
      const double y = p.lo.y() + p.span * (1.0 - (row + 0.5) / kSpeedGrid);
      for (int col = 0; col < kSpeedGrid; ++col) {
        const double x = p.lo.x() + p.span * (col + 0.5) / kSpeedGrid;
        const double v = field({x, y}).norm();
        speeds[static_cast<size_t>(row * kSpeedGrid + col)] = std::isfinite(v) ? v : 0.0;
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
      const Rgb c = SpeedColor(speeds[static_cast<size_t>(row * kSpeedGrid + col)] / vmax);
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

void DrawStreamlines(cairo_t* cr, const LpvDs& model, const internal::PlotPanel& p,
                     double density) {
  SliceField field(model, p.dim_x, p.dim_y);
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

// Fills (under the streamlines) or outlines (over them) of the components' ellipses.
enum class EllipsePart { kFill, kOutline };

void DrawEllipses(cairo_t* cr, const Mixture& mixture, const internal::PlotPanel& p, double sigma,
                  double line_width, EllipsePart part) {
  for (int k = 0; k < mixture.size(); ++k) {
    const Eigen::VectorXd& mu = mixture.means[static_cast<size_t>(k)];
    const Eigen::MatrixXd& cov = mixture.covariances[static_cast<size_t>(k)];
    Eigen::Matrix2d sub;
    sub << cov(p.dim_x, p.dim_x), cov(p.dim_x, p.dim_y), cov(p.dim_y, p.dim_x),
        cov(p.dim_y, p.dim_y);
    const std::vector<Eigen::Vector2d> dev =
        ToDevice(p, EllipsePoints(Project(mu, p), sub, sigma, 160));
    PolylinePath(cr, dev);
    cairo_close_path(cr);
    const Rgb c = ComponentColor(k);
    if (part == EllipsePart::kFill) {
      SetColor(cr, c, 0.14);
      cairo_fill(cr);
    } else {
      SetColor(cr, c, 0.95);
      cairo_set_line_width(cr, line_width);
      cairo_stroke(cr);
    }
  }
}

// Centre and index of each component. `over_points`: drawn on top of dots of the component's own
// colour, so the centre gets a dark ring and the index dark text (both keep a white halo).
void DrawComponentLabels(cairo_t* cr, const Mixture& mixture, const internal::PlotPanel& p,
                         double scale, bool over_points = false) {
  const double font = (mixture.size() > 12 ? 11.0 : 13.0) * scale;  // many labels: smaller
  for (int k = 0; k < mixture.size(); ++k) {
    const Eigen::Vector2d c = p.ToDevice(Project(mixture.means[static_cast<size_t>(k)], p));
    if (c.x() < p.left || c.x() > p.left + p.side || c.y() < p.top || c.y() > p.top + p.side) {
      continue;
    }
    const Rgb color = ComponentColor(k);
    cairo_new_path(cr);
    cairo_arc(cr, c.x(), c.y(), 3.6 * scale, 0.0, 2.0 * M_PI);
    SetColor(cr, color);
    cairo_fill_preserve(cr);
    SetColor(cr, kWhite);
    cairo_set_line_width(cr, 1.2 * scale);
    cairo_stroke(cr);
    if (over_points) {
      cairo_arc(cr, c.x(), c.y(), 4.8 * scale, 0.0, 2.0 * M_PI);
      SetColor(cr, kText);
      cairo_set_line_width(cr, 1.2 * scale);
      cairo_stroke(cr);
    }
    DrawText(cr, std::to_string(k), c.x() + 6.0 * scale, c.y() - 5.0 * scale,
             TextStyle{font, true, over_points ? kText : color, 3.2 * scale}, HAlign::kLeft,
             VAlign::kBottom);
  }
}

void DrawDemonstrations(cairo_t* cr, const Demonstrations& demos, const internal::PlotPanel& p,
                        double scale) {
  const double radius = 1.9 * scale;
  const double min_gap = 5.0 * scale;  // device units between drawn dots
  SetColor(cr, kBlack, 0.85);
  for (const Trajectory& t : demos.trajectories()) {
    const std::vector<Eigen::Vector2d> dev = PathToDevice(p, t.position);
    Eigen::Vector2d last(std::numeric_limits<double>::infinity(), 0.0);
    for (const Eigen::Vector2d& q : dev) {
      if ((q - last).norm() < min_gap) continue;
      cairo_new_sub_path(cr);
      cairo_arc(cr, q.x(), q.y(), radius, 0.0, 2.0 * M_PI);
      last = q;
    }
    cairo_fill(cr);
  }
}

void DrawReproductions(cairo_t* cr, const std::vector<Reproduction>& reps,
                       const internal::PlotPanel& p, double scale) {
  cairo_set_line_cap(cr, CAIRO_LINE_CAP_ROUND);
  cairo_set_line_join(cr, CAIRO_LINE_JOIN_ROUND);
  for (const Reproduction& r : reps) {
    const std::vector<Eigen::Vector2d> dev = PathToDevice(p, r.path);
    // Thinner than the dots are wide, so that demonstrations show on both sides of a close fit.
    PolylinePath(cr, dev);
    SetColor(cr, kReproduction, 0.95);
    cairo_set_line_width(cr, 2.0 * scale);
    cairo_stroke(cr);
    if (!dev.empty()) {
      cairo_new_path(cr);
      cairo_arc(cr, dev.front().x(), dev.front().y(), 3.4 * scale, 0.0, 2.0 * M_PI);
      SetColor(cr, kReproduction);
      cairo_fill_preserve(cr);
      SetColor(cr, kWhite);
      cairo_set_line_width(cr, 1.0 * scale);
      cairo_stroke(cr);
    }
  }
  for (const Reproduction& r : reps) {
    if (r.converged || r.path.cols() == 0) continue;
    const Eigen::Vector2d end = Clamp(p.ToDevice(Project(r.path.col(r.path.cols() - 1), p)));
    DrawCross(cr, end.x(), end.y(), 5.0 * scale, kReproduction);
  }
}

void DrawColorbar(cairo_t* cr, const internal::PlotLayout& layout, double vmax) {
  const internal::PlotPanel& p = layout.panels.back();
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

struct LegendFlags {
  bool streamlines = false;
  bool ellipses = false;
  bool demos = false;
  bool reproductions = false;
  bool not_converged = false;
};

enum class LegendIcon {
  kLine,        // a streamline
  kGaussian,    // an ellipse
  kDots,        // demonstrations
  kRedLine,     // a reproduction
  kStar,        // the attractor
  kCross,       // a reproduction that did not reach x*
  kClustered,   // clustered points, one dot per colour
  kLeftOut,     // points left out of the clustering
  kTrajectory,  // the thin line through a demonstration's points
};

// One row of items centred in the legend band; the text shrinks when the row would not fit.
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
        SetColor(cr, kBlack, 0.85);
        for (int i = 0; i < 4; ++i) {
          cairo_new_sub_path(cr);
          cairo_arc(cr, x + 4.0 + i * 6.0, y, 1.9, 0.0, 2.0 * M_PI);
        }
        cairo_fill(cr);
        break;
      case LegendIcon::kRedLine:
        SetColor(cr, kReproduction);
        cairo_set_line_width(cr, 2.2);
        cairo_move_to(cr, x, y);
        cairo_line_to(cr, x + icon_w, y);
        cairo_stroke(cr);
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
    }
    DrawText(cr, text, x + icon_w + 6.0, y, style, HAlign::kLeft, VAlign::kMiddle);
    x += icon_w + 6.0 + TextWidth(cr, text, style) + gap;
  }
}

void DrawLegend(cairo_t* cr, const internal::PlotLayout& layout, const LegendFlags& flags,
                double sigma) {
  std::vector<std::pair<LegendIcon, std::string>> items;
  if (flags.streamlines) items.emplace_back(LegendIcon::kLine, "streamlines of f");
  if (flags.ellipses) items.emplace_back(LegendIcon::kGaussian, "Gaussians (" + Num(sigma) + "σ)");
  if (flags.demos) items.emplace_back(LegendIcon::kDots, "demonstrations");
  if (flags.reproductions) items.emplace_back(LegendIcon::kRedLine, "reproductions");
  if (flags.not_converged) items.emplace_back(LegendIcon::kCross, "did not reach x*");
  items.emplace_back(LegendIcon::kStar, "attractor x*");
  DrawLegendItems(cr, layout, items);
}

std::string ModelLine(const LpvDs& model, const Demonstrations* demos) {
  const LpvDsParameters& params = model.parameters();
  std::string line = "K = " + std::to_string(model.size()) +
                     ", M = " + std::to_string(model.dim()) + ", " +
                     (params.lyapunov == LyapunovType::kQlf ? "QLF" : "P-QLF") +
                     ", ε = " + Num(params.stability_margin);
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
  flags.ellipses = options.show_ellipses && model.size() > 0;
  flags.demos = have_demos && options.show_demonstrations;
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
    if (flags.ellipses) {
      DrawEllipses(cr, mixture, p, options.sigma, 2.0 * scale, EllipsePart::kOutline);
    }
    if (flags.demos) DrawDemonstrations(cr, *demos, p, scale);
    if (flags.reproductions) DrawReproductions(cr, reps, p, scale);
    if (flags.ellipses) DrawComponentLabels(cr, mixture, p, scale);
    const Eigen::Vector2d star = p.ToDevice(Project(model.parameters().attractor, p));
    DrawAttractor(cr, star.x(), star.y(), scale);
    cairo_restore(cr);
    DrawAxes(cr, p);
    if (layout.panels.size() > 1) {
      const int other = 3 - p.dim_x - p.dim_y;
      const std::string label = AxisName(p.dim_x) + "–" + AxisName(p.dim_y) +
                                " plane   (f on the slice " + AxisName(other) + " = " +
                                Num(model.parameters().attractor(other)) + ")";
      DrawText(cr, label, p.left + p.side / 2.0, p.top - 9.0, TextStyle{12.5, false, kText, 0.0},
               HAlign::kCenter, VAlign::kBottom);
    }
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

// ---------------------------------------------------------------------------------------------
// Clustering figure.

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
    items.emplace_back(LegendIcon::kGaussian, "Gaussians (" + Num(options.sigma) + "σ)");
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

void CheckCairo(cairo_status_t status, const std::string& path) {
  if (status != CAIRO_STATUS_SUCCESS) {
    throw Error("plot: cannot write '" + path + "': " + cairo_status_to_string(status));
  }
}

// Writes via a temporary file renamed into place, so that readers never see a partial image.
void Commit(const std::string& tmp, const std::string& path) {
  std::error_code ec;
  std::filesystem::rename(tmp, path, ec);
  if (ec) {
    std::filesystem::remove(tmp, ec);
    throw Error("plot: cannot write '" + path + "': rename failed");
  }
}

// Renders a figure of the layout's size into `path` (via path.tmp).
void WriteFigure(const std::string& path, ImageFormat format, const internal::PlotLayout& layout,
                 const std::function<void(cairo_t*)>& render) {
  const std::string tmp = path + ".tmp";
  if (format == ImageFormat::kPng) {
    SurfacePtr surface(cairo_image_surface_create(CAIRO_FORMAT_RGB24, layout.width, layout.height));
    CheckCairo(cairo_surface_status(surface.get()), path);
    {
      ContextPtr cr(cairo_create(surface.get()));
      render(cr.get());
      CheckCairo(cairo_status(cr.get()), path);
    }
    CheckCairo(cairo_surface_write_to_png(surface.get(), tmp.c_str()), path);
  } else {
    SurfacePtr surface(cairo_svg_surface_create(tmp.c_str(), layout.width, layout.height));
    CheckCairo(cairo_surface_status(surface.get()), path);
    {
      ContextPtr cr(cairo_create(surface.get()));
      render(cr.get());
      CheckCairo(cairo_status(cr.get()), path);
    }
    cairo_surface_finish(surface.get());
    CheckCairo(cairo_surface_status(surface.get()), path);
  }
  Commit(tmp, path);
}

}  // namespace

void PlotOptions::Validate() const {
  ATTRACTOR_THROW_UNLESS(panel_size >= kMinPanelSize && panel_size <= kMaxPanelSize,
                         "PlotOptions.panel_size = " + std::to_string(panel_size) +
                             ": must be in [" + std::to_string(kMinPanelSize) + ", " +
                             std::to_string(kMaxPanelSize) + "]");
  ATTRACTOR_THROW_UNLESS(std::isfinite(sigma) && sigma > 0.0 && sigma <= 10.0,
                         "PlotOptions.sigma = " + Num(sigma) + ": must be in (0, 10]");
  ATTRACTOR_THROW_UNLESS(
      std::isfinite(streamline_density) && streamline_density > 0.0 && streamline_density <= 5.0,
      "PlotOptions.streamline_density = " + Num(streamline_density) + ": must be in (0, 5]");
  ATTRACTOR_THROW_UNLESS(
      std::isfinite(reproduction_tolerance_fraction) && reproduction_tolerance_fraction > 0.0 &&
          reproduction_tolerance_fraction <= 1.0,
      "PlotOptions.reproduction_tolerance_fraction = " + Num(reproduction_tolerance_fraction) +
          ": must be in (0, 1]");
  ATTRACTOR_THROW_UNLESS(std::isfinite(margin) && margin >= 0.0 && margin <= 1.0,
                         "PlotOptions.margin = " + Num(margin) + ": must be in [0, 1]");
  simulation.Validate();
}

void PlotModel(const LpvDs& model, const Demonstrations* demos, const PlotOptions& options,
               const std::string& path) {
  const ImageFormat format = FormatForPath(path);
  ATTRACTOR_THROW_UNLESS(model.dim() == 2 || model.dim() == 3,
                         "plot: model dimension M = " + std::to_string(model.dim()) +
                             ": only 2-D and 3-D models can be plotted");
  if (demos != nullptr && !demos->empty()) {
    ATTRACTOR_THROW_UNLESS(demos->dim() == model.dim(),
                           "plot: demonstrations have dimension " + std::to_string(demos->dim()) +
                               ", the model " + std::to_string(model.dim()) +
                               ": they must be equal");
  }
  options.Validate();

  const internal::PlotLayout layout = internal::ComputePlotLayout(model, demos, options);
  WriteFigure(path, format, layout,
              [&](cairo_t* cr) { Render(cr, model, demos, options, layout); });
}

void ClusteringPlotOptions::Validate() const {
  ATTRACTOR_THROW_UNLESS(panel_size >= kMinPanelSize && panel_size <= kMaxPanelSize,
                         "ClusteringPlotOptions.panel_size = " + std::to_string(panel_size) +
                             ": must be in [" + std::to_string(kMinPanelSize) + ", " +
                             std::to_string(kMaxPanelSize) + "]");
  ATTRACTOR_THROW_UNLESS(std::isfinite(sigma) && sigma > 0.0 && sigma <= 10.0,
                         "ClusteringPlotOptions.sigma = " + Num(sigma) + ": must be in (0, 10]");
  ATTRACTOR_THROW_UNLESS(std::isfinite(margin) && margin >= 0.0 && margin <= 1.0,
                         "ClusteringPlotOptions.margin = " + Num(margin) + ": must be in [0, 1]");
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
                                 std::to_string(i) + ") = " + Num(points.position(d, i)) +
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

namespace internal {

PlotLayout ComputePlotLayout(const LpvDs& model, const Demonstrations* demos,
                             const PlotOptions& options) {
  PlotLayout layout = LayoutFrame(model.dim() == 3 ? 3 : 1, options.panel_size,
                                  options.show_speed ? kColorbarWidth : 0.0);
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
  return layout;
}

PlotLayout ComputeClusteringLayout(const PointSet& points, const Mixture& mixture,
                                   const ClusteringPlotOptions& options) {
  PlotLayout layout = LayoutFrame(points.dim() == 3 ? 3 : 1, options.panel_size, 0.0);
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

std::uint32_t ComponentColorArgb(int k) {
  const Rgb c = ComponentColor(k);
  auto channel = [](double v) { return static_cast<std::uint32_t>(std::lround(255.0 * v)); };
  return 0xff000000u | (channel(c.r) << 16) | (channel(c.g) << 8) | channel(c.b);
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
    const Eigen::Vector2d seed((c % n + 0.5) / n, (c / n + 0.5) / n);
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

PngImage ReadPng(const std::string& path) {
  SurfacePtr surface(cairo_image_surface_create_from_png(path.c_str()));
  const cairo_status_t status = cairo_surface_status(surface.get());
  if (status != CAIRO_STATUS_SUCCESS) {
    throw Error("plot: cannot read PNG '" + path + "': " + cairo_status_to_string(status));
  }
  cairo_surface_flush(surface.get());
  PngImage image;
  image.width = cairo_image_surface_get_width(surface.get());
  image.height = cairo_image_surface_get_height(surface.get());
  const cairo_format_t format = cairo_image_surface_get_format(surface.get());
  if (format != CAIRO_FORMAT_ARGB32 && format != CAIRO_FORMAT_RGB24) {
    throw Error("plot: PNG '" + path + "' has an unsupported pixel format");
  }
  const unsigned char* data = cairo_image_surface_get_data(surface.get());
  const int stride = cairo_image_surface_get_stride(surface.get());
  image.argb.resize(static_cast<size_t>(image.width) * static_cast<size_t>(image.height));
  for (int y = 0; y < image.height; ++y) {
    const auto* row =
        reinterpret_cast<const std::uint32_t*>(data + static_cast<std::ptrdiff_t>(y) * stride);
    for (int x = 0; x < image.width; ++x) {
      std::uint32_t px = row[x];
      if (format == CAIRO_FORMAT_RGB24) px |= 0xff000000u;
      image.argb[static_cast<size_t>(y) * static_cast<size_t>(image.width) +
                 static_cast<size_t>(x)] = px;
    }
  }
  return image;
}

}  // namespace internal
}  // namespace attractor::core
