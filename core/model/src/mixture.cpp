#include "attractor/model/mixture.hpp"

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>
#include <algorithm>
#include <cmath>
#include <sstream>
#include <string>

#include "attractor/model/error.hpp"
#include "attractor/model/format.hpp"

namespace attractor::core {
namespace {

constexpr double kPriorSumTolerance = 1e-9;
constexpr double kSymmetryTolerance = 1e-9;  // relative to the largest absolute entry
// Built with a stream: GCC 12 raises a false -Wrestrict on "literal" + std::string&&.
std::string Index(int i) {
  std::ostringstream out;
  out << '[' << i << ']';
  return out.str();
}
}  // namespace

void Mixture::Validate() const {
  const int k = size();
  ATTRACTOR_THROW_UNLESS(k > 0, "Mixture.priors is empty: a mixture needs at least one component");
  ATTRACTOR_THROW_UNLESS(static_cast<int>(means.size()) == k,
                         "Mixture.means has " + std::to_string(means.size()) +
                             " entries, expected " + std::to_string(k) + " (size of priors)");
  ATTRACTOR_THROW_UNLESS(static_cast<int>(covariances.size()) == k,
                         "Mixture.covariances has " + std::to_string(covariances.size()) +
                             " entries, expected " + std::to_string(k) + " (size of priors)");
  const int m = dim();
  ATTRACTOR_THROW_UNLESS(m > 0, "Mixture.means[0] is empty: dimension must be >= 1");

  double sum = 0.0;
  for (int i = 0; i < k; ++i) {
    const std::string idx = Index(i);
    ATTRACTOR_THROW_UNLESS(
        std::isfinite(priors(i)) && priors(i) > 0.0,
        "Mixture.priors" + idx + " = " + FormatNumber(priors(i)) + ": must be > 0");
    sum += priors(i);

    ATTRACTOR_THROW_UNLESS(means[i].size() == m, "Mixture.means" + idx + " has size " +
                                                     std::to_string(means[i].size()) +
                                                     ", expected " + std::to_string(m));
    ATTRACTOR_THROW_UNLESS(means[i].allFinite(), "Mixture.means" + idx + " has a non-finite entry");

    const Eigen::MatrixXd& c = covariances[i];
    ATTRACTOR_THROW_UNLESS(c.rows() == m && c.cols() == m, "Mixture.covariances" + idx + " is " +
                                                               FormatShape((c).rows(), (c).cols()) +
                                                               ", expected " + std::to_string(m) +
                                                               "x" + std::to_string(m));
    ATTRACTOR_THROW_UNLESS(c.allFinite(), "Mixture.covariances" + idx + " has a non-finite entry");
    const double scale = c.cwiseAbs().maxCoeff();
    const double asym = (c - c.transpose()).cwiseAbs().maxCoeff();
    ATTRACTOR_THROW_UNLESS(asym <= kSymmetryTolerance * scale,
                           "Mixture.covariances" + idx +
                               " is not symmetric (max |C - C^T| = " + FormatNumber(asym) + ")");
    const Eigen::LLT<Eigen::MatrixXd> llt(c);
    ATTRACTOR_THROW_UNLESS(llt.info() == Eigen::Success,
                           "Mixture.covariances" + idx + " is not positive definite");
  }
  ATTRACTOR_THROW_UNLESS(
      std::abs(sum - 1.0) <= kPriorSumTolerance,
      "Mixture.priors sum to " + FormatNumber(sum) + ": must sum to 1 within 1e-9");
}

Eigen::MatrixXd FloorEigenvalues(const Eigen::MatrixXd& covariance, double min_ratio,
                                 double abs_floor) {
  ATTRACTOR_THROW_UNLESS(covariance.rows() == covariance.cols() && covariance.rows() > 0,
                         "FloorEigenvalues: covariance is " +
                             FormatShape((covariance).rows(), (covariance).cols()) +
                             ", expected a non-empty square matrix");
  ATTRACTOR_THROW_UNLESS(covariance.allFinite(),
                         "FloorEigenvalues: covariance has a non-finite entry");
  ATTRACTOR_THROW_UNLESS(
      std::isfinite(min_ratio) && min_ratio >= 0.0 && min_ratio <= 1.0,
      "FloorEigenvalues: min_ratio = " + FormatNumber(min_ratio) + ": must be in [0, 1]");
  ATTRACTOR_THROW_UNLESS(
      std::isfinite(abs_floor) && abs_floor >= 0.0,
      "FloorEigenvalues: abs_floor = " + FormatNumber(abs_floor) + ": must be >= 0");

  Eigen::MatrixXd sym = 0.5 * (covariance + covariance.transpose());
  const Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> eig(sym);
  ATTRACTOR_DEMAND(eig.info() == Eigen::Success);
  Eigen::VectorXd values = eig.eigenvalues();
  const double largest = values.maxCoeff();
  const double floor = std::max(min_ratio * std::max(largest, 0.0), abs_floor);
  if (values.minCoeff() >= floor) return sym;
  values = values.cwiseMax(floor);
  const Eigen::MatrixXd& v = eig.eigenvectors();
  Eigen::MatrixXd out = v * values.asDiagonal() * v.transpose();
  return 0.5 * (out + out.transpose());
}

}  // namespace attractor::core
