// attractord's configuration: defaults, the shipped file, overrides, and every rejection.
#include "attractor/server/config.hpp"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "attractor/learning/clustering_options.hpp"
#include "attractor/model/error.hpp"

namespace attractor::server {
namespace {

using ::testing::HasSubstr;

std::string ParseError(const std::string& yaml) {
  DaemonConfig c;
  try {
    ParseConfig(yaml, "test.yaml", c);
    c.Validate();
  } catch (const core::Error& e) {
    return e.what();
  }
  return "";
}

TEST(ConfigTest, ShippedFileEqualsTheDefaults) {
  DaemonConfig file;
  LoadConfigFile(ATTRACTOR_SOURCE_DIR "/deploy/attractord.yaml", file);
  file.Resolve();
  DaemonConfig defaults;
  defaults.Resolve();
  EXPECT_EQ(file.ToYaml(), defaults.ToYaml());
  EXPECT_NO_THROW(file.Validate());
}

TEST(ConfigTest, FileOverridesDefaults) {
  DaemonConfig c;
  ParseConfig(
      "domain: 42\nlearning:\n  variant: O3\n  seed: 9\n  stability_margin: 0.05\n"
      "limits:\n  max_dim: 3\n",
      "t.yaml", c);
  EXPECT_EQ(c.domain, 42);
  EXPECT_EQ(c.learning.variant, core::StabilityVariant::kO3);
  EXPECT_EQ(c.learning.seed, 9u);
  ASSERT_TRUE(c.learning.stability_margin.has_value());
  EXPECT_DOUBLE_EQ(*c.learning.stability_margin, 0.05);
  EXPECT_EQ(c.limits.max_dim, 3);
  EXPECT_EQ(c.store_path(), std::filesystem::path("attractor-data/attractor.db"));
  const core::FitOptions fit = c.MakeFitOptions();
  EXPECT_EQ(fit.optimize.variant, core::StabilityVariant::kO3);
  ASSERT_TRUE(fit.optimize.stability_margin.has_value());
  EXPECT_DOUBLE_EQ(*fit.optimize.stability_margin, 0.05);
  EXPECT_EQ(fit.clustering.seed, 9u);
  EXPECT_EQ(c.MakeUpdateOptions().clustering.seed, 9u);
  EXPECT_EQ(c.MakeFitOptions(core::StabilityVariant::kO1).optimize.variant,
            core::StabilityVariant::kO1);
}

TEST(ConfigTest, ConsolidationPolicyIsConfiguredAndItsRulesNameTheKeys) {
  DaemonConfig c;
  ParseConfig(
      "learning:\n  consolidation_every_updates: 10\n  consolidation_max_k_ratio: 0\n"
      "  consolidation_max_e_dot_ratio: 2.5\n  consolidation_max_samples: 1000\n",
      "t.yaml", c);
  EXPECT_NO_THROW(c.Validate());
  EXPECT_EQ(c.learning.consolidation.every_updates, 10);
  EXPECT_EQ(c.learning.consolidation.max_k_ratio, 0.0);
  EXPECT_EQ(c.learning.consolidation.max_e_dot_ratio, 2.5);
  EXPECT_EQ(c.learning.consolidation_max_samples, 1000);
  EXPECT_THAT(c.ToYaml(), HasSubstr("consolidation_every_updates: 10"));
  EXPECT_THAT(ParseError("learning:\n  consolidation_every_updates: -2\n"),
              HasSubstr("learning.consolidation_every_updates = -2: must be >= 0"));
  EXPECT_THAT(ParseError("learning:\n  consolidation_max_k_ratio: 0.5\n"),
              HasSubstr("learning.consolidation_max_k_ratio = 0.5: must be 0 or > 1"));
  EXPECT_THAT(ParseError("learning:\n  consolidation_max_e_dot_ratio: 1\n"),
              HasSubstr("learning.consolidation_max_e_dot_ratio = 1: must be 0 or > 1"));
  EXPECT_THAT(ParseError("learning:\n  consolidation_max_samples: 0\n"),
              HasSubstr("learning.consolidation_max_samples = 0: must be >= 1"));
  EXPECT_THAT(ParseError("learning:\n  consolidation_every: 3\n"),
              HasSubstr("consolidation_every"));
  EXPECT_THAT(ParseError("learning:\n  history_batches: 1001\n"),
              HasSubstr("learning.history_batches = 1001: must be in [0, 1000]"));
  EXPECT_THAT(ParseError("learning:\n  history_max_samples: 0\n"),
              HasSubstr("learning.history_max_samples = 0: must be >= 1"));
}

TEST(ConfigTest, RetentionPolicyIsConfiguredAndItsRulesNameTheKeys) {
  DaemonConfig c;
  EXPECT_EQ(c.retention.every_versions, 50);
  EXPECT_EQ(c.retention.policy.keep_versions, 100);
  EXPECT_EQ(c.retention.policy.reservoir_batches, 1000);
  ParseConfig(
      "retention:\n  every_versions: 0\n  keep_versions: 7\n  hourly_hours: 1\n"
      "  daily_days: 2\n  keep_batches: 3\n  min_batch_age_s: 4\n  reservoir_batches: 5\n",
      "t.yaml", c);
  EXPECT_NO_THROW(c.Validate());
  EXPECT_EQ(c.retention.every_versions, 0);
  EXPECT_EQ(c.retention.policy.keep_versions, 7);
  EXPECT_EQ(c.retention.policy.hourly_hours, 1);
  EXPECT_EQ(c.retention.policy.daily_days, 2);
  EXPECT_EQ(c.retention.policy.keep_batches, 3);
  EXPECT_EQ(c.retention.policy.min_batch_age_s, 4);
  EXPECT_EQ(c.retention.policy.reservoir_batches, 5);
  EXPECT_THAT(c.ToYaml(), HasSubstr("reservoir_batches: 5"));
  EXPECT_THAT(ParseError("retention:\n  keep_versions: 0\n"),
              HasSubstr("retention.keep_versions = 0: must be in [1, 1000000]"));
  EXPECT_THAT(ParseError("retention:\n  keep_batches: 0\n"),
              HasSubstr("retention.keep_batches = 0: must be in [1, 1000000]"));
  EXPECT_THAT(ParseError("retention:\n  every_versions: -1\n"),
              HasSubstr("retention.every_versions = -1: must be in [0, 1000000]"));
  EXPECT_THAT(ParseError("retention:\n  min_batch_age_s: -3\n"),
              HasSubstr("retention.min_batch_age_s = -3"));
  EXPECT_THAT(ParseError("retention:\n  keep: 3\n"), HasSubstr("keep"));
}

TEST(ConfigTest, ClusteringSectionTakesTheCommandLinesOptions) {
  DaemonConfig c;
  ParseConfig(
      "learning:\n  consolidate: false\n  clustering:\n    relative_spacing: 0.02\n"
      "    max_points: 900\n    rule: reference\n    similarity: dense\n    sweeps: 20\n"
      "    neighbors: 12\n    long_range_links: 5\n    alpha: 1.5\n",
      "test.yaml", c);
  EXPECT_NO_THROW(c.Validate());
  const core::FitOptions fit = c.MakeFitOptions();
  EXPECT_EQ(fit.clustering.budget.relative_spacing, 0.02);
  EXPECT_EQ(fit.clustering.budget.max_points, 900);
  EXPECT_EQ(fit.clustering.pcgmm.similarity.rule, core::LengthScaleRule::kReference);
  EXPECT_FALSE(fit.clustering.pcgmm.sparse);
  EXPECT_EQ(fit.clustering.pcgmm.sweeps, 20);
  EXPECT_EQ(fit.clustering.pcgmm.similarity.max_neighbors, 12);
  EXPECT_EQ(fit.clustering.pcgmm.similarity.long_range_links, 5);
  EXPECT_EQ(fit.clustering.pcgmm.alpha, 1.5);
  const core::UpdateOptions update = c.MakeUpdateOptions();
  EXPECT_FALSE(update.consolidate);
  EXPECT_EQ(update.clustering.budget.relative_spacing, 0.02);
  EXPECT_EQ(update.clustering.pcgmm.sweeps, 20);
  // The effective configuration lists every clustering option.
  const std::string yaml = c.ToYaml();
  for (const auto& option : core::ClusteringOptionTable()) {
    EXPECT_THAT(yaml, HasSubstr(std::string(option.name) + ":")) << option.name;
  }
}

TEST(ConfigTest, ClusteringRejectionsUseTheKeysName) {
  EXPECT_THAT(ParseError("learning:\n  clustering:\n    relative_spacing: 0.7\n"),
              HasSubstr("learning.clustering.relative_spacing = 0.7: must be in [0, 0.5]"));
  EXPECT_THAT(ParseError("learning:\n  clustering:\n    relative_spacing: lots\n"),
              HasSubstr("test.yaml:3:23: learning.clustering.relative_spacing = \"lots\": must be "
                        "a number"));
  EXPECT_THAT(ParseError("learning:\n  clustering:\n    neighbors: -1\n"),
              HasSubstr("learning.clustering.neighbors = -1: must be >= 0"));
  EXPECT_THAT(ParseError("learning:\n  clustering:\n    max_points: 1\n"),
              HasSubstr("learning.clustering.max_points = 1: must be >= 2"));
  EXPECT_THAT(ParseError("learning:\n  clustering:\n    rule: mine\n"),
              HasSubstr("learning.clustering.rule = \"mine\": must be paper or reference"));
  EXPECT_THAT(ParseError("learning:\n  clustering:\n    method: em\n"),
              HasSubstr("learning.clustering.method = em: must be pcgmm"));
  EXPECT_THAT(ParseError("learning:\n  clustering:\n    spacng: 1\n"),
              HasSubstr("unknown key \"learning.clustering.spacng\""));
  EXPECT_THAT(ParseError("learning:\n  clustering:\n    sweeps: [1]\n"),
              HasSubstr("learning.clustering.sweeps: must be a single value"));
}

TEST(ConfigTest, EmptyFileKeepsDefaults) {
  DaemonConfig c;
  ParseConfig("", "empty.yaml", c);
  EXPECT_EQ(c.domain, 0);
  EXPECT_EQ(c.learning.workers, 1);
}

// A file with some sections only: the others keep their defaults (a file without a learning
// section once had its absent clustering section taken for a malformed one).
TEST(ConfigTest, AFileWithSomeSectionsKeepsTheOthers) {
  DaemonConfig c;
  ParseConfig("limits:\n  max_trajectories: 4\n", "test.yaml", c);
  EXPECT_EQ(c.limits.max_trajectories, 4);
  EXPECT_EQ(c.learning.clustering.budget.max_points,
            DaemonConfig().learning.clustering.budget.max_points);
  DaemonConfig d;
  ParseConfig("learning:\n  tau: 0.5\n", "test.yaml", d);
  EXPECT_EQ(d.learning.tau, 0.5);
  DaemonConfig e;
  ParseConfig("domain: 3\n", "test.yaml", e);
  EXPECT_EQ(e.domain, 3);
}

TEST(ConfigTest, RejectionsNameTheFieldValueAndRule) {
  EXPECT_THAT(ParseError("domian: 3\n"), HasSubstr("test.yaml:1:1: unknown key \"domian\""));
  EXPECT_THAT(ParseError("learning:\n  sed: 3\n"), HasSubstr("unknown key \"learning.sed\""));
  EXPECT_THAT(ParseError("domain: x\n"), HasSubstr("domain = \"x\": must be an integer"));
  EXPECT_THAT(ParseError("domain: 233\n"), HasSubstr("domain = 233: must be in [0, 232]"));
  EXPECT_THAT(ParseError("log_level: loud\n"), HasSubstr("log_level = \"loud\": must be one of"));
  EXPECT_THAT(ParseError("status_period_s: 0\n"), HasSubstr("status_period_s = 0: must be in"));
  EXPECT_THAT(ParseError("admin_reply_cache: 0\n"), HasSubstr("admin_reply_cache = 0"));
  EXPECT_THAT(ParseError("daemon_id: \"a b\"\n"), HasSubstr("daemon_id = \"a b\""));
  EXPECT_THAT(ParseError("limits:\n  max_dim: 0\n"), HasSubstr("limits.max_dim = 0: must be >= 1"));
  EXPECT_THAT(ParseError("limits:\n  min_samples: 1\n"), HasSubstr("limits.min_samples = 1"));
  EXPECT_THAT(ParseError("limits:\n  max_trajectories: -1\n"),
              HasSubstr("limits.max_trajectories = -1"));
  EXPECT_THAT(ParseError("limits: 3\n"), HasSubstr("limits: must be a mapping"));
  EXPECT_THAT(ParseError("learning:\n  variant: o2\n"),
              HasSubstr("learning.variant = o2: must be o1 or o3"));
  EXPECT_THAT(ParseError("learning:\n  variant: best\n"),
              HasSubstr("learning.variant = \"best\": must be o1 or o3"));
  EXPECT_THAT(ParseError("learning:\n  subsample: 0\n"), HasSubstr("learning.subsample = 0"));
  EXPECT_THAT(ParseError("learning:\n  tau: -1\n"),
              HasSubstr("learning.tau = -1: must be finite and > 0"));
  EXPECT_THAT(ParseError("learning:\n  stability_margin: 0\n"),
              HasSubstr("learning.stability_margin = 0: must be > 0"));
  EXPECT_THAT(ParseError("learning:\n  attractor_tolerance: 2\n"),
              HasSubstr("learning.attractor_tolerance = 2: must be in (0, 1]"));
  EXPECT_THAT(ParseError("learning:\n  workers: 0\n"), HasSubstr("learning.workers = 0"));
  EXPECT_THAT(ParseError("learning:\n  relative_stability_margin: -2\n"),
              HasSubstr("learning.relative_stability_margin = -2: must be > 0"));
  EXPECT_THAT(ParseError("learning: [1, 2\n"), HasSubstr("test.yaml:"));
  EXPECT_THAT(ParseError("learning:\n  consolidate: maybe\n"),
              HasSubstr("learning.consolidate = \"maybe\": must be true or false"));
  DaemonConfig c;
  EXPECT_THROW(LoadConfigFile("/nonexistent/attractord.yaml", c), core::DataError);
}

}  // namespace
}  // namespace attractor::server
