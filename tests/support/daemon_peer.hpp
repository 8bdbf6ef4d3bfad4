#pragma once
// Integration-test side of the wire: an attractord process and a DDS peer that plays robot,
// controller and operator at once, with explicit timeouts and no sleeping (waitsets).
#include <stdlib.h>

#include <Eigen/Core>
#include <algorithm>
#include <chrono>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <list>
#include <memory>
#include <nlohmann/json.hpp>
#include <optional>
#include <random>
#include <string>
#include <vector>

#include "attractor/dds/admin_verbs.hpp"
#include "attractor/dds/convert.hpp"
#include "attractor/dds/entity.hpp"
#include "attractor/dds/sequence.hpp"
#include "attractor/dds/waitset.hpp"
#include "attractor/model/demonstrations.hpp"
#include "attractor/model/model_io.hpp"
#include "dds_env.hpp"
#include "process.hpp"

namespace attractor::testing {

using namespace std::chrono_literals;
using Clock = std::chrono::steady_clock;

/// A 2-D reaching motion to the origin: n demos from starts spread around (-100, 40), each
/// bulging sideways (a motion a QLF cannot follow exactly), T samples over 3 s. Seeded.
inline core::Demonstrations MakeMotion(int n, std::uint32_t seed, int first_id = 0,
                                       int samples = 150,
                                       Eigen::Vector2d target = Eigen::Vector2d::Zero()) {
  std::mt19937 rng(seed);
  std::normal_distribution<double> jitter(0.0, 4.0);
  std::vector<core::Trajectory> out;
  for (int d = 0; d < n; ++d) {
    const Eigen::Vector2d start(-100.0 + jitter(rng), 40.0 + jitter(rng));
    const double bulge = 25.0 + jitter(rng);
    core::Trajectory t;
    t.id = first_id + d;
    t.time = Eigen::VectorXd::LinSpaced(samples, 0.0, 3.0);
    t.position.resize(2, samples);
    for (int i = 0; i < samples; ++i) {
      const double s = 1.0 - std::pow(1.0 - static_cast<double>(i) / (samples - 1), 2.0);
      const Eigen::Vector2d straight = (1.0 - s) * start + s * target;
      t.position.col(i) = straight + Eigen::Vector2d(0.0, -bulge * std::sin(M_PI * s));
    }
    t.velocity = core::DeriveVelocities(t.position, t.time);
    out.push_back(std::move(t));
  }
  return core::Demonstrations(std::move(out));
}

/// Another motion to the origin than MakeMotion's: half a circle up and over from (100, 0), T
/// samples over 3 s. (MakeMotion turned about the origin would not do: far from its data an LPV-DS
/// acts as the nearest component's linear system, which predicts the turned motion well.)
inline core::Demonstrations MakeOtherMotion(int id = 0, int samples = 150) {
  core::Trajectory t;
  t.id = id;
  t.time = Eigen::VectorXd::LinSpaced(samples, 0.0, 3.0);
  t.position.resize(2, samples);
  for (int i = 0; i < samples; ++i) {
    const double a = M_PI * static_cast<double>(i) / (samples - 1);
    t.position.col(i) = Eigen::Vector2d(50.0 + 50.0 * std::cos(a), 60.0 * std::sin(a));
  }
  t.velocity = core::DeriveVelocities(t.position, t.time);
  return core::Demonstrations({t});
}

/// Writes demos as a CSV in the datasets' layout (demo,t,x,y,vx,vy), full precision.
inline void WriteCsv(const core::Demonstrations& demos, const std::string& path) {
  std::ofstream out(path);
  out.precision(17);
  out << "demo,t,x,y,vx,vy\n";
  for (const core::Trajectory& t : demos.trajectories()) {
    for (int i = 0; i < t.size(); ++i) {
      out << t.id << "," << t.time(i) << "," << t.position(0, i) << "," << t.position(1, i) << ","
          << t.velocity(0, i) << "," << t.velocity(1, i) << "\n";
    }
  }
}

inline std::string MakeTempDir(const std::string& tag) {
  std::string pattern =
      (std::filesystem::temp_directory_path() / ("attractor-" + tag + "-XXXXXX")).string();
  if (mkdtemp(pattern.data()) == nullptr) throw std::runtime_error("mkdtemp failed");
  return pattern;
}

/// An attractord process on the test's domain.
class DaemonProcess {
 public:
  DaemonProcess(std::string data_dir, dds_domainid_t domain, std::string id,
                std::vector<std::string> extra = {})
      : data_dir_(std::move(data_dir)),
        domain_(domain),
        id_(std::move(id)),
        extra_(std::move(extra)) {}

