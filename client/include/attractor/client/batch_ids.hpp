#pragma once
/// @file batch_ids.hpp
/// The ids an operator gives batches (`attractorctl submit --batch-id`, the Python client's
/// `submit(..., batch_id=...)`), the same in every process so that a re-run is the same batch.

#include <cstdint>
#include <optional>
#include <string>
#include <string_view>

#include "attractor/model/model_io.hpp"

namespace attractor::client {

/// The epoch of a batch-id label (e.g. "b45"): FNV-1a (64 bits) in 62 bits, with bit 62 set to
/// keep it apart from epoch 0 (the numeric ids') and the store's keys signed 64-bit.
std::uint64_t EpochOfLabel(std::string_view text);

/// The batch id `text` gives, for a batch of `robot` (the producer's name):
///  - ROBOT/EPOCH/SEQUENCE: exactly that id (the robot may itself contain '/'; it must equal
///    `robot` when `robot_given`);
///  - a number N: epoch 0, sequence N;
///  - other text (1..64 of [A-Za-z0-9_.:-], e.g. "b45"): epoch EpochOfLabel(text), sequence 1.
/// Without `text`, a new batch: epoch = now in ns, sequence 1. `field` names the input in
/// messages ("--batch-id", "batch_id").
/// @throws core::InvalidArgument naming the field, the value and the rule.
core::BatchId MakeBatchId(const std::optional<std::string>& text, const std::string& robot,
                          bool robot_given, std::string_view field);

/// The producer name of a program that sends batches without being told one: the DDS Security
/// identity's name when the process runs secured (a robot is its identity), else
/// "<program>-<host name>". Reads CYCLONEDDS_URI: call after dds::UseIdentity.
std::string DefaultRobotName(std::string_view program);

}  // namespace attractor::client
