#include "common.hpp"

#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>

#include "attractor/bag/bag.hpp"
#include "attractor/learning/clustering_options.hpp"
#include "attractor/learning/incremental.hpp"
#include "attractor/model/error.hpp"
#include "attractor/model/model_io.hpp"

namespace attractor::ctl {

std::string Count(long long n, const std::string& noun) {
  return std::to_string(n) + " " + noun + (n == 1 ? "" : "s");
}

namespace {

// "0-6", "0-3,5,9-11": the ids, in order, as ranges.
std::string DescribeIds(const std::vector<int>& ids) {
  std::string out;
  for (size_t i = 0; i < ids.size();) {
    size_t j = i;
    while (j + 1 < ids.size() && ids[j + 1] == ids[j] + 1) ++j;
    if (!out.empty()) out += ",";
    out += std::to_string(ids[i]);
    if (j > i) out += "-" + std::to_string(ids[j]);
    i = j + 1;
  }
  return out;
}

}  // namespace

UnstableModel::UnstableModel(const std::string& what) : core::Error(what) {}

ProgressPrinter::ProgressPrinter(std::string verb, bool quiet)
    : verb_(std::move(verb)),
      quiet_(quiet),
      terminal_(isatty(STDERR_FILENO) != 0),
      start_(std::chrono::steady_clock::now()),
      last_(start_) {
  // ATTRACTOR_PROGRESS_INTERVAL_S: seconds between two lines when stderr is not a terminal.
  if (const char* env = std::getenv("ATTRACTOR_PROGRESS_INTERVAL_S"); env != nullptr) {
    char* end = nullptr;
    const double seconds = std::strtod(env, &end);
    ATTRACTOR_THROW_UNLESS(end != env && *end == '\0' && std::isfinite(seconds) && seconds >= 0.0,
                           "ATTRACTOR_PROGRESS_INTERVAL_S = \"" + std::string(env) +
                               "\": must be a number of seconds >= 0");
    interval_ = std::chrono::duration<double>(seconds);
  }
}

ProgressPrinter::~ProgressPrinter() { Finish(); }

core::ProgressFn ProgressPrinter::Callback() {
  if (quiet_) return {};
  return [this](const core::Progress& p) { Report(p); };
}

void ProgressPrinter::Finish() {
  if (drawn_) std::fputc('\n', stderr);
  drawn_ = false;
}

void ProgressPrinter::Report(const core::Progress& p) {
  const auto now = std::chrono::steady_clock::now();
  const bool new_stage = p.stage != stage_;
  const std::chrono::duration<double> period =
      terminal_ ? std::chrono::duration<double>(0.1) : interval_;
  if (!new_stage && now - last_ < period) return;
  // Short runs stay quiet: nothing before 2 s (or the interval, if shorter).
  if (!terminal_ && now - start_ < std::min(period, std::chrono::duration<double>(2.0))) return;
  const double elapsed = std::chrono::duration<double>(now - start_).count();
  std::string what;
  if (p.total > 0) {
    const double fraction =
        std::clamp(static_cast<double>(p.done) / static_cast<double>(p.total), 0.0, 1.0);
    what = std::to_string(static_cast<int>(100.0 * fraction)) + " % (" + std::to_string(p.done) +
           " of " + std::to_string(p.total) + ")";
    if (terminal_) {
      constexpr int kWidth = 24;
      const int filled = static_cast<int>(fraction * kWidth);
      what = "[" + std::string(static_cast<size_t>(filled), '#') +
             std::string(static_cast<size_t>(kWidth - filled), '-') + "] " + what;
    }
  } else {
    what = "iteration " + std::to_string(p.done);
  }
  char seconds[32];
  std::snprintf(seconds, sizeof(seconds), "%.1f s", elapsed);
  if (terminal_) {
    if (new_stage && drawn_) std::fputc('\n', stderr);
    std::fprintf(stderr, "\r\033[K%s: %.*s %s, %s", verb_.c_str(), static_cast<int>(p.stage.size()),
                 p.stage.data(), what.c_str(), seconds);
    drawn_ = true;
  } else {
    std::fprintf(stderr, "%s: %.*s %s, %s elapsed\n", verb_.c_str(),
                 static_cast<int>(p.stage.size()), p.stage.data(), what.c_str(), seconds);
  }
  std::fflush(stderr);
  stage_ = std::string(p.stage);
  last_ = now;
}

void AddQuietOption(CLI::App* cmd, bool* quiet) {
  cmd->add_flag("--quiet", *quiet,
                "No progress display on stderr (default: a bar on a terminal, a line every 5 s "
                "otherwise)");
}

void PrintWarnings(const std::vector<core::FitWarning>& warnings) {
  for (const core::FitWarning& w : warnings) {
    std::printf("warning: %s [%s]\n", w.message.c_str(), w.code.c_str());
  }
}

namespace {

std::vector<std::string> SplitNames(const std::string& text) {
  std::vector<std::string> out;
  std::size_t start = 0;
  while (start <= text.size() && !text.empty()) {
    const std::size_t comma = text.find(',', start);
    const std::size_t end = comma == std::string::npos ? text.size() : comma;
    if (end > start) out.push_back(text.substr(start, end - start));
    if (comma == std::string::npos) break;
    start = comma + 1;
  }
  return out;
}

}  // namespace

void AddBagOptions(CLI::App* cmd, DataArgs* data) {
  cmd->add_option("--topic", data->topic,
                  "A ROS 2 bag's topic to read (default: its only topic of a type that is read)");
  cmd->add_option("--frames", data->frames,
                  "PARENT,CHILD: the transform to read from a TFMessage or TransformStamped topic");
  cmd->add_option("--joints", data->joints,
                  "j1,j2,...: the joints of a JointState topic, in this order (default: all)");
  cmd->add_option("--split-gap", data->split_gap,
                  "Seconds: cut a bag into demonstrations where its stamps pause longer "
                  "(default 0: one demonstration per bag)")
      ->check(CLI::NonNegativeNumber);
  cmd->add_option("--smooth", data->smooth,
                  "Seconds: the window of the smoothing differentiator for a bag's velocities "
                  "(Savitzky-Golay, quadratic; 0: finite differences; default 0.1)")
      ->check(CLI::NonNegativeNumber);
}

core::Demonstrations LoadData(const DataArgs& args) {
  const bool bag = core::IsBagPath(args.path);
  if (!bag) {
    const auto given = [](const std::string& flag, bool set) {
      ATTRACTOR_THROW_UNLESS(!set, flag +
                                       ": only for a ROS 2 bag (a folder with metadata.yaml, "
                                       "a .db3 or an .mcap file), not a CSV file");
    };
    given("--topic", !args.topic.empty());
    given("--frames", !args.frames.empty());
    given("--joints", !args.joints.empty());
    given("--split-gap", args.split_gap != 0.0);
    return core::LoadCsv(args.path);
  }
  core::BagOptions o;
  o.topic = args.topic;
  o.frames = SplitNames(args.frames);
  ATTRACTOR_THROW_UNLESS(o.frames.empty() || o.frames.size() == 2,
                         "--frames \"" + args.frames + "\": must be PARENT,CHILD");
  o.joints = SplitNames(args.joints);
  o.split_gap = args.split_gap;
  o.smoothing_window = args.smooth;
  return core::LoadBag(args.path, o);
}

core::Demonstrations LoadDemos(const DataArgs& args) {
  ATTRACTOR_THROW_UNLESS(args.subsample >= 1,
                         "--subsample " + std::to_string(args.subsample) + ": must be >= 1");
  core::Demonstrations demos = LoadData(args);
  if (!args.demos.empty()) {
    std::vector<int> ids;
    try {
      ids = core::ParseIndexList(args.demos);
    } catch (const core::Error& e) {
      throw core::InvalidArgument("--demos: " + std::string(e.what()));
    }
    std::vector<int> have = demos.ids();
    std::sort(have.begin(), have.end());
    for (size_t i = 0; i < ids.size(); ++i) {
      ATTRACTOR_THROW_UNLESS(std::binary_search(have.begin(), have.end(), ids[i]),
                             "--demos: no demo " + std::to_string(ids[i]) + " in " + args.path +
                                 " (it has " + DescribeIds(have) + ")");
      for (size_t j = 0; j < i; ++j) {
        ATTRACTOR_THROW_UNLESS(ids[j] != ids[i], "--demos: demo " + std::to_string(ids[i]) +
                                                     " is listed twice in \"" + args.demos + "\"");
      }
    }
    demos = demos.Select(ids);
  }
  try {
    core::ValidateScale(demos);
  } catch (const core::InvalidArgument& e) {
    throw core::InvalidArgument("--data " + args.path + ": " + e.what());
  }
  return demos.Subsample(args.subsample);
}

core::Demonstrations LoadDemosFor(const DataArgs& args, const core::ModelFile& model,
                                  const std::string& model_path) {
  core::Demonstrations demos = LoadDemos(args);
  ATTRACTOR_THROW_UNLESS(demos.dim() == model.params.dim(),
                         "--data " + args.path + " has dimension " + std::to_string(demos.dim()) +
                             ", the model " + model_path + " has dimension " +
                             std::to_string(model.params.dim()));
  return demos.AlignEndpoints(model.params.attractor);
}

void RefuseUnstable(const core::ModelFile& file, const std::string& path) {
  const core::StabilityReport report = core::CheckStability(file.params);
  if (!report.stable) {
    throw UnstableModel(path + ": the model is NOT STABLE (" + report.message +
                        "): refused; an unstable model is never used, only shown (attractorctl "
                        "show --model " +
                        path + ")");
  }
}

core::ModelFile LoadUsableModel(const std::string& path) {
  core::LoadOptions lenient;
  lenient.require_stable = false;
  core::ModelFile file = core::LoadModel(path, lenient);
  RefuseUnstable(file, path);
  return file;
}

InspectedModel LoadForInspection(const std::string& path) {
  core::LoadOptions lenient;
  lenient.require_stable = false;
  try {
    return {core::LoadModel(path, lenient), std::nullopt};
  } catch (const core::DataError& as_model) {
    try {
      core::LearnerState state = core::LoadLearnerState(path, lenient);
      const auto batches = static_cast<std::uint64_t>(state.batches_seen);
      return {std::move(state.model), batches};
    } catch (const core::Error&) {
      throw as_model;  // neither: the model file's reason
    }
  }
}

void AddClusteringOptions(CLI::App* cmd, ClusteringArgs* args, const std::string& seed_help) {
  for (const core::ClusteringOptionInfo& option : core::ClusteringOptionTable()) {
    const std::string name(option.name);
    cmd->add_option(core::ClusteringOptionFlag(name), args->values[name], std::string(option.help));
  }
  cmd->add_option("--seed", args->seed, seed_help);
}

core::ClusteringOptions MakeClusteringOptions(const ClusteringArgs& args) {
  core::ClusteringOptions o;
  const core::OptionSpelling flags{"", true};
  for (const auto& [name, value] : args.values) {
    if (!value.empty()) core::SetClusteringOption(o, name, value, flags);
  }
  o.seed = args.seed;
  core::ValidateClusteringOptions(o, flags);
  return o;
}

}  // namespace attractor::ctl