  void Start() {
    std::vector<std::string> args = {"--data-dir",  data_dir_,
                                     "--domain",    std::to_string(domain_),
                                     "--daemon-id", id_ + "-" + std::to_string(starts_)};
    if (std::find(extra_.begin(), extra_.end(), "--log-level") == extra_.end()) {
      args.insert(args.end(), {"--log-level", "debug"});
    }
    args.insert(args.end(), extra_.begin(), extra_.end());
    process_ = std::make_unique<Process>(ATTRACTORD_PATH, args, data_dir_ + "/attractord.log");
    ++starts_;
  }
  /// The daemon id of the current run.
  std::string current_id() const { return id_ + "-" + std::to_string(starts_ - 1); }
  Process& process() { return *process_; }
  void Kill9() {
    process_->Signal(SIGKILL);
    process_->Wait(30s);
  }
  /// SIGTERM and the exit code.
  std::optional<int> Terminate() {
    process_->Signal(SIGTERM);
    return process_->WaitExitCode(60s);
  }
  std::string Log() const { return process_ ? process_->Log() : ""; }
  const std::string& data_dir() const { return data_dir_; }

 private:
  std::string data_dir_;
  dds_domainid_t domain_;
  std::string id_;
  std::vector<std::string> extra_;
  int starts_ = 0;
  std::unique_ptr<Process> process_;
};

struct AckInfo {
  attractor_msg_BatchStatus status = attractor_msg_BATCH_STATUS_REJECTED;
  std::string reason;
  std::uint64_t model_version = 0;
};

struct ReplyInfo {
  attractor_msg_AdminStatus status = attractor_msg_ADMIN_STATUS_INTERNAL;
  std::string message;
  nlohmann::json payload;
  std::string bytes;
};

/// The test's DDS participant with one reader/writer per topic.
class Peer {
 public:
  explicit Peer(dds_domainid_t domain)
      : participant_(domain),
        batch_topic_(participant_),
        ack_topic_(participant_),
        model_topic_(participant_),
        request_topic_(participant_),
        reply_topic_(participant_),
        status_topic_(participant_),
        probe_writer_(participant_, batch_topic_, dds::BatchWriterQos("test-peer", "probe")),
        ack_reader_(participant_, ack_topic_, dds::AckQos("*")),  // every robot it plays
        request_writer_(participant_, request_topic_, dds::AdminRequestWriterQos(true, "test")),
        reply_reader_(participant_, reply_topic_, dds::ReplyQos("test")),
        status_reader_(participant_, status_topic_) {}

  const dds::Participant& participant() const { return participant_; }

  /// Waits until a status sample for which match(sample) holds arrives; false on timeout.
  template <typename Match>
  bool WaitForStatus(Match match, Clock::time_point deadline) {
    while (Clock::now() < deadline) {
      if (dds::WaitForData(participant_, status_reader_, deadline - Clock::now()) ==
          dds::WaitOutcome::kTimeout)
        return false;
      for (const auto& s : status_reader_.Take(64)) {
        if (s.valid_data() && match(s.data())) return true;
      }
    }
    return false;
  }

  /// Waits until a status sample of daemon `id` arrives (the daemon is serving) and the batch
  /// and request paths are matched. (The daemon's ack and reply writers, one per robot and
  /// requester, are made with their first answer, which waits for the reader.)
  bool WaitForDaemon(const std::string& id, std::chrono::milliseconds timeout = 60s) {
    const auto deadline = Clock::now() + timeout;
    const auto ours = [&](const attractor_msg_DaemonStatus& s) {
      return dds::View(s.daemon_id) == id;
    };
    return WaitForStatus(ours, deadline) &&
           dds::WaitForReaders(probe_writer_, 1, deadline - Clock::now()) ==
               dds::WaitOutcome::kTriggered &&
           dds::WaitForReaders(request_writer_, 1, deadline - Clock::now()) ==
               dds::WaitOutcome::kTriggered;
  }

