#pragma once
// The perspective panel of a 3-D model's figure (plot_perspective.cpp): the data box as a
// wireframe cube with its axes, and the scene seen through internal::PerspectiveView.

#include <cairo.h>

#include <Eigen/Core>
#include <vector>

#include "attractor/model/demonstrations.hpp"
#include "attractor/model/lpvds.hpp"
#include "attractor/model/mixture.hpp"
#include "plot_internal.hpp"

namespace attractor::core::internal {

// What the perspective panel shows; null pointers leave a layer out.
struct PerspectiveScene {
  Eigen::Vector3d attractor = Eigen::Vector3d::Zero();
  const Mixture* mixture = nullptr;  // the components' ellipses, centres and indices
  double sigma = 2.0;
  const Demonstrations* demos = nullptr;
  const std::vector<Reproduction>* reproductions = nullptr;  // one per demonstration
  std::vector<bool> test;  // per demonstration: held out (rings, dashed reproduction)
};

// The data cube of the perspective panel: the square boxes' rule in 3-D (the side is the largest
// extent of the points, the components' means and with `ellipses` their sigma boxes, plus the
// margin on each side), lo and hi its corners.
void FitDataCube(const std::vector<Eigen::Vector3d>& points, const Mixture& mixture, bool ellipses,
                 double sigma, double margin, Eigen::Vector3d& lo, Eigen::Vector3d& hi);

// The panel: the cube's back faces with grid lines, its edges, ticks and axis names, then the
// scene, and the panel's title above it.
void DrawPerspective(cairo_t* cr, const PerspectiveView& view, const PerspectiveScene& scene,
                     double scale);

}  // namespace attractor::core::internal
