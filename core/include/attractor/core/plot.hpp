#pragma once
/// @file plot.hpp
/// Figures of learned models, the way people judge them: for a 2-D model one panel with the
/// streamlines of f, the speed ||f(x)|| as a pale background colour map, each Gaussian of the
/// mixture as its n-sigma ellipse (coloured per component and labelled with its index), the
/// demonstrations (black dots), the model's reproductions from each demonstration's first
/// point (red lines) and the attractor (a star); for a 3-D model three panels x1-x2, x1-x3 and
/// x2-x3 with the projections of the demonstrations, reproductions and ellipses (the marginal
/// covariances) and the streamlines of the in-plane part of f on the slice through x*.
///
/// Coordinates: data units, equal aspect ratio, each panel a square covering the demonstrations,
/// the component means (with their ellipses when drawn) and x*, plus a margin. Rendering uses
/// Cairo; no Cairo type appears here. Output is deterministic for given inputs (no randomness; the
/// streamline seeds are a fixed grid).
///
/// Thread safety: PlotModel shares no state and may run concurrently on different paths.

#include <string>

#include "attractor/core/demonstrations.hpp"
#include "attractor/core/lpvds.hpp"
#include "attractor/core/metrics.hpp"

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
  /// Draw the demonstrations, when given.
  bool show_demonstrations = true;
  /// Draw the reproductions from each demonstration's first point, when demonstrations are given.
  bool show_reproductions = true;
  /// Integration of the reproductions. The stop tolerance used is the smaller of
  /// simulation.tolerance and reproduction_tolerance_fraction times the panel's side in data
  /// units, so that the default works for data in millimetres and in metres alike.
  SimulationOptions simulation;
  /// See simulation; in (0, 1].
  double reproduction_tolerance_fraction = 0.002;
  /// Margin added around the data on each side, as a fraction of the data's extent; in [0, 1].
  double margin = 0.08;

  /// @throws InvalidArgument naming the field, the value and the rule.
  void Validate() const;
};

/// Renders the model (and, if demos is not null, its demonstrations and reproductions) to
/// `path`: PNG for a path ending in ".png", SVG for ".svg" (case-insensitive), written to
/// `path`.tmp and renamed into place. The image is options.panel_size tall plus a title band
/// (66) and a legend band (38), and one panel wide for M = 2, three for M = 3, plus a colour bar
/// band (92) when options.show_speed. Reproductions that do not reach x* end in a red cross.
/// @throws InvalidArgument for M other than 2 or 3 ("plot: model dimension M = 1: only 2-D and
/// 3-D models can be plotted"), demonstrations of another dimension, invalid options or another
/// extension ("plot: path 'x.jpg' ...: extension must be .png or .svg"); Error when the file
/// cannot be written.
void PlotModel(const LpvDs& model, const Demonstrations* demos, const PlotOptions& options,
               const std::string& path);

}  // namespace attractor::core
