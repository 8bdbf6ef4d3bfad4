// attractor_controller: follows a skill's current model from a start point, the way a robot's
// control loop would, and reports whether it reached the attractor.
//
//   attractor_controller --skill S [--start x,y,...] [--data FILE.csv [--demo D]] [--rate 500]
//                        [--duration 60] [--tolerance T] [--min-version V] [--wait S]
//                        [--domain ID] [--json]
//
// Waits up to --wait seconds for a model of version >= --min-version, then integrates
// x += f(x) dt with dt = 1 / rate in SIMULATED time, as fast as it can (a real robot would pace
// the loop by its clock). f comes from a ModelEvaluator, so a version published meanwhile is
// picked up between two steps. Stops when ||x - x*|| < tolerance or after --duration simulated
// seconds. The tolerance is --tolerance (absolute, in the data's units), else the model's own
// (core::DefaultTolerance: 1 % of the training data's extent), so that data in millimetres and
// in metres get the same verdict. The start is --start, or the first point of demo D of --data
// (default: its first demo). Prints the result (with --json:
// {"skill","version","converged","steps","sim_time_s",
// "final_distance","tolerance","start","final","versions_seen"}).
// Exit codes: 0 converged, 3 not converged, 4 no model within --wait, 2 bad input, 1 a DDS
// failure. Honours CYCLONEDDS_URI; logs go to stderr.
#include <spdlog/sinks/stdout_color_sinks.h>
#include <spdlog/spdlog.h>

#include <CLI/CLI.hpp>
#include <Eigen/Core>
#include <array>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <vector>

#include "attractor/client/cli_checks.hpp"
#include "attractor/client/model_subscriber.hpp"
#include "attractor/dds/security.hpp"
#include "attractor/model/demonstrations.hpp"
#include "attractor/model/error.hpp"
#include "attractor/model/model_io.hpp"
#include "attractor/model/names.hpp"

