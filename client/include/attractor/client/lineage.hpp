#pragma once
/// @file lineage.hpp
/// The demonstrations a stored version was learned from, as the daemon keeps them: the newest
/// batches of its lineage (SHOW's "lineage") fetched with EXPORT_BATCH. For figures of a stored
/// version (attractorctl plot SKILL, attractor-web's version page).
#include <cstddef>
#include <functional>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "attractor/client/admin_client.hpp"
#include "attractor/model/demonstrations.hpp"

namespace attractor::client {

/// The ids of the newest `max_batches` batches of a SHOW document's lineage, oldest first.
std::vector<long long> NewestLineage(const nlohmann::json& shown, std::size_t max_batches);

/// The demonstrations of the batches `ids` of `skill`, fetched through `call` (one EXPORT_BATCH
/// each), their ids renumbered 0, 1, ... in order (batches number theirs independently). A batch
/// that cannot be fetched or read, or of another dimension than `dim`, is left out and told to
/// `skipped` (its id and why). Empty when none is left.
core::Demonstrations FetchBatchDemonstrations(
    const std::function<AdminResult(const AdminCall&)>& call, const std::string& skill,
    const std::vector<long long>& ids, int dim,
    const std::function<void(long long, const std::string&)>& skipped = {});

}  // namespace attractor::client
