// attractor.Model and attractor.load_model: a learned LPV-DS, evaluated in C++ (vectorised over
// points, without the GIL), reproduced, judged on demonstrations and saved as the CLI's files.
#include <filesystem>

#include "attractor/learning/metrics.hpp"
#include "attractor/model/format.hpp"
#include "attractor/report/report.hpp"
#include "bindings.hpp"

namespace attractor::python {
namespace {

// The points of `x_obj` for a model of dimension `dim`: (M,) -> one point, (N, M) -> N points.
struct Points {
  InputArray array;
  bool single = false;
  Eigen::Index count = 0;
};

Points ReadPoints(const py::handle& x_obj, int dim, const std::string& name) {
  Points p{ToArray(x_obj, name), false, 0};
  const py::ssize_t nd = p.array.ndim();
  const std::string rule = ": must be (M,) = (" + std::to_string(dim) + ",) for one point or (N, " +
                           std::to_string(dim) + ") for N points";
  std::string shape = "(";
  for (py::ssize_t i = 0; i < nd; ++i) {
    shape += std::to_string(p.array.shape(i)) + (nd == 1 ? "," : (i + 1 < nd ? ", " : ""));
  }
  shape += ")";
  if (nd == 1) {
    ATTRACTOR_THROW_UNLESS(p.array.shape(0) == dim, name + " has shape " + shape + rule);
    p.single = true;
    p.count = 1;
  } else {
    ATTRACTOR_THROW_UNLESS(nd == 2 && p.array.shape(1) == dim, name + " has shape " + shape + rule);
    p.count = static_cast<Eigen::Index>(p.array.shape(0));
  }
  RequireFiniteSamples(Eigen::Map<const Eigen::MatrixXd>(p.array.data(), dim, p.count), name);
  return p;
}

// f (or the gammas) at every point, without the GIL: one workspace, a column per point.
py::array_t<double> EvaluatePoints(const Model& model, const py::handle& x_obj, bool gammas) {
  model.RequireStable("evaluate");
  const int dim = model.dim();
  const int rows = gammas ? model.size() : dim;
  const Points p = ReadPoints(x_obj, dim, "X");
  py::array_t<double> out = p.single ? py::array_t<double>(rows)
                                     : py::array_t<double>({static_cast<py::ssize_t>(p.count),
                                                            static_cast<py::ssize_t>(rows)});
  const Eigen::Map<const Eigen::MatrixXd> x(p.array.data(), dim, p.count);
  Eigen::Map<Eigen::MatrixXd> y(out.mutable_data(), rows, p.count);
  const core::LpvDs& ds = *model.ds;
  {
    py::gil_scoped_release release;
    core::LpvDsWorkspace ws(ds);
    if (gammas) {
      for (Eigen::Index n = 0; n < p.count; ++n) ds.Gammas(x.col(n), ws, y.col(n));
    } else {
      ds.EvaluateMany(x, ws, y);  // the batch form: the SIMD evaluator per point
    }
  }
  return out;
}

core::SimulationOptions SimulationFrom(const Model& model, std::optional<double> dt,
                                       std::optional<double> tolerance, int max_steps,
                                       const std::string& integrator) {
  core::SimulationOptions o;
  if (dt) o.dt = *dt;
  o.tolerance = tolerance ? *tolerance : core::DefaultTolerance(model.file);
  o.max_steps = max_steps;
  if (integrator == "rk4") {
    o.integrator = core::Integrator::kRk4;
  } else if (integrator == "euler") {
    o.integrator = core::Integrator::kEuler;
  } else {
    throw core::InvalidArgument("integrator = \"" + integrator +
                                "\": must be \"rk4\" or \"euler\"");
  }
  o.Validate();
  return o;
}

std::shared_ptr<Model> FromParameters(const py::object& priors, const py::object& means,
                                      const py::object& covariances, const py::object& a,
                                      const py::object& attractor, const py::object& b,
                                      const py::object& p, double stability_margin,
                                      bool require_stable) {
  core::ModelFile f;
  core::LpvDsParameters& params = f.params;
  params.attractor = ToVector(attractor, "attractor");
  const int dim = static_cast<int>(params.attractor.size());
  params.mixture.priors = ToVector(priors, "priors");
  const int k = static_cast<int>(params.mixture.priors.size());
  const InputArray mu = ToArray(means, "means");
  ATTRACTOR_THROW_UNLESS(
      mu.ndim() == 2 && mu.shape(0) == k && mu.shape(1) == dim,
      "means: must be (K, M) = (" + std::to_string(k) + ", " + std::to_string(dim) + ")");
  const InputArray sigma = ToArray(covariances, "covariances");
  const InputArray as = ToArray(a, "A");
  for (const auto& [arr, name] : {std::pair{&sigma, "covariances"}, std::pair{&as, "A"}}) {
    ATTRACTOR_THROW_UNLESS(
        arr->ndim() == 3 && arr->shape(0) == k && arr->shape(1) == dim && arr->shape(2) == dim,
        std::string(name) + ": must be (K, M, M) = (" + std::to_string(k) + ", " +
            std::to_string(dim) + ", " + std::to_string(dim) + ")");
  }
  for (int i = 0; i < k; ++i) {
    const std::string at = Index(static_cast<std::size_t>(i));
    params.mixture.means.push_back(ToVector(mu[py::int_(i)], "means" + at, dim));
    params.mixture.covariances.push_back(
        ToMatrix(sigma[py::int_(i)], "covariances" + at, dim, dim));
    params.a.push_back(ToMatrix(as[py::int_(i)], "A" + at, dim, dim));
    params.b.push_back(b.is_none() ? Eigen::VectorXd(-params.a.back() * params.attractor)
                                   : ToVector(b[py::int_(i)], "b" + at, dim));
  }
  if (p.is_none()) {
    params.lyapunov = core::LyapunovType::kQlf;
    params.p = Eigen::MatrixXd::Identity(dim, dim);
  } else {
    params.lyapunov = core::LyapunovType::kPqlf;
    params.p = ToMatrix(p, "P", dim, dim);
  }
  params.stability_margin = stability_margin;
  auto model = std::make_shared<Model>(std::move(f));
  if (require_stable) model->RequireStable("Model.from_parameters");
  return model;
}

std::shared_ptr<Model> Load(const py::object& path_obj, bool require_stable) {
  const std::string path = PathText(path_obj);
  if (!std::filesystem::exists(path)) {
    PyErr_SetFromErrnoWithFilename(PyExc_FileNotFoundError, path.c_str());
    throw py::error_already_set();
  }
  core::LoadOptions lenient;
  lenient.require_stable = false;
  core::ModelFile file;
  {
    py::gil_scoped_release release;
    file = core::LoadModel(path, lenient);
  }
  auto model = std::make_shared<Model>(std::move(file));
  if (require_stable) model->RequireStable(path);
  return model;
}

py::object Optional(const std::optional<double>& v) {
  return v ? py::object(py::float_(*v)) : py::object(py::none());
}

}  // namespace

Model::Model(core::ModelFile f, nlohmann::json fit_report)
    : file(std::move(f)),
      ds(std::make_shared<const core::LpvDs>(file.params)),
      stability(core::CheckStability(file.params)),
      report(std::move(fit_report)) {}

void Model::RequireStable(const std::string& what) const {
  if (stability.stable) return;
  throw UnstableModel(what + ": the model is NOT STABLE (" + stability.message +
                      "): refused; an unstable model is never used, only shown "
                      "(attractor.load_model(path, require_stable=False))");
}

void BindModel(py::module_& m) {
  py::class_<Model, std::shared_ptr<Model>>(
      m, "Model",
      "A globally asymptotically stable LPV dynamical system x_dot = sum_k gamma_k(x) A_k (x - "
      "x*), with its mixture and metadata. From attractor.fit, attractor.load_model, "
      "Model.from_parameters or a daemon (Client.model).")
      .def_static("from_parameters", &FromParameters, py::arg("priors"), py::arg("means"),
                  py::arg("covariances"), py::arg("A"), py::arg("attractor"),
                  py::arg("b") = py::none(), py::arg("P") = py::none(),
                  py::arg("stability_margin") = core::LpvDsParameters{}.stability_margin,
                  py::arg("require_stable") = true,
                  "A model from its parameters: priors (K,), means (K, M), covariances (K, M, M), "
                  "A (K, M, M), attractor (M,), b (K, M; default -A_k x*), P (M, M; a P-QLF "
                  "model, default the QLF). Refused (UnstableModelError) unless stable, unless "
                  "require_stable=False.")
      .def_property_readonly("K", &Model::size, "The number of components.")
      .def_property_readonly("M", &Model::dim, "The dimension.")
      .def_property_readonly(
          "attractor", [](const Model& s) { return VectorToArray(s.file.params.attractor); },
          "x*, (M,).")
      .def_property_readonly(
          "A", [](const Model& s) { return StackMatrices(s.file.params.a, s.dim(), s.dim()); },
          "The A_k, (K, M, M).")
      .def_property_readonly(
          "b", [](const Model& s) { return StackVectors(s.file.params.b, s.dim()); },
          "The b_k = -A_k x*, (K, M).")
      .def_property_readonly(
          "priors", [](const Model& s) { return VectorToArray(s.file.params.mixture.priors); },
          "The mixing weights, (K,).")
      .def_property_readonly(
          "means",
          [](const Model& s) { return StackVectors(s.file.params.mixture.means, s.dim()); },
          "The components' means, (K, M).")
      .def_property_readonly(
          "covariances",
          [](const Model& s) {
            return StackMatrices(s.file.params.mixture.covariances, s.dim(), s.dim());
          },
          "The components' covariances, (K, M, M).")
      .def_property_readonly(
          "P", [](const Model& s) { return MatrixToArray(s.file.params.p); },
          "The Lyapunov matrix of V(x) = (x - x*)' P (x - x*) (the identity for a QLF model).")
      .def_property_readonly(
          "lyapunov",
          [](const Model& s) { return std::string(core::ToString(s.file.params.lyapunov)); },
          "\"qlf\" or \"pqlf\".")
      .def_property_readonly("stability_margin",
                             [](const Model& s) { return s.file.params.stability_margin; })
      .def_property_readonly(
          "stable", [](const Model& s) { return s.stability.stable; },
          "Whether the model passes its stability check.")
      .def_property_readonly(
          "stability",
          [](const Model& s) {
            py::dict d;
            d["stable"] = s.stability.stable;
            d["worst"] = s.stability.worst;
            d["max_eigenvalue"] = s.stability.max_eigenvalue;
            d["message"] = s.stability.message;
            return d;
          },
          "The stability check: per component the largest eigenvalue of A_k + A_k' (QLF) or "
          "A_k' P + P A_k (P-QLF), the worst, and the failure's message.")
      .def_property_readonly(
          "tolerance", [](const Model& s) { return core::DefaultTolerance(s.file); },
          "The distance to x* at which a motion counts as arrived (the training tolerance).")
      .def_property_readonly("skill", [](const Model& s) { return s.file.metadata.skill; })
      .def_property_readonly("version", [](const Model& s) { return s.file.metadata.version; })
      .def_property_readonly("parent_version",
                             [](const Model& s) { return s.file.metadata.parent_version; })
      .def_property_readonly(
          "train_metrics",
          [](const Model& s) {
            const core::TrainingMetrics& t = s.file.metadata.metrics;
            py::dict d;
            d["rmse"] = Optional(t.rmse);
            d["e_dot"] = Optional(t.e_dot);
            d["dtwd"] = Optional(t.dtwd);
            d["dtwd_per_sample"] = Optional(t.dtwd_per_sample);
            d["converged_fraction"] = Optional(t.converged_fraction);
            d["max_final_distance"] = Optional(t.max_final_distance);
            d["extent"] = Optional(t.extent);
            d["tolerance"] = Optional(t.tolerance);
            d["fit_time_s"] = Optional(t.fit_time_s);
            return d;
          },
          "The metrics recorded at training (None where not computed).")
      .def_property_readonly(
          "metadata",
          [](const Model& s) {
            return JsonToPython(nlohmann::json::parse(core::ModelToJson(s.file))["metadata"]);
          },
          "The model file's metadata, as in its JSON form.")
      .def_property_readonly(
          "summary", [](const Model& s) { return JsonToPython(s.report); },
          "The report of the fit that made it (as attractorctl fit --json), None otherwise.")
      .def(
          "evaluate",
          [](const Model& s, const py::object& x) { return EvaluatePoints(s, x, false); },
          py::arg("X"),
          "x_dot = f(x): X of shape (M,) gives (M,), (N, M) gives (N, M). Vectorised in C++, "
          "without the GIL.")
      .def(
          "gammas", [](const Model& s, const py::object& x) { return EvaluatePoints(s, x, true); },
          py::arg("X"), "The mixing weights gamma_k(x): (M,) gives (K,), (N, M) gives (N, K).")
      .def(
          "reproduce",
          [](const Model& s, const py::object& x0, std::optional<double> dt,
             std::optional<double> tolerance, int max_steps, const std::string& integrator) {
            s.RequireStable("reproduce");
            const Eigen::VectorXd start = ToVector(x0, "x0", s.dim());
            const core::SimulationOptions o =
                SimulationFrom(s, dt, tolerance, max_steps, integrator);
            core::Reproduction r;
            {
              py::gil_scoped_release release;
              r = core::Simulate(*s.ds, start, o);
            }
            return ColumnsToSamples(r.path);
          },
          py::arg("x0"), py::arg("dt") = py::none(), py::arg("tolerance") = py::none(),
          py::arg("max_steps") = core::SimulationOptions{}.max_steps, py::arg("integrator") = "rk4",
          "The motion from x0: (steps + 1, M) states at t = 0, dt, 2 dt, ... (dt default "
          "0.005 s, RK4), until within tolerance of x* (default the model's tolerance) or "
          "max_steps.")
      .def(
          "metrics",
          [](const Model& s, const core::Demonstrations& demos, std::optional<double> tolerance) {
            s.RequireStable("metrics");
            const core::Demonstrations aligned = DemosForModel(demos, s, "demos");
            report::Evaluation e;
            {
              py::gil_scoped_release release;
              e = report::Evaluate(s.file, *s.ds, aligned, tolerance, false);
            }
            return JsonToPython(report::EvaluationJson(e, s.size()));
          },
          py::arg("demos"), py::arg("tolerance") = py::none(),
          "The model judged on demonstrations, as attractorctl eval --json: rmse, e_dot, dtwd, "
          "converged_fraction, max_final_distance, tolerance and its source (the model's own "
          "unless given), warnings, judged, resemblance.")
      .def(
          "save",
          [](const Model& s, const py::object& path) {
            s.RequireStable("save");
            const std::string p = PathText(path);
            py::gil_scoped_release release;
            core::SaveModel(s.file, p);
          },
          py::arg("path"), "Writes the model file: .pb (binary) or .json, as the CLI's.")
      .def(
          "to_json", [](const Model& s) { return core::ModelToJson(s.file); },
          "The model file's JSON text.")
      .def("__repr__", [](const Model& s) {
        std::string skill =
            s.file.metadata.skill.empty()
                ? std::string()
                : s.file.metadata.skill +
                      (s.file.metadata.version ? " v" + std::to_string(s.file.metadata.version)
                                               : std::string()) +
                      ", ";
        return "<attractor.Model: " + skill + "K = " + std::to_string(s.size()) +
               ", M = " + std::to_string(s.dim()) + ", " +
               std::string(core::ToString(s.file.params.lyapunov)) + ", " +
               (s.stability.stable ? "stable" : "NOT STABLE") + ">";
      });

  m.def("load_model", &Load, py::arg("path"), py::arg("require_stable") = true,
        "Reads a model file (.pb or .json, as the CLI writes). An unstable model raises "
        "UnstableModelError unless require_stable=False (to inspect it only).");
}

}  // namespace attractor::python
