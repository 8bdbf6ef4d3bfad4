#include "attractor/client/lineage.hpp"

#include <exception>
#include <utility>

#include "attractor/model/model_io.hpp"

namespace attractor::client {

std::vector<long long> NewestLineage(const nlohmann::json& shown, std::size_t max_batches) {
  std::vector<long long> ids;
  if (shown.is_object() && shown.contains("lineage") && shown["lineage"].is_array()) {
    for (const nlohmann::json& id : shown["lineage"]) {
      if (id.is_number_integer()) ids.push_back(id.get<long long>());
    }
  }
  if (ids.size() > max_batches) {
    ids.erase(ids.begin(), ids.end() - static_cast<std::ptrdiff_t>(max_batches));
  }
  return ids;
}

core::Demonstrations FetchBatchDemonstrations(
    const std::function<AdminResult(const AdminCall&)>& call, const std::string& skill,
    const std::vector<long long>& ids, int dim,
    const std::function<void(long long, const std::string&)>& skipped) {
  std::vector<core::Trajectory> all;
  for (const long long id : ids) {
    AdminCall c;
    c.verb = AdminVerb::kExportBatch;
    c.skill = skill;
    c.payload = std::to_string(id);
    c.format = "binary";
    std::string why;
    try {
      const AdminResult r = call(c);
      if (!r.replied) {
        why = "no reply from the daemon";
      } else if (r.status != AdminStatus::kOk) {
        why = std::string(ToString(r.status)) + ": " + r.message;
      } else {
        const core::DemonstrationBatch batch =
            core::ParseDemonstrations(r.payload, {}, skill + " batch " + std::to_string(id));
        if (batch.demonstrations.dim() != dim) {
          why = "its dimension is " + std::to_string(batch.demonstrations.dim()) +
                ", the model's " + std::to_string(dim);
        } else {
          for (core::Trajectory t : batch.demonstrations.trajectories()) {
            t.id = static_cast<int>(all.size());
            all.push_back(std::move(t));
          }
        }
      }
    } catch (const std::exception& e) {
      why = e.what();
    }
    if (!why.empty() && skipped) skipped(id, why);
  }
  if (all.empty()) return core::Demonstrations();
  return core::Demonstrations(std::move(all));
}

}  // namespace attractor::client
