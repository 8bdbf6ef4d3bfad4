// The clustering options by their user-facing names (clustering_options.hpp).
#include "attractor/learning/clustering_options.hpp"

#include <array>
#include <charconv>
#include <functional>
#include <sstream>

#include "attractor/model/error.hpp"

namespace attractor::core {
namespace {

struct Entry {
  ClusteringOptionInfo info;
  /// The field names that ClusteringOptions::Validate uses for this option.
  std::vector<std::string_view> fields;
  std::function<void(ClusteringOptions&, std::string_view, const std::string&)> set;
  std::function<std::string(const ClusteringOptions&)> get;
};

// The shortest text that reads back as the same double.
std::string Text(double value) {
  std::array<char, 64> buffer{};
  const auto [end, ec] = std::to_chars(buffer.data(), buffer.data() + buffer.size(), value);
  return ec == std::errc() ? std::string(buffer.data(), end) : std::to_string(value);
}

[[noreturn]] void BadValue(const std::string& what, std::string_view value, const char* rule) {
  throw InvalidArgument(what + " = \"" + std::string(value) + "\": must be " + rule);
}

double ParseDouble(std::string_view text, const std::string& what) {
  double value = 0.0;
  const auto [end, ec] = std::from_chars(text.data(), text.data() + text.size(), value);
  if (ec != std::errc() || end != text.data() + text.size()) BadValue(what, text, "a number");
  return value;
}

int ParseInt(std::string_view text, const std::string& what) {
  int value = 0;
  const auto [end, ec] = std::from_chars(text.data(), text.data() + text.size(), value);
  if (ec != std::errc() || end != text.data() + text.size()) BadValue(what, text, "an integer");
  return value;
}

const std::vector<Entry>& Entries() {
  static const std::vector<Entry> entries = [] {
    std::vector<Entry> e;
    e.push_back({{"method", "clustering method: pcgmm (default), em (EM + BIC) or crp"},
                 {},
                 [](ClusteringOptions& o, std::string_view v, const std::string& what) {
                   if (v == "pcgmm" || v == "em" || v == "crp") {
                     o.method = ParseClusterMethod(v);
                   } else {
                     BadValue(what, v, "one of pcgmm, em, crp");
                   }
                 },
                 [](const ClusteringOptions& o) { return std::string(ToString(o.method)); }});
    e.push_back({{"relative_spacing",
                  "data budget: keep samples this fraction of the data's bounding-box diagonal "
                  "apart (default 0.015; 0 = every sample)"},
                 {"DataBudgetOptions.relative_spacing"},
                 [](ClusteringOptions& o, std::string_view v, const std::string& what) {
                   o.budget.relative_spacing = ParseDouble(v, what);
                 },
                 [](const ClusteringOptions& o) { return Text(o.budget.relative_spacing); }});
    e.push_back({{"spacing",
                  "data budget: the spacing in position units, overriding relative_spacing "
                  "(default 0 = relative)"},
                 {"DataBudgetOptions.spacing"},
                 [](ClusteringOptions& o, std::string_view v, const std::string& what) {
                   o.budget.spacing = ParseDouble(v, what);
                 },
                 [](const ClusteringOptions& o) { return Text(o.budget.spacing); }});
    e.push_back({{"max_points",
                  "data budget: at most this many points are clustered; the spacing widens to "
                  "fit (default 4000)"},
                 {"DataBudgetOptions.max_points"},
                 [](ClusteringOptions& o, std::string_view v, const std::string& what) {
                   o.budget.max_points = ParseInt(v, what);
                 },
                 [](const ClusteringOptions& o) { return std::to_string(o.budget.max_points); }});
    e.push_back({{"sweeps", "Gibbs sweeps of the PC-GMM and CRP samplers (default 50)"},
                 {"PcgmmOptions.sweeps", "CrpOptions.sweeps"},
                 [](ClusteringOptions& o, std::string_view v, const std::string& what) {
                   o.pcgmm.sweeps = ParseInt(v, what);
                   o.crp.sweeps = o.pcgmm.sweeps;
                 },
                 [](const ClusteringOptions& o) { return std::to_string(o.pcgmm.sweeps); }});
    e.push_back({{"alpha", "PC-GMM concentration: the weight of a self-link (default 2)"},
                 {"PcgmmOptions.alpha"},
                 [](ClusteringOptions& o, std::string_view v, const std::string& what) {
                   o.pcgmm.alpha = ParseDouble(v, what);
                 },
                 [](const ClusteringOptions& o) { return Text(o.pcgmm.alpha); }});
    e.push_back({{"rule",
                  "length-scale rule of the xi-similarity: paper (default) or reference (the "
                  "public MATLAB code's)"},
                 {},
                 [](ClusteringOptions& o, std::string_view v, const std::string& what) {
                   if (v == "paper") {
                     o.pcgmm.similarity.rule = LengthScaleRule::kPaper;
                   } else if (v == "reference") {
                     o.pcgmm.similarity.rule = LengthScaleRule::kReference;
                   } else {
                     BadValue(what, v, "paper or reference");
                   }
                 },
                 [](const ClusteringOptions& o) {
                   return std::string(
                       o.pcgmm.similarity.rule == LengthScaleRule::kPaper ? "paper" : "reference");
                 }});
    e.push_back({{"sensitivity", "multiplies the data-driven length scale l (default 2)"},
                 {"SimilarityOptions.sensitivity"},
                 [](ClusteringOptions& o, std::string_view v, const std::string& what) {
                   o.pcgmm.similarity.sensitivity = ParseDouble(v, what);
                 },
                 [](const ClusteringOptions& o) { return Text(o.pcgmm.similarity.sensitivity); }});
    e.push_back({{"similarity",
                  "sparse (default: neighbours and long-range links, memory linear in N) or "
                  "dense (the exact N x N reference)"},
                 {},
                 [](ClusteringOptions& o, std::string_view v, const std::string& what) {
                   if (v == "sparse") {
                     o.pcgmm.sparse = true;
                   } else if (v == "dense") {
                     o.pcgmm.sparse = false;
                   } else {
                     BadValue(what, v, "sparse or dense");
                   }
                 },
                 [](const ClusteringOptions& o) {
                   return std::string(o.pcgmm.sparse ? "sparse" : "dense");
                 }});
    e.push_back({{"neighbors",
                  "sparse similarity: the most similar neighbours kept per point (default 30; "
                  "0 = all within the cutoff)"},
                 {"SimilarityOptions.max_neighbors"},
                 [](ClusteringOptions& o, std::string_view v, const std::string& what) {
                   o.pcgmm.similarity.max_neighbors = ParseInt(v, what);
                 },
                 [](const ClusteringOptions& o) {
                   return std::to_string(o.pcgmm.similarity.max_neighbors);
                 }});
    e.push_back({{"long_range_links",
                  "sparse similarity: random far links per point that keep the dense kernel's "
                  "long-range mass (default 60; 0 = none)"},
                 {"SimilarityOptions.long_range_links"},
                 [](ClusteringOptions& o, std::string_view v, const std::string& what) {
                   o.pcgmm.similarity.long_range_links = ParseInt(v, what);
                 },
                 [](const ClusteringOptions& o) {
                   return std::to_string(o.pcgmm.similarity.long_range_links);
                 }});
    e.push_back({{"min_cluster_size",
                  "smaller clusters are dropped and their points reassigned (default 3)"},
                 {"FinalizeOptions.min_cluster_size"},
                 [](ClusteringOptions& o, std::string_view v, const std::string& what) {
                   o.pcgmm.finalize.min_cluster_size = ParseInt(v, what);
                   o.crp.finalize.min_cluster_size = o.pcgmm.finalize.min_cluster_size;
                 },
                 [](const ClusteringOptions& o) {
                   return std::to_string(o.pcgmm.finalize.min_cluster_size);
                 }});
    e.push_back({{"k_max", "EM: the largest K of the BIC search (default 15)"},
                 {"EmOptions.k_max"},
                 [](ClusteringOptions& o, std::string_view v, const std::string& what) {
                   o.em.k_max = ParseInt(v, what);
                 },
                 [](const ClusteringOptions& o) { return std::to_string(o.em.k_max); }});
    return e;
  }();
  return entries;
}

const Entry& Find(std::string_view name, const OptionSpelling& spelling) {
  for (const Entry& e : Entries()) {
    if (e.info.name == name) return e;
  }
  std::string known;
  for (const Entry& e : Entries()) known += (known.empty() ? "" : ", ") + std::string(e.info.name);
  throw InvalidArgument(spelling.Spell(name) + ": unknown clustering option (known: " + known +
                        ")");
}

}  // namespace

const std::vector<ClusteringOptionInfo>& ClusteringOptionTable() {
  static const std::vector<ClusteringOptionInfo> table = [] {
    std::vector<ClusteringOptionInfo> t;
    for (const Entry& e : Entries()) t.push_back(e.info);
    return t;
  }();
  return table;
}

std::string OptionSpelling::Spell(std::string_view name) const {
  return flag ? ClusteringOptionFlag(name) : prefix + std::string(name);
}

std::string ClusteringOptionFlag(std::string_view name) {
  std::string out = "--" + std::string(name);
  for (char& c : out) {
    if (c == '_') c = '-';
  }
  return out;
}

void SetClusteringOption(ClusteringOptions& options, std::string_view name, std::string_view value,
                         const OptionSpelling& spelling) {
  const Entry& e = Find(name, spelling);
  e.set(options, value, spelling.Spell(name));
}

std::string GetClusteringOption(const ClusteringOptions& options, std::string_view name) {
  return Find(name, OptionSpelling{}).get(options);
}

void ValidateClusteringOptions(const ClusteringOptions& options, const OptionSpelling& spelling) {
  try {
    options.Validate();
  } catch (const InvalidArgument& error) {
    const std::string what = error.what();
    for (const Entry& e : Entries()) {
      for (std::string_view field : e.fields) {
        if (what.rfind(field, 0) == 0 && what.size() > field.size() && what[field.size()] == ' ') {
          throw InvalidArgument(spelling.Spell(e.info.name) + what.substr(field.size()));
        }
      }
    }
    throw;
  }
}

}  // namespace attractor::core
