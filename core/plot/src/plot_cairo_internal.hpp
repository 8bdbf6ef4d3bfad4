#pragma once
// The Cairo layer of the figures (plot_cairo.cpp): colours, RAII for surfaces and contexts, text,
// the markers both figures draw, and writing a figure to a PNG or SVG file.

#include <cairo.h>

#include <Eigen/Core>
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "plot_internal.hpp"

namespace attractor::core::internal {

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
constexpr Rgb kLevelSetColor{0.42, 0.24, 0.60};  // the Lyapunov function's level sets

// The colour of component k: the palette (the Tableau 10 colours without red and grey), cycled.
Rgb ComponentColor(int k);

// The colour of the i-th demonstration and of its reproduction: a palette of dark colours (the
// ColorBrewer "Dark2" hues without its grey, and a dark blue), cycled.
Rgb DemoColor(int i);

// The colour mixed with white: fraction 0 gives the colour, 1 white.
Rgb Lighten(const Rgb& c, double fraction);

struct SurfaceDeleter {
  void operator()(cairo_surface_t* s) const { cairo_surface_destroy(s); }
};
struct ContextDeleter {
  void operator()(cairo_t* c) const { cairo_destroy(c); }
};
using SurfacePtr = std::unique_ptr<cairo_surface_t, SurfaceDeleter>;
using ContextPtr = std::unique_ptr<cairo_t, ContextDeleter>;

void SetColor(cairo_t* cr, const Rgb& c, double alpha = 1.0);

enum class HAlign { kLeft, kCenter, kRight };
enum class VAlign { kTop, kMiddle, kBaseline, kBottom };

struct TextStyle {
  double size = 12.0;
  bool bold = false;
  Rgb color = kText;
  double halo = 0.0;  // white outline width, 0 for none
};

double TextWidth(cairo_t* cr, const std::string& text, const TextStyle& style);

// Draws text anchored at (x, y), rotated by angle (radians, about the anchor).
void DrawText(cairo_t* cr, const std::string& text, double x, double y, const TextStyle& style,
              HAlign h, VAlign v, double angle = 0.0);

// p with its coordinates clamped to +-1e5 (Cairo uses fixed point): for far-away points.
Eigen::Vector2d Clamp(const Eigen::Vector2d& p);

void PolylinePath(cairo_t* cr, const std::vector<Eigen::Vector2d>& device);

// The attractor's marker: a black star with a white outline, centred at (x, y).
void DrawAttractor(cairo_t* cr, double x, double y, double scale = 1.0);

// A dot of `color` with a white rim (a reproduction's start, a component's centre), centred at c.
void DrawDot(cairo_t* cr, const Eigen::Vector2d& c, double radius, const Rgb& color,
             double rim_width);

// Demonstration `demo`'s samples at `device` (radii[i] for sample i): dots in DemoColor(demo),
// rings for a test demonstration (1.4 x the radius), thinned to one per min_gap device units.
void DrawDemoDots(cairo_t* cr, const std::vector<Eigen::Vector2d>& device,
                  const std::vector<double>& radii, int demo, bool test, double min_gap,
                  double scale);

// The marker of a reproduction that did not reach x*: a cross of `color` with a white outline.
void DrawCross(cairo_t* cr, double x, double y, double r, const Rgb& color);

// Filled arrowhead with its tip at `tip`, pointing along the unit vector `dir` (device units).
void DrawArrowhead(cairo_t* cr, const Eigen::Vector2d& tip, const Eigen::Vector2d& dir,
                   double length, double half_width);

enum class ImageFormat { kPng, kSvg };

// The format of `path` by its extension (.png or .svg, any case).
// @throws InvalidArgument for any other extension.
ImageFormat FormatForPath(const std::string& path);

// Renders a figure of the layout's size into `path` via path.tmp, renamed into place so that
// readers never see a partial image. @throws Error when Cairo or the rename fails.
void WriteFigure(const std::string& path, ImageFormat format, const PlotLayout& layout,
                 const std::function<void(cairo_t*)>& render);

// Renders a figure of the layout's size as SVG text in memory. @throws Error when Cairo fails.
std::string RenderSvg(const PlotLayout& layout, const std::function<void(cairo_t*)>& render);

}  // namespace attractor::core::internal