  /// Waits until a status sample shows `skill` learning (SkillStatus::learning).
  bool WaitForLearning(const std::string& skill, std::chrono::milliseconds timeout = 60s) {
    const auto learning = [&](const attractor_msg_DaemonStatus& s) {
      for (std::uint32_t i = 0; i < s.skills._length; ++i) {
        if (dds::View(s.skills._buffer[i].skill) == skill && s.skills._buffer[i].learning)
          return true;
      }
      return false;
    };
    return WaitForStatus(learning, Clock::now() + timeout);
  }

  /// Writes the batch and waits for its ack, re-sending every second meanwhile (an outbox).
  std::optional<AckInfo> Submit(const attractor_msg_DemonstrationBatch& batch,
                                std::chrono::milliseconds timeout = 60s) {
    const auto deadline = Clock::now() + timeout;
    const auto& writer = BatchWriter(batch);
    while (Clock::now() < deadline) {
      writer.Write(batch);
      const auto resend = std::min(Clock::now() + 1s, deadline);
      while (Clock::now() < resend) {
        dds::WaitForData(participant_, ack_reader_, resend - Clock::now());
        // Every sample taken is looked at (a follow-up behind the answer is kept).
        std::optional<AckInfo> answer;
        for (const auto& s : ack_reader_.Take(64)) {
          const auto& a = s.data();
          if (KeptFollowUp(s) || answer) continue;
          if (!s.valid_data() || dds::View(a.skill) != dds::View(batch.skill) ||
              dds::View(a.robot) != dds::View(batch.robot) || a.epoch != batch.epoch ||
              a.sequence_number != batch.sequence_number)
            continue;
          answer = AckInfo{a.status, std::string(dds::View(a.reason)), a.model_version};
        }
        if (answer) return answer;
      }
    }
    return std::nullopt;
  }

  /// Waits for the ack of the batch (epoch, sequence), whatever names it carries.
  std::optional<AckInfo> WaitForAck(std::uint64_t epoch, std::uint64_t sequence,
                                    std::chrono::milliseconds timeout = 60s) {
    const auto deadline = Clock::now() + timeout;
    while (Clock::now() < deadline) {
      dds::WaitForData(participant_, ack_reader_, deadline - Clock::now());
      std::optional<AckInfo> answer;
      for (const auto& s : ack_reader_.Take(64)) {
        if (KeptFollowUp(s) || answer) continue;
        if (!s.valid_data() || s.data().epoch != epoch || s.data().sequence_number != sequence)
          continue;
        answer = AckInfo{s.data().status, std::string(dds::View(s.data().reason)),
                         s.data().model_version};
      }
      if (answer) return answer;
    }
    return std::nullopt;
  }

  /// Waits for the follow-up (LEARNED, HELD or FAILED, sent once the batch's learning is recorded)
  /// of the batch (epoch, sequence). The functions above keep follow-ups aside for this one.
  std::optional<AckInfo> WaitForFollowUp(std::uint64_t epoch, std::uint64_t sequence,
                                         std::chrono::milliseconds timeout = 120s) {
    const auto deadline = Clock::now() + timeout;
    for (;;) {
      for (auto it = follow_ups_.begin(); it != follow_ups_.end(); ++it) {
        if (it->first == std::make_pair(epoch, sequence)) {
          AckInfo found = it->second;
          follow_ups_.erase(it);
          return found;
        }
      }
      if (Clock::now() >= deadline) return std::nullopt;
      dds::WaitForData(participant_, ack_reader_, deadline - Clock::now());
      for (const auto& s : ack_reader_.Take(64)) KeptFollowUp(s);
    }
  }

  /// Writes a batch once (no waiting for its ack).
  void Write(const attractor_msg_DemonstrationBatch& batch) { BatchWriter(batch).Write(batch); }

  /// The writer of batches in the partition of the batch's robot and skill (as a robot
  /// writes them: dds::BatchPartition), made when first needed and matched with the daemon's
  /// reader before it is returned. The last 16 are kept (hostile tests use many names).
  const dds::Writer<attractor_msg_DemonstrationBatch>& BatchWriter(
      const attractor_msg_DemonstrationBatch& batch) {
    return BatchWriterIn(dds::BatchPartition(dds::View(batch.robot), dds::View(batch.skill)));
  }

