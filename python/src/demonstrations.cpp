// attractor.Demonstrations and attractor.load_demonstrations: demonstrations from numpy arrays
// or the CLI's CSV files.
#include <cmath>
#include <filesystem>

#include "attractor/bag/bag.hpp"
#include "attractor/model/format.hpp"
#include "bindings.hpp"

namespace attractor::python {
namespace {

// The trajectories of an argument: a list or tuple of (T_i, M) arrays, one (T, M) array (one
// trajectory) or a (n, T, M) array (n trajectories of one length).
std::vector<py::object> Trajectories(const py::handle& obj, const std::string& name) {
  std::vector<py::object> out;
  if (py::isinstance<py::array>(obj)) {
    const auto a = py::reinterpret_borrow<py::array>(obj);
    if (a.ndim() == 3) {
      for (py::ssize_t i = 0; i < a.shape(0); ++i) out.push_back(a[py::int_(i)]);
      return out;
    }
    out.push_back(py::reinterpret_borrow<py::object>(obj));
    return out;
  }
  ATTRACTOR_THROW_UNLESS(py::isinstance<py::list>(obj) || py::isinstance<py::tuple>(obj),
                         name +
                             ": must be a list of (T, M) arrays, one per trajectory, or one "
                             "(T, M) array");
  for (const py::handle item : obj) out.push_back(py::reinterpret_borrow<py::object>(item));
  ATTRACTOR_THROW_UNLESS(!out.empty(), name + " = []: must hold at least one trajectory");
  return out;
}

// The sampling period that makes positions and velocities agree (least squares over the
// steps: dx_t ~ dt (v_t + v_t+1) / 2), for trajectories given without time stamps.
double EstimatePeriod(const Eigen::MatrixXd& x, const Eigen::MatrixXd& v, const std::string& name) {
  double num = 0.0;
  double den = 0.0;
  for (Eigen::Index t = 0; t + 1 < x.cols(); ++t) {
    const Eigen::VectorXd mid = 0.5 * (v.col(t) + v.col(t + 1));
    num += (x.col(t + 1) - x.col(t)).dot(mid);
    den += mid.squaredNorm();
  }
  const double dt = num / den;
  ATTRACTOR_THROW_UNLESS(std::isfinite(dt) && dt > 0.0,
                         name +
                             ": times not given, and the positions and velocities give no "
                             "positive sampling period (estimated " +
                             core::FormatNumber(dt) +
                             " s): give times (one array per trajectory, or the period in s)");
  return dt;
}

core::Demonstrations FromArrays(const py::object& positions, const py::object& velocities,
                                const py::object& times, const py::object& ids) {
  const std::vector<py::object> xs = Trajectories(positions, "positions");
  std::vector<py::object> vs;
  if (!velocities.is_none()) {
    vs = Trajectories(velocities, "velocities");
    ATTRACTOR_THROW_UNLESS(vs.size() == xs.size(),
                           "velocities: " + std::to_string(vs.size()) + " trajectories for " +
                               std::to_string(xs.size()) + " of positions: must be one each");
  }
  std::optional<double> period;
  std::vector<py::object> ts;
  if (py::isinstance<py::float_>(times) || py::isinstance<py::int_>(times)) {
    period = times.cast<double>();
    ATTRACTOR_THROW_UNLESS(
        std::isfinite(*period) && *period > 0.0,
        "times = " + core::FormatNumber(*period) + ": a sampling period must be finite and > 0 s");
  } else if (!times.is_none()) {
    ts = Trajectories(times, "times");
    ATTRACTOR_THROW_UNLESS(ts.size() == xs.size(),
                           "times: " + std::to_string(ts.size()) + " arrays for " +
                               std::to_string(xs.size()) +
                               " trajectories of positions: must be one each");
  } else {
    ATTRACTOR_THROW_UNLESS(!vs.empty(),
                           "times: needed to derive the velocities (velocities not given): give "
                           "times, one array of T_i seconds per trajectory or the sampling period "
                           "in s");
  }
  std::vector<int> id_list;
  if (!ids.is_none()) {
    id_list = ids.cast<std::vector<int>>();
    ATTRACTOR_THROW_UNLESS(id_list.size() == xs.size(),
                           "ids: " + std::to_string(id_list.size()) + " ids for " +
                               std::to_string(xs.size()) + " trajectories: must be one each");
  }
  std::vector<core::Trajectory> trajectories;
  std::optional<int> dim;
  for (std::size_t i = 0; i < xs.size(); ++i) {
    const std::string index = Index(i);
    core::Trajectory t;
    t.id = id_list.empty() ? static_cast<int>(i) : id_list[i];
    t.position = SamplesToColumns(xs[i], "positions" + index, dim);
    dim = static_cast<int>(t.position.rows());
    RequireFiniteSamples(t.position, "positions" + index);
    const Eigen::Index samples = t.position.cols();
    ATTRACTOR_THROW_UNLESS(samples >= 2, "positions" + index + " has " + std::to_string(samples) +
                                             " sample(s): a trajectory needs at least 2");
    if (!vs.empty()) {
      t.velocity = SamplesToColumns(vs[i], "velocities" + index, dim);
      RequireFiniteSamples(t.velocity, "velocities" + index);
      ATTRACTOR_THROW_UNLESS(t.velocity.cols() == samples,
                             "velocities" + index + " has " + std::to_string(t.velocity.cols()) +
                                 " samples, positions" + index + " " + std::to_string(samples) +
                                 ": must be as many");
    }
    if (!ts.empty()) {
      t.time = ToVector(ts[i], "times" + index, static_cast<int>(samples));
    } else {
      const double dt =
          period ? *period : EstimatePeriod(t.position, t.velocity, "trajectory " + index);
      t.time = Eigen::VectorXd::LinSpaced(samples, 0.0, dt * static_cast<double>(samples - 1));
    }
    for (Eigen::Index s = 0; s + 1 < samples; ++s) {
      ATTRACTOR_THROW_UNLESS(t.time(s + 1) > t.time(s),
                             "times" + index + Index(static_cast<std::size_t>(s + 1)) + " = " +
                                 core::FormatNumber(t.time(s + 1)) +
                                 ": must be greater than the sample before (" +
                                 core::FormatNumber(t.time(s)) + ")");
    }
    if (vs.empty()) t.velocity = core::DeriveVelocities(t.position, t.time);
    trajectories.push_back(std::move(t));
  }
  core::Demonstrations demos(std::move(trajectories));
  core::ValidateScale(demos);
  return demos;
}

std::vector<int> IdList(const py::object& demos, const std::string& name) {
  if (py::isinstance<py::str>(demos)) {
    try {
      return core::ParseIndexList(demos.cast<std::string>());
    } catch (const core::Error& e) {
      throw core::InvalidArgument(name + ": " + e.what());
    }
  }
  return demos.cast<std::vector<int>>();
}

core::Demonstrations Load(const py::object& path_obj, const py::object& demos, int subsample,
                          const std::string& topic, const std::vector<std::string>& frames,
                          const std::vector<std::string>& joints, double split_gap, double smooth) {
  const std::string path = PathText(path_obj);
  ATTRACTOR_THROW_UNLESS(subsample >= 1,
                         "subsample = " + std::to_string(subsample) + ": must be >= 1");
  if (!std::filesystem::exists(path)) {
    PyErr_SetFromErrnoWithFilename(PyExc_FileNotFoundError, path.c_str());
    throw py::error_already_set();
  }
  core::Demonstrations all;
  if (core::IsBagPath(path)) {
    core::BagOptions o;
    o.topic = topic;
    o.frames = frames;
    o.joints = joints;
    o.split_gap = split_gap;
    o.smoothing_window = smooth;
    py::gil_scoped_release release;
    all = core::LoadBag(path, o);
  } else {
    ATTRACTOR_THROW_UNLESS(topic.empty() && frames.empty() && joints.empty() && split_gap == 0.0,
                           "topic, frames, joints, split_gap: only for a ROS 2 bag (a folder "
                           "with metadata.yaml, a .db3 or an .mcap file), not " +
                               path);
    py::gil_scoped_release release;
    all = core::LoadCsv(path);
  }
  if (!demos.is_none()) {
    const std::vector<int> ids = IdList(demos, "demos");
    try {
      all = all.Select(ids);
    } catch (const core::Error& e) {
      throw core::InvalidArgument("demos: " + std::string(e.what()) + " (" + path + ")");
    }
  }
  try {
    core::ValidateScale(all);
  } catch (const core::InvalidArgument& e) {
    throw core::InvalidArgument(path + ": " + e.what());
  }
  return all.Subsample(subsample);
}

py::list EachTrajectory(const core::Demonstrations& d,
                        const std::function<py::object(const core::Trajectory&)>& f) {
  py::list out;
  for (const core::Trajectory& t : d.trajectories()) out.append(f(t));
  return out;
}

}  // namespace

core::Demonstrations DemosForModel(const core::Demonstrations& demos, const Model& model,
                                   const std::string& name) {
  ATTRACTOR_THROW_UNLESS(demos.dim() == model.dim(),
                         name + " has dimension M = " + std::to_string(demos.dim()) +
                             ", the model M = " + std::to_string(model.dim()) + ": must agree");
  return demos.AlignEndpoints(model.file.params.attractor);
}

void BindDemonstrations(py::module_& m) {
  py::class_<core::Demonstrations>(m, "Demonstrations",
                                   "Demonstrated trajectories of one skill, all of dimension M.\n\n"
                                   "Make them with Demonstrations.from_arrays or "
                                   "attractor.load_demonstrations; they are immutable.")
      .def_static("from_arrays", &FromArrays, py::arg("positions"),
                  py::arg("velocities") = py::none(), py::arg("times") = py::none(),
                  py::arg("ids") = py::none(),
                  "Demonstrations from numpy arrays.\n\n"
                  "positions: a list of (T_i, M) arrays, one per trajectory (or one (T, M) array, "
                  "or an (n, T, M) array).\n"
                  "velocities: the same shapes; when None, derived from positions and times by "
                  "the CLI's finite differences (central inside, one-sided at the ends).\n"
                  "times: a list of (T_i,) arrays of seconds, or the sampling period in seconds; "
                  "when None, the period that makes positions and velocities agree (least "
                  "squares) is used (velocities must then be given).\n"
                  "ids: the trajectories' ids (default 0, 1, ...).\n\n"
                  "Raises attractor.InvalidArgument (a ValueError) naming the argument, the value "
                  "and the rule.")
      .def_property_readonly("M", &core::Demonstrations::dim, "The dimension.")
      .def_property_readonly("dim", &core::Demonstrations::dim, "The dimension (as M).")
      .def("__len__", &core::Demonstrations::size)
      .def_property_readonly("ids", &core::Demonstrations::ids, "The trajectories' ids, in order.")
      .def_property_readonly("total_samples", &core::Demonstrations::total_samples)
      .def_property_readonly(
          "positions",
          [](const core::Demonstrations& d) {
            return EachTrajectory(d, [](const core::Trajectory& t) {
              return py::object(ColumnsToSamples(t.position));
            });
          },
          "A list of (T_i, M) position arrays.")
      .def_property_readonly(
          "velocities",
          [](const core::Demonstrations& d) {
            return EachTrajectory(d, [](const core::Trajectory& t) {
              return py::object(ColumnsToSamples(t.velocity));
            });
          },
          "A list of (T_i, M) velocity arrays [position units / s].")
      .def_property_readonly(
          "times",
          [](const core::Demonstrations& d) {
            return EachTrajectory(
                d, [](const core::Trajectory& t) { return py::object(VectorToArray(t.time)); });
          },
          "A list of (T_i,) time-stamp arrays [s].")
      .def_property_readonly(
          "attractor",
          [](const core::Demonstrations& d) { return VectorToArray(d.EstimateAttractor()); },
          "The mean of the trajectories' final positions.")
      .def_property_readonly("extent", &core::Demonstrations::Extent,
                             "The diagonal of the positions' bounding box.")
      .def(
          "select",
          [](const core::Demonstrations& d, const py::object& ids) {
            return d.Select(IdList(ids, "ids"));
          },
          py::arg("ids"), "The trajectories with these ids (a list, or text such as \"0-2,5\").")
      .def("subsample", &core::Demonstrations::Subsample, py::arg("step"),
           "Every step-th sample of each trajectory, and its last.")
      .def("__repr__", [](const core::Demonstrations& d) {
        return "<attractor.Demonstrations: " + std::to_string(d.size()) +
               " trajectories, M = " + std::to_string(d.dim()) + ", " +
               std::to_string(d.total_samples()) + " samples>";
      });

  m.def("load_demonstrations", &Load, py::arg("path"), py::arg("demos") = py::none(),
        py::arg("subsample") = 1, py::kw_only(), py::arg("topic") = "",
        py::arg("frames") = std::vector<std::string>(),
        py::arg("joints") = std::vector<std::string>(), py::arg("split_gap") = 0.0,
        py::arg("smooth") = 0.1,
        "Demonstrations from a CSV file, by the CLI's rules (a time column t, time or "
        "timestamp, an optional demo column, positions and optional velocities matched by "
        "name; see attractorctl's --data), or from a ROS 2 bag (a folder with metadata.yaml, a "
        ".db3 or an .mcap file; topic, frames=[PARENT, CHILD], joints, split_gap and smooth as "
        "the CLI's --topic, --frames, --joints, --split-gap and --smooth).\n\n"
        "demos: the ids to keep (a list, or text such as \"0-2,5\"); subsample: keep every "
        "S-th sample (and the last). Raises FileNotFoundError, or attractor.DataError (a "
        "ValueError) naming the file, line, column and rule.");
}

}  // namespace attractor::python
