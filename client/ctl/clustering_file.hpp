#pragma once
// The clustering file of `attractorctl cluster --out CLUSTERING.json`, read by `plot --clustering`:
// one JSON object with the mixture and every point with its component label.
//
//   {"format": "attractor-clustering", "format_version": 2, "method": "pcgmm", "seed": 1,
//    "K": 5, "M": 2, "n_points": 7000, "n_points_clustered": 717, "spacing": 1.05,
//    "budget_capped": false, "options": {"relative_spacing": "0.015", ...},
//    "source": {"data": "CShape.csv", "demos": "0-3", "subsample": 1},
//    "mixture": {"components": [{"prior": 0.2, "mean": {"data": [x, y]},
//                                "covariance": {"rows": 2, "cols": 2, "data": [...]}}, ...]},
//    "points": {"demo": [...], "sample": [...], "position": [[x, y], ...],
//               "velocity": [[vx, vy], ...], "label": [...], "clustered": [true, ...]}}
//
// Positions are the data's own units; "clustered" marks the points the data budget kept (the
// mixture is theirs); every point's label indexes the mixture. The mixture has the model file's
// form (schema/attractor-model.v1.schema.json); format 1 (this program reads it too) had
// "priors", "means" and "covariances" as lists of rows instead. The JSON Schema of the file is
// `clustering_file` in schema/attractor-cli.v1.schema.json.
#include <string>
#include <vector>

#include "attractor/learning/clustering.hpp"
#include "attractor/model/demonstrations.hpp"
#include "attractor/model/mixture.hpp"
#include "common.hpp"

namespace attractor::ctl {

inline constexpr int kClusteringFormatVersion = 2;

struct ClusteringFile {
  core::PointSet points;
  std::vector<int> labels;      ///< per point, in [0, K)
  std::vector<bool> clustered;  ///< per point
  core::Mixture mixture;
  std::string method;
  std::uint64_t seed = 0;
  std::string source;  ///< the data file, for titles
};

/// The file's JSON for a Cluster() result on `points`.
nlohmann::json ClusteringJson(const core::PointSet& points, const core::ClusterResult& result,
                              const core::ClusteringOptions& options, const DataArgs& source);

/// Writes it via a temporary file renamed into place. @throws core::Error when writing fails.
void WriteClusteringFile(const std::string& path, const nlohmann::json& json);

/// Reads and checks a clustering file. @throws core::DataError(path, 0, 0, what) naming the
/// field and the rule (format, version, sizes, labels in range, finite values, a valid mixture).
ClusteringFile ReadClusteringFile(const std::string& path);

}  // namespace attractor::ctl
