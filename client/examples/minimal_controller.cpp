// The robot-side API in a few lines (README "Robot side and examples"): follow the current model
// of a skill and evaluate x_dot = f(x) in a control loop. Build target
// attractor_minimal_controller;
//   attractor_minimal_controller SKILL X0 Y0 [--domain N] [--identity DIR/NAME]
#include <Eigen/Core>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <string>

#include "attractor/client/model_subscriber.hpp"
#include "attractor/dds/security.hpp"

int main(int argc, char** argv) try {
  // SKILL X0 Y0, then optionally --domain N and --identity DIR/NAME, as every other program.
  dds_domainid_t domain = DDS_DOMAIN_DEFAULT;
  for (int i = 4; i + 1 < argc; i += 2) {
    const std::string flag = argv[i];
    if (flag == "--domain") domain = static_cast<dds_domainid_t>(std::atoi(argv[i + 1]));
    if (flag == "--identity") attractor::dds::UseIdentity(argv[i + 1]);
  }
  if (argc < 4 || argc % 2 != 0) {
    std::fprintf(stderr, "usage: %s SKILL X0 Y0 [--domain N] [--identity DIR/NAME]\n", argv[0]);
    return 2;
  }
  attractor::dds::Participant participant(domain);
  attractor::client::ModelSubscriberOptions options;
  options.skill = argv[1];
  attractor::client::ModelSubscriber subscriber(participant, options);
  if (!subscriber.WaitForModel(std::chrono::seconds(30))) {
    std::fprintf(stderr,
                 "no model of %s within 30 s (is attractord publishing it on this domain, "
                 "--domain N, with credentials of the same CA?)\n",
                 argv[1]);
    return 4;
  }
  // One evaluator per control thread: Evaluate() is noexcept, lock-free and allocation-free.
  attractor::client::ModelEvaluator evaluator(subscriber);
  Eigen::Vector2d x(std::atof(argv[2]), std::atof(argv[3]));
  Eigen::Vector2d xdot;
  const double dt = 0.002;  // a 500 Hz loop, simulated
  for (int step = 0; step < 100000 && evaluator.Evaluate(x, xdot); ++step) {
    x += dt * xdot;
    if ((x - evaluator.model()->file.params.attractor).norm() < 1e-3) break;
  }
  std::printf("v%llu: ended at (%g, %g)\n", static_cast<unsigned long long>(evaluator.version()),
              x(0), x(1));
  return 0;
} catch (const attractor::dds::CredentialError& e) {  // unreadable, expired or foreign credentials
  std::fprintf(stderr, "credentials refused: %s\n", e.what());
  return 3;
} catch (const attractor::dds::PermissionError& e) {  // the permissions deny this skill's topics
  std::fprintf(stderr, "permission refused: %s\n", e.what());
  return 3;
} catch (const std::exception& e) {
  std::fprintf(stderr, "error: %s\n", e.what());
  return 1;
}
