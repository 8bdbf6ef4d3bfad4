#include "relearn.hpp"

#include <algorithm>
#include <vector>

#include "attractor/model/format.hpp"
#include "learner.hpp"

namespace attractor::server {
namespace {

// `count` of `n` indices spread evenly, the last (n - 1) included.
std::vector<std::size_t> Spread(std::size_t n, std::size_t count) {
  std::vector<std::size_t> at;
  count = std::min(count, n);
  for (std::size_t i = 0; i < count; ++i) {
    const std::size_t j = count == 1 ? n - 1 : (n - 1) - ((count - 1 - i) * (n - 1)) / (count - 1);
    if (at.empty() || at.back() != j) at.push_back(j);
  }
  return at;
}

// The batches a chain of updates learned (not held, not excluded), oldest first.
std::vector<const BatchRecord*> Learned(const std::vector<BatchRecord>& summaries) {
  std::vector<const BatchRecord*> learned;
  for (const BatchRecord& b : summaries) {
    if (b.status == BatchStatus::kLearned && b.review == BatchReview::kNone) learned.push_back(&b);
  }
  return learned;
}

// The learned batches of a consolidation: all of them when their samples fit in `max_samples`,
// else evenly spaced over the history (the newest always), as many as fit. From the summaries
// (no payloads); the payloads of the chosen ones are read after.
std::vector<std::int64_t> ConsolidationBatches(const std::vector<BatchRecord>& summaries,
                                               std::int64_t max_samples) {
  const std::vector<const BatchRecord*> learned = Learned(summaries);
  std::int64_t total = 0;
  for (const BatchRecord* b : learned) total += b->samples.value_or(0);
  std::vector<std::int64_t> ids;
  if (learned.empty()) return ids;
  if (total <= max_samples) {
    for (const BatchRecord* b : learned) ids.push_back(b->id);
    return ids;
  }
  const double mean =
      std::max(1.0, static_cast<double>(total) / static_cast<double>(learned.size()));
  const auto keep = std::clamp<std::size_t>(
      static_cast<std::size_t>(static_cast<double>(max_samples) / mean), 1, learned.size());
  for (const std::size_t at : Spread(learned.size(), keep)) ids.push_back(learned[at]->id);
  return ids;
}

}  // namespace

core::Demonstrations StoredHistory(const Store& store, const std::string& skill, int batches,
                                   std::int64_t max_samples) {
  const std::vector<BatchRecord> summaries = store.BatchSummaries(skill);
  const std::vector<const BatchRecord*> learned = Learned(summaries);
  std::vector<BatchRecord> chosen;
  std::int64_t total = 0;
  for (const std::size_t i :
       Spread(learned.size(), static_cast<std::size_t>(std::max(0, batches)))) {
    const std::int64_t samples = learned[i]->samples.value_or(max_samples + 1);
    if (total + samples > max_samples) continue;
    if (std::optional<BatchRecord> b = store.GetBatch(skill, learned[i]->id)) {
      total += samples;
      chosen.push_back(std::move(*b));
    }
  }
  return chosen.empty() ? core::Demonstrations() : CombineBatches(chosen);
}

RelearnResult Relearn(Store& store, VersionWriter& versions, const DaemonConfig& config,
                      const core::StopToken& cancel, const RelearnRequest& request) {
  const auto t0 = SteadyClock::now();
  RelearnResult out;
  std::vector<BatchRecord> batches;
  if (request.consolidation) {
    for (const std::int64_t id : ConsolidationBatches(store.BatchSummaries(request.skill),
                                                      config.learning.consolidation_max_samples)) {
      if (std::optional<BatchRecord> b = store.GetBatch(request.skill, id)) {
        batches.push_back(std::move(*b));
      }
    }
  } else {
    batches = store.RefitBatches(request.skill);
  }
  out.batches = batches.size();
  if (batches.empty()) return out;
  std::vector<std::int64_t> pending;
  std::vector<std::int64_t> lineage;
  for (const BatchRecord& b : batches) {
    lineage.push_back(b.id);
    if (b.status == BatchStatus::kQueued) pending.push_back(b.id);
  }
  const VersionName name = versions.NextName(
      request.skill,
      // A refit replaces the active version; a consolidation continues the chain it consolidates.
      request.consolidation ? VersionWriter::Parent::kNewestGood : VersionWriter::Parent::kActive,
      request.source, request.notes + " from " + std::to_string(batches.size()) + " batch(es)");
  core::FitOptions fit = config.MakeFitOptions(request.variant);
  fit.stop = cancel.WithBudget(config.learning.max_learn_s);
  const LearnOutcome outcome =
      Learn(std::nullopt, CombineBatches(batches), name, fit, config.MakeUpdateOptions());
  if (!outcome.version) {
    out.failure = outcome.failure;
    out.seconds = core::SecondsSince(t0);
    return out;
  }
  NewModelVersion nv = *outcome.version;
  nv.learned_batches = pending;
  nv.lineage = lineage;
  out.added = versions.Add(request.skill, nv, nullptr);
  out.seconds = core::SecondsSince(t0);
  return out;
}

}  // namespace attractor::server
