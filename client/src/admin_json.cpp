#include "attractor/client/admin_json.hpp"

#include <algorithm>
#include <cstdint>
#include <utility>
#include <vector>

namespace attractor::client {
namespace {

using nlohmann::json;

const json& ArrayOf(const json& j, const char* key) {
  static const json kEmpty = json::array();
  if (!j.is_object()) return kEmpty;
  const auto it = j.find(key);
  return it != j.end() && it->is_array() ? *it : kEmpty;
}

// The fields of a version object as "path" -> value, nested objects flattened with dots
// (parameters.options.clustering.seed); arrays stay whole.
void Flatten(const json& j, const std::string& prefix,
             std::vector<std::pair<std::string, json>>* out) {
  if (!j.is_object()) return;
  for (auto it = j.begin(); it != j.end(); ++it) {
    const std::string path = prefix.empty() ? it.key() : prefix + "." + it.key();
    if (it->is_object()) {
      Flatten(*it, path, out);
    } else {
      out->emplace_back(path, *it);
    }
  }
}

// What `diff` compares: what a version is and how it scores, not where it is now (active,
// created_at) or what the daemon derived for display (the duplicated variant and e_dot).
bool Compared(const std::string& field) {
  return field == "K" || field == "stable" || field == "status" || field == "parent_version" ||
         field == "failure_reason" || field == "tags" || field == "note" || field == "dim" ||
         field == "attractor" || field == "n_points" || field == "batches_included" ||
         field == "lineage" || field == "lineage_thinned" || field == "review" ||
         field.rfind("parameters.", 0) == 0 || field.rfind("metrics.", 0) == 0;
}

}  // namespace

json RecordsWithSkill(const json& payload, const char* key, const std::string& skill) {
  json out = json::array();
  for (json record : ArrayOf(payload, key)) {
    if (record.is_object()) record["skill"] = skill;
    out.push_back(std::move(record));
  }
  return out;
}

json DiffVersions(const std::string& skill, const json& a, const json& b) {
  const json* docs[2] = {&a, &b};
  std::vector<std::pair<std::string, json>> fields[2];
  for (int i = 0; i < 2; ++i) Flatten(*docs[i], "", &fields[i]);
  // Every compared field of either version, in the first one's order, then the second's new ones.
  std::vector<std::string> names;
  for (const auto& side : fields) {
    for (const auto& [name, value] : side) {
      if (Compared(name) && std::find(names.begin(), names.end(), name) == names.end()) {
        names.push_back(name);
      }
    }
  }
  const auto value = [&fields](int i, const std::string& name) {
    for (const auto& [n, v] : fields[i]) {
      if (n == name) return v;
    }
    return json(nullptr);
  };
  json rows = json::array();
  int changed = 0;
  for (const std::string& name : names) {
    const json va = value(0, name);
    const json vb = value(1, name);
    const bool same = va == vb;
    if (!same) ++changed;
    rows.push_back(json{{"field", name}, {"a", va}, {"b", vb}, {"same", same}});
  }
  // The batches one version was learned from and the other was not.
  std::vector<std::int64_t> only[2];
  for (int i = 0; i < 2; ++i) {
    const json& mine = ArrayOf(*docs[i], "lineage");
    const json& theirs = ArrayOf(*docs[1 - i], "lineage");
    for (const json& id : mine) {
      if (id.is_number_integer() && std::find(theirs.begin(), theirs.end(), id) == theirs.end()) {
        only[i].push_back(id.get<std::int64_t>());
      }
    }
  }
  const auto version = [](const json& d) {
    return d.is_object() ? d.value("version", json(0)) : json(0);
  };
  return json{{"skill", skill},           {"a", version(a)},           {"b", version(b)},
              {"changed", changed},       {"fields", std::move(rows)}, {"batches_only_a", only[0]},
              {"batches_only_b", only[1]}};
}

}  // namespace attractor::client
