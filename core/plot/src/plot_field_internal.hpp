#pragma once
// The model's field on a panel (plot_field.cpp): the speed background with its colour bar and
// the streamlines (internal::ComputeStreamlines traces them).

#include <cairo.h>

#include <vector>

#include "attractor/model/lpvds.hpp"
#include "plot_internal.hpp"

namespace attractor::core::internal {

struct SpeedMap {
  std::vector<std::vector<double>> per_panel;  // kSpeedGrid^2 samples, row 0 at the top
  double vmax = 0.0;
};

// The speed ||f|| on a grid over every panel's data box (f on the slice through x*), and the top
// of the colour scale.
SpeedMap ComputeSpeeds(const LpvDs& model, const PlotLayout& layout);

// The panel's speed samples as an image over its plot area.
void DrawSpeed(cairo_t* cr, const PlotPanel& p, const std::vector<double>& speeds, double vmax);

// The colour bar of the speed, beside the first row of panels.
void DrawColorbar(cairo_t* cr, const PlotLayout& layout, double vmax);

// The streamlines of f on the panel's slice through x*, with arrowheads.
void DrawStreamlines(cairo_t* cr, const LpvDs& model, const PlotPanel& p, double density);

}  // namespace attractor::core::internal
