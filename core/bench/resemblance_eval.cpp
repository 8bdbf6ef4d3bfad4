// How well the "batch looks like another motion" warning (core::CompareWithModel, warning
// batch_unlike_model) tells a skill's own demonstrations from another motion's, measured on the
// datasets of $ATTRACTOR_DATASETS:
//  - LASA: a model of each motion fitted with the defaults at full resolution on demos 0-3 (and,
//    harder, on demo 0 alone); its held-out demos (4-6, or 1-6) are one batch that should not be
//    flagged, and demos 0-2 of each of the other 19 motions are a batch that should;
//  - PC-GMM 2-D sets (other motions, other units, not used to choose the thresholds): a model of
//    each set's motion on the first half of its demos; the second half should not be flagged,
//    the first demos (at most 3) of each other set should. A set's motion is its demos that go
//    one way to one target (pcgmm-2d/README.md): demos 0-3 of 2D_opposing, 0-2 of 2D_multiple;
//    2D_multi-behavior (6 behaviours) and 2D_concentric (no common end point) have none and are
//    only the other motions of the rest.
// Prints, per case, how many own batches were flagged (false alarms) and how many other-motion
// batches were (detections), the batches missed, and the largest e_dot / outside fraction of the
// own batches.
//   build/release/core/resemblance_eval [--json FILE]
#include <algorithm>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <map>
#include <nlohmann/json.hpp>
#include <numeric>
#include <string>
#include <vector>

#include "attractor/learning/metrics.hpp"
#include "attractor/learning/pipeline.hpp"

namespace {

using namespace attractor::core;

struct Motion {
  std::string name;
  Demonstrations demos;
  std::vector<int> motion;  // the demos that are one motion (all by default; none: no model)
};

std::vector<Motion> LoadFolder(const std::string& dir) {
  std::vector<std::string> files;
  for (const auto& e : std::filesystem::directory_iterator(dir)) {
    if (e.path().extension() == ".csv") files.push_back(e.path().string());
  }
  std::sort(files.begin(), files.end());
  std::vector<Motion> out;
  for (const std::string& f : files) {
    Motion m{std::filesystem::path(f).stem().string(), LoadCsv(f), {}};
    m.motion = m.demos.ids();
    out.push_back(std::move(m));
  }
  return out;
}

std::vector<int> Range(const Demonstrations& d, int first, int last) {
  std::vector<int> ids;
  for (const int id : d.ids()) {
    if (id >= first && id <= last) ids.push_back(id);
  }
  return ids;
}

struct Case {
  std::string name;
  int own = 0, own_flagged = 0, other = 0, other_flagged = 0;
  double own_max_e_dot = 0.0, own_max_outside = 0.0;
  std::vector<std::string> missed;
  std::vector<std::string> false_alarms;
};

// For each motion: a model on train(motion), its own batch own(motion), the others' other(m).
template <typename Train, typename Own, typename Other>
Case Run(const std::string& name, const std::vector<Motion>& motions, Train train, Own own,
         Other other) {
  Case c;
  c.name = name;
  for (const Motion& a : motions) {
    if (a.motion.empty()) continue;
    const Demonstrations motion = a.demos.Select(a.motion);
    const std::vector<int> train_ids = train(motion);
    const std::vector<int> own_ids = own(motion);
    if (train_ids.empty() || own_ids.empty()) continue;
    FitOptions fo;
    fo.compute_train_metrics = false;
    const FitResult fit = FitModel(motion.Select(train_ids), fo);
    if (fit.summary.termination != FitTermination::kStable) {
      std::fprintf(stderr, "%s: %s: fit not stable: %s\n", name.c_str(), a.name.c_str(),
                   fit.summary.message.c_str());
      continue;
    }
    const LpvDs model(fit.parameters);
    const auto compare = [&](const Demonstrations& batch) {
      return CompareWithModel(model, batch.AlignEndpoints(fit.parameters.attractor));
    };
    const BatchResemblance mine = compare(motion.Select(own_ids));
    ++c.own;
    c.own_max_e_dot = std::max(c.own_max_e_dot, mine.e_dot);
    c.own_max_outside = std::max(c.own_max_outside, mine.outside_fraction);
    if (mine.unlike) {
      ++c.own_flagged;
      c.false_alarms.push_back(a.name);
    }
    for (const Motion& b : motions) {
      if (&b == &a) continue;
      const std::vector<int> ids = other(b.demos);
      if (ids.empty() || b.demos.dim() != a.demos.dim()) continue;
      const BatchResemblance r = compare(b.demos.Select(ids));
      ++c.other;
      if (r.unlike) {
        ++c.other_flagged;
      } else {
        c.missed.push_back(b.name + " as " + a.name);
      }
    }
  }
  return c;
}

std::string Join(const std::vector<std::string>& v) {
  std::string out;
  for (const std::string& s : v) out += (out.empty() ? "" : ", ") + s;
  return out.empty() ? "-" : out;
}

}  // namespace

