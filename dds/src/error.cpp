#include "attractor/dds/error.hpp"

namespace attractor::dds {
namespace {

std::string Describe(std::string_view call, dds_return_t code) {
  std::string message(call);
  message += ": ";
  message += dds_strretcode(code);
  message += " (DDS_RETCODE ";
  message += std::to_string(code);
  message += ")";
  return message;
}

}  // namespace

DdsError::DdsError(std::string_view call, dds_return_t code)
    : std::runtime_error(Describe(call, code)), code_(code) {}

dds_return_t Check(dds_return_t rc, std::string_view call) {
  if (rc < 0) throw DdsError(call, rc);
  return rc;
}

}  // namespace attractor::dds
