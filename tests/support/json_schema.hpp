#pragma once
// Checks the programs' JSON output against the repository's JSON Schemas (schema/*.schema.json)
// with tests/support/validate_json.py (python3-jsonschema, draft 7): each document against the
// definition named for it in schema/attractor-cli.v1.schema.json (or another schema file of the
// folder, e.g. attractor-bench.v1.schema.json), and, so that the check can
// fail, each document once more without a property its definition requires, which must be
// caught on its own line.
#include <gtest/gtest.h>

#include <fstream>
#include <map>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "process.hpp"

namespace attractor::testing {

class SchemaCheck {
 public:
  /// Files go to `dir` (the test's own folder); `schema` is a file of schema/.
  explicit SchemaCheck(std::string dir, const std::string& schema = "attractor-cli.v1.schema.json")
      : dir_(std::move(dir)),
        schema_path_(std::string(ATTRACTOR_SOURCE_DIR) + "/schema/" + schema) {
    std::ifstream in(schema_path_);
    schema_ = nlohmann::json::parse(in);
  }

  static std::string ValidatorPath() {
    return std::string(ATTRACTOR_SOURCE_DIR) + "/tests/support/validate_json.py";
  }

  /// `doc` (what a program printed) must follow definitions/`definition`; `what` names it in
  /// failure messages (e.g. the command line).
  void Add(const std::string& definition, const nlohmann::json& doc, const std::string& what) {
    ASSERT_TRUE(schema_["definitions"].contains(definition)) << definition;
    ASSERT_TRUE(doc.is_object() || doc.is_array()) << what << ": " << doc.dump();
    docs_[definition].push_back({doc, what});
  }

  /// Validates everything added; one validator run per definition and kind.
  void Run() {
    for (const auto& [definition, entries] : docs_) {
      const std::string key = RequiredKey(definition);
      const std::string valid = dir_ + "/schema-" + definition + ".jsonl";
      const std::string broken = dir_ + "/schema-" + definition + "-broken.jsonl";
      {
        std::ofstream ok(valid);
        std::ofstream bad(broken);
        for (const auto& [doc, what] : entries) {
          ok << doc.dump() << "\n";
          bad << Mutant(doc, key).dump() << "\n";
        }
      }
      std::string shown;
      for (const auto& [doc, what] : entries) shown += "\n  " + what;
      const auto [rc, log] = Validate(definition, valid);
      EXPECT_EQ(rc, 0) << definition << ":" << shown << "\n" << log;
      const auto [brc, blog] = Validate(definition, broken);
      const std::string change = key.empty() ? "with a value of the wrong type" : "without " + key;
      EXPECT_EQ(brc, 1) << definition << " " << change << ":" << shown << "\n" << blog;
      for (size_t line = 1; line <= entries.size(); ++line) {
        EXPECT_NE(blog.find(broken + ":" + std::to_string(line) + ":"), std::string::npos)
            << definition << " " << change << ", line " << line << " not caught:\n"
            << blog;
      }
    }
  }

 private:
  // A property the definition requires: its first (of its items' for an array); "skill" for
  // those made of other schemas (the version record, export, the controller's result), which all
  // require it; "" for a table keyed by names (its rows are then broken instead).
  std::string RequiredKey(const std::string& definition) const {
    nlohmann::json d = schema_["definitions"][definition];
    if (d.value("type", "") == "array" && d.contains("items")) d = d["items"];
    if (d.contains("required") && !d["required"].empty()) return d["required"][0];
    if (d.contains("propertyNames")) return "";
    return "skill";
  }

  // The document without `key` (in each element, for an array); with no key, its first number or
  // boolean (depth first) made a string.
  static nlohmann::json Mutant(nlohmann::json doc, const std::string& key) {
    if (key.empty()) {
      BreakFirstLeaf(doc);
    } else if (doc.is_array()) {
      for (nlohmann::json& e : doc) e.erase(key);
    } else {
      doc.erase(key);
    }
    return doc;
  }
  static bool BreakFirstLeaf(nlohmann::json& j) {
    if (j.is_number() || j.is_boolean()) {
      j = "not a number";
      return true;
    }
    if (j.is_object() || j.is_array()) {
      for (auto& e : j) {
        if (BreakFirstLeaf(e)) return true;
      }
    }
    return false;
  }

  std::pair<int, std::string> Validate(const std::string& definition, const std::string& file) {
    return RunProgram("/usr/bin/python3", {ValidatorPath(), schema_path_ + "#" + definition, file},
                      dir_ + "/schema-validate.log");
  }

  std::string dir_;
  std::string schema_path_;
  nlohmann::json schema_;
  std::map<std::string, std::vector<std::pair<nlohmann::json, std::string>>> docs_;
};

}  // namespace attractor::testing
