// The admin verbs: requests from attractorctl (or any client) on the admin topic, one reply each.
#include "admin.hpp"

#include <dds/dds.h>
#include <spdlog/spdlog.h>

#include <Eigen/Eigenvalues>
#include <algorithm>
#include <cctype>
#include <charconv>
#include <map>
#include <set>
#include <sstream>

#include "attractor/dds/admin_verbs.hpp"
#include "attractor/dds/convert.hpp"
#include "attractor/dds/sequence.hpp"
#include "attractor/model/error.hpp"
#include "attractor/model/format.hpp"
#include "attractor/model/model_io.hpp"
#include "attractor/model/names.hpp"
#include "learner.hpp"
#include "relearn.hpp"
#include "retention.hpp"

namespace attractor::server {
namespace {

using json = nlohmann::json;
using Request = attractor_msg_AdminRequest;

ReplyData Error(attractor_msg_AdminStatus status, std::string message) {
  ReplyData r;
  r.status = status;
  r.message = std::move(message);
  return r;
}

ReplyData Ok(std::string message, const json& payload) {
  ReplyData r;
  r.message = std::move(message);
  r.payload_json = payload.dump();
  return r;
}

}  // namespace

json AdminService::VersionJson(const ModelVersionInfo& info) {
  const std::optional<SkillInfo> skill = store_.GetSkill(info.skill);
  const bool active = skill && skill->active_version && *skill->active_version == info.version;
  // What the daemon recorded; for a version stored before the registry (schema < 4), what its
  // model file says.
  const auto parse = [](const std::string& text) {
    return text.empty() ? json(nullptr) : json::parse(text, nullptr, /*allow_exceptions=*/false);
  };
  json parameters = parse(info.parameters);
  json metrics = parse(info.metrics);
  if (!parameters.is_object() || !metrics.is_object()) {
    core::ModelFile model;
    bool read = false;
    if (const std::optional<ModelVersion> stored = store_.GetVersion(info.skill, info.version)) {
      try {
        core::LoadOptions lenient;
        lenient.require_stable = false;
        model = core::ParseModel(stored->payload, lenient, info.skill);
        read = true;
      } catch (const core::Error& e) {
        spdlog::warn("{} v{}: stored model does not parse: {}", info.skill, info.version, e.what());
      }
    }
    if (!parameters.is_object()) {
      parameters = read ? ModelParametersJson(model) : json::object();
      parameters["source"] = "unrecorded";
    }
    if (!metrics.is_object()) metrics = read ? MetricsJson(model) : json::object();
  }
  const auto e_dot = metrics.find("e_dot");
  return json{{"skill", info.skill},
              {"version", info.version},
              {"parent_version", info.parent_version.value_or(0)},
              {"K", info.k},
              {"stable", info.stable},
              {"status", info.status == VersionStatus::kOk ? "ok" : "failed"},
              {"failure_reason", info.failure_reason},
              {"created_at", FormatTime(info.created_at_ms)},
              {"active", active},
              {"variant", parameters.value("variant", std::string())},
              {"e_dot", e_dot != metrics.end() ? *e_dot : json(nullptr)},
              {"tags", info.tags},
              {"note", info.note},
              {"review", std::string(ToString(info.review))},
              {"review_reason", info.review_reason},
              {"parameters", std::move(parameters)},
              {"metrics", std::move(metrics)}};
}

void AdminService::Reply(const RequestKey& key, ReplyData data, bool cache) {
  dds::Message<attractor_msg_AdminReply> reply;
  reply->header.stamp = dds::WireNow();
  reply->header.frame_id = dds::DupString("");
  reply->requester = dds::DupString(core::EchoName(key.requester));
  reply->request_id = key.id;
  reply->status = data.status;
  reply->message = dds::DupString(data.message);
  reply->payload_json = dds::DupString(data.payload_json);
  reply->payload = dds::CopySequence<dds_sequence_octet>(std::span<const std::uint8_t>(
      reinterpret_cast<const std::uint8_t*>(data.payload.data()), data.payload.size()));
  if (cache) {
    std::lock_guard lock(mu_);
    in_progress_.erase(key);
    if (replies_.emplace(key, data).second) order_.push_back(key);
    while (order_.size() > static_cast<std::size_t>(config_.admin_reply_cache)) {
      replies_.erase(order_.front());
      order_.pop_front();
    }
  }
  writer_.Write(key.sender, reply.get());
}

void AdminService::Handle(const Request& request, const std::optional<std::string>& partition) {
  // Who sent it, and may they? (With DDS Security the partition is what their permissions
  // allowed them to write.)
  const std::string_view from = partition ? std::string_view(*partition) : std::string_view();
  const auto starts = [&](std::string_view prefix) {
    return from.size() > prefix.size() && from.substr(0, prefix.size()) == prefix;
  };
  const bool may_write = starts(dds::kAdminWritePrefix);
  const bool may_read = may_write || starts(dds::kAdminReadPrefix);
  const std::string sender =
      may_read ? std::string(from.substr(dds::kAdminWritePrefix.size())) : std::string();
  const RequestKey key{sender, std::string(dds::View(request.requester)), request.request_id};
  if (!may_read || sender.find_first_of("*?[]\\") != std::string::npos) {
    // No participant to answer: its reply partition is unknown (or a pattern that would
    // reach every reader).
    const std::string reason =
        !partition ? std::string("the request's writer left before it was read (sender unknown)")
                   : "its writer is in partition \"" + core::ShownName(from) +
                         "\", not an admin partition (attractor/admin/rw/NAME or "
                         "attractor/admin/ro/NAME)";
    registry_.CountAdminRequest();
    registry_.CountRefused(true, "admin " + dds::AdminVerbName(request.verb) + " from " +
                                     core::ShownName(key.requester) + ": " + reason);
    spdlog::warn("admin {} from {}#{} refused, not answered: not permitted: {}",
                 dds::AdminVerbName(request.verb), core::ShownName(key.requester), key.id, reason);
    return;
  }
  try {
    core::ValidateId(key.requester, "requester");
  } catch (const core::InvalidArgument& e) {
    // Answered (its reader matches on the requester) but neither cached nor logged in full.
    registry_.CountAdminRequest();
    spdlog::warn("admin request from {}#{} refused: {}", core::ShownName(key.requester), key.id,
                 e.what());
    Reply(key, Error(attractor_msg_ADMIN_STATUS_INVALID_ARGUMENT, e.what()), /*cache=*/false);
    return;
  }
  if (dds::AdminVerbWrites(request.verb) && !may_write) {
    const std::string reason = "operator \"" + core::ShownName(sender) +
                               "\" may make read-only requests only " + "(" +
                               dds::ReadOnlyCommands() + "): " + dds::AdminVerbName(request.verb) +
                               " needs an operator identity (make-identities.sh --operator NAME)";
    registry_.CountAdminRequest();
    registry_.CountRefused(true, "admin " + dds::AdminVerbName(request.verb) + " from " +
                                     core::ShownName(key.requester) + ": " + reason);
    spdlog::warn("admin {} from {}#{} refused: not permitted: {}", dds::AdminVerbName(request.verb),
                 core::ShownName(key.requester), key.id, reason);
    Reply(key, Error(attractor_msg_ADMIN_STATUS_PERMISSION_DENIED, "not permitted: " + reason),
          /*cache=*/false);
    return;
  }
  std::optional<ReplyData> cached;
  {
    std::lock_guard lock(mu_);
    if (auto it = replies_.find(key); it != replies_.end()) {
      cached = it->second;
    } else if (in_progress_.count(key) != 0) {
      return;  // queued to a skill's learning; its reply comes when done
    } else {
      in_progress_.insert(key);
    }
  }
  if (cached) {
    // A repeat of an answered request (its first reply may have been missed): the same reply.
    spdlog::debug("admin request {}#{} of {} repeated: reply re-sent", key.requester, key.id,
                  key.sender);
    Reply(key, std::move(*cached));
    return;
  }
  registry_.CountAdminRequest();
  spdlog::info(
      "admin {} by {} from {}#{} (skill \"{}\", version {}, variant \"{}\", format "
      "\"{}\", annotation \"{}\")",
      dds::AdminVerbName(request.verb), core::ShownName(sender), key.requester, key.id,
      core::ShownName(dds::View(request.skill)), request.version,
      core::ShownName(dds::View(request.variant)), core::ShownName(dds::View(request.format)),
      core::ShownName(dds::View(request.annotation)));
  std::optional<ReplyData> reply;
  try {
    reply = Dispatch(request, key);
  } catch (const core::InvalidArgument& e) {
    reply = Error(attractor_msg_ADMIN_STATUS_INVALID_ARGUMENT, e.what());
  } catch (const std::exception& e) {
    reply = Error(attractor_msg_ADMIN_STATUS_INTERNAL, e.what());
    registry_.NoteError("admin " + dds::AdminVerbName(request.verb) + ": " + e.what());
  }
  if (reply) Reply(key, std::move(*reply));
}

std::optional<ReplyData> AdminService::NeedSkill(const std::string& skill) {
  try {
    core::ValidateSkillName(skill);
  } catch (const core::InvalidArgument& e) {
    return Error(attractor_msg_ADMIN_STATUS_INVALID_ARGUMENT, e.what());
  }
  if (!store_.GetSkill(skill)) {
    return Error(attractor_msg_ADMIN_STATUS_NOT_FOUND, "skill = \"" + skill + "\": no such skill");
  }
  return std::nullopt;
}

ReplyData AdminService::ActiveJson(const std::string& skill, const std::string& message) {
  const std::optional<SkillInfo> info = store_.GetSkill(skill);
  const std::int64_t active = info && info->active_version ? *info->active_version : 0;
  return Ok(
      message,
      json{{"skill", skill}, {"active_version", active}, {"pinned", info ? info->pinned : false}});
}

std::optional<ReplyData> AdminService::Dispatch(const Request& request, const RequestKey& key) {
  const std::string skill(dds::View(request.skill));
  const std::optional<dds::AdminVerbSpec> spec = dds::FindAdminVerb(request.verb);
  if (!spec) {
    return Error(
        attractor_msg_ADMIN_STATUS_UNIMPLEMENTED,
        "verb = " + std::to_string(static_cast<int>(request.verb)) + ": unknown to this daemon");
  }
  // Verbs that create or remove versions run on the skill's learning worker (they check the
  // skill there: an import may make a new one).
  if (spec->queued) return Queue(request, skill, key);
  if (spec->fields.skill) {
    if (auto e = NeedSkill(skill)) return e;
  }
  switch (spec->verb) {
    case dds::AdminVerb::kStatus:
      return Ok("ok", status_.Json());
    case dds::AdminVerb::kListSkills:
      return ListSkills();
    case dds::AdminVerb::kListVersions: {
      json list = json::array();
      for (const ModelVersionInfo& info : store_.ListVersions(skill)) {
        list.push_back(VersionJson(info));
      }
      // The message first: the order in which arguments are evaluated is unspecified.
      const std::string message = std::to_string(list.size()) + " version(s)";
      return Ok(message, json{{"skill", skill}, {"versions", std::move(list)}});
    }
    case dds::AdminVerb::kShow:
    case dds::AdminVerb::kExport:
      return ShowOrExport(request, skill);
    case dds::AdminVerb::kPin:
    case dds::AdminVerb::kRollback:
      return PinOrRollback(request, skill);
    case dds::AdminVerb::kUnpin:
      return Unpin(skill);
    case dds::AdminVerb::kAnnotate:
      return Annotate(request, skill);
    case dds::AdminVerb::kListBatches:
      return ListBatches(skill);
    case dds::AdminVerb::kExportBatch:
      return ExportBatch(request, skill);
    case dds::AdminVerb::kImport:
    case dds::AdminVerb::kRefit:
    case dds::AdminVerb::kDelete:
    case dds::AdminVerb::kApprove:
    case dds::AdminVerb::kReject:
    case dds::AdminVerb::kExclude:
    case dds::AdminVerb::kInclude:
    case dds::AdminVerb::kGc:
      break;  // queued above
  }
  return Error(attractor_msg_ADMIN_STATUS_INTERNAL,
               spec->name.data() + std::string(": no handler in this daemon"));
}

ReplyData AdminService::ListSkills() {
  json list = json::array();
  for (const SkillInfo& info : store_.ListSkills()) {
    const StoreCounts c = store_.Counts(info.name);
    list.push_back(json{{"skill", info.name},
                        {"active_version", info.active_version.value_or(0)},
                        {"latest_version", info.latest_version.value_or(0)},
                        {"pinned", info.pinned},
                        {"created_at", FormatTime(info.created_at_ms)},
                        {"batches", c.batches_queued + c.batches_learned + c.batches_failed},
                        {"queue_depth", registry_.QueueDepth(info.name)},
                        {"quarantined", registry_.QuarantineOf(info.name)}});
  }
  const std::string message = std::to_string(list.size()) + " skill(s)";  // before the move
  return Ok(message, json{{"skills", std::move(list)}});
}

ReplyData AdminService::ShowOrExport(const Request& request, const std::string& skill) {
  const auto requested = static_cast<std::int64_t>(request.version);
  // The version a verb names: 0 = the active one.
  const std::optional<std::int64_t> v =
      requested != 0 ? std::optional<std::int64_t>(requested) : store_.ActiveVersion(skill);
  if (!v) {
    return Error(attractor_msg_ADMIN_STATUS_NOT_FOUND,
                 "skill \"" + skill + "\" has no active version yet; name one (version)");
  }
  const std::optional<ModelVersion> stored = store_.GetVersion(skill, *v);
  if (!stored) {
    // Version numbers are dense: one below the newest that is gone was removed by retention.
    const std::optional<SkillInfo> info = store_.GetSkill(skill);
    const bool removed = info && info->latest_version && *v < *info->latest_version;
    return Error(
        attractor_msg_ADMIN_STATUS_NOT_FOUND,
        "version = " + std::to_string(*v) + ": skill \"" + skill + "\" has no such version" +
            (removed ? " (retention removed it: attractorctl versions lists those kept)" : ""));
  }
  json doc = VersionJson(stored->info);
  core::LoadOptions lenient;
  lenient.require_stable = false;
  const core::ModelFile model =
      core::ParseModel(stored->payload, lenient, skill + " v" + std::to_string(*v));
  if (request.verb == attractor_msg_ADMIN_VERB_EXPORT) {
    const std::string format = core::AsciiLower(dds::View(request.format));
    ReplyData r;
    if (format.empty() || format == "binary") {
      r.payload = stored->payload;
    } else if (format == "json") {
      r.payload = core::ModelToJson(model);
    } else {
      return Error(attractor_msg_ADMIN_STATUS_INVALID_ARGUMENT,
                   "format = \"" + format + "\": must be \"binary\" or \"json\"");
    }
    r.message = skill + " v" + std::to_string(*v) + " exported";
    r.payload_json = doc.dump();
    return r;
  }
  const core::LpvDsParameters& p = model.params;
  const core::StabilityReport report = core::CheckStability(p);
  doc["dim"] = p.dim();
  doc["attractor"] = std::vector<double>(p.attractor.data(), p.attractor.data() + p.dim());
  doc["clustering"] =
      model.metadata.method ? std::string(core::ToString(*model.metadata.method)) : "";
  doc["seed"] = model.metadata.seed;
  doc["stability_margin"] = p.stability_margin;
  doc["lyapunov"] = std::string(core::ToString(p.lyapunov));
  doc["n_points"] = model.metadata.n_points;
  doc["n_points_clustered"] = model.metadata.n_points;
  doc["n_points_fitted"] =
      model.metadata.n_points_fitted ? json(*model.metadata.n_points_fitted) : json(nullptr);
  doc["max_eigenvalue"] = report.max_eigenvalue;
  // Its lineage: every batch it was learned from (its own and, for an update, its parent's).
  const std::vector<std::int64_t> lineage = store_.Lineage(skill, *v);
  json learned = json::array();
  for (const BatchRecord& b : store_.BatchSummaries(skill)) {
    if (b.model_version && *b.model_version == *v) {
      learned.push_back(json{{"batch_id", b.id},
                             {"robot", b.key.robot},
                             {"epoch", b.key.epoch},
                             {"sequence", b.key.sequence},
                             {"status", BatchJson(b)["status"]}});
    }
  }
  doc["learned_batches"] = std::move(learned);
  doc["batches_included"] = lineage.size();
  doc["lineage"] = lineage;
  doc["lineage_thinned"] = store_.LineageThinned(skill, *v);
  return Ok(skill + " v" + std::to_string(*v), doc);
}

ReplyData AdminService::Annotate(const Request& request, const std::string& skill) {
  const auto version = static_cast<std::int64_t>(request.version);
  if (version == 0) {
    return Error(attractor_msg_ADMIN_STATUS_INVALID_ARGUMENT,
                 "version = 0: ANNOTATE needs the version to tag or note (>= 1)");
  }
  if (!store_.GetVersion(skill, version)) {
    return Error(
        attractor_msg_ADMIN_STATUS_NOT_FOUND,
        "version = " + std::to_string(version) + ": skill \"" + skill + "\" has no such version");
  }
  const std::string what = core::AsciiLower(dds::View(request.annotation));
  const std::string text(reinterpret_cast<const char*>(request.payload._buffer),
                         request.payload._length);
  core::CheckUtf8(text, what == "note" ? "note" : "tag");
  const std::string name = skill + " v" + std::to_string(version);
  std::string message;
  if (what == "tag") {
    message = store_.TagVersion(skill, version, text) ? name + " tagged \"" + text + "\""
                                                      : name + " already had tag \"" + text + "\"";
  } else if (what == "untag") {
    if (!store_.UntagVersion(skill, version, text)) {
      return Error(attractor_msg_ADMIN_STATUS_NOT_FOUND,
                   "tag \"" + text + "\": " + name + " has no such tag");
    }
    message = name + ": tag \"" + text + "\" removed";
  } else if (what == "note") {
    store_.SetVersionNote(skill, version, text);
    message = text.empty() ? name + ": note removed" : name + ": note set";
  } else {
    return Error(attractor_msg_ADMIN_STATUS_INVALID_ARGUMENT,
                 "annotation = \"" + what + "\": must be \"tag\", \"untag\" or \"note\"");
  }
  return Ok(message, VersionJson(store_.GetVersion(skill, version)->info));
}

ReplyData AdminService::PinOrRollback(const Request& request, const std::string& skill) {
  const bool pin = request.verb == attractor_msg_ADMIN_VERB_PIN;
  const auto version = static_cast<std::int64_t>(request.version);
  if (pin && version == 0) {
    return Error(attractor_msg_ADMIN_STATUS_INVALID_ARGUMENT,
                 "version = 0: PIN needs the version to make active (>= 1)");
  }
  if (version != 0) {
    const std::optional<ModelVersion> stored = store_.GetVersion(skill, version);
    if (!stored) {
      return Error(
          attractor_msg_ADMIN_STATUS_NOT_FOUND,
          "version = " + std::to_string(version) + ": skill \"" + skill + "\" has no such version");
    }
    if (stored->info.status != VersionStatus::kOk) {
      return Error(attractor_msg_ADMIN_STATUS_FAILED_PRECONDITION,
                   "version = " + std::to_string(version) +
                       ": failed its checks and can never be active (" +
                       stored->info.failure_reason + ")");
    }
    store_.SetActive(skill, version);
  } else {
    try {
      store_.Rollback(skill);
    } catch (const core::InvalidArgument& e) {
      return Error(attractor_msg_ADMIN_STATUS_FAILED_PRECONDITION, e.what());
    }
  }
  publisher_.PublishActive(skill);
  signal_.Raise();
  const std::int64_t active = store_.ActiveVersion(skill).value_or(0);
  return ActiveJson(skill, skill + ": v" + std::to_string(active) + " active and pinned");
}

ReplyData AdminService::Unpin(const std::string& skill) {
  store_.Unpin(skill);
  publisher_.PublishActive(skill);
  signal_.Raise();
  return ActiveJson(skill, skill + ": unpinned, following the newest version");
}

std::optional<ReplyData> AdminService::Queue(const Request& request, const std::string& skill,
                                             const RequestKey& key) {
  SkillJob job;
  job.request = key;
  job.verb = request.verb;
  if (request.verb == attractor_msg_ADMIN_VERB_IMPORT) {
    try {
      core::ValidateSkillName(skill);
    } catch (const core::InvalidArgument& e) {
      return Error(attractor_msg_ADMIN_STATUS_INVALID_ARGUMENT, e.what());
    }
    const std::string bytes(reinterpret_cast<const char*>(request.payload._buffer),
                            request.payload._length);
    const std::string format = core::AsciiLower(dds::View(request.format));
    core::ModelFile model;
    try {
      if (format.empty() || format == "binary") {
        model = core::ParseModel(bytes, {}, "payload");
      } else if (format == "json") {
        model = core::ModelFromJson(bytes, {}, "payload");
      } else {
        return Error(attractor_msg_ADMIN_STATUS_INVALID_ARGUMENT,
                     "format = \"" + format + "\": must be \"binary\" or \"json\"");
      }
    } catch (const core::Error& e) {
      return Error(attractor_msg_ADMIN_STATUS_INVALID_ARGUMENT, e.what());
    }
    if (model.metadata.n_points < static_cast<std::uint64_t>(model.params.size())) {
      return Error(attractor_msg_ADMIN_STATUS_INVALID_ARGUMENT,
                   "payload: n_points = " + std::to_string(model.metadata.n_points) +
                       ": must be >= K = " + std::to_string(model.params.size()) +
                       " (the point count behind the model, for incremental learning)");
    }
    if (auto refused = CheckImport(model, skill)) return refused;
    job.model = std::move(model);
  } else if (auto e = NeedSkill(skill)) {
    return e;
  }
  if (request.verb == attractor_msg_ADMIN_VERB_APPROVE ||
      request.verb == attractor_msg_ADMIN_VERB_REJECT) {
    if (request.version == 0) {
      return Error(attractor_msg_ADMIN_STATUS_INVALID_ARGUMENT,
                   "version = 0: " + dds::AdminVerbName(request.verb) +
                       " needs the candidate's version (>= 1; attractorctl versions marks them)");
    }
    job.version = static_cast<std::int64_t>(request.version);
  }
  if (request.verb == attractor_msg_ADMIN_VERB_EXCLUDE ||
      request.verb == attractor_msg_ADMIN_VERB_INCLUDE) {
    const std::string ids(reinterpret_cast<const char*>(request.payload._buffer),
                          request.payload._length);
    std::string item;
    std::istringstream items(ids);
    while (std::getline(items, item, ',')) {
      std::int64_t id = 0;
      const auto [end, ec] = std::from_chars(item.data(), item.data() + item.size(), id);
      if (ec != std::errc() || end != item.data() + item.size() || id < 1) {
        return Error(attractor_msg_ADMIN_STATUS_INVALID_ARGUMENT,
                     "payload = \"" + core::ShownName(ids) + "\": batch id \"" +
                         core::ShownName(item) +
                         "\" must be a whole number >= 1 (the ids attractorctl batches lists)");
      }
      job.batches.push_back(id);
    }
    if (job.batches.empty()) {
      return Error(attractor_msg_ADMIN_STATUS_INVALID_ARGUMENT,
                   "payload = \"\": name the batches (ids, comma-separated)");
    }
  }
  if (request.verb == attractor_msg_ADMIN_VERB_GC) {
    const std::string mode(dds::View(request.annotation));
    if (!mode.empty() && mode != "dry-run") {
      return Error(attractor_msg_ADMIN_STATUS_INVALID_ARGUMENT,
                   "annotation = \"" + core::ShownName(mode) +
                       "\": GC takes \"dry-run\" (say what would be removed) or \"\"");
    }
    job.dry_run = mode == "dry-run";
  }
  if (request.verb == attractor_msg_ADMIN_VERB_REFIT) {
    const std::string variant(dds::View(request.variant));
    if (!variant.empty()) {
      std::optional<core::StabilityVariant> v;
      try {
        v = core::ParseStabilityVariant(variant);
      } catch (const core::InvalidArgument&) {
      }
      if (!v || *v == core::StabilityVariant::kO2) {
        return Error(attractor_msg_ADMIN_STATUS_INVALID_ARGUMENT,
                     "variant = \"" + variant + "\": must be O1 or O3");
      }
      job.variant = v;
    }
  }
  scheduler_.Enqueue(skill, std::move(job));
  return std::nullopt;
}

// The limits and skill facts that batches meet, applied to a model from outside.
std::optional<ReplyData> AdminService::CheckImport(const core::ModelFile& model,
                                                   const std::string& skill) {
  const dds::BatchLimits& limits = config_.limits;
  const int dim = model.params.dim();
  const int k = model.params.size();
  if (dim > limits.max_dim) {
    return Error(attractor_msg_ADMIN_STATUS_INVALID_ARGUMENT,
                 "payload: dim = " + std::to_string(dim) +
                     ": must be <= limits.max_dim = " + std::to_string(limits.max_dim));
  }
  if (k > limits.max_components) {
    return Error(attractor_msg_ADMIN_STATUS_INVALID_ARGUMENT,
                 "payload: K = " + std::to_string(k) + ": must be <= limits.max_components = " +
                     std::to_string(limits.max_components));
  }
  for (int i = 0; i < k; ++i) {
    const Eigen::MatrixXd& a = model.params.a[static_cast<std::size_t>(i)];
    const double rate = a.eigenvalues().cwiseAbs().maxCoeff();
    if (!(rate <= limits.max_rate)) {
      return Error(attractor_msg_ADMIN_STATUS_INVALID_ARGUMENT,
                   "payload: components[" + std::to_string(i) + "].A: largest |eigenvalue| " +
                       core::FormatNumber(rate) +
                       " 1/s: must be <= limits.max_rate = " + core::FormatNumber(limits.max_rate) +
                       " 1/s (a controller integrating it at its control rate would diverge)");
    }
  }
  const SkillFacts facts = registry_.Facts(skill);
  if (facts.dim && *facts.dim != dim) {
    return Error(attractor_msg_ADMIN_STATUS_FAILED_PRECONDITION,
                 "payload: dim = " + std::to_string(dim) + ": skill \"" + skill +
                     "\" has dimension " + std::to_string(*facts.dim));
  }
  if (facts.attractor) {
    // The batches' rule: within attractor_tolerance of the extent, here the extent of the
    // model's components and attractor (the region it was learned on).
    Eigen::VectorXd lo = model.params.attractor, hi = model.params.attractor;
    for (int i = 0; i < k; ++i) {
      lo = lo.cwiseMin(model.params.mixture.means[static_cast<std::size_t>(i)]);
      hi = hi.cwiseMax(model.params.mixture.means[static_cast<std::size_t>(i)]);
    }
    const double extent = (hi - lo).norm();
    const double offset = (model.params.attractor - *facts.attractor).norm();
    const double limit = config_.learning.attractor_tolerance * extent;
    if (!(offset <= limit)) {
      return Error(attractor_msg_ADMIN_STATUS_FAILED_PRECONDITION,
                   "payload: attractor " + core::FormatVector(model.params.attractor) + " is " +
                       core::FormatNumber(offset) + " from skill \"" + skill + "\"'s attractor " +
                       core::FormatVector(*facts.attractor) + ": must be within " +
                       core::FormatNumber(limit) + " (learning.attractor_tolerance = " +
                       core::FormatNumber(config_.learning.attractor_tolerance) +
                       " of the model's extent); delete the skill first to move its attractor");
    }
  }
  return std::nullopt;
}

// Runs on the skill's learning worker, so that it is ordered with the skill's batches.
void AdminService::RunJob(const std::string& skill, SkillJob job) {
  ReplyData reply;
  try {
    switch (job.verb) {
      case attractor_msg_ADMIN_VERB_DELETE:
        reply = Delete(skill);
        break;
      case attractor_msg_ADMIN_VERB_IMPORT:
        reply = Import(skill, std::move(*job.model));
        break;
      case attractor_msg_ADMIN_VERB_REFIT:
        reply = Refit(skill, job.variant);
        break;
      case attractor_msg_ADMIN_VERB_APPROVE:
        reply = Approve(skill, job.version);
        break;
      case attractor_msg_ADMIN_VERB_REJECT:
        reply = Reject(skill, job.version, job.request.sender);
        break;
      case attractor_msg_ADMIN_VERB_EXCLUDE:
      case attractor_msg_ADMIN_VERB_INCLUDE:
        reply = ExcludeOrInclude(skill, job);
        break;
      case attractor_msg_ADMIN_VERB_GC:
        reply = Gc(skill, job.dry_run);
        break;
      default:
        reply = Error(attractor_msg_ADMIN_STATUS_INTERNAL, "not a queued verb");
    }
  } catch (const core::InvalidArgument& e) {
    reply = Error(attractor_msg_ADMIN_STATUS_INVALID_ARGUMENT, e.what());
  } catch (const std::exception& e) {
    reply = Error(attractor_msg_ADMIN_STATUS_INTERNAL, e.what());
    registry_.NoteError("admin " + dds::AdminVerbName(job.verb) + " of " + skill + ": " + e.what());
  }
  try {
    Reply(job.request, std::move(reply));
  } catch (const std::exception& e) {
    registry_.NoteError(std::string("admin reply: ") + e.what());
  }
}

ReplyData AdminService::Gc(const std::string& skill, bool dry_run) {
  if (!store_.GetSkill(skill)) {
    return Error(attractor_msg_ADMIN_STATUS_NOT_FOUND,
                 "skill = \"" + core::ShownName(skill) + "\": no such skill (attractorctl skills)");
  }
  const RetentionReport report = Retain(store_, config_.retention, skill, dry_run);
  if (!dry_run && report.removed()) {
    registry_.RecordRetention(skill, "by an operator: " + RetentionWords(report));
  }
  json doc = RetentionJson(report);
  doc["store_bytes"] = store_.SizeBytes();
  return Ok(skill + ": " + RetentionWords(report), doc);
}

ReplyData AdminService::Delete(const std::string& skill) {
  const DeleteOutcome outcome = store_.DeleteSkill(skill);
  publisher_.PublishActive(skill);
  registry_.Forget(skill);
  spdlog::info("{} deleted", skill);
  return Ok(outcome == DeleteOutcome::kDeleted ? skill + " deleted" : skill + " was gone",
            json{{"skill", skill}, {"active_version", 0}, {"pinned", false}});
}

ReplyData AdminService::Import(const std::string& skill, core::ModelFile model) {
  const SkillFacts facts{model.params.dim(), model.params.attractor};
  const VersionName name =
      versions_.NextName(skill, VersionWriter::Parent::kNone, "import", "imported");
  const AddVersionResult added =
      versions_.Add(skill, ImportedVersion(std::move(model), name), nullptr);
  registry_.SetFacts(skill, facts);
  registry_.Release(skill);  // the skill has a readable head again
  return Ok(skill + " v" + std::to_string(added.info.version) + " imported (" +
                std::string(ToString(added.activation)) + ")",
            VersionJson(added.info));
}

ReplyData AdminService::Refit(const std::string& skill,
                              std::optional<core::StabilityVariant> variant) {
  if (auto refused = RefuseWhilePending(skill, "refit")) return *refused;
  return Relearn(skill, variant, "refit", "refitted");
}

std::optional<ReplyData> AdminService::RefuseWhilePending(const std::string& skill,
                                                          std::string_view verb) {
  const std::optional<std::int64_t> pending = store_.PendingCandidate(skill);
  if (!pending) return std::nullopt;
  return Error(attractor_msg_ADMIN_STATUS_FAILED_PRECONDITION,
               std::string(verb) + " " + skill + ": v" + std::to_string(*pending) +
                   " is a candidate awaiting review: approve or reject it first "
                   "(attractorctl approve|reject " +
                   skill + " " + std::to_string(*pending) + ")");
}

ReplyData AdminService::Relearn(const std::string& skill,
                                std::optional<core::StabilityVariant> variant,
                                const std::string& source, const std::string& what) {
  // Every batch not excluded: the excluded ones are never learned again until included.
  // Recorded as a refit (parameters.source), whichever verb asked for it; its notes say which.
  RelearnRequest request;
  request.skill = skill;
  request.variant = variant;
  request.notes = source == "refit" ? std::string("refit") : "refit after an " + source;
  const RelearnResult r = server::Relearn(store_, versions_, config_, cancel_, request);
  if (r.batches == 0) {
    return Error(attractor_msg_ADMIN_STATUS_FAILED_PRECONDITION,
                 "skill \"" + skill + "\" has no stored batches to learn from" +
                     std::string(source == "refit" ? "" : " that are not excluded") +
                     " (its active version is kept)");
  }
  if (!r.added) {
    return Error(attractor_msg_ADMIN_STATUS_FAILED_PRECONDITION, source + ": " + r.failure);
  }
  const AddVersionResult& added = *r.added;
  if (added.info.status != VersionStatus::kOk) {
    ReplyData reply = Error(attractor_msg_ADMIN_STATUS_FAILED_PRECONDITION,
                            skill + " v" + std::to_string(added.info.version) +
                                " stored as failed: " + added.info.failure_reason);
    reply.payload_json = VersionJson(added.info).dump();
    return reply;
  }
  return Ok(skill + " v" + std::to_string(added.info.version) + " " + what + " from " +
                std::to_string(r.batches) + " batch(es) in " + core::FormatNumber(r.seconds) +
                " s (" + std::string(ToString(added.activation)) + ")",
            VersionJson(added.info));
}

json AdminService::BatchJson(const BatchRecord& b) {
  std::string status(ToString(b.status));
  std::string reason = b.error;
  if (b.review == BatchReview::kHeld) {
    status = "held";
    reason = b.review_reason;
  } else if (b.review == BatchReview::kExcluded) {
    status = "excluded";
    reason = b.review_reason;
  }
  json resemblance = nullptr;
  json warnings = json::array();
  if (!b.resemblance.empty()) {
    resemblance = json::parse(b.resemblance, nullptr, /*allow_exceptions=*/false);
    if (resemblance.is_discarded() || !resemblance.is_object()) {
      resemblance = nullptr;
    } else if (resemblance.contains("warnings")) {
      warnings = resemblance["warnings"];
      resemblance.erase("warnings");
    }
  }
  std::optional<std::int64_t> demos = b.demos;
  std::optional<std::int64_t> samples = b.samples;
  if (!demos || !samples) {
    // A batch stored before its size was kept (schema < 5): read from its payload.
    if (const std::optional<BatchRecord> full = store_.FindBatch(b.skill, b.key)) {
      try {
        const core::DemonstrationBatch parsed = core::ParseDemonstrations(full->payload);
        demos = parsed.demonstrations.size();
        samples = parsed.demonstrations.total_samples();
      } catch (const core::Error&) {
      }
    }
  }
  return json{{"batch_id", b.id},
              {"robot", b.key.robot},
              {"epoch", b.key.epoch},
              {"sequence", b.key.sequence},
              {"received_at", FormatTime(b.received_at_ms)},
              {"demos", demos ? json(*demos) : json(nullptr)},
              {"samples", samples ? json(*samples) : json(nullptr)},
              {"status", status},
              {"reason", reason},
              {"version", b.model_version.value_or(0)},
              {"resemblance", std::move(resemblance)},
              {"warnings", std::move(warnings)}};
}

ReplyData AdminService::ListBatches(const std::string& skill) {
  json list = json::array();
  for (const BatchRecord& b : store_.BatchSummaries(skill)) list.push_back(BatchJson(b));
  const std::string message = std::to_string(list.size()) + " batch(es)";
  return Ok(message, json{{"skill", skill}, {"batches", std::move(list)}});
}

ReplyData AdminService::ExportBatch(const Request& request, const std::string& skill) {
  const std::string text(reinterpret_cast<const char*>(request.payload._buffer),
                         request.payload._length);
  std::int64_t id = 0;
  const bool digits = !text.empty() && text.size() <= 18 &&
                      text.find_first_not_of("0123456789") == std::string::npos;
  if (digits) id = std::stoll(text);
  if (id <= 0) {
    return Error(attractor_msg_ADMIN_STATUS_INVALID_ARGUMENT,
                 "payload = \"" + core::ShownName(text) + "\": must be one batch id >= 1");
  }
  const std::optional<BatchRecord> b = store_.GetBatch(skill, id);
  if (!b) {
    return Error(
        attractor_msg_ADMIN_STATUS_NOT_FOUND,
        "batch_id = " + std::to_string(id) + ": skill \"" + skill + "\" has no such batch");
  }
  const std::string format = core::AsciiLower(dds::View(request.format));
  ReplyData r;
  if (format.empty() || format == "binary") {
    r.payload = b->payload;
  } else if (format == "json") {
    r.payload = core::DemonstrationsToJson(
        core::ParseDemonstrations(b->payload, {}, "stored batch " + std::to_string(id)));
  } else {
    return Error(attractor_msg_ADMIN_STATUS_INVALID_ARGUMENT,
                 "format = \"" + format + "\": must be \"binary\" or \"json\"");
  }
  r.message = skill + " batch " + std::to_string(id) + " exported";
  r.payload_json = BatchJson(*b).dump();
  return r;
}

ReplyData AdminService::Approve(const std::string& skill, std::int64_t version) {
  const Activation activation = store_.ApproveVersion(skill, version);
  publisher_.PublishActive(skill);
  signal_.Raise();
  scheduler_.Wake(skill);  // the batches that waited behind the candidate
  spdlog::info("{} v{} approved ({})", skill, version, ToString(activation));
  return Ok(skill + " v" + std::to_string(version) + " approved (" +
                std::string(ToString(activation)) + ")",
            VersionJson(store_.GetVersion(skill, version)->info));
}

ReplyData AdminService::Reject(const std::string& skill, std::int64_t version,
                               const std::string& sender) {
  store_.RejectVersion(
      skill, version,
      "its candidate v" + std::to_string(version) + " was rejected by " + core::ShownName(sender));
  signal_.Raise();
  scheduler_.Wake(skill);
  spdlog::info("{} v{} rejected by {}: its batches are excluded", skill, version,
               core::ShownName(sender));
  return Ok(skill + " v" + std::to_string(version) + " rejected: its batches are excluded",
            VersionJson(store_.GetVersion(skill, version)->info));
}

ReplyData AdminService::ExcludeOrInclude(const std::string& skill, const SkillJob& job) {
  const bool exclude = job.verb == attractor_msg_ADMIN_VERB_EXCLUDE;
  if (auto refused = RefuseWhilePending(skill, exclude ? "exclude" : "include")) return *refused;
  const std::vector<std::int64_t> changed =
      exclude ? store_.ExcludeBatches(skill, job.batches,
                                      "excluded by " + core::ShownName(job.request.sender))
              : store_.IncludeBatches(skill, job.batches);
  std::string ids;
  for (const std::int64_t id : changed) {
    if (!ids.empty()) ids += ',';
    ids += std::to_string(id);
  }
  spdlog::info("{}: batch(es) {} {} by {}", skill, ids.empty() ? "(none)" : ids,
               exclude ? "excluded" : "included", core::ShownName(job.request.sender));
  signal_.Raise();
  if (changed.empty()) {
    return Error(attractor_msg_ADMIN_STATUS_FAILED_PRECONDITION,
                 std::string("no batch changed: ") +
                     (exclude ? "they are excluded already" : "none of them is excluded") +
                     " (attractorctl batches " + skill + " shows them)");
  }
  ReplyData r = Relearn(
      skill, std::nullopt, exclude ? "exclude" : "include",
      exclude ? "learned without the excluded batches" : "learned with the included batches");
  if (r.status == attractor_msg_ADMIN_STATUS_OK) {
    r.message = "batch(es) " + ids + (exclude ? " excluded; " : " included; ") + r.message;
    json doc = json::parse(r.payload_json);
    doc["changed_batches"] = changed;
    r.payload_json = doc.dump();
  } else if (!exclude) {
    r.message = "batch(es) " + ids + " included, but: " + r.message;
  } else {
    r.message = "batch(es) " + ids + " excluded, but: " + r.message;
  }
  scheduler_.Wake(skill);  // an included queued batch is learned as usual
  return r;
}

}  // namespace attractor::server
