#pragma once
// Trajectory data generated in code for unit tests (fixed seeds).
#include <Eigen/Core>
#include <cmath>
#include <random>
#include <vector>

#include "attractor/model/demonstrations.hpp"

namespace attractor::testing {

/// Appends a straight segment from a to b with `samples` points moving at `speed` along it, with
/// Gaussian position noise of standard deviation `noise`, as trajectory `demo`.
inline void AppendSegment(core::PointSet& points, const Eigen::Vector2d& a,
                          const Eigen::Vector2d& b, int samples, double noise, int demo,
                          std::mt19937_64& rng) {
  std::normal_distribution<double> gauss(0.0, noise);
  const Eigen::Vector2d dir = (b - a).normalized();
  const int start = points.size();
  points.position.conservativeResize(2, start + samples);
  points.velocity.conservativeResize(2, start + samples);
  for (int s = 0; s < samples; ++s) {
    const double t = static_cast<double>(s) / (samples - 1);
    points.position.col(start + s) = a + t * (b - a) + Eigen::Vector2d(gauss(rng), gauss(rng));
    points.velocity.col(start + s) = dir;
    points.demo.push_back(demo);
    points.sample.push_back(s);
  }
}

/// Appends `samples` points drawn from a Gaussian elongated along the unit direction `dir`
/// (standard deviation `along` on it, `across` across it) around `centre`, sorted along dir and
/// all moving along dir: a cluster that one Gaussian describes exactly, as trajectory `demo`.
inline void AppendGaussianStroke(core::PointSet& points, const Eigen::Vector2d& centre,
                                 const Eigen::Vector2d& dir, double along, double across,
                                 int samples, int demo, std::mt19937_64& rng) {
  std::normal_distribution<double> gauss(0.0, 1.0);
  std::vector<double> t(samples);
  for (double& v : t) v = along * gauss(rng);
  std::sort(t.begin(), t.end());
  const Eigen::Vector2d normal(-dir.y(), dir.x());
  const int start = points.size();
  points.position.conservativeResize(2, start + samples);
  points.velocity.conservativeResize(2, start + samples);
  for (int s = 0; s < samples; ++s) {
    points.position.col(start + s) = centre + t[s] * dir + across * gauss(rng) * normal;
    points.velocity.col(start + s) = dir;
    points.demo.push_back(demo);
    points.sample.push_back(s);
  }
}

/// Appends a circle of radius r around the origin, counter-clockwise when ccw, as trajectory demo.
inline void AppendCircle(core::PointSet& points, double r, bool ccw, int samples, double noise,
                         int demo, std::mt19937_64& rng) {
  std::normal_distribution<double> gauss(0.0, noise);
  const int start = points.size();
  points.position.conservativeResize(2, start + samples);
  points.velocity.conservativeResize(2, start + samples);
  for (int s = 0; s < samples; ++s) {
    const double th = 2.0 * M_PI * s / samples * (ccw ? 1.0 : -1.0);
    points.position.col(start + s) =
        Eigen::Vector2d(r * std::cos(th) + gauss(rng), r * std::sin(th) + gauss(rng));
    const double sign = ccw ? 1.0 : -1.0;
    points.velocity.col(start + s) = sign * Eigen::Vector2d(-std::sin(th), std::cos(th));
    points.demo.push_back(demo);
    points.sample.push_back(s);
  }
}

/// Cluster purity with respect to a grouping of the points: sum_k max_g n_kg / N.
inline double Purity(const std::vector<int>& labels, const std::vector<int>& group) {
  int k_max = 0, g_max = 0;
  for (size_t i = 0; i < labels.size(); ++i) {
    k_max = std::max(k_max, labels[i] + 1);
    g_max = std::max(g_max, group[i] + 1);
  }
  std::vector<std::vector<int>> count(k_max, std::vector<int>(g_max, 0));
  for (size_t i = 0; i < labels.size(); ++i) count[labels[i]][group[i]]++;
  int pure = 0;
  for (const auto& row : count) pure += *std::max_element(row.begin(), row.end());
  return static_cast<double>(pure) / static_cast<double>(labels.size());
}

}  // namespace attractor::testing