int main(int argc, char** argv) {
  std::string json_path;
  for (int i = 1; i < argc; ++i) {
    const std::string flag = argv[i];
    if (flag == "--json" && i + 1 < argc) {
      json_path = argv[++i];
    } else {
      std::fprintf(stderr, "usage: resemblance_eval [--json FILE]\n");
      return 2;
    }
  }
  const char* env = std::getenv("ATTRACTOR_DATASETS");
  const std::string root = env != nullptr && *env ? env : ATTRACTOR_DEFAULT_DATASETS;
  if (!std::filesystem::is_directory(root + "/lasa") ||
      !std::filesystem::is_directory(root + "/pcgmm-2d")) {
    std::fprintf(stderr,
                 "resemblance_eval: %s/lasa or %s/pcgmm-2d not found (set "
                 "ATTRACTOR_DATASETS)\n",
                 root.c_str(), root.c_str());
    return 2;
  }
  const std::vector<Motion> lasa = LoadFolder(root + "/lasa");
  std::vector<Motion> pcgmm = LoadFolder(root + "/pcgmm-2d");
  for (Motion& m : pcgmm) {
    if (m.name == "2D_opposing") m.motion = {0, 1, 2, 3};
    if (m.name == "2D_multiple") m.motion = {0, 1, 2};
    if (m.name == "2D_multi-behavior" || m.name == "2D_concentric") m.motion.clear();
  }
  const auto first3 = [](const Demonstrations& d) { return Range(d, 0, 2); };
  std::vector<Case> cases;
  cases.push_back(Run(
      "LASA, model of demos 0-3", lasa, [](const Demonstrations& d) { return Range(d, 0, 3); },
      [](const Demonstrations& d) { return Range(d, 4, 6); }, first3));
  cases.push_back(Run(
      "LASA, model of demo 0", lasa, [](const Demonstrations& d) { return Range(d, 0, 0); },
      [](const Demonstrations& d) { return Range(d, 1, 6); }, first3));
  const auto half = [](const Demonstrations& d) { return (d.size() + 1) / 2; };
  cases.push_back(Run(
      "PC-GMM 2-D sets, model of the first half", pcgmm,
      [&](const Demonstrations& d) {
        const std::vector<int> ids = d.ids();
        return std::vector<int>(ids.begin(), ids.begin() + half(d));
      },
      [&](const Demonstrations& d) {
        const std::vector<int> ids = d.ids();
        return std::vector<int>(ids.begin() + half(d), ids.end());
      },
      first3));

  std::printf(
      "| case | own batches flagged | other motions flagged | own max e_dot | own max "
      "outside |\n|---|---|---|---|---|\n");
  nlohmann::json out = nlohmann::json::array();
  for (const Case& c : cases) {
    std::printf("| %s | %d of %d | %d of %d (%.1f %%) | %.3f | %.3f |\n", c.name.c_str(),
                c.own_flagged, c.own, c.other_flagged, c.other,
                c.other > 0 ? 100.0 * c.other_flagged / c.other : 0.0, c.own_max_e_dot,
                c.own_max_outside);
    out.push_back({{"case", c.name},
                   {"own", c.own},
                   {"own_flagged", c.own_flagged},
                   {"other", c.other},
                   {"other_flagged", c.other_flagged},
                   {"own_max_e_dot", c.own_max_e_dot},
                   {"own_max_outside_fraction", c.own_max_outside},
                   {"false_alarms", c.false_alarms},
                   {"missed", c.missed}});
  }
  for (const Case& c : cases) {
    std::printf("\n%s: false alarms: %s\n  missed: %s\n", c.name.c_str(),
                Join(c.false_alarms).c_str(), Join(c.missed).c_str());
  }
  if (!json_path.empty()) std::ofstream(json_path) << out.dump(2) << "\n";
  return 0;
}
