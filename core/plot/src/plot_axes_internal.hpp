#pragma once
// Canvas geometry, panel layout and axes of the figures (plot_axes.cpp): where the panels and their
// data boxes land, data -> device units, nice ticks, and each panel's frame with its labels.

#include <cairo.h>

#include <Eigen/Core>
#include <limits>
#include <string>
#include <vector>

#include "attractor/model/mixture.hpp"
#include "plot_internal.hpp"

namespace attractor::core::internal {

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

// Subscript digits for axis names: x₁, x₂, x₃.
std::string AxisName(int dim);

struct Ticks {
  std::vector<double> values;
  int decimals = 0;
};

// "Nice" tick positions (1, 2, 2.5 or 5 times a power of ten) inside [lo, hi].
Ticks NiceTicks(double lo, double hi, int target);

// A tick value with `decimals` decimals, "0" for zero (never "-0") and a real minus sign.
std::string TickLabel(double value, int decimals);

// The panel's frame, ticks, tick labels and axis names.
void DrawAxes(cairo_t* cr, const PlotPanel& p);

// The panel's coordinates of a state: its (dim_x, dim_y) entries, in data units.
Eigen::Vector2d Project(const Eigen::Ref<const Eigen::VectorXd>& x, const PlotPanel& p);

// Data points (projected already) and the columns of a path (states) in device units, clamped.
std::vector<Eigen::Vector2d> ToDevice(const PlotPanel& p, const std::vector<Eigen::Vector2d>& data);
std::vector<Eigen::Vector2d> PathToDevice(const PlotPanel& p, const Eigen::MatrixXd& path);

// A grid of n_cells square cells of `size`, `columns` to a row, below the title band, then the
// legend band, plus extra_width on the right (the colour bar, beside the first row). The first
// n_panels cells (n_panels <= n_cells) hold the planar panels x1-x2, x1-x3, x2-x3; their data
// boxes are left to FitDataBox.
PlotLayout LayoutFrame(int n_panels, int n_cells, int columns, double size, double extra_width);

// The plot area of cell i of that grid: a square (left, top, side), device units.
struct PlotArea {
  double left = 0.0;
  double top = 0.0;
  double side = 0.0;
};
PlotArea CellPlotArea(int cell, int columns, double size);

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
void GrowByMixture(Bounds& b, const Mixture& mixture, const PlotPanel& p, bool ellipses,
                   double sigma);

// Sets the panel's data box: the square around b, plus the margin (a fraction of its side).
void FitDataBox(PlotPanel& p, const Bounds& b, const Mixture& mixture, double margin);

}  // namespace attractor::core::internal
