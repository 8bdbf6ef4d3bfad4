// The admin verbs: requests from attractorctl (or any client) on the admin topic, one reply each.
#include <spdlog/spdlog.h>

#include <algorithm>
#include <cctype>

#include "attractor/core/error.hpp"
#include "attractor/core/model_io.hpp"
#include "attractor/core/pipeline.hpp"
#include "daemon_internal.hpp"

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

std::string VerbName(attractor_msg_AdminVerb verb) {
  switch (verb) {
    case attractor_msg_ADMIN_VERB_STATUS:
      return "STATUS";
    case attractor_msg_ADMIN_VERB_LIST_SKILLS:
      return "LIST_SKILLS";
    case attractor_msg_ADMIN_VERB_LIST_VERSIONS:
      return "LIST_VERSIONS";
    case attractor_msg_ADMIN_VERB_SHOW:
      return "SHOW";
    case attractor_msg_ADMIN_VERB_PIN:
      return "PIN";
    case attractor_msg_ADMIN_VERB_UNPIN:
      return "UNPIN";
    case attractor_msg_ADMIN_VERB_ROLLBACK:
      return "ROLLBACK";
    case attractor_msg_ADMIN_VERB_EXPORT:
      return "EXPORT";
    case attractor_msg_ADMIN_VERB_IMPORT:
      return "IMPORT";
    case attractor_msg_ADMIN_VERB_REFIT:
      return "REFIT";
    case attractor_msg_ADMIN_VERB_DELETE:
      return "DELETE";
  }
  return "verb " + std::to_string(static_cast<int>(verb));
}

std::string Lower(std::string s) {
  std::transform(s.begin(), s.end(), s.begin(), [](unsigned char c) { return std::tolower(c); });
  return s;
}

json Optional(const std::optional<double>& v) { return v ? json(*v) : json(nullptr); }

}  // namespace

json Daemon::Impl::VersionJson(const ModelVersionInfo& info) {
  const std::optional<SkillInfo> skill = store.GetSkill(info.skill);
  const bool active = skill && skill->active_version && *skill->active_version == info.version;
  return json{{"skill", info.skill},
              {"version", info.version},
              {"parent_version", info.parent_version.value_or(0)},
              {"K", info.k},
              {"stable", info.stable},
              {"status", info.status == VersionStatus::kOk ? "ok" : "failed"},
              {"failure_reason", info.failure_reason},
              {"created_at", FormatTime(info.created_at_ms)},
              {"active", active}};
}

json Daemon::Impl::StatusJson() {
  std::lock_guard lock(mu);  // one snapshot of the store's view and the counters
  const std::vector<SkillInfo> infos = store.ListSkills();
  json skills_json = json::array();
  std::uint32_t depth = 0;
  for (const SkillInfo& info : infos) {
    json k{{"skill", info.name},
           {"active_version", info.active_version.value_or(0)},
           {"latest_version", info.latest_version.value_or(0)},
           {"pinned", info.pinned},
           {"queue_depth", 0},
           {"batches_accepted", 0},
           {"batches_duplicate", 0},
           {"batches_rejected", 0},
           {"models_failed", 0}};
    if (auto it = skills.find(info.name); it != skills.end()) {
      const SkillRuntime& rt = it->second;
      k["queue_depth"] = rt.queue_depth;
      k["batches_accepted"] = rt.accepted;
      k["batches_duplicate"] = rt.duplicate;
      k["batches_rejected"] = rt.rejected;
      k["models_failed"] = rt.failed;
      depth += rt.queue_depth;
    }
    skills_json.push_back(std::move(k));
  }
  json recent = json::array();
  const std::size_t first = timings.size() > 20 ? timings.size() - 20 : 0;
  for (std::size_t i = first; i < timings.size(); ++i) {
    const VersionTiming& t = timings[i];
    recent.push_back(json{{"skill", t.skill},
                          {"version", t.version},
                          {"batch", t.batch},
                          {"validate_s", t.validate_s},
                          {"persist_s", t.persist_s},
                          {"queued_s", t.queued_s},
                          {"learn_s", t.learn_s},
                          {"store_s", t.store_s},
                          {"publish_s", t.publish_s}});
  }
  return json{{"daemon_id", config.daemon_id},
              {"recent", std::move(recent)},
              {"started_at", FormatTime(started_at_ms)},
              {"uptime_s", SecondsSince(started_steady)},
              {"queue_depth", depth},
              {"batches_accepted", counters.batches_accepted},
              {"batches_duplicate", counters.batches_duplicate},
              {"batches_rejected", counters.batches_rejected},
              {"models_published", counters.models_published},
              {"models_failed", counters.models_failed},
              {"admin_requests", counters.admin_requests},
              {"last_error", last_error},
              {"skills", std::move(skills_json)}};
}

