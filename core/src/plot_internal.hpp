#pragma once
// Private pieces of the plot_*.cpp files, exposed for the unit tests: the figure layouts (where
// each panel and its data box land on the canvas), the component colours, the evenly spaced
// streamline tracer and a PNG reader.

#include <Eigen/Core>
#include <cstdint>
#include <functional>
#include <limits>
#include <optional>
#include <string>
#include <vector>

#include "attractor/core/demonstrations.hpp"
#include "attractor/core/lpvds.hpp"
#include "attractor/core/mixture.hpp"
#include "attractor/core/plot.hpp"

namespace attractor::core::internal {

// One panel: the state dimensions on its axes, the square plot area on the canvas (device units,
// y down) and the square data box it shows (equal aspect ratio).
struct PlotPanel {
  int dim_x = 0;
  int dim_y = 1;
  double left = 0.0;  // plot area, device units
  double top = 0.0;
  double side = 0.0;
  Eigen::Vector2d lo = Eigen::Vector2d::Zero();  // data box: [lo, lo + span]^2
  double span = 1.0;
  // 3-D: the value of the third coordinate on the panel's slice of f (the plane through the data:
  // the median of the demonstrations' samples, else x*'s); NaN for 2-D.
  double slice = std::numeric_limits<double>::quiet_NaN();

  Eigen::Vector2d ToDevice(const Eigen::Vector2d& p) const {
    return {left + (p.x() - lo.x()) / span * side, top + (lo.y() + span - p.y()) / span * side};
  }
};

struct PlotLayout {
  int width = 0;  // canvas, device units
  int height = 0;
  std::vector<PlotPanel> panels;
  double title_height = 0.0;
  double legend_top = 0.0;     // top of the legend band
  double colorbar_left = 0.0;  // left of the colour bar band (== width when there is none)
};

// Canvas size and panels for a model of dimension 2 or 3 (the caller checks it).
PlotLayout ComputePlotLayout(const LpvDs& model, const Demonstrations* demos,
                             const PlotOptions& options);

// Where the labels of component centres go (device units): for each centre, the top-left corner
// of its label's box of size `label` (width, height), tried to the upper right, upper left,
// lower right and lower left of the centre, the first place that overlaps no label placed before
// and no other centre's dot (radius `dot`); none when every place overlaps: at high K a crowded
// label is left out rather than drawn over another.
std::vector<std::optional<Eigen::Vector2d>> PlaceLabels(const std::vector<Eigen::Vector2d>& centres,
                                                        const std::vector<Eigen::Vector2d>& label,
                                                        double gap, double dot);

// Canvas size and panels of PlotClustering for valid inputs (the caller checks them).
PlotLayout ComputeClusteringLayout(const PointSet& points, const Mixture& mixture,
                                   const ClusteringPlotOptions& options);

// The generated second title line of PlotClustering ("K = 5, M = 2, 7 demos, 717 of 7,000 points
// clustered").
std::string ClusteringLine(const PointSet& points, const std::vector<bool>& clustered,
                           const Mixture& mixture);

// The colour of component k (the palette, cycled), 0xffRRGGBB with 8-bit channels.
std::uint32_t ComponentColorArgb(int k);
// The colour of the i-th demonstration and its reproduction, 0xffRRGGBB.
std::uint32_t DemoColorArgb(int i);

using PlaneField = std::function<Eigen::Vector2d(const Eigen::Vector2d&)>;

// Evenly spaced streamlines of a planar field over the square box [lo, lo + span]^2, in data
// units, each ordered along the field. Seeds are the cells of a (30 density)^2 grid, visited from
// the border inwards; a line stops at the box's border, near `attractor` (or where the field
// vanishes) and where it enters a cell another line (or itself) has crossed; lines shorter than
// a tenth of the box are dropped.
std::vector<std::vector<Eigen::Vector2d>> ComputeStreamlines(const PlaneField& field,
                                                             const Eigen::Vector2d& lo, double span,
                                                             const Eigen::Vector2d& attractor,
                                                             double density);

// A PNG read back: pixels row by row, 0xAARRGGBB.
struct PngImage {
  int width = 0;
  int height = 0;
  std::vector<std::uint32_t> argb;

  std::uint32_t At(int x, int y) const {
    return argb[static_cast<size_t>(y) * static_cast<size_t>(width) + static_cast<size_t>(x)];
  }
};

// @throws Error when the file is missing or not a PNG.
PngImage ReadPng(const std::string& path);

}  // namespace attractor::core::internal
