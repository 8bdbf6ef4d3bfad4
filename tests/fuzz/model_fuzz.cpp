// libFuzzer target: the model and learner-state loaders (binary Protobuf and JSON). Any input is
// a valid model or a core::Error; a model that loads can be evaluated and checked.
#include <cstddef>
#include <cstdint>
#include <string_view>

#include "attractor/learning/incremental.hpp"
#include "attractor/model/error.hpp"
#include "attractor/model/lpvds.hpp"
#include "attractor/model/model_io.hpp"

namespace {

void Use(const attractor::core::ModelFile& model) {
  const attractor::core::LpvDs ds(model.params);
  attractor::core::LpvDsWorkspace ws(ds);
  const Eigen::VectorXd x = model.params.attractor + Eigen::VectorXd::Ones(model.params.dim());
  Eigen::VectorXd xdot(model.params.dim());
  ds.Evaluate(x, ws, xdot);
  (void)attractor::core::CheckStability(model.params);
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string_view bytes(reinterpret_cast<const char*>(data), size);
  attractor::core::LoadOptions options;
  options.require_stable = false;
  try {
    Use(attractor::core::ParseModel(bytes, options, "fuzz"));
  } catch (const attractor::core::Error&) {
  }
  try {
    Use(attractor::core::ModelFromJson(bytes, options, "fuzz"));
  } catch (const attractor::core::Error&) {
  }
  try {
    (void)attractor::core::ParseLearnerState(bytes);
  } catch (const attractor::core::Error&) {
  }
  return 0;
}