void Daemon::Impl::AdminLoop() {
  Serve(
      request_reader, "admin", [this](const Request& request) { HandleRequest(request); },
      [this](const Request&, const char* error) { NoteError(std::string("admin: ") + error); });
}

void Daemon::Impl::Reply(const RequestKey& key, ReplyData data) {
  dds::Message<attractor_msg_AdminReply> reply;
  reply->header.stamp = dds::WireNow();
  reply->header.frame_id = dds::DupString("");
  reply->requester = dds::DupString(key.first);
  reply->request_id = key.second;
  reply->status = data.status;
  reply->message = dds::DupString(data.message);
  reply->payload_json = dds::DupString(data.payload_json);
  if (!data.payload.empty()) {
    reply->payload._buffer = static_cast<std::uint8_t*>(dds_alloc(data.payload.size()));
    std::copy(data.payload.begin(), data.payload.end(), reply->payload._buffer);
    reply->payload._length = reply->payload._maximum =
        static_cast<std::uint32_t>(data.payload.size());
    reply->payload._release = true;
  }
  {
    std::lock_guard lock(reply_mu);
    in_progress.erase(key);
    if (replies.emplace(key, CachedReply{data}).second) reply_order.push_back(key);
    while (reply_order.size() > static_cast<std::size_t>(config.admin_reply_cache)) {
      replies.erase(reply_order.front());
      reply_order.pop_front();
    }
  }
  reply_writer.Write(reply.get());
}

void Daemon::Impl::HandleRequest(const Request& request) {
  const RequestKey key{std::string(dds::View(request.requester)), request.request_id};
  std::optional<ReplyData> cached;
  {
    std::lock_guard lock(reply_mu);
    if (auto it = replies.find(key); it != replies.end()) {
      cached = it->second.data;
    } else if (in_progress.count(key) != 0) {
      return;  // queued to a skill's learning; its reply comes when done
    } else {
      in_progress.insert(key);
    }
  }
  if (cached) {
    // A repeat of an answered request (its first reply may have been missed): the same reply.
    spdlog::debug("admin request {}#{} repeated: reply re-sent", key.first, key.second);
    Reply(key, std::move(*cached));
    return;
  }
  {
    std::lock_guard lock(mu);
    ++counters.admin_requests;
  }
  spdlog::info("admin {} from {}#{} (skill \"{}\", version {}, variant \"{}\")",
               VerbName(request.verb), key.first, key.second, dds::View(request.skill),
               request.version, dds::View(request.variant));
  std::optional<ReplyData> reply;
  try {
    reply = Dispatch(request, key);
  } catch (const core::InvalidArgument& e) {
    reply = Error(attractor_msg_ADMIN_STATUS_INVALID_ARGUMENT, e.what());
  } catch (const std::exception& e) {
    reply = Error(attractor_msg_ADMIN_STATUS_INTERNAL, e.what());
    NoteError("admin " + VerbName(request.verb) + ": " + e.what());
  }
  if (reply) Reply(key, std::move(*reply));
}