namespace {

constexpr int kExitConverged = 0;
constexpr int kExitError = 1;
constexpr int kExitBadInput = 2;
constexpr int kExitNotConverged = 3;
constexpr int kExitNoModel = 4;
constexpr int kExitRefused = 3;  // credentials or permissions refused: 3 in every program

// "1.5,-2,3e2" -> its values; every token a finite number.
Eigen::VectorXd ParsePoint(const std::string& text) {
  std::vector<double> values;
  std::size_t start = 0;
  for (;;) {
    const std::size_t end = text.find(',', start);
    const std::string token = text.substr(start, end == std::string::npos ? end : end - start);
    std::size_t used = 0;
    double value = 0.0;
    try {
      value = std::stod(token, &used);
    } catch (const std::exception&) {
      used = 0;
    }
    ATTRACTOR_THROW_UNLESS(used > 0 && token.find_first_not_of(" \t", used) == std::string::npos &&
                               std::isfinite(value),
                           "--start = \"" + text + "\": value " + std::to_string(values.size()) +
                               " = \"" + token + "\" is not a finite number");
    values.push_back(value);
    if (end == std::string::npos) break;
    start = end + 1;
  }
  return Eigen::Map<const Eigen::VectorXd>(values.data(), static_cast<Eigen::Index>(values.size()));
}

nlohmann::json ToJson(const Eigen::VectorXd& v) {
  return nlohmann::json(std::vector<double>(v.data(), v.data() + v.size()));
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"attractor_controller: follow a skill's current model and report convergence"};
  app.footer(
      "Exit codes: 0 converged, 1 other errors, 2 bad input, 3 did not converge, credentials "
      "refused or not permitted, 4 no model in time.");
  std::string skill, start_text, data, log_level = "warn";
  int demo = -1, domain = -1;
  double rate = 500.0, duration = 60.0, wait_s = 30.0;
  std::optional<double> tolerance_arg;
  std::uint64_t min_version = 1;
  bool json = false;
  app.add_option("--skill", skill, "Skill name")->required();
  auto* start_opt = app.add_option("--start", start_text, "Start point x1,...,xM");
  auto* data_opt = app.add_option("--data", data, "CSV file whose demo gives the start point");
  app.add_option("--demo", demo, "Demo id in --data (default: the first demo)")
      ->needs(data_opt)
      ->check(attractor::client::NonNegative());
  start_opt->excludes(data_opt);
  app.add_option("--rate", rate, "Control rate [Hz]; dt = 1 / rate")
      ->check(attractor::client::Positive())
      ->capture_default_str();
  app.add_option("--duration", duration, "Longest simulated time [s]")
      ->check(attractor::client::Positive())
      ->capture_default_str();
  app.add_option("--tolerance", tolerance_arg,
                 "Converged when ||x - x*|| < tolerance [position units]; default: the model's "
                 "(1 % of its training data's extent)")
      ->check(attractor::client::Positive());
  app.add_option("--min-version", min_version, "Wait for at least this version")
      ->check(attractor::client::Positive())
      ->capture_default_str();
  app.add_option("--wait", wait_s, "Seconds to wait for the model")
      ->check(attractor::client::NonNegative())
      ->capture_default_str();
  app.add_option("--domain", domain, "DDS domain id, 0..232 (default: the configuration's)")
      ->check(CLI::Range(0, 232));
  app.add_option("--log-level", log_level, "trace, debug, info, warn, error or off")
      ->check(CLI::IsMember({"trace", "debug", "info", "warn", "error", "off"}))
      ->capture_default_str();
  app.add_flag("--json", json, "Print the result as one JSON object");
  std::string identity;
  bool require_security = false;
  app.add_option("--identity", identity, std::string("DIR: ") + attractor::dds::kIdentityHelp);
  app.add_flag("--require-security", require_security, attractor::dds::kRequireSecurityHelp);
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    return app.exit(e) == 0 ? kExitConverged : kExitBadInput;
  }
  spdlog::set_default_logger(spdlog::stderr_color_mt("attractor_controller"));
  spdlog::set_level(spdlog::level::from_str(log_level));

  Eigen::VectorXd start;
  try {
    attractor::core::ValidateSkillName(skill, "--skill");
    if (!start_text.empty()) {
      start = ParsePoint(start_text);
    } else if (!data.empty()) {
      const attractor::core::Demonstrations demos = attractor::core::LoadCsv(data);
      const int id = demo >= 0 ? demo : demos.ids().front();
      const std::vector<int> one{id};
      start = demos.Select(one)[0].position.col(0);
    } else {
      throw attractor::core::InvalidArgument("give the start point: --start x,y,... or --data");
    }
  } catch (const attractor::core::Error& e) {
    std::fprintf(stderr, "attractor_controller: error: %s\n", e.what());
    return kExitBadInput;
  }

  try {
    if (!identity.empty()) attractor::dds::UseIdentity(identity);
    if (require_security) attractor::dds::RequireSecurity("--require-security");
    attractor::dds::Participant participant(domain >= 0 ? static_cast<dds_domainid_t>(domain)
                                                        : DDS_DOMAIN_DEFAULT);
    std::fprintf(stderr, "attractor_controller: %s\n", participant.profile().StartLine().c_str());
    attractor::client::ModelSubscriberOptions options;
    options.skill = skill;
    attractor::client::ModelSubscriber subscriber(participant, options);
    const auto wait =
        std::chrono::duration_cast<std::chrono::nanoseconds>(std::chrono::duration<double>(wait_s));
    const auto model = subscriber.WaitForModel(wait, min_version);
    if (model == nullptr) {
      std::array<char, 32> seconds{};
      std::snprintf(seconds.data(), seconds.size(), "%g", wait_s);
      const std::string why = "no model of skill " + skill +
                              " with version >= " + std::to_string(min_version) + " within " +
                              seconds.data() +
                              " s (is the daemon running on the same domain and "
                              "CYCLONEDDS_URI, and has it learned the skill?)";
      if (json) {
        std::printf("%s\n", nlohmann::json({{"skill", skill}, {"error", why}}).dump().c_str());
      }
      std::fprintf(stderr, "attractor_controller: %s\n", why.c_str());
      return kExitNoModel;
    }
    if (start.size() != model->ds.dim()) {
      std::fprintf(stderr,
                   "attractor_controller: error: the start point has %d values, the model of "
                   "%s version %llu has dimension %d\n",
                   static_cast<int>(start.size()), skill.c_str(),
                   static_cast<unsigned long long>(model->version()), model->ds.dim());
      return kExitBadInput;
    }

    const double tolerance =
        tolerance_arg ? *tolerance_arg : attractor::core::DefaultTolerance(model->file);
    // The control loop: no allocation, no lock; a new version is picked up between steps.
    attractor::client::ModelEvaluator evaluator(subscriber);
    const double dt = 1.0 / rate;
    const auto max_steps = static_cast<long long>(std::ceil(duration * rate));
    Eigen::VectorXd x = start;
    Eigen::VectorXd xdot(x.size());
    std::vector<std::uint64_t> versions_seen;
    versions_seen.reserve(16);
    long long steps = 0;
    double distance = 0.0;
    bool converged = false;
    for (;;) {
      if (!evaluator.Evaluate(x, xdot)) {
        std::fprintf(stderr,
                     "attractor_controller: error: version %llu has dimension %d, the state %d\n",
                     static_cast<unsigned long long>(subscriber.Current()->version()),
                     subscriber.Current()->ds.dim(), static_cast<int>(x.size()));
        return kExitError;
      }
      if (versions_seen.empty() || versions_seen.back() != evaluator.version()) {
        versions_seen.push_back(evaluator.version());
      }
      distance = (x - evaluator.model()->ds.parameters().attractor).norm();
      if (distance < tolerance) {
        converged = true;
        break;
      }
      if (steps >= max_steps || !std::isfinite(distance)) break;
      x += dt * xdot;
      ++steps;
    }

    const double sim_time = static_cast<double>(steps) * dt;
    if (json) {
      const nlohmann::json result = {{"skill", skill},         {"version", evaluator.version()},
                                     {"converged", converged}, {"steps", steps},
                                     {"sim_time_s", sim_time}, {"final_distance", distance},
                                     {"tolerance", tolerance}, {"start", ToJson(start)},
                                     {"final", ToJson(x)},     {"versions_seen", versions_seen}};
      std::printf("%s\n", result.dump().c_str());
    } else {
      std::string seen;
      for (const std::uint64_t v : versions_seen)
        seen += (seen.empty() ? "" : ",") + std::to_string(v);
      std::printf(
          "%s version %llu: %s after %lld steps (%.3f s simulated at %g Hz), final "
          "distance %.6g (tolerance %g), versions seen %s\n",
          skill.c_str(), static_cast<unsigned long long>(evaluator.version()),
          converged ? "converged" : "NOT converged", steps, sim_time, rate, distance, tolerance,
          seen.c_str());
    }
    return converged ? kExitConverged : kExitNotConverged;
  } catch (const attractor::dds::PermissionError& e) {
    std::fprintf(stderr, "attractor_controller: %s\n", e.what());
    return kExitRefused;
  } catch (const attractor::dds::CredentialError& e) {
    std::fprintf(stderr, "attractor_controller: DDS credentials refused: %s\n", e.what());
    return kExitRefused;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "attractor_controller: error: %s\n", e.what());
    return kExitError;
  }
}
