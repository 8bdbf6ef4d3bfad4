// What a valid model is: the checks of ValidateModel (and so of every model read or written).
#include <Eigen/Core>
#include <cmath>
#include <optional>
#include <string>

#include "attractor/model/error.hpp"
#include "attractor/model/format.hpp"
#include "attractor/model/lpvds.hpp"
#include "attractor/model/model_io.hpp"
#include "model_internal.hpp"

namespace attractor::core {
namespace internal {
namespace {

// Checks on core types. They throw InvalidArgument naming the field as the .proto does; the
// callers add the file or buffer name.

void CheckFinite(const Eigen::MatrixXd& m, const std::string& field) {
  for (Eigen::Index r = 0; r < m.rows(); ++r) {
    for (Eigen::Index c = 0; c < m.cols(); ++c) {
      ATTRACTOR_THROW_UNLESS(std::isfinite(m(r, c)),
                             field + " (row " + std::to_string(r) + ", col " + std::to_string(c) +
                                 ") = " + FormatNumber(m(r, c)) + ": must be finite");
    }
  }
}

void CheckFinite(const Eigen::VectorXd& v, const std::string& field) {
  for (Eigen::Index i = 0; i < v.size(); ++i) {
    ATTRACTOR_THROW_UNLESS(std::isfinite(v(i)), field + "[" + std::to_string(i) + "] = " +
                                                    FormatNumber(v(i)) + ": must be finite");
  }
}

void CheckMatrix(const Eigen::MatrixXd& m, int rows, int cols, const std::string& field,
                 const std::string& why) {
  ATTRACTOR_THROW_UNLESS(m.rows() == rows && m.cols() == cols,
                         field + " is " + Shape(m.rows(), m.cols()) + ", expected " +
                             Shape(rows, cols) + " (" + why + ")");
  CheckFinite(m, field);
}

void CheckVector(const Eigen::VectorXd& v, int size, const std::string& field,
                 const std::string& why) {
  ATTRACTOR_THROW_UNLESS(v.size() == size, field + " has " + std::to_string(v.size()) +
                                               " entries, expected " + std::to_string(size) + " (" +
                                               why + ")");
  CheckFinite(v, field);
}

void CheckOptionalFinite(const std::optional<double>& value, const std::string& field) {
  ATTRACTOR_THROW_UNLESS(!value || std::isfinite(*value),
                         field + " = " + FormatNumber(value.value_or(0.0)) + ": must be finite");
}

// "model is not stable: component 2 max eig 0.31 > -0.001 (qlf rule: ...)", plus
// CheckStability's own message when the equilibrium rule fails too.
std::string StabilityFailure(const LpvDsParameters& params, const StabilityReport& report) {
  std::string out;
  for (size_t k = 0; k < report.max_eigenvalue.size(); ++k) {
    const double lambda = report.max_eigenvalue[k];
    if (lambda <= -params.stability_margin) continue;
    if (!out.empty()) out += "; ";
    out += "component " + std::to_string(k) + " max eig " + FormatNumber(lambda) + " > " +
           FormatNumber(-params.stability_margin);
  }
  if (out.empty()) return "model is not stable: " + report.message;
  const char* rule = params.lyapunov == LyapunovType::kPqlf
                         ? "lambda_max(A_k^T P + P A_k) <= -stability_margin"
                         : "lambda_max(A_k + A_k^T) <= -stability_margin";
  out = "model is not stable: " + out + " (" + std::string(ToString(params.lyapunov)) +
        " rule: " + rule + ")";
  // The equilibrium rule of lpvds.hpp: ||b_k + A_k x*|| <= 1e-9 (1 + |A_k| |x*|).
  for (size_t k = 0; k < report.equilibrium_error.size(); ++k) {
    const double bound = 1e-9 * (1.0 + params.a[k].norm() * params.attractor.norm());
    if (!(report.equilibrium_error[k] <= bound)) return out + "; " + report.message;
  }
  return out;
}

}  // namespace

void CheckModel(const ModelFile& model, bool require_stable) {
  const LpvDsParameters& p = model.params;
  const int m = p.dim();
  ATTRACTOR_THROW_UNLESS(m >= 1, "attractor is empty: the dimension M must be >= 1");
  CheckFinite(p.attractor, "attractor");
  const int k_count = p.size();
  ATTRACTOR_THROW_UNLESS(k_count >= 1,
                         "mixture.components is empty: a model needs K >= 1 components");
  const std::string why_m = "M = " + std::to_string(m);
  ATTRACTOR_THROW_UNLESS(static_cast<int>(p.mixture.means.size()) == k_count &&
                             static_cast<int>(p.mixture.covariances.size()) == k_count,
                         "mixture has " + std::to_string(k_count) + " priors, " +
                             std::to_string(p.mixture.means.size()) + " means and " +
                             std::to_string(p.mixture.covariances.size()) +
                             " covariances: expected K of each");
  ATTRACTOR_THROW_UNLESS(static_cast<int>(p.a.size()) == k_count,
                         "a has " + std::to_string(p.a.size()) + " matrices, expected K = " +
                             std::to_string(k_count) + " (one per mixture component)");
  ATTRACTOR_THROW_UNLESS(static_cast<int>(p.b.size()) == k_count,
                         "b has " + std::to_string(p.b.size()) + " vectors, expected K = " +
                             std::to_string(k_count) + " (one per mixture component)");
  for (int k = 0; k < k_count; ++k) {
    const std::string comp = Idx("mixture.components", k);
    const auto ks = static_cast<size_t>(k);
    ATTRACTOR_THROW_UNLESS(
        std::isfinite(p.mixture.priors(k)),
        comp + ".prior = " + FormatNumber(p.mixture.priors(k)) + ": must be finite");
    CheckVector(p.mixture.means[ks], m, comp + ".mean", why_m);
    CheckMatrix(p.mixture.covariances[ks], m, m, comp + ".covariance", why_m);
    CheckMatrix(p.a[ks], m, m, Idx("a", k), why_m);
    CheckVector(p.b[ks], m, Idx("b", k), why_m);
  }
  if (p.lyapunov == LyapunovType::kPqlf || p.p.size() != 0) {
    CheckMatrix(p.p, m, m, "p", why_m);
  }
  ATTRACTOR_THROW_UNLESS(
      std::isfinite(p.stability_margin) && p.stability_margin >= 0.0,
      "stability_margin = " + FormatNumber(p.stability_margin) + ": must be finite and >= 0");

  const ModelMetadata& md = model.metadata;
  ATTRACTOR_THROW_UNLESS(
      md.created_at_unix_ms >= kMinUnixMs && md.created_at_unix_ms <= kMaxUnixMs,
      "created_at = " + std::to_string(md.created_at_unix_ms) +
          " ms since 1970: must lie in years 0001..9999 (google.protobuf.Timestamp's range)");
  CheckUtf8(md.skill, "skill");
  CheckUtf8(md.notes, "provenance.notes");
  CheckOptionalFinite(md.metrics.rmse, "metrics.rmse");
  CheckOptionalFinite(md.metrics.e_dot, "metrics.e_dot");
  CheckOptionalFinite(md.metrics.dtwd, "metrics.dtwd");
  CheckOptionalFinite(md.metrics.dtwd_per_sample, "metrics.dtwd_per_sample");
  CheckOptionalFinite(md.metrics.fit_time_s, "metrics.fit_time_s");
  CheckOptionalFinite(md.metrics.converged_fraction, "metrics.converged_fraction");
  CheckOptionalFinite(md.metrics.max_final_distance, "metrics.max_final_distance");
  CheckOptionalFinite(md.metrics.extent, "metrics.extent");
  CheckOptionalFinite(md.metrics.tolerance, "metrics.tolerance");
  if (md.clustering_spacing) {
    ATTRACTOR_THROW_UNLESS(
        std::isfinite(*md.clustering_spacing) && *md.clustering_spacing > 0.0,
        "provenance.clustering_spacing = " + FormatNumber(*md.clustering_spacing) +
            ": must be finite and > 0 (or absent)");
  }

  // Priors, symmetry and positive definiteness of covariances and P, P = I for a QLF:
  // LpvDs's constructor is the one definition of a valid model.
  const LpvDs ds(p);
  if (require_stable) {
    const StabilityReport report = ds.CheckStability();
    ATTRACTOR_THROW_UNLESS(report.stable, StabilityFailure(ds.parameters(), report));
  }
}

}  // namespace internal

using internal::CheckModel;
using internal::Convert;

void ValidateModel(const ModelFile& model, const LoadOptions& options, const std::string& source) {
  Convert<int>(source, [&] {
    CheckModel(model, options.require_stable);
    return 0;
  });
}

}  // namespace attractor::core
