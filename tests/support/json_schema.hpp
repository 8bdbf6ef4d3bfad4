#pragma once
// Checks the programs' JSON output against the repository's JSON Schemas (schema/*.schema.json)
// with tests/support/validate_json.py (python3-jsonschema, draft 7): each document against the
// definition named for it in schema/attractor-cli.v1.schema.json, and, so that the check can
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
  /// Files go to `dir` (the test's own folder).
  explicit SchemaCheck(std::string dir) : dir_(std::move(dir)) {
    std::ifstream in(SchemaPath());
    schema_ = nlohmann::json::parse(in);
  }

  static std::string SchemaPath() {
    return std::string(ATTRACTOR_SOURCE_DIR) + "/schema/attractor-cli.v1.schema.json";
  }
  static std::string ValidatorPath() {
    return std::string(ATTRACTOR_SOURCE_DIR) + "/tests/support/validate_json.py";
  }

  /// `doc` (what a program printed) must follow definitions/`definition`; `what` names it in
  /// failure messages (e.g. the command line).
  void Add(const std::string& definition, const nlohmann::json& doc, const std::string& what) {
    ASSERT_TRUE(schema_["definitions"].contains(definition)) << definition;
    ASSERT_TRUE(doc.is_object()) << what << ": " << doc.dump();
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
          nlohmann::json mutant = doc;
          mutant.erase(key);
          bad << mutant.dump() << "\n";
        }
      }
      std::string shown;
      for (const auto& [doc, what] : entries) shown += "\n  " + what;
      const auto [rc, log] = Validate(definition, valid);
      EXPECT_EQ(rc, 0) << definition << ":" << shown << "\n" << log;
      const auto [brc, blog] = Validate(definition, broken);
      EXPECT_EQ(brc, 1) << definition << " without " << key << ":" << shown << "\n" << blog;
      for (size_t line = 1; line <= entries.size(); ++line) {
        EXPECT_NE(blog.find(broken + ":" + std::to_string(line) + ":"), std::string::npos)
            << definition << " without " << key << ", line " << line << " not caught:\n"
            << blog;
      }
    }
  }

 private:
  // A property the definition requires: its first; "skill" for those made of other schemas
  // (the version record, export, the controller's result), which all require it.
  std::string RequiredKey(const std::string& definition) const {
    const nlohmann::json& d = schema_["definitions"][definition];
    if (d.contains("required") && !d["required"].empty()) return d["required"][0];
    return "skill";
  }

  std::pair<int, std::string> Validate(const std::string& definition, const std::string& file) {
    return RunProgram("/usr/bin/python3", {ValidatorPath(), SchemaPath() + "#" + definition, file},
                      dir_ + "/schema-validate.log");
  }

  std::string dir_;
  nlohmann::json schema_;
  std::map<std::string, std::vector<std::pair<nlohmann::json, std::string>>> docs_;
};

}  // namespace attractor::testing
