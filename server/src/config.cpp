#include "attractor/model/names.hpp"
#include "attractor/server/config.hpp"

#include <unistd.h>
#include <yaml-cpp/yaml.h>

#include <array>
#include <cmath>
#include <fstream>
#include <set>
#include <sstream>

#include "attractor/model/error.hpp"
#include "attractor/model/format.hpp"
#include "attractor/server/store.hpp"
#include "postgres_internal.hpp"

namespace attractor::server {
namespace {

using core::DataError;
constexpr std::array<std::string_view, 7> kLogLevels = {"trace", "debug",    "info", "warn",
                                                        "error", "critical", "off"};

class Reader {
 public:
  explicit Reader(std::string source) : source_(std::move(source)) {}

  [[noreturn]] void Fail(const YAML::Node& node, const std::string& what) const {
    const YAML::Mark mark = node.Mark();
    throw DataError(source_, mark.line >= 0 ? mark.line + 1 : 0,
                    mark.column >= 0 ? mark.column + 1 : 0, what);
  }

  void CheckKeys(const YAML::Node& map, const std::string& where,
                 const std::set<std::string>& known) const {
    if (!map.IsMap()) Fail(map, where + ": must be a mapping of keys to values");
    for (const auto& entry : map) {
      const std::string key = entry.first.as<std::string>();
      if (known.count(key) == 0) {
        std::string list;
        for (const auto& k : known) list += (list.empty() ? "" : ", ") + k;
        Fail(entry.first, "unknown key \"" + (where.empty() ? "" : where + ".") + key +
                              "\" (known: " + list + ")");
      }
    }
  }

  template <typename T>
  void Get(const YAML::Node& map, const std::string& key, const std::string& field, T& out) const {
    const YAML::Node node = map[key];
    if (!node) return;
    if (!node.IsScalar()) Fail(node, field + ": must be a single value");
    try {
      out = node.as<T>();
    } catch (const YAML::Exception&) {
      Fail(node, field + " = \"" + node.Scalar() + "\": must be " + TypeName<T>());
    }
  }

 private:
  template <typename T>
  static std::string TypeName() {
    if constexpr (std::is_same_v<T, bool>) return "true or false";
    if constexpr (std::is_integral_v<T>) return "an integer";
    if constexpr (std::is_floating_point_v<T>) return "a number";
    return "a string";
  }

