#pragma once
/// @file error.hpp
/// The one place where Cyclone DDS return codes become C++ exceptions.
///
/// Every call into the Cyclone C API that can fail goes through Check(): a negative
/// dds_return_t (or a negative dds_entity_t, which carries a return code) throws DdsError,
/// whose message names the call and gives Cyclone's text and number for the code, e.g.
///   "dds_create_topic(attractor_models): Bad Parameter (DDS_RETCODE -3)".
/// Timeouts of waits are expected outcomes and are returned as values (see waitset.hpp), never
/// thrown.

#include <dds/dds.h>

#include <stdexcept>
#include <string>
#include <string_view>

namespace attractor::dds {

/// A Cyclone DDS call failed. code() is the (negative) dds_return_t.
class DdsError : public std::runtime_error {
 public:
  DdsError(std::string_view call, dds_return_t code);
  dds_return_t code() const { return code_; }

 private:
  dds_return_t code_;
};

/// Returns `rc` when it is >= 0 (success, a count or an entity handle); throws DdsError naming
/// `call` (e.g. "dds_write(attractor_batches)") otherwise.
dds_return_t Check(dds_return_t rc, std::string_view call);

}  // namespace attractor::dds
