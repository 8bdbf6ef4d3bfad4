#pragma once
// The admin verbs: every request on the admin topic gets exactly one reply, in its sender's
// reply partition; a repeated request (same sender, requester and id) gets the same reply again
// from a bounded cache. Verbs that create or
// remove versions (REFIT, IMPORT, DELETE) are queued to the skill's learning (Scheduler) and
// answered when done (RunJob, on the worker).
#include <attractor.h>

#include <deque>
#include <map>
#include <mutex>
#include <nlohmann/json.hpp>
#include <optional>
#include <set>
#include <string>

#include "attractor/dds/entity.hpp"
#include "attractor/dds/partitioned_writer.hpp"
#include "attractor/server/config.hpp"
#include "attractor/server/store.hpp"
#include "publisher.hpp"
#include "registry.hpp"
#include "scheduler.hpp"
#include "status.hpp"
#include "versions.hpp"

namespace attractor::server {

/// The outcome of an admin request.
struct ReplyData {
  attractor_msg_AdminStatus status = attractor_msg_ADMIN_STATUS_OK;
  std::string message;
  std::string payload_json;
  std::string payload;
};

class AdminService {
 public:
  AdminService(const DaemonConfig& config, Store& store, SkillRegistry& registry,
               Publisher& publisher, VersionWriter& versions, Scheduler& scheduler,
               const StatusService& status, StatusSignal& signal,
               dds::PartitionedWriter<attractor_msg_AdminReply>& writer,
               core::StopToken cancel = {})
      : config_(config),
        store_(store),
        registry_(registry),
        publisher_(publisher),
        versions_(versions),
        scheduler_(scheduler),
        status_(status),
        signal_(signal),
        writer_(writer),
        cancel_(std::move(cancel)) {}

  /// Answers one request (the admin thread), or queues it to the skill's learning.
  /// `partition`: the request's writer's (serve.hpp Received): a verb that changes state must
  /// come from an attractor/admin/rw/ writer (an operator), any other from .../ro/ or .../rw/;
  /// else the request is answered PERMISSION_DENIED, counted and logged. Replies go to the
  /// sender's reply partition (dds::ReplyPartition of the name in `partition`); a request from
  /// a writer outside the admin partitions has no sender to answer: it is counted and logged.
  void Handle(const attractor_msg_AdminRequest& request,
              const std::optional<std::string>& partition);
  /// Runs a queued verb on the skill's learning worker and replies.
  void RunJob(const std::string& skill, SkillJob job);

 private:
  /// The reply, or none when the request was queued to a skill's learning.
  std::optional<ReplyData> Dispatch(const attractor_msg_AdminRequest& request,
                                    const RequestKey& key);
  ReplyData ListSkills();
  ReplyData ShowOrExport(const attractor_msg_AdminRequest& request, const std::string& skill);
  ReplyData PinOrRollback(const attractor_msg_AdminRequest& request, const std::string& skill);
  ReplyData Unpin(const std::string& skill);
  ReplyData Annotate(const attractor_msg_AdminRequest& request, const std::string& skill);
  /// Validates a REFIT, IMPORT or DELETE and queues it; the error reply when it is invalid.
  std::optional<ReplyData> Queue(const attractor_msg_AdminRequest& request,
                                 const std::string& skill, const RequestKey& key);
  ReplyData Delete(const std::string& skill);
  ReplyData Import(const std::string& skill, core::ModelFile model);
  ReplyData Refit(const std::string& skill, std::optional<core::StabilityVariant> variant);
  /// A version learned from every batch not excluded (a refit, an exclude, an include): the
  /// reply's message starts with `what`.
  ReplyData Relearn(const std::string& skill, std::optional<core::StabilityVariant> variant,
                    const std::string& source, const std::string& what);
  ReplyData ListBatches(const std::string& skill);
  ReplyData ExportBatch(const attractor_msg_AdminRequest& request, const std::string& skill);
  ReplyData Approve(const std::string& skill, std::int64_t version);
  ReplyData Reject(const std::string& skill, std::int64_t version, const std::string& sender);
  ReplyData ExcludeOrInclude(const std::string& skill, const SkillJob& job);
  ReplyData Gc(const std::string& skill, bool dry_run);
  /// The refusal of a verb that learns a version while a candidate awaits review, if any.
  std::optional<ReplyData> RefuseWhilePending(const std::string& skill, std::string_view verb);
  /// The batch object of the LIST_BATCHES reply.
  nlohmann::json BatchJson(const BatchRecord& batch);
  /// The refusal of an imported model that breaks the limits or the skill's facts, if any.
  std::optional<ReplyData> CheckImport(const core::ModelFile& model, const std::string& skill);
  /// An error reply unless `skill` is a valid name of a stored skill.
  std::optional<ReplyData> NeedSkill(const std::string& skill);
  ReplyData ActiveJson(const std::string& skill, const std::string& message);
  nlohmann::json VersionJson(const ModelVersionInfo& info);
  /// Writes the reply; cached (answered again to a repeat) unless `cache` is false.
  void Reply(const RequestKey& key, ReplyData data, bool cache = true);

  const DaemonConfig& config_;
  Store& store_;
  SkillRegistry& registry_;
  Publisher& publisher_;
  VersionWriter& versions_;
  Scheduler& scheduler_;
  const StatusService& status_;
  StatusSignal& signal_;
  dds::PartitionedWriter<attractor_msg_AdminReply>& writer_;
  core::StopToken cancel_;  ///< raised when the daemon stops (a refit then stops)

  std::mutex mu_;  // guards the reply cache
  std::map<RequestKey, ReplyData> replies_;
  std::deque<RequestKey> order_;
  std::set<RequestKey> in_progress_;
};

}  // namespace attractor::server
