// The file figures of attractor.plot (PNG or SVG through the C++ plotting, as attractorctl
// plot draws them). Drawing onto matplotlib axes is in attractor/_plot.py.
#include "attractor/plot/plot.hpp"

#include <algorithm>

#include "attractor/model/kinds.hpp"
#include "bindings.hpp"

namespace attractor::python {
namespace {

void PlotModelFile(const Model& model, const std::optional<core::Demonstrations>& demos,
                   const py::object& path_obj, const std::string& title, double sigma, int size,
                   bool perspective, const std::vector<int>& test_demos) {
  model.RequireStable("plot");
  const std::string path = PathText(path_obj);
  std::optional<core::Demonstrations> aligned;
  if (demos) aligned = DemosForModel(*demos, model, "demos");
  core::PlotOptions o;
  const core::ModelMetadata& meta = model.file.metadata;
  o.title = !title.empty() ? title : !meta.skill.empty() ? meta.skill : std::string("LPV-DS");
  if (title.empty() && meta.variant) o.title += ", " + std::string(core::ToString(*meta.variant));
  o.sigma = sigma;
  o.panel_size = size;
  o.show_perspective = perspective;
  if (!test_demos.empty()) {
    ATTRACTOR_THROW_UNLESS(aligned.has_value(),
                           "test_demos: needs demos, the demonstrations to draw");
    const std::vector<int> ids = aligned->ids();
    for (const int id : test_demos) {
      ATTRACTOR_THROW_UNLESS(
          std::find(ids.begin(), ids.end(), id) != ids.end(),
          "test_demos: demo " + std::to_string(id) + " is not among the demos drawn");
    }
    o.test_demos = test_demos;
  }
  py::gil_scoped_release release;
  core::PlotModel(*model.ds, aligned ? &*aligned : nullptr, o, path);
}

void PlotClusteringFile(const Clustering& c, const py::object& path_obj, const std::string& title,
                        double sigma, int size) {
  const std::string path = PathText(path_obj);
  core::ClusteringPlotOptions o;
  o.title = !title.empty() ? title : std::string("Clustering, ") + c.report.value("method", "");
  o.sigma = sigma;
  o.panel_size = size;
  std::vector<bool> clustered(static_cast<std::size_t>(c.points.size()), false);
  for (const int i : c.result.clustered) clustered[static_cast<std::size_t>(i)] = true;
  py::gil_scoped_release release;
  core::PlotClustering(c.points, c.result.labels, clustered, c.result.mixture, o, path);
}

}  // namespace

void BindPlot(py::module_& m) {
  m.def("_plot_model_file", &PlotModelFile, py::arg("model"), py::arg("demos"), py::arg("path"),
        py::arg("title") = "", py::arg("sigma") = 2.0, py::arg("size") = 720,
        py::arg("perspective") = true, py::arg("test_demos") = std::vector<int>{});
  m.def("_plot_clustering_file", &PlotClusteringFile, py::arg("clustering"), py::arg("path"),
        py::arg("title") = "", py::arg("sigma") = 2.0, py::arg("size") = 720);
}

}  // namespace attractor::python
