#pragma once
/// @file clustering_options.hpp
/// The clustering options (ClusteringOptions) by the names users write, in one table, so that
/// every entry point takes the same options with the same names, defaults and messages:
///  - attractorctl cluster / fit / update: `--relative-spacing 0.015` (the name, '_' as '-');
///  - attractord's configuration: `learning.clustering.relative_spacing: 0.015`.
/// A rejected value is reported as "<prefix><name> = <value>: <rule>", e.g.
/// "--relative-spacing = 0.7: must be in [0, 0.5] ..." on the command line and
/// "learning.clustering.relative_spacing = 0.7: must be in [0, 0.5] ..." in the configuration.

#include <string>
#include <string_view>
#include <vector>

#include "attractor/learning/clustering.hpp"

namespace attractor::core {

/// One user-facing clustering option.
struct ClusteringOptionInfo {
  std::string_view name;  ///< e.g. "relative_spacing"
  std::string_view help;  ///< one line, with the default's meaning
};

/// Every option, in the order they are documented: method, the data budget (relative_spacing,
/// spacing, max_points), the PC-GMM sampler (sweeps, alpha, rule, sensitivity, similarity,
/// neighbors, long_range_links, min_cluster_size) and EM's k_max. The seed is not here: every
/// entry point already has one (`--seed`, `learning.seed`).
const std::vector<ClusteringOptionInfo>& ClusteringOptionTable();

/// How messages spell an option: a configuration key under a prefix ("learning.clustering."
/// + name) or a command-line flag ("--" + name with '_' written '-').
struct OptionSpelling {
  std::string prefix;  ///< Before the key; unused for flags.
  bool flag = false;
  std::string Spell(std::string_view name) const;
};

/// The flag of an option: "--" + name with '_' written '-' ("--relative-spacing").
std::string ClusteringOptionFlag(std::string_view name);

/// Sets option `name` from its text (numbers in C locale, the enum names).
/// The value is only parsed here; ValidateClusteringOptions checks the rules.
/// @throws InvalidArgument "<option> = \"<value>\": must be ..." for an unknown name or text
/// that is not of the option's type.
void SetClusteringOption(ClusteringOptions& options, std::string_view name, std::string_view value,
                         const OptionSpelling& spelling);

/// The option's current value as text (as SetClusteringOption reads it).
/// @throws InvalidArgument for an unknown name.
std::string GetClusteringOption(const ClusteringOptions& options, std::string_view name);

/// ClusteringOptions::Validate, with the failing field named as the user wrote it:
/// "<option> = <value>: <rule>". @throws InvalidArgument.
void ValidateClusteringOptions(const ClusteringOptions& options, const OptionSpelling& spelling);

}  // namespace attractor::core
