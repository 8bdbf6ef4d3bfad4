#include "attractor/client/admin_client.hpp"

namespace attractor::client {

std::string_view ToString(attractor_msg_AdminStatus status) {
  switch (status) {
    case attractor_msg_ADMIN_STATUS_OK:
      return "ok";
    case attractor_msg_ADMIN_STATUS_INVALID_ARGUMENT:
      return "invalid_argument";
    case attractor_msg_ADMIN_STATUS_NOT_FOUND:
      return "not_found";
    case attractor_msg_ADMIN_STATUS_FAILED_PRECONDITION:
      return "failed_precondition";
    case attractor_msg_ADMIN_STATUS_UNIMPLEMENTED:
      return "unimplemented";
    case attractor_msg_ADMIN_STATUS_INTERNAL:
      return "internal";
  }
  return "unknown";
}

}  // namespace attractor::client
