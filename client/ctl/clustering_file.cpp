#include "clustering_file.hpp"

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <sstream>

#include "attractor/learning/clustering_options.hpp"
#include "attractor/model/error.hpp"

namespace attractor::ctl {
namespace {

[[noreturn]] void Bad(const std::string& path, const std::string& what) {
  throw core::DataError(path, 0, 0, what);
}

Eigen::VectorXd ReadVector(const std::string& path, const nlohmann::json& j, int size,
                           const std::string& field) {
  if (!j.is_array() || static_cast<int>(j.size()) != size) {
    Bad(path, field + ": must be an array of " + std::to_string(size) + " numbers");
  }
  Eigen::VectorXd v(size);
  for (int i = 0; i < size; ++i) {
    const nlohmann::json& e = j[static_cast<size_t>(i)];
    if (!e.is_number() || !std::isfinite(e.get<double>())) {
      Bad(path, field + "[" + std::to_string(i) + "]: must be a finite number");
    }
    v(i) = e.get<double>();
  }
  return v;
}

const nlohmann::json& Member(const std::string& path, const nlohmann::json& j,
                             const std::string& key, const std::string& where) {
  if (!j.contains(key)) Bad(path, where + key + ": missing");
  return j.at(key);
}

// Format 2: "mixture" as the model file writes it (MixtureJson).
core::Mixture ReadMixture(const std::string& path, const nlohmann::json& j, int m) {
  const nlohmann::json& mixture = Member(path, j, "mixture", "");
  const nlohmann::json& components = Member(path, mixture, "components", "mixture.");
  if (!components.is_array() || components.empty()) {
    Bad(path, "mixture.components: must be a non-empty array");
  }
  const int k = static_cast<int>(components.size());
  core::Mixture out;
  out.priors.resize(k);
  for (int c = 0; c < k; ++c) {
    const std::string at = "mixture.components[" + std::to_string(c) + "].";
    const nlohmann::json& e = components[static_cast<size_t>(c)];
    const nlohmann::json& prior = Member(path, e, "prior", at);
    if (!prior.is_number() || !std::isfinite(prior.get<double>())) {
      Bad(path, at + "prior: must be a finite number");
    }
    out.priors(c) = prior.get<double>();
    const nlohmann::json& mean = Member(path, e, "mean", at);
    out.means.push_back(
        ReadVector(path, Member(path, mean, "data", at + "mean."), m, at + "mean.data"));
    const nlohmann::json& cov = Member(path, e, "covariance", at);
    const nlohmann::json& rows = Member(path, cov, "rows", at + "covariance.");
    const nlohmann::json& cols = Member(path, cov, "cols", at + "covariance.");
    if (rows != m || cols != m) {
      Bad(path, at + "covariance: must be " + std::to_string(m) + " x " + std::to_string(m) +
                    " (rows " + rows.dump() + ", cols " + cols.dump() + ")");
    }
    const Eigen::VectorXd data = ReadVector(path, Member(path, cov, "data", at + "covariance."),
                                            m * m, at + "covariance.data");
    out.covariances.push_back(Eigen::Map<const Eigen::MatrixXd>(data.data(), m, m).transpose());
  }
  return out;
}

// Format 1: "priors", "means" (one array per component) and "covariances" (lists of rows).
core::Mixture ReadMixtureV1(const std::string& path, const nlohmann::json& j, int m) {
  const nlohmann::json& priors = Member(path, j, "priors", "");
  const nlohmann::json& means = Member(path, j, "means", "");
  const nlohmann::json& covs = Member(path, j, "covariances", "");
  if (!priors.is_array() || priors.empty()) Bad(path, "priors: must be a non-empty array");
  const int k = static_cast<int>(priors.size());
  if (!means.is_array() || static_cast<int>(means.size()) != k) {
    Bad(path, "means: must have K = " + std::to_string(k) + " entries (one per prior)");
  }
  if (!covs.is_array() || static_cast<int>(covs.size()) != k) {
    Bad(path, "covariances: must have K = " + std::to_string(k) + " entries (one per prior)");
  }
  core::Mixture out;
  out.priors = ReadVector(path, priors, k, "priors");
  for (int c = 0; c < k; ++c) {
    const std::string at = "[" + std::to_string(c) + "]";
    out.means.push_back(ReadVector(path, means[static_cast<size_t>(c)], m, "means" + at));
    const nlohmann::json& cj = covs[static_cast<size_t>(c)];
    if (!cj.is_array() || static_cast<int>(cj.size()) != m) {
      Bad(path, "covariances" + at + ": must be " + std::to_string(m) + " rows");
    }
    Eigen::MatrixXd cov(m, m);
    for (int r = 0; r < m; ++r) {
      cov.row(r) = ReadVector(path, cj[static_cast<size_t>(r)], m,
                              "covariances" + at + "[" + std::to_string(r) + "]")
                       .transpose();
    }
    out.covariances.push_back(cov);
  }
  return out;
}

}  // namespace

nlohmann::json ClusteringJson(const core::PointSet& points, const core::ClusterResult& result,
                              const core::ClusteringOptions& options, const DataArgs& source) {
  nlohmann::json j;
  j["format"] = "attractor-clustering";
  j["format_version"] = kClusteringFormatVersion;
  j["method"] = std::string(core::ToString(options.method));
  j["seed"] = options.seed;
  j["K"] = result.mixture.size();
  j["M"] = points.dim();
  j["n_points"] = points.size();
  j["n_points_clustered"] = result.summary.n_points;
  j["spacing"] = result.summary.budget_spacing;
  j["budget_capped"] = result.summary.budget_capped;
  nlohmann::json opts = nlohmann::json::object();
  for (const core::ClusteringOptionInfo& o : core::ClusteringOptionTable()) {
    opts[std::string(o.name)] = core::GetClusteringOption(options, o.name);
  }
  j["options"] = opts;
  j["mixture"] = MixtureJson(result.mixture);
  j["source"] = {{"data", source.path}, {"demos", source.demos}, {"subsample", source.subsample}};
  std::vector<bool> clustered(static_cast<size_t>(points.size()), result.clustered.empty());
  for (int i : result.clustered) clustered[static_cast<size_t>(i)] = true;
  nlohmann::json position = nlohmann::json::array();
  nlohmann::json velocity = nlohmann::json::array();
  for (int i = 0; i < points.size(); ++i) {
    position.push_back(ToJson(Eigen::VectorXd(points.position.col(i))));
    velocity.push_back(ToJson(Eigen::VectorXd(points.velocity.col(i))));
  }
  j["points"] = {{"demo", points.demo},  {"sample", points.sample}, {"position", position},
                 {"velocity", velocity}, {"label", result.labels},  {"clustered", clustered}};
  return j;
}

void WriteClusteringFile(const std::string& path, const nlohmann::json& json) {
  const std::string tmp = path + ".tmp";
  {
    std::ofstream out(tmp, std::ios::binary | std::ios::trunc);
    if (!out) throw core::Error("cannot write " + tmp);
    out << json.dump() << "\n";
    out.flush();
    if (!out) throw core::Error("cannot write " + tmp);
  }
  std::error_code ec;
  std::filesystem::rename(tmp, path, ec);
  if (ec) throw core::Error("cannot rename " + tmp + " to " + path + ": " + ec.message());
}

ClusteringFile ReadClusteringFile(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) Bad(path, "cannot open the clustering file");
  nlohmann::json j;
  try {
    j = nlohmann::json::parse(in);
  } catch (const nlohmann::json::parse_error& e) {
    Bad(path, std::string("not JSON: ") + e.what());
  }
  if (!j.is_object() || j.value("format", std::string()) != "attractor-clustering") {
    Bad(path, "format: must be \"attractor-clustering\" (written by attractorctl cluster --out)");
  }
  const nlohmann::json& version = Member(path, j, "format_version", "");
  if (!version.is_number_integer() || version.get<int>() < 1 ||
      version.get<int>() > kClusteringFormatVersion) {
    Bad(path, "format_version = " + version.dump() + ": this program reads 1.." +
                  std::to_string(kClusteringFormatVersion));
  }
  const nlohmann::json& mj = Member(path, j, "M", "");
  if (!mj.is_number_integer() || mj.get<int>() < 1) Bad(path, "M: must be an integer >= 1");
  const int m = mj.get<int>();
  ClusteringFile f;
  f.method = j.value("method", std::string());
  f.seed = j.value("seed", std::uint64_t{0});
  if (j.contains("source") && j["source"].is_object()) {
    f.source = j["source"].value("data", std::string());
  }
  f.mixture = version.get<int>() == 1 ? ReadMixtureV1(path, j, m) : ReadMixture(path, j, m);
  try {
    f.mixture.Validate();
  } catch (const core::InvalidArgument& e) {
    Bad(path, std::string("mixture: ") + e.what());
  }
  const nlohmann::json& pts = Member(path, j, "points", "");
  const nlohmann::json& pos = Member(path, pts, "position", "points.");
  const nlohmann::json& vel = Member(path, pts, "velocity", "points.");
  const nlohmann::json& lab = Member(path, pts, "label", "points.");
  const nlohmann::json& clu = Member(path, pts, "clustered", "points.");
  if (!pos.is_array() || pos.empty()) Bad(path, "points.position: must be a non-empty array");
  const int n = static_cast<int>(pos.size());
  for (const auto& [name, arr] : {std::pair<const char*, const nlohmann::json*>{"velocity", &vel},
                                  {"label", &lab},
                                  {"clustered", &clu}}) {
    if (!arr->is_array() || static_cast<int>(arr->size()) != n) {
      Bad(path, std::string("points.") + name + ": must have " + std::to_string(n) +
                    " entries (one per position)");
    }
  }
  f.points.position.resize(m, n);
  f.points.velocity.resize(m, n);
  for (int i = 0; i < n; ++i) {
    const std::string at = "[" + std::to_string(i) + "]";
    f.points.position.col(i) =
        ReadVector(path, pos[static_cast<size_t>(i)], m, "points.position" + at);
    f.points.velocity.col(i) =
        ReadVector(path, vel[static_cast<size_t>(i)], m, "points.velocity" + at);
    const nlohmann::json& l = lab[static_cast<size_t>(i)];
    if (!l.is_number_integer() || l.get<int>() < 0 || l.get<int>() >= f.mixture.size()) {
      Bad(path, "points.label" + at + " = " + l.dump() +
                    ": must be an integer in [0, K = " + std::to_string(f.mixture.size()) + ")");
    }
    f.labels.push_back(l.get<int>());
    const nlohmann::json& c = clu[static_cast<size_t>(i)];
    if (!c.is_boolean()) Bad(path, "points.clustered" + at + ": must be true or false");
    f.clustered.push_back(c.get<bool>());
  }
  for (const char* key : {"demo", "sample"}) {
    if (!pts.contains(key)) continue;
    const nlohmann::json& ids = pts[key];
    if (!ids.is_array() || (!ids.empty() && static_cast<int>(ids.size()) != n)) {
      Bad(path,
          std::string("points.") + key + ": must have 0 or " + std::to_string(n) + " entries");
    }
    std::vector<int>& out = std::string(key) == "demo" ? f.points.demo : f.points.sample;
    for (const auto& e : ids) {
      if (!e.is_number_integer()) Bad(path, std::string("points.") + key + ": must be integers");
      out.push_back(e.get<int>());
    }
  }
  return f;
}

}  // namespace attractor::ctl
