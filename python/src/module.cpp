// The extension module attractor._attractor: the C++ libraries for Python. The package
// attractor (python/attractor/__init__.py) re-exports it; see the README's Python section.
#include <spdlog/spdlog.h>

#include "bindings.hpp"

PYBIND11_MODULE(_attractor, m) {
  namespace py = pybind11;
  namespace ap = attractor::python;
  m.doc() =
      "Stable motion policies (PC-GMM + LPV-DS) learned from demonstrations: the C++ "
      "core of the attractor package.";
  // The library logs (the client's re-sends, refused models) only when asked: warnings and
  // errors go to stderr as in the CLI.
  spdlog::set_level(spdlog::level::warn);
  m.attr("__version__") = ATTRACTOR_VERSION;
  ap::BindErrors(m);
  ap::BindDemonstrations(m);
  ap::BindModel(m);
  ap::BindLearning(m);
  ap::BindPlot(m);
  ap::BindClient(m);
  m.def(
      "set_log_level",
      [](const std::string& level) {
        const auto l = spdlog::level::from_str(level);
        ATTRACTOR_THROW_UNLESS(
            l != spdlog::level::off || level == "off",
            "level = \"" + level + "\": must be trace, debug, info, warning, error or off");
        spdlog::set_level(l);
      },
      py::arg("level"), "The C++ libraries' log level (default \"warning\"), on stderr.");
}
