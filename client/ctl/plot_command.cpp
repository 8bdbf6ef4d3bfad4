// attractorctl plot: a figure of a model (streamlines, ellipses, demos, reproductions), or of a
// clustering alone (points coloured by component, ellipses) from `cluster --out`.
#include <algorithm>
#include <cstdio>
#include <filesystem>
#include <memory>
#include <optional>

#include "attractor/client/admin_client.hpp"
#include "attractor/client/cli_checks.hpp"
#include "attractor/client/lineage.hpp"
#include "attractor/dds/entity.hpp"
#include "attractor/model/error.hpp"
#include "attractor/model/model_io.hpp"
#include "attractor/model/names.hpp"
#include "attractor/plot/plot.hpp"
#include "clustering_file.hpp"
#include "commands.hpp"
#include "common.hpp"
#include "daemon_common.hpp"

namespace attractor::ctl {
namespace {

struct PlotArgs {
  std::string model;
  std::string clustering;
  DataArgs data;
  std::string test_demos;  // --test-demos LIST: drawn as held out
  std::string out;
  std::string title;
  std::string skill;          // plot SKILL: the daemon's stored version
  std::uint64_t version = 0;  // --version (0: the active one)
  double sigma = 2.0;
  int size = 720;
  bool no_perspective = false;
  int lyapunov_levels = -1;  // -1: 8 for a P-QLF model, none for a QLF
};

int RunPlotClustering(const PlotArgs& a) {
  const ClusteringFile f = ReadClusteringFile(a.clustering);
  core::ClusteringPlotOptions o;
  o.title = !a.title.empty()    ? a.title
            : !f.source.empty() ? std::filesystem::path(f.source).stem().string()
                                : a.clustering;
  if (a.title.empty() && !f.method.empty()) o.title += ", " + f.method;
  o.sigma = a.sigma;
  o.panel_size = a.size;
  core::PlotClustering(f.points, f.labels, f.clustered, f.mixture, o, a.out);
  std::printf("plot written to %s\n", a.out.c_str());
  return kExitOk;
}

// The figure of a loaded model (with `demos` when given), as `plot` draws it.
int PlotLoaded(const PlotArgs& a, const core::ModelFile& file,
               const std::optional<core::Demonstrations>& demos, const std::string& label) {
  const core::LpvDs model(file.params);
  core::PlotOptions o;
  o.title = !a.title.empty() ? a.title : !file.metadata.skill.empty() ? file.metadata.skill : label;
  if (a.title.empty() && !file.metadata.skill.empty() && file.metadata.version > 0) {
    o.title += " v" + std::to_string(file.metadata.version);
  }
  // The default title names the variant; a title given (--title) is drawn as given.
  if (a.title.empty() && file.metadata.variant) {
    o.title += ", " + std::string(core::ToString(*file.metadata.variant));
  }
  o.sigma = a.sigma;
  o.panel_size = a.size;
  o.show_perspective = !a.no_perspective;
  o.lyapunov_levels = a.lyapunov_levels;
  if (!a.test_demos.empty()) {
    ATTRACTOR_THROW_UNLESS(demos.has_value(),
                           "--test-demos: needs --data FILE, the demonstrations to draw");
    try {
      o.test_demos = core::ParseIndexList(a.test_demos);
    } catch (const core::InvalidArgument& e) {
      throw core::InvalidArgument("--test-demos: " + std::string(e.what()));
    }
    const std::vector<int> ids = demos->ids();
    for (const int id : o.test_demos) {
      ATTRACTOR_THROW_UNLESS(std::find(ids.begin(), ids.end(), id) != ids.end(),
                             "--test-demos: demo " + std::to_string(id) +
                                 " is not among the demos drawn from " + a.data.path);
    }
  }
  core::PlotModel(model, demos ? &*demos : nullptr, o, a.out);
  std::printf("plot written to %s\n", a.out.c_str());
  return kExitOk;
}

// plot SKILL [--version V]: the stored version (export), with the demonstrations of its newest
// batches (export-batch of its lineage), or --data's.
int RunPlotSkill(const GlobalOptions& g, const PlotArgs& a) {
  core::ValidateSkillName(a.skill, "SKILL");
  dds::Participant participant = Join(g);
  client::AdminClient admin(participant);
  client::AdminCall call;
  call.verb = client::AdminVerb::kExport;
  call.skill = a.skill;
  call.version = a.version;
  call.format = "binary";
  Reply reply;
  if (const int rc = Ask(g, admin, call, "plot", &reply); rc != kExitOk) return rc;
  core::LoadOptions lenient;
  lenient.require_stable = false;  // a failed version is drawn too (its title says NOT STABLE)
  const std::string label = a.skill + " v" + Field(reply.payload, "version");
  const core::ModelFile file = core::ParseModel(reply.result.payload, lenient, label);
  std::optional<core::Demonstrations> demos;
  if (!a.data.path.empty()) {
    demos = LoadDemosFor(a.data, file, a.data.path);
  } else {
    client::AdminCall show;
    show.verb = client::AdminVerb::kShow;
    show.skill = a.skill;
    show.version = file.metadata.version;
    Reply shown;
    if (const int rc = Ask(g, admin, show, "plot", &shown); rc != kExitOk) return rc;
    constexpr std::size_t kNewest = 8;  // as attractor-web's figures
    core::Demonstrations stored = client::FetchBatchDemonstrations(
        [&](const client::AdminCall& c) { return admin.Call(c, g.Timeout()); }, a.skill,
        client::NewestLineage(shown.payload, kNewest), file.params.dim(),
        [](long long id, const std::string& why) {
          std::fprintf(stderr, "attractorctl: plot: batch %lld left out: %s\n", id, why.c_str());
        });
    if (!stored.empty()) demos = std::move(stored);
  }
  return PlotLoaded(a, file, demos, label);
}

int RunPlot(const GlobalOptions& g, const PlotArgs& a) {
  if (!a.skill.empty()) return RunPlotSkill(g, a);
  if (!a.clustering.empty()) return RunPlotClustering(a);
  ATTRACTOR_THROW_UNLESS(!a.model.empty(),
                         "plot: give --model MODEL.pb (a model) or --clustering FILE.json (a "
                         "clustering from `attractorctl cluster --out`), or SKILL (a version the "
                         "daemon stores)");
  const core::ModelFile file = LoadUsableModel(a.model);
  std::optional<core::Demonstrations> demos;
  if (!a.data.path.empty()) demos = LoadDemosFor(a.data, file, a.model);
  return PlotLoaded(a, file, demos, a.model);
}

}  // namespace

void RegisterPlot(CLI::App& app, int* exit_code, const GlobalOptions* globals) {
  auto args = std::make_shared<PlotArgs>();
  CLI::App* cmd = app.add_subcommand(
      "plot",
      "Draw a 2-D or 3-D model (a file, or SKILL: a version the daemon stores, with the "
      "demonstrations of its newest batches), or a clustering, to PNG or SVG");
  CLI::Option* skill =
      cmd->add_option("SKILL", args->skill, "A skill of the daemon (its active version)");
  cmd->add_option("--version", args->version, "With SKILL: this version (default: the active)")
      ->check(attractor::client::Positive())
      ->needs(skill);
  CLI::Option* model = cmd->add_option("--model", args->model, "Model file (.pb or .json)");
  skill->excludes(model);
  CLI::Option* clustering =
      cmd->add_option("--clustering", args->clustering,
                      "Clustering file from `attractorctl cluster --out` (points coloured by "
                      "component, ellipses)");
  model->excludes(clustering);
  cmd->add_option("--data", args->data.path, "Demonstrations CSV to draw with their reproductions")
      ->excludes(clustering);
  cmd->add_option("--demos", args->data.demos, "Demos to draw (default: all)");
  cmd->add_option("--test-demos", args->test_demos,
                  "Demos held out from training, e.g. 4-6: drawn as rings, their reproductions "
                  "dashed (the others as dots); each demo and its reproduction share a colour");
  cmd->add_option("--subsample", args->data.subsample, "Keep every S-th sample")
      ->check(attractor::client::Positive());
  cmd->add_option("--out", args->out, "Figure: .png or .svg")->required();
  cmd->add_option("--title", args->title, "Title (default: skill or file name, and variant)");
  cmd->add_option("--sigma", args->sigma, "Ellipse radius in standard deviations, in (0, 10]")
      ->check(attractor::client::Positive())
      ->check(CLI::Range(0.0, 10.0).description(""))
      ->capture_default_str();
  cmd->add_option("--size", args->size, "Panel size in pixels, 240..4000")
      ->check(CLI::Range(240, 4000).description(""))
      ->capture_default_str();
  cmd->add_option("--lyapunov-levels", args->lyapunov_levels,
                  "Level sets of the Lyapunov function V = (x - x*)^T P (x - x*) to draw, 0..50 "
                  "(default: 8 for a P-QLF model, from O3 or O2; none for a QLF, whose are "
                  "circles)")
      ->check(CLI::Range(0, 50).description(""))
      ->excludes(clustering);
  cmd->add_flag("--no-perspective", args->no_perspective,
                "3-D models: leave out the perspective view (the three planes in a row)")
      ->excludes(clustering);
  cmd->callback([args, exit_code, globals] { *exit_code = RunPlot(*globals, *args); });
}

}  // namespace attractor::ctl
