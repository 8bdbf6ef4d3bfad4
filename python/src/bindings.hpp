#pragma once
// What the parts of the extension module attractor._attractor share: the Python exception
// types, conversions between numpy arrays and Eigen (numpy's one row per sample, Eigen's one
// column per sample), JSON reports as Python objects, the objects the module hands out (Model,
// Clustering, Learner) and the Bind* functions of each part.
//
// Arrays: the module takes anything numpy converts to float64 (lists, int arrays, views) and
// returns fresh C-contiguous float64 arrays. A position set is (N, M): row-major (N, M) is the
// same memory as Eigen's column-major M x N, so evaluation maps it without a copy.

#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include <Eigen/Core>
#include <memory>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <vector>

#include "attractor/learning/clustering.hpp"
#include "attractor/learning/incremental.hpp"
#include "attractor/learning/stop.hpp"
#include "attractor/model/demonstrations.hpp"
#include "attractor/model/error.hpp"
#include "attractor/model/lpvds.hpp"
#include "attractor/model/model_io.hpp"

namespace attractor::python {

namespace py = pybind11;
/// What the module reads arrays as: C-contiguous float64, converting what numpy can convert.
using InputArray = py::array_t<double, py::array::c_style | py::array::forcecast>;

// ---- errors ----------------------------------------------------------------------------------

/// A model that fails its stability check, where it would be used (attractor.UnstableModelError).
class UnstableModel : public core::Error {
 public:
  using core::Error::Error;
};

/// A fit or update that gave no usable model (attractor.FitError); `report` is its JSON report.
class FitFailed : public core::Error {
 public:
  FitFailed(const std::string& what, nlohmann::json report)
      : core::Error(what), report_(std::move(report)) {}
  const nlohmann::json& report() const { return report_; }

 private:
  nlohmann::json report_;
};

/// The daemon did not answer in time (attractor.NoAnswerError, a TimeoutError).
class NoAnswer : public core::Error {
 public:
  using core::Error::Error;
};

/// The daemon answered a request with an error status (attractor.AdminError and its
/// subclasses by status: NotFound, FailedPrecondition, PermissionDenied; invalid_argument is
/// attractor.InvalidArgument).
class AdminRefused : public core::Error {
 public:
  AdminRefused(const std::string& what, std::string status)
      : core::Error(what), status_(std::move(status)) {}
  const std::string& status() const { return status_; }

 private:
  std::string status_;
};

/// The daemon rejected a batch (attractor.BatchRejected, a ValueError).
class BatchRefused : public core::Error {
 public:
  using core::Error::Error;
};

/// Creates the exception types in `m` and translates the C++ exceptions into them.
void BindErrors(py::module_& m);

// ---- conversions -----------------------------------------------------------------------------

/// `obj` as a float64 array. @throws core::InvalidArgument naming `name` when numpy cannot
/// convert it to numbers.
InputArray ToArray(const py::handle& obj, const std::string& name);
/// A (T, M) array as an M x T matrix (one column per sample). `dim`, when given, is the M
/// required. @throws core::InvalidArgument naming `name`, the shape and the rule.
Eigen::MatrixXd SamplesToColumns(const py::handle& obj, const std::string& name,
                                 std::optional<int> dim = std::nullopt);
/// A 1-D array of `size` entries (any size when unset). @throws core::InvalidArgument.
Eigen::VectorXd ToVector(const py::handle& obj, const std::string& name,
                         std::optional<int> size = std::nullopt);
/// A (rows, cols) matrix. @throws core::InvalidArgument.
Eigen::MatrixXd ToMatrix(const py::handle& obj, const std::string& name, int rows, int cols);
/// Throws core::InvalidArgument "name[i, j] = nan: must be finite" for the first non-finite entry
/// of an M x N matrix of samples (reported as numpy's (N, M) indices).
void RequireFiniteSamples(const Eigen::Ref<const Eigen::MatrixXd>& columns,
                          const std::string& name);

/// An M x T matrix as a (T, M) array.
py::array_t<double> ColumnsToSamples(const Eigen::MatrixXd& columns);
py::array_t<double> VectorToArray(const Eigen::VectorXd& v);
/// A matrix as a (rows, cols) array.
py::array_t<double> MatrixToArray(const Eigen::MatrixXd& m);
/// K matrices of one shape as a (K, rows, cols) array; vectors as (K, size).
py::array_t<double> StackMatrices(const std::vector<Eigen::MatrixXd>& ms, int rows, int cols);
py::array_t<double> StackVectors(const std::vector<Eigen::VectorXd>& vs, int size);

/// A JSON document as Python objects (dict, list, str, int, float, bool, None).
py::object JsonToPython(const nlohmann::json& j);

/// "[i]", for messages naming an element (built by appending: GCC 12 warns falsely about
/// "[" + std::to_string(i) at -O3).
inline std::string Index(std::size_t i) {
  std::string s = "[";
  s += std::to_string(i);
  s += ']';
  return s;
}

/// A str or os.PathLike as a path string.
std::string PathText(const py::handle& path);

// ---- options ---------------------------------------------------------------------------------

/// The clustering options of `kwargs` (the names of core::ClusteringOptionTable(), as the
/// CLI's flags with '_' for '-') set on top of the defaults, with `seed`; messages name the
/// keyword ("relative_spacing = 0.7: must be in [0, 0.5] ..."). Keywords in `own` (the
/// caller's other keywords) are skipped. @throws py::type_error for an unknown keyword,
/// core::InvalidArgument for a bad value.
core::ClusteringOptions ClusteringFromKwargs(const py::kwargs& kwargs, std::uint64_t seed,
                                             const char* function);

/// Runs `work` without the GIL, with a stop flag raised when Python has a pending signal
/// (Ctrl-C: the computation stops at its next check and KeyboardInterrupt is raised). `work`
/// gets the stop token and the progress callback to pass on.
void RunInterruptible(
    const std::function<void(const core::StopToken&, const core::ProgressFn&)>& work);

// ---- the objects -----------------------------------------------------------------------------

/// A model: its file (parameters and metadata), its evaluator and, from fit, its report.
struct Model {
  core::ModelFile file;
  std::shared_ptr<const core::LpvDs> ds;
  core::StabilityReport stability;
  nlohmann::json report;  ///< fit's report (null otherwise)

  explicit Model(core::ModelFile f, nlohmann::json fit_report = nullptr);
  int dim() const { return file.params.dim(); }
  int size() const { return file.params.size(); }
  /// @throws UnstableModel with the CLI's message when the model fails its stability check.
  void RequireStable(const std::string& what) const;
};

/// A clustering of demonstrations' points (attractor.cluster).
struct Clustering {
  core::PointSet points;
  core::ClusterResult result;
  nlohmann::json report;
  int n_demos = 0;
};

/// The state of incremental learning (attractor.Learner).
struct Learner {
  core::LearnerState state;
};

/// The demonstrations `demos` for `model`: of its dimension (the message names `name` and
/// both dimensions), aligned to its x* (as attractorctl's verbs that take --data and a model).
core::Demonstrations DemosForModel(const core::Demonstrations& demos, const Model& model,
                                   const std::string& name);

void BindDemonstrations(py::module_& m);
void BindModel(py::module_& m);
void BindLearning(py::module_& m);
void BindPlot(py::module_& m);
void BindClient(py::module_& m);

}  // namespace attractor::python