std::optional<ReplyData> Daemon::Impl::Dispatch(const Request& request, const RequestKey& key) {
  const std::string skill(dds::View(request.skill));
  const auto version = static_cast<std::int64_t>(request.version);
  auto need_skill = [&]() -> std::optional<ReplyData> {
    try {
      dds::ValidateSkillName(skill);
    } catch (const core::InvalidArgument& e) {
      return Error(attractor_msg_ADMIN_STATUS_INVALID_ARGUMENT, e.what());
    }
    if (!store.GetSkill(skill)) {
      return Error(attractor_msg_ADMIN_STATUS_NOT_FOUND,
                   "skill = \"" + skill + "\": no such skill");
    }
    return std::nullopt;
  };
  auto active_json = [&](const std::string& what) {
    const std::optional<SkillInfo> info = store.GetSkill(skill);
    const std::int64_t active = info && info->active_version ? *info->active_version : 0;
    return Ok(what, json{{"skill", skill},
                         {"active_version", active},
                         {"pinned", info ? info->pinned : false}});
  };
  // The version a verb names: 0 = the active one.
  auto resolve = [&](std::int64_t v) -> std::optional<std::int64_t> {
    if (v != 0) return v;
    return store.ActiveVersion(skill);
  };

  switch (request.verb) {
    case attractor_msg_ADMIN_VERB_STATUS:
      return Ok("ok", StatusJson());

    case attractor_msg_ADMIN_VERB_LIST_SKILLS: {
      json list = json::array();
      for (const SkillInfo& info : store.ListSkills()) {
        const StoreCounts c = store.Counts(info.name);
        std::uint32_t depth = 0;
        {
          std::lock_guard lock(mu);
          if (auto it = skills.find(info.name); it != skills.end()) depth = it->second.queue_depth;
        }
        list.push_back(json{{"skill", info.name},
                            {"active_version", info.active_version.value_or(0)},
                            {"latest_version", info.latest_version.value_or(0)},
                            {"pinned", info.pinned},
                            {"created_at", FormatTime(info.created_at_ms)},
                            {"batches", c.batches_queued + c.batches_learned + c.batches_failed},
                            {"queue_depth", depth}});
      }
      return Ok(std::to_string(list.size()) + " skill(s)", json{{"skills", std::move(list)}});
    }

    case attractor_msg_ADMIN_VERB_LIST_VERSIONS: {
      if (auto e = need_skill()) return e;
      json list = json::array();
      for (const ModelVersionInfo& info : store.ListVersions(skill))
        list.push_back(VersionJson(info));
      return Ok(std::to_string(list.size()) + " version(s)",
                json{{"skill", skill}, {"versions", std::move(list)}});
    }

    case attractor_msg_ADMIN_VERB_SHOW:
    case attractor_msg_ADMIN_VERB_EXPORT: {
      if (auto e = need_skill()) return e;
      const std::optional<std::int64_t> v = resolve(version);
      if (!v) {
        return Error(attractor_msg_ADMIN_STATUS_NOT_FOUND,
                     "skill \"" + skill + "\" has no active version yet; name one (version)");
      }
      const std::optional<ModelVersion> stored = store.GetVersion(skill, *v);
      if (!stored) {
        return Error(
            attractor_msg_ADMIN_STATUS_NOT_FOUND,
            "version = " + std::to_string(*v) + ": skill \"" + skill + "\" has no such version");
      }
      json doc = VersionJson(stored->info);
      core::LoadOptions lenient;
      lenient.require_stable = false;
      const core::ModelFile model =
          core::ParseModel(stored->payload, lenient, skill + " v" + std::to_string(*v));
      if (request.verb == attractor_msg_ADMIN_VERB_EXPORT) {
        const std::string format = Lower(std::string(dds::View(request.variant)));
        ReplyData r;
        if (format.empty() || format == "binary") {
          r.payload = stored->payload;
        } else if (format == "json") {
          r.payload = core::ModelToJson(model);
        } else {
          return Error(attractor_msg_ADMIN_STATUS_INVALID_ARGUMENT,
                       "variant = \"" + format + "\": must be \"binary\" or \"json\"");
        }
        r.message = skill + " v" + std::to_string(*v) + " exported";
        r.payload_json = doc.dump();
        return r;
      }
      const core::LpvDsParameters& p = model.params;
      const core::StabilityReport report = core::CheckStability(p);
      const core::TrainingMetrics& m = model.metadata.metrics;
      doc["dim"] = p.dim();
      doc["attractor"] = std::vector<double>(p.attractor.data(), p.attractor.data() + p.dim());
      doc["variant"] = model.metadata.variant ? std::string(core::ToString(*model.metadata.variant))
                                              : std::string();
      doc["clustering"] =
          model.metadata.method ? std::string(core::ToString(*model.metadata.method)) : "";
      doc["seed"] = model.metadata.seed;
      doc["stability_margin"] = p.stability_margin;
      doc["lyapunov"] = std::string(core::ToString(p.lyapunov));
      doc["n_points"] = model.metadata.n_points;
      doc["metrics"] = json{{"rmse", Optional(m.rmse)},
                            {"edot", Optional(m.e_dot)},
                            {"dtwd", Optional(m.dtwd)},
                            {"fit_time_s", Optional(m.fit_time_s)},
                            {"converged_fraction", Optional(m.converged_fraction)},
                            {"max_final_distance", Optional(m.max_final_distance)}};
      doc["max_eigenvalue"] = report.max_eigenvalue;
      json learned = json::array();
      for (const BatchRecord& b : store.ListBatches(skill)) {
        if (b.model_version && *b.model_version == *v) {
          learned.push_back(json{{"robot", b.key.robot},
                                 {"epoch", b.key.epoch},
                                 {"sequence", b.key.sequence},
                                 {"status", ToString(b.status)}});
        }
      }
      doc["learned_batches"] = std::move(learned);
      return Ok(skill + " v" + std::to_string(*v), doc);
    }

    case attractor_msg_ADMIN_VERB_PIN:
    case attractor_msg_ADMIN_VERB_ROLLBACK: {
      if (auto e = need_skill()) return e;
      const bool pin = request.verb == attractor_msg_ADMIN_VERB_PIN;
      if (pin && version == 0) {
        return Error(attractor_msg_ADMIN_STATUS_INVALID_ARGUMENT,
                     "version = 0: PIN needs the version to make active (>= 1)");
      }
      if (version != 0) {
        const std::optional<ModelVersion> stored = store.GetVersion(skill, version);
        if (!stored) {
          return Error(attractor_msg_ADMIN_STATUS_NOT_FOUND,
                       "version = " + std::to_string(version) + ": skill \"" + skill +
                           "\" has no such version");
        }
        if (stored->info.status != VersionStatus::kOk) {
          return Error(attractor_msg_ADMIN_STATUS_FAILED_PRECONDITION,
                       "version = " + std::to_string(version) +
                           ": failed its checks and can never be active (" +
                           stored->info.failure_reason + ")");
        }
        store.SetActive(skill, version);
      } else {
        try {
          store.Rollback(skill);
        } catch (const core::InvalidArgument& e) {
          return Error(attractor_msg_ADMIN_STATUS_FAILED_PRECONDITION, e.what());
        }
      }
      PublishActive(skill);
      MarkStatusDirty();
      const std::int64_t active = store.ActiveVersion(skill).value_or(0);
      return active_json(skill + ": v" + std::to_string(active) + " active and pinned");
    }

    case attractor_msg_ADMIN_VERB_UNPIN: {
      if (auto e = need_skill()) return e;
      store.Unpin(skill);
      PublishActive(skill);
      MarkStatusDirty();
      return active_json(skill + ": unpinned, following the newest version");
    }

    case attractor_msg_ADMIN_VERB_REFIT:
    case attractor_msg_ADMIN_VERB_IMPORT:
    case attractor_msg_ADMIN_VERB_DELETE: {
      SkillJob job;
      job.request = key;
      job.verb = request.verb;
      if (request.verb == attractor_msg_ADMIN_VERB_IMPORT) {
        try {
          dds::ValidateSkillName(skill);
        } catch (const core::InvalidArgument& e) {
          return Error(attractor_msg_ADMIN_STATUS_INVALID_ARGUMENT, e.what());
        }
        const std::string bytes(reinterpret_cast<const char*>(request.payload._buffer),
                                request.payload._length);
        const std::string format = Lower(std::string(dds::View(request.variant)));
        core::ModelFile model;
        try {
          if (format.empty() || format == "binary") {
            model = core::ParseModel(bytes, {}, "payload");
          } else if (format == "json") {
            model = core::ModelFromJson(bytes, {}, "payload");
          } else {
            return Error(attractor_msg_ADMIN_STATUS_INVALID_ARGUMENT,
                         "variant = \"" + format + "\": must be \"binary\" or \"json\"");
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
        {
          std::lock_guard lock(mu);
          if (auto it = skills.find(skill);
              it != skills.end() && it->second.dim && *it->second.dim != model.params.dim()) {
            return Error(attractor_msg_ADMIN_STATUS_FAILED_PRECONDITION,
                         "payload: dim = " + std::to_string(model.params.dim()) + ": skill \"" +
                             skill + "\" has dimension " + std::to_string(*it->second.dim));
          }
        }
        job.model = std::move(model);
      } else {
        if (auto e = need_skill()) return e;
      }
      if (request.verb == attractor_msg_ADMIN_VERB_REFIT) {
        const std::string variant(dds::View(request.variant));
        if (!variant.empty()) {
          core::StabilityVariant v;
          try {
            v = core::ParseStabilityVariant(variant);
          } catch (const core::InvalidArgument&) {
            return Error(attractor_msg_ADMIN_STATUS_INVALID_ARGUMENT,
                         "variant = \"" + variant + "\": must be O1 or O3");
          }
          if (v == core::StabilityVariant::kO2) {
            return Error(attractor_msg_ADMIN_STATUS_INVALID_ARGUMENT,
                         "variant = \"" + variant + "\": must be O1 or O3");
          }
          job.variant = v;
        }
      }
      std::lock_guard lock(mu);
      SkillRuntime& rt = skills[skill];
      rt.jobs.push_back(std::move(job));
      Schedule(skill);
      return std::nullopt;
    }
  }
  return Error(
      attractor_msg_ADMIN_STATUS_UNIMPLEMENTED,
      "verb = " + std::to_string(static_cast<int>(request.verb)) + ": unknown to this daemon");
}

// Runs on the skill's learning worker, so that it is ordered with the skill's batches.
void Daemon::Impl::RunJob(const std::string& skill, SkillJob job) {
  ReplyData reply;
  try {
    switch (job.verb) {
      case attractor_msg_ADMIN_VERB_DELETE: {
        const DeleteOutcome outcome = store.DeleteSkill(skill);
        PublishActive(skill);
        {
          std::lock_guard lock(mu);
          SkillRuntime& rt = skills[skill];
          rt.dim.reset();
          rt.attractor.reset();
          rt.queue_depth = 0;
          rt.ingest.clear();
          status_dirty = true;
        }
        status_cv.notify_all();
        reply = Ok(outcome == DeleteOutcome::kDeleted ? skill + " deleted" : skill + " was gone",
                   json{{"skill", skill}, {"active_version", 0}, {"pinned", false}});
        spdlog::info("{} deleted", skill);
        break;
      }
      case attractor_msg_ADMIN_VERB_IMPORT: {
        core::ModelFile model = std::move(*job.model);
        const std::optional<SkillInfo> info = store.GetSkill(skill);
        const std::int64_t next = info && info->latest_version ? *info->latest_version + 1 : 1;
        model.metadata.skill = skill;
        model.metadata.version = static_cast<std::uint64_t>(next);
        model.metadata.parent_version = 0;
        model.metadata.created_at_unix_ms = dds::UnixMillisNow();
        model.metadata.notes = "imported";
        core::LearnerState state =
            core::StartLearner(model, static_cast<double>(model.metadata.n_points));
        NewModelVersion nv;
        nv.k = model.params.size();
        nv.stable = true;
        nv.payload = core::SerializeModel(model);
        nv.created_at_ms = model.metadata.created_at_unix_ms;
        nv.learner_state = core::SerializeLearnerState(state);
        const AddVersionResult added = StoreVersion(skill, std::move(nv), nullptr);
        {
          std::lock_guard lock(mu);
          SkillRuntime& rt = skills[skill];
          rt.dim = model.params.dim();
          rt.attractor = model.params.attractor;
        }
        reply = Ok(skill + " v" + std::to_string(added.info.version) + " imported (" +
                       std::string(ToString(added.activation)) + ")",
                   VersionJson(added.info));
        break;
      }
      case attractor_msg_ADMIN_VERB_REFIT: {
        const auto t0 = SteadyClock::now();
        std::vector<core::Trajectory> all;
        const std::vector<BatchRecord> batches = store.ListBatches(skill);
        std::vector<std::int64_t> pending;
        for (const BatchRecord& b : batches) {
          if (b.status == BatchStatus::kQueued) pending.push_back(b.id);
          const core::DemonstrationBatch batch = core::ParseDemonstrations(b.payload);
          for (core::Trajectory t : batch.demonstrations.trajectories()) {
            t.id = static_cast<int>(all.size());
            all.push_back(std::move(t));
          }
        }
        if (all.empty()) {
          reply = Error(attractor_msg_ADMIN_STATUS_FAILED_PRECONDITION,
                        "skill \"" + skill + "\" has no stored batches to refit from");
          break;
        }
        const core::Demonstrations demos(std::move(all));
        const core::FitOptions options = config.MakeFitOptions(job.variant);
        const core::FitResult fit = core::FitModel(demos, options);
        if (fit.summary.termination == core::FitTermination::kFailed) {
          reply = Error(attractor_msg_ADMIN_STATUS_FAILED_PRECONDITION,
                        "refit failed: " + fit.summary.message);
          break;
        }
        const std::optional<SkillInfo> info = store.GetSkill(skill);
        const std::int64_t next = info && info->latest_version ? *info->latest_version + 1 : 1;
        core::ModelFile file = core::ModelFileFromFit(fit, options);
        core::ModelMetadata& m = file.metadata;
        m.skill = skill;
        m.version = static_cast<std::uint64_t>(next);
        m.parent_version =
            static_cast<std::uint64_t>(info && info->active_version ? *info->active_version : 0);
        m.created_at_unix_ms = dds::UnixMillisNow();
        m.notes = "refit from " + std::to_string(batches.size()) + " batch(es)";
        NewModelVersion nv;
        if (m.parent_version != 0) nv.parent_version = static_cast<std::int64_t>(m.parent_version);
        nv.k = file.params.size();
        nv.payload = core::SerializeModel(file);
        nv.created_at_ms = m.created_at_unix_ms;
        nv.learned_batches = pending;
        if (fit.summary.termination == core::FitTermination::kStable) {
          core::LearnerState state = core::StartLearner(fit, options);
          state.model = file;
          nv.learner_state = core::SerializeLearnerState(state);
          nv.stable = true;
        } else {
          nv.status = VersionStatus::kFailed;
          nv.failure_reason = "unstable: " + fit.summary.message;
        }
        const bool ok = nv.status == VersionStatus::kOk;
        const AddVersionResult added = StoreVersion(skill, std::move(nv), nullptr);
        if (ok) {
          reply = Ok(skill + " v" + std::to_string(added.info.version) + " refitted from " +
                         std::to_string(batches.size()) + " batch(es) in " +
                         std::to_string(SecondsSince(t0)) + " s (" +
                         std::string(ToString(added.activation)) + ")",
                     VersionJson(added.info));
        } else {
          reply = Error(attractor_msg_ADMIN_STATUS_FAILED_PRECONDITION,
                        skill + " v" + std::to_string(added.info.version) +
                            " stored as failed: " + added.info.failure_reason);
          reply.payload_json = VersionJson(added.info).dump();
        }
        break;
      }
      default:
        reply = Error(attractor_msg_ADMIN_STATUS_INTERNAL, "not a queued verb");
    }
  } catch (const core::InvalidArgument& e) {
    reply = Error(attractor_msg_ADMIN_STATUS_INVALID_ARGUMENT, e.what());
  } catch (const std::exception& e) {
    reply = Error(attractor_msg_ADMIN_STATUS_INTERNAL, e.what());
    NoteError("admin " + VerbName(job.verb) + " of " + skill + ": " + e.what());
  }
  try {
    Reply(job.request, std::move(reply));
  } catch (const std::exception& e) {
    NoteError(std::string("admin reply: ") + e.what());
  }
}

}  // namespace attractor::server
