#pragma once
// The mapping between the core types and the attractor.v1 Protobuf messages (model_proto.cpp).
// Structural errors throw InvalidArgument naming the field as the .proto does; the callers add the
// file or buffer name.
#include "attractor.pb.h"
#include "attractor/model/model_io.hpp"

namespace attractor::core::internal {

namespace pb = ::attractor::v1;

// Validates (all but stability) and converts; InvalidArgument prefixed with `what`.
pb::LpvDsModel ToProto(const ModelFile& model, const char* what);

// The model of a message; its values are checked by CheckModel afterwards.
ModelFile FromProto(const pb::LpvDsModel& in);

// Checks that the batch has trajectories and UTF-8 strings, and converts; InvalidArgument
// prefixed with `what`.
pb::DemonstrationBatch ToProto(const DemonstrationBatch& batch, const char* what);

DemonstrationBatch FromProto(const pb::DemonstrationBatch& in);

}  // namespace attractor::core::internal
