#pragma once
// Layers both figures draw (plot_layers.cpp): the components' ellipses, centres and indices, and
// the legend row.

#include <cairo.h>

#include <Eigen/Core>
#include <string>
#include <utility>
#include <vector>

#include "attractor/model/mixture.hpp"
#include "plot_axes_internal.hpp"
#include "plot_cairo_internal.hpp"
#include "plot_internal.hpp"

namespace attractor::core::internal {

// Fills (under the streamlines) or outlines (over them) of the components' ellipses.
enum class EllipsePart { kFill, kOutline };

// The sigma-ellipses of every component on the panel, in the component's colour.
void DrawEllipses(cairo_t* cr, const Mixture& mixture, const PlotPanel& p, double sigma,
                  double line_width, EllipsePart part);

// The n-sigma ellipse of a 2 x 2 covariance around mean, as a closed polygon of n points.
std::vector<Eigen::Vector2d> EllipsePoints(const Eigen::Vector2d& mean, const Eigen::Matrix2d& cov,
                                           double sigma, int n);

// One ellipse (a closed polygon, device units) in colour: filled pale or outlined.
void PaintEllipse(cairo_t* cr, const std::vector<Eigen::Vector2d>& device, const Rgb& color,
                  double line_width, EllipsePart part);

// Centre and index of each component. `over_points`: drawn on top of dots of the component's own
// colour, so the centre gets a dark ring and the index dark text (both keep a white halo).
void DrawComponentLabels(cairo_t* cr, const Mixture& mixture, const PlotPanel& p, double scale,
                         bool over_points = false);

// The same with component k's centre at centres[k] (device units); centres outside the plot
// area are left out.
void DrawComponentLabelsAt(cairo_t* cr, const std::vector<Eigen::Vector2d>& centres,
                           const PlotArea& area, double scale, bool over_points = false);

enum class LegendIcon {
  kLine,        // a streamline
  kGaussian,    // an ellipse
  kDots,        // demonstrations (dots in their colours)
  kRing,        // held-out test demonstrations
  kRedLine,     // reproductions (lines in their demonstrations' colours)
  kStar,        // the attractor
  kCross,       // a reproduction that did not reach x*
  kClustered,   // clustered points, one dot per colour
  kLeftOut,     // points left out of the clustering
  kTrajectory,  // the thin line through a demonstration's points
  kLevelSet,    // a dashed level set of the Lyapunov function
};

// One row of items centred in the legend band; the text shrinks when the row would not fit.
void DrawLegendItems(cairo_t* cr, const PlotLayout& layout,
                     const std::vector<std::pair<LegendIcon, std::string>>& items);

}  // namespace attractor::core::internal
