#pragma once
// A version's figure for the browser: the plotting library's SVG of the vector field
// (streamlines, speed, Gaussians, demonstrations, reproductions, x*), wrapped in an SVG that
// adds, over each planar panel, one hover target per Gaussian (<ellipse class="gaussian">, its
// n-sigma ellipse of the panel's marginal covariance, with a tooltip: k, prior, mean).
#include <string>
#include <vector>

#include "attractor/model/demonstrations.hpp"
#include "attractor/model/model_io.hpp"

namespace attractor::web {

/// @throws core::InvalidArgument for a model that cannot be drawn (M other than 2 or 3).
std::string FigureSvg(const core::ModelFile& model, const core::Demonstrations* demos,
                      const std::string& title);

}  // namespace attractor::web
