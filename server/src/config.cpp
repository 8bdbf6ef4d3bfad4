#include "attractor/server/config.hpp"

#include <unistd.h>
#include <yaml-cpp/yaml.h>

#include <array>
#include <cmath>
#include <fstream>
#include <map>
#include <set>
#include <sstream>
#include <type_traits>
#include <utility>

#include "attractor/model/error.hpp"
#include "attractor/model/format.hpp"
#include "attractor/model/names.hpp"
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

// Every key of the configuration, declared once: its YAML path and its field, in the order
// --print-config writes them. ToYaml and ParseConfig both follow it (the known keys of each
// mapping too); learning.clustering is the clustering options' own table
// (core::ClusteringOptionTable). Validate() holds the rules.
template <typename Config, typename Visit>
void ForEachKey(Config& c, Visit&& visit) {
  visit("data_dir", c.data_dir);
  visit("store_file", c.store_file);
  visit("store", c.store);
  visit("domain", c.domain);
  visit("daemon_id", c.daemon_id);
  visit("log_level", c.log_level);
  visit("status_period_s", c.status_period_s);
  visit("admin_reply_cache", c.admin_reply_cache);
  visit("lease_s", c.lease_s);
  visit("require_security", c.require_security);
  auto& l = c.limits;
  visit("limits.max_dim", l.max_dim);
  visit("limits.max_trajectories", l.max_trajectories);
  visit("limits.max_samples_per_trajectory", l.max_samples_per_trajectory);
  visit("limits.max_total_samples", l.max_total_samples);
  visit("limits.min_samples", l.min_samples);
  visit("limits.max_components", l.max_components);
  visit("limits.max_rate", l.max_rate);
  auto& g = c.learning;
  visit("learning.on_unlike_batch", g.on_unlike_batch);
  visit("learning.variant", g.variant);
  visit("learning.seed", g.seed);
  visit("learning.subsample", g.subsample);
  visit("learning.tau", g.tau);
  visit("learning.consolidate", g.consolidate);
  visit("learning.stability_margin", g.stability_margin);
  visit("learning.relative_stability_margin", g.relative_stability_margin);
  visit("learning.attractor_tolerance", g.attractor_tolerance);
  visit("learning.workers", g.workers);
  visit("learning.max_batches_per_version", g.max_batches_per_version);
  visit("learning.max_bytes_per_version", g.max_bytes_per_version);
  visit("learning.max_learn_s", g.max_learn_s);
  visit("learning.consolidation_every_updates", g.consolidation.every_updates);
  visit("learning.consolidation_max_k_ratio", g.consolidation.max_k_ratio);
  visit("learning.consolidation_max_e_dot_ratio", g.consolidation.max_e_dot_ratio);
  visit("learning.consolidation_min_updates", g.consolidation.min_updates);
  visit("learning.consolidation_max_samples", g.consolidation_max_samples);
  visit("learning.history_batches", g.history_batches);
  visit("learning.history_max_samples", g.history_max_samples);
  auto& r = c.retention;
  visit("retention.every_versions", r.every_versions);
  visit("retention.keep_versions", r.policy.keep_versions);
  visit("retention.hourly_hours", r.policy.hourly_hours);
  visit("retention.daily_days", r.policy.daily_days);
  visit("retention.keep_batches", r.policy.keep_batches);
  visit("retention.min_batch_age_s", r.policy.min_batch_age_s);
  visit("retention.reservoir_batches", r.policy.reservoir_batches);
}

// "limits.max_dim" -> ("limits", "max_dim"); "domain" -> ("", "domain").
std::pair<std::string, std::string> SplitKey(std::string_view path) {
  const auto dot = path.rfind('.');
  if (dot == std::string_view::npos) return {"", std::string(path)};
  return {std::string(path.substr(0, dot)), std::string(path.substr(dot + 1))};
}

// The known keys of each mapping ("" is the top level), from the table.
std::map<std::string, std::set<std::string>> KnownKeys() {
  std::map<std::string, std::set<std::string>> known;
  DaemonConfig c;
  ForEachKey(c, [&](std::string_view path, auto&) {
    auto [map, key] = SplitKey(path);
    known[map].insert(key);
    if (!map.empty()) known[""].insert(map);  // a mapping is a key of its parent
  });
  known["learning"].insert("clustering");
  for (const auto& option : core::ClusteringOptionTable()) {
    known["learning.clustering"].emplace(option.name);
  }
  return known;
}

}  // namespace