  /// How many daemons' batch readers a new batch writer waits for (default 1): with several
  /// daemons, a batch written before one of them matched would not reach it.
  void SetBatchReaders(std::uint32_t n) { batch_readers_ = n; }

  /// A batch writer in any partition (e.g. another robot's, to test the daemon's refusal).
  const dds::Writer<attractor_msg_DemonstrationBatch>& BatchWriterIn(const std::string& partition) {
    for (auto it = batch_writers_.begin(); it != batch_writers_.end(); ++it) {
      if (it->first == partition) {
        batch_writers_.splice(batch_writers_.begin(), batch_writers_, it);
        return batch_writers_.front().second;
      }
    }
    if (batch_writers_.size() >= 16) batch_writers_.pop_back();
    batch_writers_.emplace_front(
        std::piecewise_construct, std::forward_as_tuple(partition),
        std::forward_as_tuple(participant_, batch_topic_,
                              dds::WithPartition(dds::BatchQos(), partition)));
    dds::WaitForReaders(batch_writers_.front().second, batch_readers_, std::chrono::seconds(30));
    return batch_writers_.front().second;
  }

  /// Waits up to `timeout` for acks and returns the sequence numbers and statuses received.
  std::vector<std::pair<std::uint64_t, AckInfo>> TakeAcks(std::chrono::nanoseconds timeout) {
    std::vector<std::pair<std::uint64_t, AckInfo>> out;
    if (dds::WaitForData(participant_, ack_reader_, timeout) == dds::WaitOutcome::kTimeout)
      return out;
    for (const auto& s : ack_reader_.Take(256)) {
      if (!s.valid_data() || KeptFollowUp(s)) continue;
      out.emplace_back(s.data().sequence_number,
                       AckInfo{s.data().status, std::string(dds::View(s.data().reason)),
                               s.data().model_version});
    }
    return out;
  }

  /// One admin request with re-sends until its reply.
  std::optional<ReplyInfo> Admin(attractor_msg_AdminVerb verb, const std::string& skill = "",
                                 std::uint64_t version = 0, const std::string& variant = "",
                                 const std::string& payload = "",
                                 std::chrono::milliseconds timeout = 60s) {
    const std::uint64_t id = ++request_id_;
    dds::Message<attractor_msg_AdminRequest> req;
    req->header.stamp = dds::WireNow();
    req->header.frame_id = dds::DupString("");
    req->requester = dds::DupString(requester_);
    req->request_id = id;
    req->verb = verb;
    req->skill = dds::DupString(skill);
    req->version = version;
    // `variant` is the verb's option: the field the verb table names (admin_verbs.hpp).
    const auto spec = dds::FindAdminVerb(verb);
    const bool format = spec && spec->fields.format;
    const bool annotation = spec && spec->fields.annotation;
    req->variant = dds::DupString(format || annotation ? "" : variant);
    req->format = dds::DupString(format ? variant : "");
    req->annotation = dds::DupString(annotation ? variant : "");
    req->payload = dds::CopySequence<dds_sequence_octet>(std::span<const std::uint8_t>(
        reinterpret_cast<const std::uint8_t*>(payload.data()), payload.size()));
    const auto deadline = Clock::now() + timeout;
    while (Clock::now() < deadline) {
      request_writer_.Write(req.get());
      const auto resend = std::min(Clock::now() + 1s, deadline);
      while (Clock::now() < resend) {
        dds::WaitForData(participant_, reply_reader_, resend - Clock::now());
        for (const auto& s : reply_reader_.Take(64)) {
          const auto& r = s.data();
          if (!s.valid_data() || dds::View(r.requester) != requester_ || r.request_id != id)
            continue;
          ReplyInfo info;
          info.status = r.status;
          info.message = dds::View(r.message);
          const std::string_view pj = dds::View(r.payload_json);
          info.payload = pj.empty() ? nlohmann::json() : nlohmann::json::parse(pj);
          info.bytes.assign(reinterpret_cast<const char*>(r.payload._buffer), r.payload._length);
          return info;
        }
      }
    }
    return std::nullopt;
  }