  std::string source_;
};

}  // namespace

std::filesystem::path DaemonConfig::store_path() const {
  const std::filesystem::path file = store.empty() ? store_file : std::filesystem::path(store);
  return file.is_absolute() ? file : data_dir / file;
}

bool DaemonConfig::shared_store() const { return Store::IsDatabaseUri(store); }

std::string DaemonConfig::store_label() const {
  return shared_store() ? internal::RedactedUri(store) : store_path().string();
}

void DaemonConfig::Resolve() {
  if (daemon_id.empty()) {
    std::array<char, 256> host{};
    if (gethostname(host.data(), host.size() - 1) != 0) host = {};
    std::string h(host.data());
    if (h.empty()) h = "localhost";
    daemon_id = "attractord-" + h + "-" + std::to_string(getpid());
  }
}

void DaemonConfig::Validate() const {
  ATTRACTOR_THROW_UNLESS(!data_dir.empty(), "data_dir = \"\": must name a folder");
  ATTRACTOR_THROW_UNLESS(!store_file.empty(), "store_file = \"\": must name a file");
  ATTRACTOR_THROW_UNLESS(domain >= 0 && domain <= 232,
                         "domain = " + std::to_string(domain) + ": must be in [0, 232]");
  if (!daemon_id.empty()) core::ValidateId(daemon_id, "daemon_id");
  bool level_ok = false;
  for (const auto l : kLogLevels) level_ok = level_ok || l == log_level;
  ATTRACTOR_THROW_UNLESS(level_ok, "log_level = \"" + log_level +
                                       "\": must be one of trace, debug, info, warn, error, "
                                       "critical, off");
  ATTRACTOR_THROW_UNLESS(
      std::isfinite(status_period_s) && status_period_s >= 0.01 && status_period_s <= 3600,
      "status_period_s = " + core::FormatNumber(status_period_s) +
          ": must be in [0.01, 3600] seconds");
  ATTRACTOR_THROW_UNLESS(
      admin_reply_cache >= 1 && admin_reply_cache <= 100000,
      "admin_reply_cache = " + std::to_string(admin_reply_cache) + ": must be in [1, 100000]");
  ATTRACTOR_THROW_UNLESS(
      std::isfinite(lease_s) && lease_s >= 0.5 && lease_s <= 600,
      "lease_s = " + core::FormatNumber(lease_s) + ": must be in [0.5, 600] seconds");
  try {
    limits.Validate();
  } catch (const core::InvalidArgument& e) {
    std::string what = e.what();
    const std::string prefix = "BatchLimits.";
    if (what.rfind(prefix, 0) == 0) what = "limits." + what.substr(prefix.size());
    throw core::InvalidArgument(what);
  }
  const LearningConfig& l = learning;
  ATTRACTOR_THROW_UNLESS(
      l.variant == core::StabilityVariant::kO1 || l.variant == core::StabilityVariant::kO3,
      "learning.variant = " + std::string(core::ToString(l.variant)) + ": must be o1 or o3");
  ATTRACTOR_THROW_UNLESS(
      l.clustering.method == core::ClusterMethod::kPcgmm,
      "learning.clustering.method = " + std::string(core::ToString(l.clustering.method)) +
          ": must be pcgmm (the daemon learns PC-GMM models)");
  core::ValidateClusteringOptions(l.clustering,
                                  core::OptionSpelling{"learning.clustering.", false});
  // The learning options' rules are core's: the fit's and the update's own Validate, their
  // fields spelled as the configuration's keys.
  try {
    MakeFitOptions().Validate();
    MakeUpdateOptions().Validate();
  } catch (const core::InvalidArgument& e) {
    std::string what = e.what();
    static const std::pair<const char*, const char*> kFields[] = {
        {"FitOptions.subsample", "learning.subsample"},
        {"UpdateOptions.subsample", "learning.subsample"},
        {"UpdateOptions.tau", "learning.tau"},
        {"UpdateOptions.attractor_tolerance", "learning.attractor_tolerance"},
        {"OptimizeOptions.stability_margin", "learning.stability_margin"},
        {"OptimizeOptions.relative_stability_margin", "learning.relative_stability_margin"}};
    for (const auto& [core_field, key] : kFields) {
      const std::string field = std::string(core_field) + " ";
      if (what.rfind(field, 0) == 0) {
        what = std::string(key) + what.substr(field.size() - 1);
        break;
      }
    }
    throw core::InvalidArgument(what);
  }
  ATTRACTOR_THROW_UNLESS(
      l.workers >= 1 && l.workers <= 64,
      "learning.workers = " + std::to_string(l.workers) + ": must be in [1, 64]");
  ATTRACTOR_THROW_UNLESS(l.max_batches_per_version >= 1 && l.max_batches_per_version <= 10000,
                         "learning.max_batches_per_version = " +
                             std::to_string(l.max_batches_per_version) + ": must be in [1, 10000]");
  ATTRACTOR_THROW_UNLESS(
      std::isfinite(l.max_learn_s) && l.max_learn_s > 0.0,
      "learning.max_learn_s = " + core::FormatNumber(l.max_learn_s) + ": must be finite and > 0");
  ATTRACTOR_THROW_UNLESS(l.max_bytes_per_version >= 1, "learning.max_bytes_per_version = " +
                                                           std::to_string(l.max_bytes_per_version) +
                                                           ": must be >= 1");
}

std::string DaemonConfig::ToYaml() const {
  YAML::Emitter out;
  out << YAML::BeginMap;
  out << YAML::Key << "data_dir" << YAML::Value << data_dir.string();
  out << YAML::Key << "store_file" << YAML::Value << store_file.string();
  if (shared_store()) {
    out << YAML::Key << "store" << YAML::Value << store_label();
  } else {
    if (!store.empty()) out << YAML::Key << "store" << YAML::Value << store;
    out << YAML::Key << "store_path" << YAML::Value << store_path().string();
  }
  out << YAML::Key << "domain" << YAML::Value << domain;
  out << YAML::Key << "daemon_id" << YAML::Value << daemon_id;
  out << YAML::Key << "log_level" << YAML::Value << log_level;
  out << YAML::Key << "status_period_s" << YAML::Value << status_period_s;
  out << YAML::Key << "admin_reply_cache" << YAML::Value << admin_reply_cache;
  out << YAML::Key << "lease_s" << YAML::Value << lease_s;
  out << YAML::Key << "require_security" << YAML::Value << require_security;
  out << YAML::Key << "limits" << YAML::Value << YAML::BeginMap;
  out << YAML::Key << "max_dim" << YAML::Value << limits.max_dim;
  out << YAML::Key << "max_trajectories" << YAML::Value << limits.max_trajectories;
  out << YAML::Key << "max_samples_per_trajectory" << YAML::Value
      << limits.max_samples_per_trajectory;
  out << YAML::Key << "max_total_samples" << YAML::Value << limits.max_total_samples;
  out << YAML::Key << "min_samples" << YAML::Value << limits.min_samples;
  out << YAML::Key << "max_components" << YAML::Value << limits.max_components;
  out << YAML::Key << "max_rate" << YAML::Value << limits.max_rate;
  out << YAML::EndMap;
  out << YAML::Key << "learning" << YAML::Value << YAML::BeginMap;
  out << YAML::Key << "variant" << YAML::Value << std::string(core::ToString(learning.variant));
  out << YAML::Key << "seed" << YAML::Value << learning.seed;
  out << YAML::Key << "subsample" << YAML::Value << learning.subsample;
  out << YAML::Key << "tau" << YAML::Value << learning.tau;
  out << YAML::Key << "consolidate" << YAML::Value << learning.consolidate;
  if (learning.stability_margin) {
    out << YAML::Key << "stability_margin" << YAML::Value << *learning.stability_margin;
  } else {
    out << YAML::Key << "stability_margin" << YAML::Value << YAML::Null;
  }
  out << YAML::Key << "relative_stability_margin" << YAML::Value
      << learning.relative_stability_margin;
  out << YAML::Key << "attractor_tolerance" << YAML::Value << learning.attractor_tolerance;
  out << YAML::Key << "workers" << YAML::Value << learning.workers;
  out << YAML::Key << "max_batches_per_version" << YAML::Value << learning.max_batches_per_version;
  out << YAML::Key << "max_bytes_per_version" << YAML::Value << learning.max_bytes_per_version;
  out << YAML::Key << "max_learn_s" << YAML::Value << learning.max_learn_s;
  out << YAML::Key << "clustering" << YAML::Value << YAML::BeginMap;
  for (const auto& option : core::ClusteringOptionTable()) {
    out << YAML::Key << std::string(option.name) << YAML::Value
        << core::GetClusteringOption(learning.clustering, option.name);
  }
  out << YAML::EndMap;
  out << YAML::EndMap;
  out << YAML::EndMap;
  return out.c_str();
}

core::FitOptions DaemonConfig::MakeFitOptions(std::optional<core::StabilityVariant> variant) const {
  core::FitOptions o;
  o.clustering = learning.clustering;
  o.clustering.seed = learning.seed;
  o.optimize.variant = variant.value_or(learning.variant);
  if (learning.stability_margin) o.optimize.stability_margin = *learning.stability_margin;
  o.optimize.relative_stability_margin = learning.relative_stability_margin;
  o.subsample = learning.subsample;
  return o;
}

core::UpdateOptions DaemonConfig::MakeUpdateOptions() const {
  core::UpdateOptions o;
  o.tau = learning.tau;
  o.consolidate = learning.consolidate;
  o.clustering = learning.clustering;
  o.clustering.seed = learning.seed;
  o.subsample = learning.subsample;
  o.attractor_tolerance = learning.attractor_tolerance;
  return o;
}

void ParseConfig(const std::string& yaml, const std::string& source, DaemonConfig& config) {
  YAML::Node root;
  try {
    root = YAML::Load(yaml);
  } catch (const YAML::ParserException& e) {
    throw DataError(source, e.mark.line + 1, e.mark.column + 1, e.msg);
  }
  if (!root || root.IsNull()) return;  // an empty file: all defaults
  const Reader r(source);
  r.CheckKeys(
      root, "",
      {"data_dir", "store_file", "store", "domain", "daemon_id", "log_level", "status_period_s",
       "admin_reply_cache", "lease_s", "require_security", "limits", "learning"});
  std::string text;
  if (root["data_dir"]) {
    r.Get(root, "data_dir", "data_dir", text);
    config.data_dir = text;
  }
  if (root["store_file"]) {
    r.Get(root, "store_file", "store_file", text);
    config.store_file = text;
  }
  r.Get(root, "store", "store", config.store);
  r.Get(root, "domain", "domain", config.domain);
  r.Get(root, "daemon_id", "daemon_id", config.daemon_id);
  r.Get(root, "log_level", "log_level", config.log_level);
  r.Get(root, "status_period_s", "status_period_s", config.status_period_s);
  r.Get(root, "admin_reply_cache", "admin_reply_cache", config.admin_reply_cache);
  r.Get(root, "lease_s", "lease_s", config.lease_s);
  r.Get(root, "require_security", "require_security", config.require_security);
  if (const YAML::Node limits = root["limits"]) {
    r.CheckKeys(limits, "limits",
                {"max_dim", "max_trajectories", "max_samples_per_trajectory", "max_total_samples",
                 "max_components", "min_samples", "max_rate"});
    dds::BatchLimits& l = config.limits;
    r.Get(limits, "max_dim", "limits.max_dim", l.max_dim);
    r.Get(limits, "max_trajectories", "limits.max_trajectories", l.max_trajectories);
    r.Get(limits, "max_samples_per_trajectory", "limits.max_samples_per_trajectory",
          l.max_samples_per_trajectory);
    r.Get(limits, "max_total_samples", "limits.max_total_samples", l.max_total_samples);
    r.Get(limits, "min_samples", "limits.min_samples", l.min_samples);
    r.Get(limits, "max_components", "limits.max_components", l.max_components);
    r.Get(limits, "max_rate", "limits.max_rate", l.max_rate);
  }
  if (const YAML::Node learning = root["learning"]) {
    r.CheckKeys(learning, "learning",
                {"variant", "seed", "subsample", "tau", "consolidate", "stability_margin",
                 "relative_stability_margin", "attractor_tolerance", "workers",
                 "max_batches_per_version", "max_bytes_per_version", "max_learn_s", "clustering"});
    LearningConfig& l = config.learning;
    if (learning["variant"]) {
      r.Get(learning, "variant", "learning.variant", text);
      try {
        l.variant = core::ParseStabilityVariant(text);
      } catch (const core::InvalidArgument&) {
        r.Fail(learning["variant"], "learning.variant = \"" + text + "\": must be o1 or o3");
      }
    }
    r.Get(learning, "seed", "learning.seed", l.seed);
    r.Get(learning, "subsample", "learning.subsample", l.subsample);
    r.Get(learning, "tau", "learning.tau", l.tau);
    r.Get(learning, "consolidate", "learning.consolidate", l.consolidate);
    if (const YAML::Node eps = learning["stability_margin"]) {
      if (eps.IsNull()) {
        l.stability_margin.reset();
      } else {
        double value = 0;
        r.Get(learning, "stability_margin", "learning.stability_margin", value);
        l.stability_margin = value;
      }
    }
    r.Get(learning, "relative_stability_margin", "learning.relative_stability_margin",
          l.relative_stability_margin);
    r.Get(learning, "attractor_tolerance", "learning.attractor_tolerance", l.attractor_tolerance);
    r.Get(learning, "workers", "learning.workers", l.workers);
    r.Get(learning, "max_batches_per_version", "learning.max_batches_per_version",
          l.max_batches_per_version);
    r.Get(learning, "max_bytes_per_version", "learning.max_bytes_per_version",
          l.max_bytes_per_version);
    r.Get(learning, "max_learn_s", "learning.max_learn_s", l.max_learn_s);
    if (const YAML::Node clustering = learning["clustering"]) {
      std::set<std::string> known;
      for (const auto& option : core::ClusteringOptionTable()) known.emplace(option.name);
      r.CheckKeys(clustering, "learning.clustering", known);
      for (const auto& entry : clustering) {
        const std::string key = entry.first.as<std::string>();
        if (!entry.second.IsScalar()) {
          r.Fail(entry.second, "learning.clustering." + key + ": must be a single value");
        }
        try {
          core::SetClusteringOption(l.clustering, key, entry.second.Scalar(),
                                    core::OptionSpelling{"learning.clustering.", false});
        } catch (const core::InvalidArgument& e) {
          r.Fail(entry.second, e.what());
        }
      }
    }
  }
}

void LoadConfigFile(const std::filesystem::path& path, DaemonConfig& config) {
  std::ifstream in(path);
  if (!in) throw DataError(path.string(), 0, 0, "cannot open the configuration file");
  std::stringstream buffer;
  buffer << in.rdbuf();
  ParseConfig(buffer.str(), path.string(), config);
}

}  // namespace attractor::server