std::string_view ToString(UnlikeBatchPolicy policy) {
  switch (policy) {
    case UnlikeBatchPolicy::kHold:
      return "hold";
    case UnlikeBatchPolicy::kLearn:
      return "learn";
    case UnlikeBatchPolicy::kReject:
      return "reject";
  }
  return "unknown";
}

UnlikeBatchPolicy ParseUnlikeBatchPolicy(std::string_view text) {
  if (text == "hold") return UnlikeBatchPolicy::kHold;
  if (text == "learn") return UnlikeBatchPolicy::kLearn;
  if (text == "reject") return UnlikeBatchPolicy::kReject;
  throw core::InvalidArgument("learning.on_unlike_batch = \"" + std::string(text) +
                              "\": must be hold, learn or reject");
}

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
    l.consolidation.Validate();
  } catch (const core::InvalidArgument& e) {
    std::string what = e.what();
    static const std::pair<const char*, const char*> kFields[] = {
        {"FitOptions.subsample", "learning.subsample"},
        {"UpdateOptions.subsample", "learning.subsample"},
        {"UpdateOptions.tau", "learning.tau"},
        {"UpdateOptions.attractor_tolerance", "learning.attractor_tolerance"},
        {"OptimizeOptions.stability_margin", "learning.stability_margin"},
        {"OptimizeOptions.relative_stability_margin", "learning.relative_stability_margin"},
        {"ConsolidationPolicy.every_updates", "learning.consolidation_every_updates"},
        {"ConsolidationPolicy.max_k_ratio", "learning.consolidation_max_k_ratio"},
        {"ConsolidationPolicy.max_e_dot_ratio", "learning.consolidation_max_e_dot_ratio"},
        {"ConsolidationPolicy.min_updates", "learning.consolidation_min_updates"}};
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
  ATTRACTOR_THROW_UNLESS(
      l.history_batches >= 0 && l.history_batches <= 1000,
      "learning.history_batches = " + std::to_string(l.history_batches) + ": must be in [0, 1000]");
  ATTRACTOR_THROW_UNLESS(
      l.history_max_samples >= 1,
      "learning.history_max_samples = " + std::to_string(l.history_max_samples) + ": must be >= 1");
  ATTRACTOR_THROW_UNLESS(l.consolidation_max_samples >= 1,
                         "learning.consolidation_max_samples = " +
                             std::to_string(l.consolidation_max_samples) + ": must be >= 1");
  const auto in_range = [](std::int64_t value, std::int64_t min, std::int64_t max,
                           const char* field) {
    ATTRACTOR_THROW_UNLESS(value >= min && value <= max,
                           std::string(field) + " = " + std::to_string(value) + ": must be in [" +
                               std::to_string(min) + ", " + std::to_string(max) + "]");
  };
  const RetentionPolicy& r = retention.policy;
  constexpr std::int64_t kMillion = 1'000'000;
  in_range(retention.every_versions, 0, kMillion, "retention.every_versions");
  in_range(r.keep_versions, 1, kMillion, "retention.keep_versions");
  in_range(r.hourly_hours, 0, std::int64_t{24} * 3650, "retention.hourly_hours");
  in_range(r.daily_days, 0, 36500, "retention.daily_days");
  in_range(r.keep_batches, 1, kMillion, "retention.keep_batches");
  in_range(r.min_batch_age_s, 0, std::int64_t{3650} * 86400, "retention.min_batch_age_s");
  in_range(r.reservoir_batches, 0, kMillion, "retention.reservoir_batches");
  ATTRACTOR_THROW_UNLESS(l.max_bytes_per_version >= 1, "learning.max_bytes_per_version = " +
                                                           std::to_string(l.max_bytes_per_version) +
                                                           ": must be >= 1");
}

