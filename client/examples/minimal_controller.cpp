// The robot-side API in a few lines (README "Robot side and examples"): follow the current model
// of a skill and evaluate x_dot = f(x) in a control loop. Build target
// attractor_minimal_controller;
//   attractor_minimal_controller SKILL X0 Y0   (DDS domain from CYCLONEDDS_URI's default)
#include <Eigen/Core>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <string>

#include "attractor/client/model_subscriber.hpp"

int main(int argc, char** argv) {
  if (argc != 4) {
    std::fprintf(stderr, "usage: %s SKILL X0 Y0\n", argv[0]);
    return 2;
  }
  attractor::dds::Participant participant(DDS_DOMAIN_DEFAULT);
  attractor::client::ModelSubscriberOptions options;
  options.skill = argv[1];
  attractor::client::ModelSubscriber subscriber(participant, options);
  if (!subscriber.WaitForModel(std::chrono::seconds(30))) {
    std::fprintf(stderr, "no model of %s within 30 s\n", argv[1]);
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
}
