#include "figure.hpp"

#include <Eigen/Eigenvalues>
#include <cmath>
#include <cstdio>
#include <string>
#include <utility>

#include "attractor/model/lpvds.hpp"
#include "attractor/plot/plot.hpp"
#include "html.hpp"

namespace attractor::web {
namespace {

std::string Number(double v) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.6g", v);
  return buf;
}

// The Cairo document without its XML declaration, so that it nests as an <svg> element, sized
// in the outer document's units (Cairo gives points: "812pt").
std::string Nested(const std::string& svg, int width, int height) {
  const std::size_t start = svg.find("<svg");
  std::string out = start == std::string::npos ? svg : svg.substr(start);
  const std::size_t end = out.find('>');
  for (const auto& [name, value] :
       {std::pair<std::string, int>{"width", width}, {"height", height}}) {
    const std::string key = " " + name + "=\"";
    const std::size_t at = out.find(key);
    if (at == std::string::npos || at > end) continue;
    const std::size_t close = out.find('"', at + key.size());
    out.replace(at, close + 1 - at, key + std::to_string(value) + "\"");
  }
  return out;
}

}  // namespace

std::string FigureSvg(const core::ModelFile& file, const core::Demonstrations* demos,
                      const std::string& title) {
  const core::LpvDs model(file.params);
  core::PlotOptions options;
  options.title = title;
  const core::SvgFigure figure = core::PlotModelSvg(model, demos, options);
  const core::Mixture& mixture = file.params.mixture;

  std::string out;
  out.reserve(figure.svg.size() + 4096);
  const std::string w = std::to_string(figure.width);
  const std::string h = std::to_string(figure.height);
  out +=
      "<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n<svg xmlns=\"http://www.w3.org/2000/svg\" "
      "xmlns:xlink=\"http://www.w3.org/1999/xlink\" width=\"" +
      w + "\" height=\"" + h + "\" viewBox=\"0 0 " + w + " " + h + "\">\n";
  out +=
      "<style>ellipse.gaussian{fill:transparent;stroke:transparent;stroke-width:3;"
      "pointer-events:all}ellipse.gaussian:hover{stroke:#d62728;fill:rgba(214,39,40,.06)}"
      "</style>\n";
  out += Nested(figure.svg, figure.width, figure.height);
  out += "\n<g class=\"gaussians\">\n";
  for (const core::FigurePanel& panel : figure.panels) {
    const double scale = panel.side / panel.span;  // device units per data unit
    for (int k = 0; k < mixture.size(); ++k) {
      const Eigen::VectorXd& mu = mixture.means[static_cast<std::size_t>(k)];
      const Eigen::MatrixXd& sigma = mixture.covariances[static_cast<std::size_t>(k)];
      Eigen::Matrix2d c;
      c << sigma(panel.dim_x, panel.dim_x), sigma(panel.dim_x, panel.dim_y),
          sigma(panel.dim_y, panel.dim_x), sigma(panel.dim_y, panel.dim_y);
      const Eigen::SelfAdjointEigenSolver<Eigen::Matrix2d> eig(c);
      const Eigen::Vector2d l = eig.eigenvalues().cwiseMax(0.0);
      const Eigen::Vector2d major = eig.eigenvectors().col(1);
      const double rx = options.sigma * std::sqrt(l(1)) * scale;
      const double ry = options.sigma * std::sqrt(l(0)) * scale;
      // Device y points down: the angle of the major axis is mirrored.
      const double angle = -std::atan2(major.y(), major.x()) * 180.0 / M_PI;
      const double cx = panel.left + (mu(panel.dim_x) - panel.lo_x) * scale;
      const double cy = panel.top + (panel.lo_y + panel.span - mu(panel.dim_y)) * scale;
      std::string mean;
      for (Eigen::Index i = 0; i < mu.size(); ++i) mean += (i ? ", " : "") + Number(mu(i));
      out += "<ellipse class=\"gaussian\" data-k=\"" + std::to_string(k) + "\" data-panel=\"x" +
             std::to_string(panel.dim_x + 1) + "-x" + std::to_string(panel.dim_y + 1) + "\" cx=\"" +
             Number(cx) + "\" cy=\"" + Number(cy) + "\" rx=\"" + Number(std::max(rx, 1.0)) +
             "\" ry=\"" + Number(std::max(ry, 1.0)) + "\" transform=\"rotate(" + Number(angle) +
             " " + Number(cx) + " " + Number(cy) + ")\"><title>" +
             Escape("component " + std::to_string(k) + ": prior " + Number(mixture.priors(k)) +
                    ", mean [" + mean + "]") +
             "</title></ellipse>\n";
    }
  }
  out += "</g>\n</svg>\n";
  return out;
}

}  // namespace attractor::web
