// attractor.Client: the daemon from Python, as attractorctl's daemon verbs reach it (the same
// admin requests, batch publisher and model subscriber of the C++ client library).
#include <attractor.h>

#include <chrono>
#include <condition_variable>
#include <deque>
#include <map>
#include <mutex>

#include "attractor/client/admin_client.hpp"
#include "attractor/client/batch_ids.hpp"
#include "attractor/client/batch_publisher.hpp"
#include "attractor/client/model_subscriber.hpp"
#include "attractor/dds/entity.hpp"
#include "attractor/dds/security.hpp"
#include "attractor/model/format.hpp"
#include "attractor/model/names.hpp"
#include "bindings.hpp"

namespace attractor::python {
namespace {

using Clock = std::chrono::steady_clock;
using client::AdminVerb;

std::chrono::nanoseconds Seconds(double s, const char* name) {
  ATTRACTOR_THROW_UNLESS(std::isfinite(s) && s > 0.0,
                         std::string(name) + " = " + core::FormatNumber(s) +
                             ": must be a finite number of seconds > 0");
  return std::chrono::duration_cast<std::chrono::nanoseconds>(
      std::chrono::duration<double>(std::min(s, 1e9)));
}

// New versions of one skill, as the latched model topic delivers them (the current one first).
class Subscription {
 public:
  Subscription(const dds::Participant& participant, const std::string& skill,
               std::optional<std::uint64_t> pin, std::optional<double> timeout)
      : timeout_(timeout) {
    client::ModelSubscriberOptions o;
    o.skill = skill;
    o.pin_version = pin;
    o.on_model = [this](const std::shared_ptr<const client::LoadedModel>& model) {
      {
        const std::lock_guard lock(mutex_);
        queue_.push_back(model);
      }
      ready_.notify_all();
    };
    subscriber_ = std::make_unique<client::ModelSubscriber>(participant, std::move(o));
  }

  // The next version, waiting at most `timeout` (None: the subscription's; unset: forever);
  // nullptr when none came. Waits in slices, so that Ctrl-C interrupts it.
  std::shared_ptr<const client::LoadedModel> Next(std::optional<double> timeout) {
    const std::optional<double> limit = timeout ? timeout : timeout_;
    const Clock::time_point deadline =
        limit ? Clock::now() + Seconds(*limit, "timeout") : Clock::time_point::max();
    for (;;) {
      {
        py::gil_scoped_release release;
        std::unique_lock lock(mutex_);
        const auto until = std::min(Clock::now() + std::chrono::milliseconds(100), deadline);
        ready_.wait_until(lock, until, [this] { return !queue_.empty(); });
        if (!queue_.empty()) {
          auto model = queue_.front();
          queue_.pop_front();
          return model;
        }
      }
      if (PyErr_CheckSignals() != 0) throw py::error_already_set();
      if (Clock::now() >= deadline) return nullptr;
    }
  }

  std::uint64_t rejected() const { return subscriber_->rejected(); }

 private:
  std::optional<double> timeout_;
  std::mutex mutex_;
  std::condition_variable ready_;
  std::deque<std::shared_ptr<const client::LoadedModel>> queue_;
  std::unique_ptr<client::ModelSubscriber> subscriber_;
};

std::shared_ptr<Model> ToModel(const client::LoadedModel& loaded) {
  return std::make_shared<Model>(loaded.file);
}

class Client {
 public:
  Client(std::optional<std::uint32_t> domain, const py::object& identity, bool require_security,
         double timeout)
      : domain_(domain), timeout_s_(timeout) {
    Seconds(timeout, "timeout");
    if (domain) {
      ATTRACTOR_THROW_UNLESS(*domain <= 232, "domain = " + std::to_string(*domain) +
                                                 ": must be a DDS domain id, 0..232");
    }
    if (!identity.is_none()) dds::UseIdentity(PathText(identity));
    if (require_security) dds::RequireSecurity("Client(require_security=True)");
    py::gil_scoped_release release;
    participant_.emplace(domain ? static_cast<dds_domainid_t>(*domain) : DDS_DOMAIN_DEFAULT);
  }

  const dds::Participant& participant() const { return *participant_; }

