#pragma once
/// @file plot.hpp
/// Figures of learned models, the way people judge them: for a 2-D model one panel with the
/// streamlines of f, the speed ||f(x)|| as a pale background colour map, each Gaussian of the
/// mixture as its n-sigma ellipse (coloured per component and labelled with its index), the
/// demonstrations (black dots), the model's reproductions from each demonstration's first
/// point (red lines) and the attractor (a star); for a 3-D model three panels x1-x2, x1-x3 and
/// x2-x3 with the projections of the demonstrations, reproductions and ellipses (the marginal
/// covariances) and the streamlines of the in-plane part of f on the plane through the data (the
/// median of the demonstrations' third coordinate, x*'s without them), and a fourth panel, the
/// perspective view: a pinhole camera looking at the centre of the data's cube from azimuth -60
/// and elevation 30 degrees (PlotOptions::perspective_azimuth, perspective_elevation), 2.5 cube
/// diagonals away, showing the cube as a wireframe (its back faces pale with grid lines, its
/// front edges dashed, each axis's ticks and name x1, x2, x3 along one edge), the demonstrations
/// and reproductions in their colours, each component's n-sigma ellipsoid (its outline,
/// linearised at the mean), centre and index, and x*. No f is drawn there.
///
/// Figures of a clustering alone (PlotClustering), the first picture to look at when a model
/// goes wrong: every point in the colour of its component, the points the data budget left out
/// smaller and lighter, each component's n-sigma ellipse, centre and index, and a thin grey line
/// through each demonstration's points; one panel for 2-D points, three projections for 3-D.
///
/// Coordinates: data units, equal aspect ratio, each panel a square (the perspective: a cube)
/// covering the demonstrations,
/// the component means (with their ellipses when drawn) and x* (PlotModel) or the points
/// (PlotClustering), plus a margin. Rendering uses Cairo; no Cairo type appears here. Output is
/// deterministic for given inputs (no randomness; the streamline seeds are a fixed grid): PNG
/// files are byte-identical, SVG files too apart from the id Cairo numbers its surfaces with
/// within a process (id="surfaceN").
///
/// Component colours: the Tableau 10 palette without its red and grey (8 colours, cycled for
/// K > 8); a component has the same colour in both figures, for its points and its ellipse.
///
/// Thread safety: PlotModel and PlotClustering share no state and may run concurrently on
/// different paths.

#include <string>
#include <vector>

#include "attractor/learning/metrics.hpp"
#include "attractor/model/demonstrations.hpp"
#include "attractor/model/lpvds.hpp"
#include "attractor/model/mixture.hpp"

namespace attractor::core {

/// What PlotModel draws and how. Defaults make a figure fit for a report.
struct PlotOptions {
  /// First title line, e.g. the skill and the variant ("CShape, O3"); empty gives "LPV-DS".
  /// The second line is always generated: "K = 4, M = 2, P-QLF, eps = 0.001, 7 demos".
  std::string title;
  /// Appended to the generated second line after a separator when non-empty (e.g. metrics).
  std::string subtitle;
  /// Width and height of one panel in pixels (PNG) or points (SVG); in [240, 4000].
  int panel_size = 720;
  /// Ellipse radius in standard deviations (1 and 2 are usual); in (0, 10].
  double sigma = 2.0;
  /// Streamline density: 1 gives about 30 evenly spaced streamlines across a panel; in (0, 5].
  double streamline_density = 1.0;
  /// Draw the streamlines of f (grey, with arrowheads).
  bool show_streamlines = true;
  /// Paint ||f|| (the in-plane part for 3-D) as a pale background with a colour bar.
  bool show_speed = true;
  /// Draw each component's ellipse, centre and index.
  bool show_ellipses = true;
  /// Level sets {V = c} of the Lyapunov function V(x) = (x - x*)^T P (x - x*) to draw (dashed,
  /// violet; on a 3-D panel, V on the panel's slice), their sizes evenly spaced up to the
  /// panel's farthest corner from x*: the picture of what O3/O2 certify, as ds-opt draws it.
  /// -1 (the default) draws 8 for a P-QLF model and none for a QLF (whose level sets are
  /// circles); in [-1, 50].
  int lyapunov_levels = -1;
  /// Draw the demonstrations, when given.
  bool show_demonstrations = true;
  /// Draw the reproductions from each demonstration's first point, when demonstrations are given.
  /// Each demonstration and its reproduction share a colour.
  bool show_reproductions = true;
  /// Ids of the demonstrations held out from training: drawn as rings (the training ones as
  /// dots), their reproductions dashed. Each must be a demonstration given to PlotModel.
  std::vector<int> test_demos;
  /// Integration of the reproductions. The stop tolerance used is the smaller of
  /// simulation.tolerance and reproduction_tolerance_fraction times the panel's side in data
  /// units, so that the default works for data in millimetres and in metres alike.
  SimulationOptions simulation;
  /// See simulation; in (0, 1].
  double reproduction_tolerance_fraction = 0.002;
  /// Margin added around the data on each side, as a fraction of the data's extent; in [0, 1].
  double margin = 0.08;
  /// 3-D models: add the perspective panel (ignored for 2-D models).
  bool show_perspective = true;
  /// The perspective panel's viewpoint, degrees: the azimuth about the x3 axis from x1, in
  /// [-360, 360], and the elevation above the x1-x2 plane, in (-90, 90).
  double perspective_azimuth = -60.0;
  double perspective_elevation = 30.0;