 private:
  dds::Participant participant_;
  dds::Topic<attractor_msg_DemonstrationBatch> batch_topic_;
  dds::Topic<attractor_msg_BatchAck> ack_topic_;
  dds::Topic<attractor_msg_Model> model_topic_;
  dds::Topic<attractor_msg_AdminRequest> request_topic_;
  dds::Topic<attractor_msg_AdminReply> reply_topic_;
  dds::Topic<attractor_msg_DaemonStatus> status_topic_;
  dds::Writer<attractor_msg_DemonstrationBatch> probe_writer_;  // matched = daemon reads batches
  std::list<std::pair<std::string, dds::Writer<attractor_msg_DemonstrationBatch>>> batch_writers_;
  /// Whether `s` is a follow-up (kept in follow_ups_ for WaitForFollowUp), not a first answer.
  bool KeptFollowUp(const dds::Sample<attractor_msg_BatchAck>& s) {
    if (!s.valid_data()) return false;
    const auto& a = s.data();
    if (a.status != attractor_msg_BATCH_STATUS_LEARNED &&
        a.status != attractor_msg_BATCH_STATUS_HELD &&
        a.status != attractor_msg_BATCH_STATUS_FAILED) {
      return false;
    }
    follow_ups_.emplace_back(std::make_pair(a.epoch, a.sequence_number),
                             AckInfo{a.status, std::string(dds::View(a.reason)), a.model_version});
    return true;
  }

  dds::Reader<attractor_msg_BatchAck> ack_reader_;
  std::vector<std::pair<std::pair<std::uint64_t, std::uint64_t>, AckInfo>> follow_ups_;
  dds::Writer<attractor_msg_AdminRequest> request_writer_;
  dds::Reader<attractor_msg_AdminReply> reply_reader_;
  dds::Reader<attractor_msg_DaemonStatus> status_reader_;
  std::string requester_ = "test-" + std::to_string(getpid());
  std::uint32_t batch_readers_ = 1;
  std::uint64_t request_id_ = 0;

 public:
  /// A new reader of the (latched) status topic.
  std::unique_ptr<dds::Reader<attractor_msg_DaemonStatus>> NewStatusReader() {
    return std::make_unique<dds::Reader<attractor_msg_DaemonStatus>>(participant_, status_topic_);
  }
  /// A model reader of every skill that keeps every sample it receives (KEEP_ALL), in arrival
  /// order: what a controller saw, version after version.
  std::unique_ptr<dds::Reader<attractor_msg_Model>> NewModelHistoryReader() {
    return std::make_unique<dds::Reader<attractor_msg_Model>>(
        participant_, model_topic_,
        dds::WithPartition(dds::ModelKeepAllQos(), std::string(dds::kModelPartitionPrefix) + "*"));
  }
  /// A new model subscriber of every skill (an operator's view), with the model QoS
  /// (TRANSIENT_LOCAL).
  std::unique_ptr<dds::Reader<attractor_msg_Model>> NewModelReader() {
    return std::make_unique<dds::Reader<attractor_msg_Model>>(
        participant_, model_topic_,
        dds::WithPartition(dds::ModelQos(), std::string(dds::kModelPartitionPrefix) + "*"));
  }
};

/// Takes model samples from `reader` until one of `skill` with version `version` arrives.
inline std::optional<core::ModelFile> WaitForModel(const dds::Participant& participant,
                                                   const dds::Reader<attractor_msg_Model>& reader,
                                                   const std::string& skill, std::uint64_t version,
                                                   std::chrono::milliseconds timeout = 90s,
                                                   std::vector<std::uint64_t>* seen = nullptr) {
  const auto deadline = Clock::now() + timeout;
  while (Clock::now() < deadline) {
    dds::WaitForData(participant, reader, deadline - Clock::now());
    for (const auto& s : reader.Take(64)) {
      if (!s.valid_data() || dds::View(s.data().skill) != skill) continue;
      if (seen) seen->push_back(s.data().version);
      if (s.data().version == version) return dds::FromWire(s.data());
    }
  }
  return std::nullopt;
}

inline dds::Message<attractor_msg_DemonstrationBatch> WireBatch(
    const std::string& skill, const core::Demonstrations& demos, std::uint64_t sequence,
    const std::string& robot = "robot-1", std::uint64_t epoch = 7) {
  core::DemonstrationBatch b;
  b.skill = skill;
  b.id = core::BatchId{robot, epoch, sequence};
  b.demonstrations = demos;
  return dds::ToWire(b);
}

}  // namespace attractor::testing
