// The exception types, array conversions, JSON conversion and option parsing of the module.
#include <Python.h>

#include <atomic>
#include <cmath>
#include <sstream>

#include "attractor/dds/error.hpp"
#include "attractor/dds/security.hpp"
#include "attractor/learning/clustering_options.hpp"
#include "attractor/model/format.hpp"
#include "bindings.hpp"

namespace attractor::python {
namespace {

// The Python exception types, made once by BindErrors (owned by the module).
struct ErrorTypes {
  PyObject* error = nullptr;
  PyObject* invalid_argument = nullptr;
  PyObject* data_error = nullptr;
  PyObject* unstable = nullptr;
  PyObject* fit_error = nullptr;
  PyObject* no_answer = nullptr;
  PyObject* admin_error = nullptr;
  PyObject* not_found = nullptr;
  PyObject* failed_precondition = nullptr;
  PyObject* permission_denied = nullptr;
  PyObject* credential_error = nullptr;
  PyObject* batch_rejected = nullptr;
  PyObject* dds_error = nullptr;
};
ErrorTypes types;

// A new exception class attractor.<name> with the given bases, added to the module.
PyObject* NewError(py::module_& m, const char* name, std::initializer_list<PyObject*> bases,
                   const char* doc) {
  py::tuple b(bases.size());
  std::size_t i = 0;
  for (PyObject* base : bases) b[i++] = py::reinterpret_borrow<py::object>(base);
  const std::string qualified = std::string("attractor.") + name;
  PyObject* type = PyErr_NewExceptionWithDoc(qualified.c_str(), doc, b.ptr(), nullptr);
  if (type == nullptr) throw py::error_already_set();
  m.add_object(name, py::reinterpret_borrow<py::object>(type));
  return type;
}

// Raises `type` with `message` and, when not null, the attribute `name` = value.
void Raise(PyObject* type, const char* message, const char* name = nullptr,
           py::object value = py::none()) {
  py::object instance = py::reinterpret_borrow<py::object>(type)(py::str(message));
  if (name != nullptr) instance.attr(name) = std::move(value);
  PyErr_SetObject(type, instance.ptr());
}

PyObject* AdminType(const std::string& status) {
  if (status == "not_found") return types.not_found;
  if (status == "failed_precondition") return types.failed_precondition;
  if (status == "permission_denied") return types.permission_denied;
  if (status == "invalid_argument") return types.invalid_argument;
  return types.admin_error;
}

std::string ShapeText(const py::array& a) {
  std::string s = "(";
  for (py::ssize_t i = 0; i < a.ndim(); ++i) {
    s += std::to_string(a.shape(i));
    if (a.ndim() == 1 || i + 1 < a.ndim()) s += a.ndim() == 1 ? "," : ", ";
  }
  return s + ")";
}

}  // namespace

void BindErrors(py::module_& m) {
  types.error = NewError(m, "Error", {PyExc_RuntimeError},
                         "Base of every error Attractor raises; the message names the field, "
                         "the value and the rule.");
  types.invalid_argument =
      NewError(m, "InvalidArgument", {types.error, PyExc_ValueError},
               "An argument or option breaks a rule (bad shape, NaN, wrong dimension...).");
  types.data_error = NewError(m, "DataError", {types.error, PyExc_ValueError},
                              "A file or record cannot be read: its place and the rule.");
  types.unstable = NewError(m, "UnstableModelError", {types.error},
                            "A model that fails its stability check, where it would be used.");
  types.fit_error = NewError(m, "FitError", {types.error},
                             "A fit or update gave no usable model; .report is its report.");
  types.no_answer = NewError(m, "NoAnswerError", {types.error, PyExc_TimeoutError},
                             "The daemon did not answer within the timeout.");
  types.admin_error = NewError(m, "AdminError", {types.error},
                               "The daemon refused a request; .status is its status.");
  types.not_found = NewError(m, "NotFound", {types.admin_error, PyExc_LookupError},
                             "Unknown skill, version or batch.");
  types.failed_precondition = NewError(m, "FailedPrecondition", {types.admin_error},
                                       "A valid request that cannot be done now.");
  types.permission_denied =
      NewError(m, "PermissionDenied", {types.admin_error, PyExc_PermissionError},
               "The identity may not do this (a viewer's write, an entity not granted).");
  types.credential_error = NewError(m, "CredentialError", {types.error, PyExc_PermissionError},
                                    "DDS Security credentials that cannot be used.");
  types.batch_rejected = NewError(m, "BatchRejected", {types.error, PyExc_ValueError},
                                  "The daemon rejected a batch; the message gives its reason.");
  types.dds_error = NewError(m, "DdsError", {types.error}, "A DDS call failed.");

  py::register_exception_translator([](std::exception_ptr p) {
    try {
      if (p) std::rethrow_exception(p);
    } catch (const FitFailed& e) {
      Raise(types.fit_error, e.what(), "report", JsonToPython(e.report()));
    } catch (const AdminRefused& e) {
      Raise(AdminType(e.status()), e.what(), "status", py::str(e.status()));
    } catch (const UnstableModel& e) {
      Raise(types.unstable, e.what());
    } catch (const NoAnswer& e) {
      Raise(types.no_answer, e.what());
    } catch (const BatchRefused& e) {
      Raise(types.batch_rejected, e.what());
    } catch (const core::InvalidArgument& e) {
      Raise(types.invalid_argument, e.what());
    } catch (const core::DataError& e) {
      Raise(types.data_error, e.what());
    } catch (const core::Error& e) {
      Raise(types.error, e.what());
    } catch (const dds::CredentialError& e) {
      Raise(types.credential_error, e.what());
    } catch (const dds::PermissionError& e) {
      Raise(types.permission_denied, e.what(), "status", py::str("permission_denied"));
    } catch (const dds::DdsError& e) {
      Raise(types.dds_error, e.what());
    }
  });
}

InputArray ToArray(const py::handle& obj, const std::string& name) {
  if (obj.is_none()) throw core::InvalidArgument(name + " = None: must be an array of numbers");
  InputArray converted = InputArray::ensure(obj);
  if (!converted) {
    throw core::InvalidArgument(name + ": a " +
                                std::string(py::str(obj.get_type().attr("__name__"))) +
                                " that is not an array of numbers (numpy cannot convert it to "
                                "float64)");
  }
  return converted;
}

Eigen::MatrixXd SamplesToColumns(const py::handle& obj, const std::string& name,
                                 std::optional<int> dim) {
  const InputArray a = ToArray(obj, name);
  const std::string shape = name + " has shape " + ShapeText(a);
  ATTRACTOR_THROW_UNLESS(a.ndim() == 2, shape + ": must be a 2-D array (T, M), one row per sample");
  const auto rows = static_cast<Eigen::Index>(a.shape(0));
  const auto cols = static_cast<Eigen::Index>(a.shape(1));
  ATTRACTOR_THROW_UNLESS(cols >= 1, shape + ": must have at least one column (M >= 1)");
  if (dim) {
    ATTRACTOR_THROW_UNLESS(cols == *dim, shape + ": must have M = " + std::to_string(*dim) +
                                             " columns, one per dimension");
  }
  return Eigen::Map<const Eigen::MatrixXd>(a.data(), cols, rows);
}

Eigen::VectorXd ToVector(const py::handle& obj, const std::string& name, std::optional<int> size) {
  const InputArray a = ToArray(obj, name);
  ATTRACTOR_THROW_UNLESS(a.ndim() == 1,
                         name + " has shape " + ShapeText(a) + ": must be a 1-D array");
  const auto n = static_cast<Eigen::Index>(a.shape(0));
  if (size) {
    ATTRACTOR_THROW_UNLESS(n == *size, name + " has shape " + ShapeText(a) + ": must have " +
                                           std::to_string(*size) + " entries");
  }
  Eigen::VectorXd v = Eigen::Map<const Eigen::VectorXd>(a.data(), n);
  for (Eigen::Index i = 0; i < n; ++i) {
    ATTRACTOR_THROW_UNLESS(std::isfinite(v(i)), name + "[" + std::to_string(i) + "] = " +
                                                    core::FormatNumber(v(i)) + ": must be finite");
  }
  return v;
}

Eigen::MatrixXd ToMatrix(const py::handle& obj, const std::string& name, int rows, int cols) {
  const InputArray a = ToArray(obj, name);
  ATTRACTOR_THROW_UNLESS(a.ndim() == 2 && a.shape(0) == rows && a.shape(1) == cols,
                         name + " has shape " + ShapeText(a) + ": must be (" +
                             std::to_string(rows) + ", " + std::to_string(cols) + ")");
  // Row-major (rows, cols) is column-major (cols, rows): transpose.
  Eigen::MatrixXd m = Eigen::Map<const Eigen::MatrixXd>(a.data(), cols, rows).transpose();
  for (Eigen::Index r = 0; r < m.rows(); ++r) {
    for (Eigen::Index c = 0; c < m.cols(); ++c) {
      ATTRACTOR_THROW_UNLESS(std::isfinite(m(r, c)),
                             name + "[" + std::to_string(r) + ", " + std::to_string(c) +
                                 "] = " + core::FormatNumber(m(r, c)) + ": must be finite");
    }
  }
  return m;
}

void RequireFiniteSamples(const Eigen::Ref<const Eigen::MatrixXd>& columns,
                          const std::string& name) {
  if (columns.allFinite()) return;
  for (Eigen::Index n = 0; n < columns.cols(); ++n) {
    for (Eigen::Index i = 0; i < columns.rows(); ++i) {
      if (!std::isfinite(columns(i, n))) {
        throw core::InvalidArgument(name + "[" + std::to_string(n) + ", " + std::to_string(i) +
                                    "] = " + core::FormatNumber(columns(i, n)) +
                                    ": must be finite");
      }
    }
  }
}

py::array_t<double> ColumnsToSamples(const Eigen::MatrixXd& columns) {
  py::array_t<double> out(
      {static_cast<py::ssize_t>(columns.cols()), static_cast<py::ssize_t>(columns.rows())});
  Eigen::Map<Eigen::MatrixXd>(out.mutable_data(), columns.rows(), columns.cols()) = columns;
  return out;
}

py::array_t<double> VectorToArray(const Eigen::VectorXd& v) {
  py::array_t<double> out(static_cast<py::ssize_t>(v.size()));
  Eigen::Map<Eigen::VectorXd>(out.mutable_data(), v.size()) = v;
  return out;
}

py::array_t<double> MatrixToArray(const Eigen::MatrixXd& m) {
  py::array_t<double> out({static_cast<py::ssize_t>(m.rows()), static_cast<py::ssize_t>(m.cols())});
  Eigen::Map<Eigen::MatrixXd>(out.mutable_data(), m.cols(), m.rows()) = m.transpose();
  return out;
}

py::array_t<double> StackMatrices(const std::vector<Eigen::MatrixXd>& ms, int rows, int cols) {
  py::array_t<double> out({static_cast<py::ssize_t>(ms.size()), static_cast<py::ssize_t>(rows),
                           static_cast<py::ssize_t>(cols)});
  double* data = out.mutable_data();
  for (std::size_t k = 0; k < ms.size(); ++k) {
    Eigen::Map<Eigen::MatrixXd>(data + k * static_cast<std::size_t>(rows * cols), cols, rows) =
        ms[k].transpose();
  }
  return out;
}

py::array_t<double> StackVectors(const std::vector<Eigen::VectorXd>& vs, int size) {
  py::array_t<double> out({static_cast<py::ssize_t>(vs.size()), static_cast<py::ssize_t>(size)});
  double* data = out.mutable_data();
  for (std::size_t k = 0; k < vs.size(); ++k) {
    Eigen::Map<Eigen::VectorXd>(data + k * static_cast<std::size_t>(size), size) = vs[k];
  }
  return out;
}

py::object JsonToPython(const nlohmann::json& j) {
  switch (j.type()) {
    case nlohmann::json::value_t::null:
    case nlohmann::json::value_t::discarded:
      return py::none();
    case nlohmann::json::value_t::boolean:
      return py::bool_(j.get<bool>());
    case nlohmann::json::value_t::number_integer:
      return py::int_(j.get<std::int64_t>());
    case nlohmann::json::value_t::number_unsigned:
      return py::int_(j.get<std::uint64_t>());
    case nlohmann::json::value_t::number_float:
      return py::float_(j.get<double>());
    case nlohmann::json::value_t::string:
      return py::str(j.get_ref<const std::string&>());
    case nlohmann::json::value_t::array: {
      py::list out;
      for (const nlohmann::json& e : j) out.append(JsonToPython(e));
      return out;
    }
    case nlohmann::json::value_t::object: {
      py::dict out;
      for (auto it = j.begin(); it != j.end(); ++it) out[py::str(it.key())] = JsonToPython(*it);
      return out;
    }
    case nlohmann::json::value_t::binary:
      break;
  }
  return py::none();
}

std::string PathText(const py::handle& path) {
  const py::object text = py::module_::import("os").attr("fspath")(path);
  ATTRACTOR_THROW_UNLESS(py::isinstance<py::str>(text),
                         "path: must be a str or os.PathLike of str (got bytes)");
  return text.cast<std::string>();
}

core::ClusteringOptions ClusteringFromKwargs(const py::kwargs& kwargs, std::uint64_t seed,
                                             const char* function) {
  core::ClusteringOptions o;
  const core::OptionSpelling spelling{"", false};
  for (const auto& [key, value] : kwargs) {
    const std::string name = py::str(key);
    bool known = false;
    for (const core::ClusteringOptionInfo& info : core::ClusteringOptionTable()) {
      known = known || info.name == name;
    }
    if (!known) {
      std::string names;
      for (const core::ClusteringOptionInfo& info : core::ClusteringOptionTable()) {
        names += (names.empty() ? "" : ", ") + std::string(info.name);
      }
      throw py::type_error(std::string(function) + "() got an unexpected keyword argument '" +
                           name + "' (the clustering options are " + names + ")");
    }
    // Floats as Python's shortest round-trip text (repr); the rest as str().
    const std::string text = py::isinstance<py::float_>(value) ? std::string(py::repr(value))
                                                               : std::string(py::str(value));
    core::SetClusteringOption(o, name, text, spelling);
  }
  o.seed = seed;
  core::ValidateClusteringOptions(o, spelling);
  return o;
}

void RunInterruptible(
    const std::function<void(const core::StopToken&, const core::ProgressFn&)>& work) {
  auto flag = std::make_shared<std::atomic<bool>>(false);
  const core::StopToken stop(flag);
  // The progress callback runs on this thread (the computation's): it takes the GIL to look
  // for a pending signal, and raises the flag when there is one.
  const core::ProgressFn progress = [flag](const core::Progress&) {
    if (flag->load(std::memory_order_relaxed)) return;
    py::gil_scoped_acquire gil;
    if (PyErr_CheckSignals() != 0) {
      PyErr_Clear();
      flag->store(true, std::memory_order_relaxed);
    }
  };
  {
    py::gil_scoped_release release;
    work(stop, progress);
  }
  if (flag->load()) {
    PyErr_SetNone(PyExc_KeyboardInterrupt);
    throw py::error_already_set();
  }
}

}  // namespace attractor::python
