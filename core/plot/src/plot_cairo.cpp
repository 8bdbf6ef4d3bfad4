// The Cairo layer: colours, text, markers, figure files and reading a PNG back.

#include <cairo-svg.h>
#include <cairo.h>

#include <array>
#include <cctype>
#include <cmath>
#include <cstdint>
#include <filesystem>
#include <string>
#include <system_error>
#include <vector>

#include "attractor/model/error.hpp"
#include "attractor/model/format.hpp"
#include "plot_cairo_internal.hpp"
#include "plot_internal.hpp"

namespace attractor::core::internal {
namespace {

constexpr double kMaxDevice = 1e5;  // clamp for far-away points (Cairo uses fixed point)
constexpr const char* kFont = "DejaVu Sans";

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

constexpr std::array<Rgb, 8> kDemoColors = {{
    {0.106, 0.620, 0.467},  // teal
    {0.459, 0.439, 0.702},  // slate purple
    {0.906, 0.161, 0.541},  // magenta
    {0.129, 0.306, 0.576},  // dark blue
    {0.400, 0.651, 0.118},  // leaf green
    {0.651, 0.463, 0.114},  // ochre
    {0.902, 0.671, 0.008},  // mustard
    {0.851, 0.373, 0.008},  // dark orange
}};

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

}  // namespace

Rgb ComponentColor(int k) {
  return kComponentColors[static_cast<size_t>(k) % kComponentColors.size()];
}

Rgb DemoColor(int i) { return kDemoColors[static_cast<size_t>(i) % kDemoColors.size()]; }

Rgb Lighten(const Rgb& c, double fraction) {
  return {c.r + fraction * (1.0 - c.r), c.g + fraction * (1.0 - c.g), c.b + fraction * (1.0 - c.b)};
}

ImageFormat FormatForPath(const std::string& path) {
  const std::string ext = AsciiLower(std::filesystem::path(path).extension().string());
  if (ext == ".png") return ImageFormat::kPng;
  if (ext == ".svg") return ImageFormat::kSvg;
  throw InvalidArgument("plot: path '" + path + "' has extension '" + ext +
                        "': extension must be .png or .svg");
}

void SetColor(cairo_t* cr, const Rgb& c, double alpha) {
  cairo_set_source_rgba(cr, c.r, c.g, c.b, alpha);
}

double TextWidth(cairo_t* cr, const std::string& text, const TextStyle& style) {
  cairo_select_font_face(cr, kFont, CAIRO_FONT_SLANT_NORMAL,
                         style.bold ? CAIRO_FONT_WEIGHT_BOLD : CAIRO_FONT_WEIGHT_NORMAL);
  cairo_set_font_size(cr, style.size);
  cairo_text_extents_t ext;
  cairo_text_extents(cr, text.c_str(), &ext);
  return ext.x_advance;
}

void DrawText(cairo_t* cr, const std::string& text, double x, double y, const TextStyle& style,
              HAlign h, VAlign v, double angle) {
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

void DrawAttractor(cairo_t* cr, double x, double y, double scale) {
  StarPath(cr, x, y, 11.0 * scale, 4.6 * scale);
  SetColor(cr, kBlack);
  cairo_fill_preserve(cr);
  SetColor(cr, kWhite);
  cairo_set_line_width(cr, 1.4 * scale);
  cairo_set_line_join(cr, CAIRO_LINE_JOIN_MITER);
  cairo_stroke(cr);
}

void DrawDot(cairo_t* cr, const Eigen::Vector2d& c, double radius, const Rgb& color,
             double rim_width) {
  cairo_new_path(cr);
  cairo_arc(cr, c.x(), c.y(), radius, 0.0, 2.0 * M_PI);
  SetColor(cr, color);
  cairo_fill_preserve(cr);
  SetColor(cr, kWhite);
  cairo_set_line_width(cr, rim_width);
  cairo_stroke(cr);
}

void DrawDemoDots(cairo_t* cr, const std::vector<Eigen::Vector2d>& device,
                  const std::vector<double>& radii, int demo, bool test, double min_gap,
                  double scale) {
  Eigen::Vector2d last(std::numeric_limits<double>::infinity(), 0.0);
  cairo_new_path(cr);
  for (size_t i = 0; i < device.size(); ++i) {
    const Eigen::Vector2d& q = device[i];
    if ((q - last).norm() < min_gap) continue;
    cairo_new_sub_path(cr);
    cairo_arc(cr, q.x(), q.y(), test ? 1.4 * radii[i] : radii[i], 0.0, 2.0 * M_PI);
    last = q;
  }
  SetColor(cr, DemoColor(demo), 0.9);
  if (test) {
    cairo_set_line_width(cr, 1.1 * scale);
    cairo_stroke(cr);
  } else {
    cairo_fill(cr);
  }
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

std::string RenderSvg(const PlotLayout& layout, const std::function<void(cairo_t*)>& render) {
  std::string out;
  const cairo_write_func_t append = [](void* closure, const unsigned char* data,
                                       unsigned int length) {
    static_cast<std::string*>(closure)->append(reinterpret_cast<const char*>(data), length);
    return CAIRO_STATUS_SUCCESS;
  };
  SurfacePtr surface(
      cairo_svg_surface_create_for_stream(append, &out, layout.width, layout.height));
  CheckCairo(cairo_surface_status(surface.get()), "(SVG in memory)");
  {
    ContextPtr cr(cairo_create(surface.get()));
    render(cr.get());
    CheckCairo(cairo_status(cr.get()), "(SVG in memory)");
  }
  cairo_surface_finish(surface.get());
  CheckCairo(cairo_surface_status(surface.get()), "(SVG in memory)");
  return out;
}

namespace {
std::uint32_t Argb(const Rgb& c) {
  auto channel = [](double v) { return static_cast<std::uint32_t>(std::lround(255.0 * v)); };
  return 0xff000000u | (channel(c.r) << 16) | (channel(c.g) << 8) | channel(c.b);
}
}  // namespace

std::uint32_t ComponentColorArgb(int k) { return Argb(ComponentColor(k)); }

std::uint32_t DemoColorArgb(int i) { return Argb(DemoColor(i)); }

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

}  // namespace attractor::core::internal