  // One admin exchange: the reply's JSON payload, or an exception with the CLI's message.
  nlohmann::json Ask(const client::AdminCall& call, std::optional<double> timeout,
                     std::string* bytes = nullptr) {
    const double seconds = timeout.value_or(timeout_s_);
    const auto limit = Seconds(seconds, "timeout");
    const std::string verb(dds::SpecOf(call.verb).command);
    // The admin side is made at the first admin call (under the GIL, so once): a robot's
    // identity, which may only submit and subscribe, makes a Client too, and is refused here.
    if (!admin_) admin_ = std::make_unique<client::AdminClient>(*participant_);
    client::AdminResult r;
    {
      py::gil_scoped_release release;
      r = admin_->Call(call, limit);
    }
    if (!r.replied) {
      throw NoAnswer(verb + ": no reply from the daemon within " + core::FormatNumber(seconds) +
                     " s on " + DomainText() +
                     " (is attractord running with the same domain and CYCLONEDDS_URI? raise "
                     "timeout for slow verbs such as refit; " +
                     dds::NoAnswerHint(participant_->profile()) + ")");
    }
    if (r.status != client::AdminStatus::kOk) {
      const std::string status(client::ToString(r.status));
      throw AdminRefused(verb + ": " + status + ": " + r.message, status);
    }
    if (bytes != nullptr) *bytes = r.payload;
    if (r.payload_json.empty()) return nlohmann::json::object();
    try {
      return nlohmann::json::parse(r.payload_json);
    } catch (const nlohmann::json::exception& e) {
      throw core::Error(verb + ": the daemon's payload_json is not JSON: " + e.what());
    }
  }

  py::object Verb(AdminVerb verb, const std::string& skill, std::uint64_t version,
                  std::optional<double> timeout, const char* key = nullptr) {
    client::AdminCall call;
    call.verb = verb;
    if (!skill.empty() || dds::SpecOf(verb).fields.skill) {
      core::ValidateSkillName(skill, "skill");
      call.skill = skill;
    }
    call.version = version;
    const nlohmann::json payload = Ask(call, timeout);
    if (key == nullptr) return JsonToPython(payload);
    const auto it = payload.find(key);
    return it == payload.end() ? py::object(py::list()) : JsonToPython(*it);
  }

  py::object Call(client::AdminCall call, std::optional<double> timeout) {
    core::ValidateSkillName(call.skill, "skill");
    return JsonToPython(Ask(call, timeout));
  }

  std::shared_ptr<Model> FetchModel(const std::string& skill, std::uint64_t version,
                                    std::optional<double> timeout) {
    core::ValidateSkillName(skill, "skill");
    client::AdminCall call;
    call.verb = AdminVerb::kExport;
    call.skill = skill;
    call.version = version;
    call.format = "binary";
    std::string bytes;
    const nlohmann::json payload = Ask(call, timeout, &bytes);
    const std::string label = skill + " v" + payload.value("version", nlohmann::json(0)).dump();
    core::LoadOptions lenient;
    lenient.require_stable = false;
    auto model = std::make_shared<Model>(core::ParseModel(bytes, lenient, label));
    model->RequireStable(label);
    return model;
  }

  py::object Submit(const std::string& skill, const core::Demonstrations& demos,
                    const py::object& batch_id, bool wait, const std::string& robot,
                    std::optional<double> timeout) {
    core::ValidateSkillName(skill, "skill");
    ATTRACTOR_THROW_UNLESS(!demos.empty(), "demos: no demonstrations to send");
    const std::string producer = robot.empty() ? client::DefaultRobotName("python") : robot;
    std::optional<std::string> id_text;
    if (!batch_id.is_none()) id_text = std::string(py::str(batch_id));
    const core::BatchId id = client::MakeBatchId(id_text, producer, !robot.empty(), "batch_id");
    core::ValidateId(id.robot, "robot");
    const double seconds = timeout.value_or(std::max(timeout_s_, wait ? 120.0 : 0.0));
    const auto limit = Seconds(seconds, "timeout");
    client::AckResult ack;
    std::optional<client::BatchOutcome> outcome;
    {
      py::gil_scoped_release release;
      client::BatchPublisherOptions o;
      o.robot = id.robot;
      o.epoch = id.epoch;
      o.first_sequence = id.sequence;
      client::BatchPublisher publisher(*participant_, o);
      const auto t0 = Clock::now();
      ack = publisher.Submit(skill, demos, limit, id);
      const bool stored =
          ack.status == client::AckStatus::kAccepted || ack.status == client::AckStatus::kDuplicate;
      if (wait && stored) {
        const auto left = limit - (Clock::now() - t0);
        outcome = publisher.WaitForOutcome(ack, std::max<std::chrono::nanoseconds>(left, {}));
      }
    }
    const std::string label = core::BatchLabel(skill, id.robot, id.epoch, id.sequence);
    switch (ack.status) {
      case client::AckStatus::kRejected:
        throw BatchRefused("submit: batch " + label + " rejected: " + ack.reason);
      case client::AckStatus::kUnavailable:
        throw NoAnswer("submit: batch " + label + " not stored: " + ack.reason);
      case client::AckStatus::kTimeout:
        throw NoAnswer("submit: no acknowledgement of batch " + label + " within " +
                       core::FormatNumber(seconds) + " s on " + DomainText() + " (" +
                       std::to_string(ack.sends) +
                       " send(s); is attractord running with the same domain and "
                       "CYCLONEDDS_URI?)");
      case client::AckStatus::kAccepted:
      case client::AckStatus::kDuplicate:
        break;
    }
    nlohmann::json line{{"skill", skill},
                        {"batch_id", id_text ? nlohmann::json(*id_text) : nlohmann::json(nullptr)},
                        {"robot", id.robot},
                        {"epoch", id.epoch},
                        {"sequence", id.sequence},
                        {"status", std::string(client::ToString(ack.status))},
                        {"reason", ack.reason},
                        {"model_version", ack.model_version},
                        {"sends", ack.sends},
                        {"demos", demos.size()},
                        {"samples", demos.total_samples()}};
    if (wait) {
      line["outcome"] = {
          {"status", outcome ? std::string(client::ToString(outcome->kind)) : std::string("none")},
          {"version", outcome ? outcome->version : 0},
          {"active", outcome && outcome->active},
          {"reason", outcome ? outcome->reason : std::string()}};
    }
    return JsonToPython(line);
  }

