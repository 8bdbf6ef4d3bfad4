#pragma once
// Private pieces of the plot_*.cpp files, exposed for the unit tests: the figure layouts (where
// each panel and its data box land on the canvas), the perspective view of 3-D figures, the
// component colours, the evenly spaced streamline tracer and a PNG reader.

#include <Eigen/Core>
#include <cstdint>
#include <functional>
#include <limits>
#include <optional>
#include <string>
#include <vector>

#include "attractor/model/demonstrations.hpp"
#include "attractor/model/lpvds.hpp"
#include "attractor/model/mixture.hpp"
#include "attractor/plot/plot.hpp"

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

// The perspective panel of a 3-D model's figure: a pinhole camera looking at the centre of the
// cube [lo, hi] from the direction (cos e cos a, cos e sin a, sin e) (azimuth a about the x3 axis
// from x1, elevation e above the x1-x2 plane, the convention of common 3-D plotting tools), at
// kCameraDistance cube diagonals from the centre, x3 up on the screen. The image is scaled so
// that the cube's corners fill kPerspectiveFill of the square plot area, centred on its centre.
struct PerspectiveView {
  double left = 0.0;  // plot area, device units
  double top = 0.0;
  double side = 0.0;
  Eigen::Vector3d lo = Eigen::Vector3d::Zero();  // the data box, a cube, data units
  Eigen::Vector3d hi = Eigen::Vector3d::Ones();
  double azimuth = -60.0;  // degrees
  double elevation = 30.0;
  Eigen::Vector3d camera = Eigen::Vector3d::Zero();     // data units
  Eigen::Matrix3d frame = Eigen::Matrix3d::Identity();  // rows: right, up, forward (unit)
  double focal = 1.0;  // device units per unit of (lateral offset / depth)

  Eigen::Vector3d centre() const { return 0.5 * (lo + hi); }
  // The distance of x from the camera along the view direction, data units (> 0: in front).
  double Depth(const Eigen::Vector3d& x) const { return frame.row(2).dot(x - camera); }
  // The device position of x (y down); x must be in front of the camera.
  Eigen::Vector2d ToDevice(const Eigen::Vector3d& x) const {
    const Eigen::Vector3d c = frame * (x - camera);
    return {left + side / 2.0 + focal * c.x() / c.z(), top + side / 2.0 - focal * c.y() / c.z()};
  }
  // The derivative of ToDevice at x (2 x 3, device units per data unit).
  Eigen::Matrix<double, 2, 3> Jacobian(const Eigen::Vector3d& x) const;
};

constexpr double kCameraDistance = 2.5;  // cube diagonals from the camera to the cube's centre
constexpr double kPerspectiveFill = 0.82;

// The view of the cube [lo, hi] on the square plot area (left, top, side) from azimuth and
// elevation in degrees (the elevation in (-90, 90)).
PerspectiveView MakePerspectiveView(const Eigen::Vector3d& lo, const Eigen::Vector3d& hi,
                                    double azimuth, double elevation, double left, double top,
                                    double side);

struct PlotLayout {
  int width = 0;  // canvas, device units
  int height = 0;
  std::vector<PlotPanel> panels;
  // A 3-D model's perspective panel (PlotOptions::show_perspective), in the grid cell after the
  // planar panels; none for 2-D models and clusterings.
  std::optional<PerspectiveView> perspective;
  double title_height = 0.0;
  double legend_top = 0.0;     // top of the legend band
  double colorbar_left = 0.0;  // left of the colour bar band (== width when there is none)
};

// Canvas size and panels for a model of dimension 2 or 3 (the caller checks it): one panel for
// 2-D; for 3-D the planes x1-x2, x1-x3 and x2-x3 in a row, or with the perspective panel a 2 x 2
// grid (x1-x2 and x1-x3 above, x2-x3 and the perspective below).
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