  /// @throws InvalidArgument naming the field, the value and the rule.
  void Validate() const;
  /// The number of level sets drawn for a model with this Lyapunov function.
  int LyapunovLevels(LyapunovType lyapunov) const;
};

/// Renders the model (and, if demos is not null, its demonstrations and reproductions) to
/// `path`: PNG for a path ending in ".png", SVG for ".svg" (case-insensitive), written to
/// `path`.tmp and renamed into place. The image is a title band (66), a grid of square cells of
/// options.panel_size and a legend band (38) tall, plus a colour bar band (92) on the right when
/// options.show_speed; the grid is one cell for M = 2, for M = 3 two by two (x1-x2 and x1-x3
/// above, x2-x3 and the perspective below), or three in a row without
/// options.show_perspective. Reproductions that do not reach x* end in a red cross.
/// @throws InvalidArgument for M other than 2 or 3 ("plot: model dimension M = 1: only 2-D and
/// 3-D models can be plotted"), demonstrations of another dimension, invalid options or another
/// extension ("plot: path 'x.jpg' ...: extension must be .png or .svg"); Error when the file
/// cannot be written.
void PlotModel(const LpvDs& model, const Demonstrations* demos, const PlotOptions& options,
               const std::string& path);

/// Where one planar panel of a figure lands on its canvas: the state dimensions on its axes,
/// the square plot area (device units: pixels or points, y down) and the square data box it
/// shows, [lo_x, lo_x + span] x [lo_y, lo_y + span]. A point (x, y) of the data is at
/// (left + (x - lo_x) / span * side, top + (lo_y + span - y) / span * side).
struct FigurePanel {
  int dim_x = 0;
  int dim_y = 1;
  double left = 0.0;
  double top = 0.0;
  double side = 0.0;
  double lo_x = 0.0;
  double lo_y = 0.0;
  double span = 1.0;
};

/// PlotModel's figure as SVG text in memory, with its size and planar panels, for programs that
/// serve or overlay it (attractor-web draws hover targets over the Gaussians).
struct SvgFigure {
  std::string svg;
  int width = 0;
  int height = 0;
  std::vector<FigurePanel> panels;  ///< 1 for M = 2; x1-x2, x1-x3, x2-x3 for M = 3
};

/// PlotModel rendered to memory as SVG; the same checks and the same drawing.
SvgFigure PlotModelSvg(const LpvDs& model, const Demonstrations* demos, const PlotOptions& options);

/// What PlotClustering draws and how. Defaults make a figure fit for a report.
struct ClusteringPlotOptions {
  /// First title line, e.g. the skill and the method ("CShape, PC-GMM"); empty gives
  /// "Clustering". The second line is always generated:
  /// "K = 5, M = 2, 7 demos, 717 of 7,000 points clustered" ("all 7,000 points clustered" when
  /// none was left out; the demo count only when the points carry demo ids).
  std::string title;
  /// Appended to the generated second line after a separator when non-empty.
  std::string subtitle;
  /// Width and height of one panel in pixels (PNG) or points (SVG); in [240, 4000].
  int panel_size = 720;
  /// Ellipse radius in standard deviations (1 and 2 are usual); in (0, 10].
  double sigma = 2.0;
  /// Margin added around the data on each side, as a fraction of the data's extent; in [0, 1].
  double margin = 0.08;
  /// Draw each component's ellipse, centre and index.
  bool show_ellipses = true;
  /// Draw a thin grey polyline through each demonstration's points, in order. Demonstrations
  /// are the runs of consecutive points with one points.demo id and increasing points.sample
  /// (either may be empty; with neither, all points form one run).
  bool show_trajectories = true;

  /// @throws InvalidArgument naming the field, the value and the rule.
  void Validate() const;
};

/// Renders a clustering to `path`: PNG for a path ending in ".png", SVG for ".svg"
/// (case-insensitive), written to `path`.tmp and renamed into place. Each point is a dot in the
/// colour of its component labels[n] (in [0, K), K = mixture.size()); points with
/// clustered[n] true are drawn as filled dots, the others (those the data budget left out of
/// the clustering) smaller and lighter, under them. `clustered` is either empty (every point
/// was clustered) or has one entry per point; ClusterResult::clustered (indices) converts to it
/// by setting those entries of an N-vector of false to true. The data box covers every point and
/// the component means (with their ellipses when drawn); velocities are not used. The image is
/// options.panel_size tall plus a title band (66) and a legend band (38), and one panel wide for
/// M = 2, three (x1-x2, x1-x3, x2-x3, marginal covariances) for M = 3.
/// @throws InvalidArgument, naming the argument, the value and the rule, for another extension
/// ("plot: path 'x.jpg' ...: extension must be .png or .svg"), no points, M other than 2 or 3
/// ("plot: points dimension M = 4: only 2-D and 3-D points can be plotted"), points.demo or
/// points.sample sizes other than 0 or N, a non-finite position, an invalid mixture
/// (Mixture::Validate, prefixed with "plot: mixture: "), a mixture dimension other than M,
/// labels of a size other than N or with an entry outside [0, K), clustered of a size other than
/// 0 or N, and invalid options; Error when the file cannot be written.
void PlotClustering(const PointSet& points, const std::vector<int>& labels,
                    const std::vector<bool>& clustered, const Mixture& mixture,
                    const ClusteringPlotOptions& options, const std::string& path);

}  // namespace attractor::core