  std::string DomainText() const {
    return domain_ ? "DDS domain " + std::to_string(*domain_)
                   : std::string("the default DDS domain");
  }

  double timeout() const { return timeout_s_; }
  std::optional<std::uint32_t> domain() const { return domain_; }

 private:
  std::optional<std::uint32_t> domain_;
  double timeout_s_;
  std::optional<dds::Participant> participant_;
  std::unique_ptr<client::AdminClient> admin_;
};

std::string BatchIdList(const std::vector<std::uint64_t>& ids) {
  ATTRACTOR_THROW_UNLESS(!ids.empty(), "batch_ids = []: give at least one batch id");
  std::string text;
  for (const std::uint64_t id : ids) {
    ATTRACTOR_THROW_UNLESS(id >= 1,
                           "batch_ids: 0 is not a batch id (they start at 1, as "
                           "Client.batches lists them)");
    if (!text.empty()) text += ',';
    text += std::to_string(id);
  }
  return text;
}

client::AdminCall Call(AdminVerb verb, const std::string& skill, std::uint64_t version = 0) {
  client::AdminCall c;
  c.verb = verb;
  c.skill = skill;
  c.version = version;
  return c;
}

}  // namespace

void BindClient(py::module_& m) {
  py::class_<Subscription, std::shared_ptr<Subscription>>(
      m, "Subscription",
      "New versions of a skill, as Model objects: the current one first (the latched model "
      "topic), then each one the daemon publishes. Iterate over it, or call next(timeout).")
      .def("__iter__", [](const std::shared_ptr<Subscription>& s) { return s; })
      .def("__next__",
           [](Subscription& s) {
             auto model = s.Next(std::nullopt);
             if (!model) throw py::stop_iteration();
             return ToModel(*model);
           })
      .def(
          "next",
          [](Subscription& s, std::optional<double> timeout) -> py::object {
            auto model = s.Next(timeout);
            return model ? py::cast(ToModel(*model)) : py::none();
          },
          py::arg("timeout") = py::none(),
          "The next version, or None when none came within timeout seconds.")
      .def_property_readonly("rejected", &Subscription::rejected,
                             "Samples refused (invalid or unstable models of the skill).");

  py::class_<Client, std::shared_ptr<Client>>(
      m, "Client",
      "The daemon (attractord) over DDS: submit batches, read skills and versions, fetch and "
      "follow models, and the operator's verbs, as attractorctl. domain: the DDS domain id "
      "(default: the Cyclone configuration's, normally 0); identity: a DDS Security identity "
      "folder (deploy/security/make-identities.sh), process-wide as attractorctl's --identity; "
      "timeout: seconds to wait for a reply. Errors: NoAnswerError (a TimeoutError), "
      "NotFound, FailedPrecondition, PermissionDenied, InvalidArgument, BatchRejected.")
      .def(py::init([](std::optional<std::uint32_t> domain, const py::object& identity,
                       bool require_security, double timeout) {
             return std::make_shared<Client>(domain, identity, require_security, timeout);
           }),
           py::arg("domain") = py::none(), py::arg("identity") = py::none(), py::kw_only(),
           py::arg("require_security") = false, py::arg("timeout") = 10.0)
      .def_property_readonly("domain", &Client::domain)
      .def_property_readonly("timeout", &Client::timeout)
      .def_property_readonly(
          "profile",
          [](const Client& c) {
            const dds::SecurityProfile& p = c.participant().profile();
            py::dict d;
            d["secured"] = p.secured;
            d["name"] = p.name;
            d["description"] = p.StartLine();
            return d;
          },
          "The DDS profile this client runs under (secured or plain, the identity's name).")
      .def("submit", &Client::Submit, py::arg("skill"), py::arg("demos"),
           py::arg("batch_id") = py::none(), py::arg("wait") = true, py::kw_only(),
           py::arg("robot") = "", py::arg("timeout") = py::none(),
           "Sends demonstrations as one batch of the skill, re-sending until the daemon "
           "acknowledges it, and (wait=True) waits for its outcome: a dict as attractorctl "
           "--json submit --wait prints (status, robot, epoch, sequence, outcome: learned / "
           "held / failed / none, version, active, reason). batch_id: text such as \"b45\", a "
           "number, or ROBOT/EPOCH/SEQUENCE (a re-send is the same batch); default a new one. "
           "robot: the producer's name (default the identity's, else python-<host>). Raises "
           "BatchRejected with the daemon's reason, NoAnswerError without an answer.")
      .def(
          "status",
          [](Client& c, std::optional<double> t) { return c.Verb(AdminVerb::kStatus, "", 0, t); },
          py::arg("timeout") = py::none(), "The daemon's status (attractorctl --json status).")
      .def(
          "skills",
          [](Client& c, std::optional<double> t) {
            return c.Verb(AdminVerb::kListSkills, "", 0, t, "skills");
          },
          py::arg("timeout") = py::none(), "Every skill, as a list of dicts.")
      .def(
          "versions",
          [](Client& c, const std::string& skill, std::optional<double> t) {
            return c.Verb(AdminVerb::kListVersions, skill, 0, t, "versions");
          },
          py::arg("skill"), py::arg("timeout") = py::none(),
          "The skill's versions, oldest first, as a list of dicts.")
      .def(
          "show",
          [](Client& c, const std::string& skill, std::optional<std::uint64_t> version,
             std::optional<double> t) {
            return c.Verb(AdminVerb::kShow, skill, version.value_or(0), t);
          },
          py::arg("skill"), py::arg("version") = py::none(), py::arg("timeout") = py::none(),
          "One version's record (default the active one), with its lineage.")
      .def(
          "batches",
          [](Client& c, const std::string& skill, std::optional<double> t) {
            return c.Verb(AdminVerb::kListBatches, skill, 0, t, "batches");
          },
          py::arg("skill"), py::arg("timeout") = py::none(),
          "Every stored batch of the skill, oldest first (attractorctl batches).")
      .def(
          "model",
          [](Client& c, const std::string& skill, std::optional<std::uint64_t> version,
             std::optional<double> t) { return c.FetchModel(skill, version.value_or(0), t); },
          py::arg("skill"), py::arg("version") = py::none(), py::arg("timeout") = py::none(),
          "The skill's model (default the active version) as a Model.")
      .def(
          "subscribe",
          [](const Client& c, const std::string& skill, std::optional<std::uint64_t> version,
             std::optional<double> timeout) {
            core::ValidateSkillName(skill, "skill");
            if (timeout) Seconds(*timeout, "timeout");
            return std::make_shared<Subscription>(c.participant(), skill, version, timeout);
          },
          py::arg("skill"), py::kw_only(), py::arg("version") = py::none(),
          py::arg("timeout") = py::none(),
          "An iterator of the skill's versions as the daemon publishes them (the current one "
          "first). version: follow that version only; timeout: stop iterating when no new "
          "version came within that many seconds (default: wait for ever; Ctrl-C stops).")
      .def(
          "pin",
          [](Client& c, const std::string& skill, std::uint64_t version, std::optional<double> t) {
            return c.Call(Call(AdminVerb::kPin, skill, version), t);
          },
          py::arg("skill"), py::arg("version"), py::arg("timeout") = py::none(),
          "Makes the version active and keeps it active.")
      .def(
          "unpin",
          [](Client& c, const std::string& skill, std::optional<double> t) {
            return c.Call(Call(AdminVerb::kUnpin, skill), t);
          },
          py::arg("skill"), py::arg("timeout") = py::none())
      .def(
          "rollback",
          [](Client& c, const std::string& skill, std::optional<std::uint64_t> version,
             std::optional<double> t) {
            return c.Call(Call(AdminVerb::kRollback, skill, version.value_or(0)), t);
          },
          py::arg("skill"), py::arg("version") = py::none(), py::arg("timeout") = py::none(),
          "Activates the version (default the newest good one below the active one).")
      .def(
          "refit",
          [](Client& c, const std::string& skill, const std::optional<std::string>& variant,
             std::optional<double> t) {
            client::AdminCall call = Call(AdminVerb::kRefit, skill);
            if (variant) {
              ATTRACTOR_THROW_UNLESS(*variant == "o1" || *variant == "o3",
                                     "variant = \"" + *variant + "\": must be \"o1\" or \"o3\"");
              call.variant = *variant == "o1" ? "O1" : "O3";
            }
            return c.Call(call, t ? t : std::optional<double>(std::max(c.timeout(), 300.0)));
          },
          py::arg("skill"), py::arg("variant") = py::none(), py::arg("timeout") = py::none(),
          "Learns a new version from every stored batch not excluded (timeout default 300 s).")
      .def(
          "delete",
          [](Client& c, const std::string& skill, bool yes, std::optional<double> t) {
            ATTRACTOR_THROW_UNLESS(yes, "delete(\"" + skill +
                                            "\"): deletes the skill, its batches and versions: "
                                            "confirm with yes=True");
            return c.Call(Call(AdminVerb::kDelete, skill), t);
          },
          py::arg("skill"), py::kw_only(), py::arg("yes") = false, py::arg("timeout") = py::none())
      .def(
          "tag",
          [](Client& c, const std::string& skill, std::uint64_t version, const std::string& text,
             bool remove, std::optional<double> t) {
            client::AdminCall call = Call(AdminVerb::kAnnotate, skill, version);
            call.annotation = remove ? "untag" : "tag";
            call.payload = text;
            return c.Call(call, t);
          },
          py::arg("skill"), py::arg("version"), py::arg("text"), py::kw_only(),
          py::arg("remove") = false, py::arg("timeout") = py::none())
      .def(
          "note",
          [](Client& c, const std::string& skill, std::uint64_t version, const std::string& text,
             std::optional<double> t) {
            client::AdminCall call = Call(AdminVerb::kAnnotate, skill, version);
            call.annotation = "note";
            call.payload = text;
            return c.Call(call, t);
          },
          py::arg("skill"), py::arg("version"), py::arg("text"), py::arg("timeout") = py::none())
      .def(
          "import_model",
          [](Client& c, const std::string& skill, const Model& model, std::optional<double> t) {
            client::AdminCall call = Call(AdminVerb::kImport, skill);
            call.format = "binary";
            call.payload = core::SerializeModel(model.file);
            return c.Call(call, t);
          },
          py::arg("skill"), py::arg("model"), py::arg("timeout") = py::none(),
          "Stores a model as the skill's next version (the daemon checks it).")
      .def(
          "approve",
          [](Client& c, const std::string& skill, std::uint64_t version, std::optional<double> t) {
            return c.Call(Call(AdminVerb::kApprove, skill, version), t);
          },
          py::arg("skill"), py::arg("version"), py::arg("timeout") = py::none(),
          "Activates and publishes a candidate held for review.")
      .def(
          "reject",
          [](Client& c, const std::string& skill, std::uint64_t version, std::optional<double> t) {
            return c.Call(Call(AdminVerb::kReject, skill, version), t);
          },
          py::arg("skill"), py::arg("version"), py::arg("timeout") = py::none(),
          "Rejects a candidate: never active, its batches excluded.")
      .def(
          "exclude",
          [](Client& c, const std::string& skill, const std::vector<std::uint64_t>& ids,
             std::optional<double> t) {
            client::AdminCall call = Call(AdminVerb::kExclude, skill);
            call.payload = BatchIdList(ids);
            return c.Call(call, t ? t : std::optional<double>(std::max(c.timeout(), 300.0)));
          },
          py::arg("skill"), py::arg("batch_ids"), py::arg("timeout") = py::none(),
          "Takes batches out and learns a version without them (replied when stored).")
      .def(
          "include",
          [](Client& c, const std::string& skill, const std::vector<std::uint64_t>& ids,
             std::optional<double> t) {
            client::AdminCall call = Call(AdminVerb::kInclude, skill);
            call.payload = BatchIdList(ids);
            return c.Call(call, t ? t : std::optional<double>(std::max(c.timeout(), 300.0)));
          },
          py::arg("skill"), py::arg("batch_ids"), py::arg("timeout") = py::none(),
          "Takes excluded batches back and learns a version with them.")
      .def("__repr__", [](const Client& c) {
        return "<attractor.Client: " + c.DomainText() + ", " +
               (c.participant().profile().secured ? "secured" : "plain") + ">";
      });
}

}  // namespace attractor::python