std::string DaemonConfig::ToYaml() const {
  YAML::Emitter out;
  out << YAML::BeginMap;
  std::string open;  // the mapping being written ("" = the top level)
  const auto enter = [&](const std::string& map) {
    if (map == open) return;
    if (!open.empty()) out << YAML::EndMap;
    if (!map.empty()) out << YAML::Key << map << YAML::Value << YAML::BeginMap;
    open = map;
  };
  const auto write = [&](const std::string& key, const auto& value) {
    using T = std::decay_t<decltype(value)>;
    out << YAML::Key << key << YAML::Value;
    if constexpr (std::is_same_v<T, std::filesystem::path>) {
      out << value.string();
    } else if constexpr (std::is_same_v<T, core::StabilityVariant> ||
                         std::is_same_v<T, UnlikeBatchPolicy>) {
      out << std::string(ToString(value));
    } else if constexpr (std::is_same_v<T, std::optional<double>>) {
      if (value) {
        out << *value;
      } else {
        out << YAML::Null;
      }
    } else {
      out << value;
    }
  };
  ForEachKey(*this, [&](std::string_view path, const auto& value) {
    const auto [map, key] = SplitKey(path);
    enter(map);
    if (path == "store") {
      // The store as it is used: a database without its password, or the file it resolves to.
      if (shared_store()) {
        write("store", store_label());
      } else {
        if (!store.empty()) write("store", store);
        write("store_path", store_path());
      }
      return;
    }
    write(key, value);
  });
  enter("learning");
  out << YAML::Key << "clustering" << YAML::Value << YAML::BeginMap;
  for (const auto& option : core::ClusteringOptionTable()) {
    out << YAML::Key << std::string(option.name) << YAML::Value
        << core::GetClusteringOption(learning.clustering, option.name);
  }
  out << YAML::EndMap;
  enter("");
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
  const YAML::Node& top = root;  // const: reading a key never adds it
  const std::map<std::string, std::set<std::string>> known = KnownKeys();
  r.CheckKeys(top, "", known.at(""));
  for (const char* map : {"limits", "learning", "retention"}) {
    if (const YAML::Node node = top[map]) r.CheckKeys(node, map, known.at(map));
  }
  ForEachKey(config, [&](std::string_view path, auto& field) {
    using T = std::decay_t<decltype(field)>;
    const auto [map, key] = SplitKey(path);
    const YAML::Node parent = map.empty() ? top : top[map];
    if (!parent || !parent[key]) return;
    const std::string name(path);
    if constexpr (std::is_same_v<T, std::filesystem::path>) {
      std::string text;
      r.Get(parent, key, name, text);
      field = text;
    } else if constexpr (std::is_same_v<T, core::StabilityVariant>) {
      std::string text;
      r.Get(parent, key, name, text);
      try {
        field = core::ParseStabilityVariant(text);
      } catch (const core::InvalidArgument&) {
        r.Fail(parent[key], name + " = \"" + text + "\": must be o1 or o3");
      }
    } else if constexpr (std::is_same_v<T, UnlikeBatchPolicy>) {
      std::string text;
      r.Get(parent, key, name, text);
      try {
        field = ParseUnlikeBatchPolicy(text);
      } catch (const core::InvalidArgument& e) {
        r.Fail(parent[key], e.what());
      }
    } else if constexpr (std::is_same_v<T, std::optional<double>>) {
      if (parent[key].IsNull()) {
        field.reset();
      } else {
        double value = 0;
        r.Get(parent, key, name, value);
        field = value;
      }
    } else {
      r.Get(parent, key, name, field);
    }
  });
  const YAML::Node learning = top["learning"];
  if (learning && learning["clustering"]) {
    const YAML::Node clustering = learning["clustering"];
    r.CheckKeys(clustering, "learning.clustering", known.at("learning.clustering"));
    for (const auto& entry : clustering) {
      const std::string key = entry.first.as<std::string>();
      if (!entry.second.IsScalar()) {
        r.Fail(entry.second, "learning.clustering." + key + ": must be a single value");
      }
      try {
        core::SetClusteringOption(config.learning.clustering, key, entry.second.Scalar(),
                                  core::OptionSpelling{"learning.clustering.", false});
      } catch (const core::InvalidArgument& e) {
        r.Fail(entry.second, e.what());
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
