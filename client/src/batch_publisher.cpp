#include "attractor/client/batch_publisher.hpp"

#include <spdlog/spdlog.h>

#include <algorithm>
#include <array>
#include <atomic>
#include <cstdio>
#include <deque>
#include <map>
#include <mutex>
#include <system_error>
#include <tuple>
#include <utility>
#include <vector>

#include "attractor/dds/convert.hpp"
#include "attractor/dds/qos.hpp"
#include "attractor/dds/security.hpp"
#include "attractor/dds/waitset.hpp"
#include "attractor/model/error.hpp"
#include "attractor/model/names.hpp"
#include "wait_internal.hpp"

namespace attractor::client {
namespace {

namespace fs = std::filesystem;
using Clock = std::chrono::steady_clock;

constexpr std::size_t kTakeBatch = 64;
constexpr std::string_view kOutboxPrefix = "batch-";
constexpr std::string_view kOutboxExtension = ".pb";

// FNV-1a, 64 bits: a short, stable file-name tag for a robot id of any characters.
std::uint64_t Fnv1a(std::string_view s) {
  std::uint64_t h = 0xcbf29ce484222325ULL;
  for (const char ch : s) {
    h ^= static_cast<unsigned char>(ch);
    h *= 0x100000001b3ULL;
  }
  return h;
}

// batch-<epoch>-<sequence>-<robot hash>-<skill>.pb: zero-padded numbers so that names sort by
// id; the skill is file-name safe by ValidateSkillName; the robot id (any printable ASCII) is
// hashed. The file itself holds the full id.
std::string OutboxFileName(const std::string& skill, const core::BatchId& id) {
  std::array<char, 80> buffer{};
  std::snprintf(buffer.data(), buffer.size(), "%020llu-%020llu-%016llx-",
                static_cast<unsigned long long>(id.epoch),
                static_cast<unsigned long long>(id.sequence),
                static_cast<unsigned long long>(Fnv1a(id.robot)));
  return std::string(kOutboxPrefix) + buffer.data() + skill + std::string(kOutboxExtension);
}

bool IsOutboxFile(const fs::directory_entry& entry) {
  const std::string name = entry.path().filename().string();
  return entry.is_regular_file() && name.starts_with(kOutboxPrefix) &&
         name.ends_with(kOutboxExtension);
}

std::uint64_t UnixNanosNow() {
  return static_cast<std::uint64_t>(std::chrono::duration_cast<std::chrono::nanoseconds>(
                                        std::chrono::system_clock::now().time_since_epoch())
                                        .count());
}

std::string Label(const std::string& skill, const core::BatchId& id) {
  return core::BatchLabel(skill, id.robot, id.epoch, id.sequence);
}

}  // namespace

std::string_view ToString(AckStatus status) {
  switch (status) {
    case AckStatus::kAccepted:
      return "accepted";
    case AckStatus::kDuplicate:
      return "duplicate";
    case AckStatus::kRejected:
      return "rejected";
    case AckStatus::kTimeout:
      return "timeout";
    case AckStatus::kUnavailable:
      return "unavailable";
  }
  return "unknown";
}

void BatchPublisherOptions::Validate() const {
  core::ValidateId(robot, "BatchPublisherOptions.robot");
  // The robot's name is part of its DDS partition (dds::BatchPartition), where these are
  // pattern characters.
  ATTRACTOR_THROW_UNLESS(robot.find_first_of("*?[]\\") == std::string::npos,
                         "BatchPublisherOptions.robot = \"" + robot.substr(0, 80) +
                             "\": must not contain * ? [ ] or \\ (DDS partition patterns)");
  ATTRACTOR_THROW_UNLESS(resend_interval.count() > 0, "BatchPublisherOptions.resend_interval = " +
                                                          std::to_string(resend_interval.count()) +
                                                          " ms: must be > 0");
}

namespace {

// An entity the robot's DDS permissions do not allow: said in one line, not a time-out.
template <typename Make>
auto Guarded(const std::string& robot, const std::string& what, Make make) {
  return dds::CreateOrExplain(make, [&] {
    return "not permitted: robot \"" + robot + "\" may not " + what +
           " (its DDS permissions do not grant it: deploy/security/make-identities.sh DIR "
           "--robot " +
           robot + ":SKILL,... makes a robot identity, named as the robot, with its skills)";
  });
}

}  // namespace

struct BatchPublisher::Impl {
  // One batch on its way: sent until acknowledged or the deadline passes.
  struct Pending {
    core::DemonstrationBatch batch;
    dds::Message<attractor_msg_DemonstrationBatch> message;
    fs::path file;  // outbox copy; empty = none
    AckResult result;
    bool done = false;
    std::string unavailable;  // the daemon's last "cannot store it now" reason, if any
  };

  Impl(const dds::Participant& p, BatchPublisherOptions o)
      : options((o.Validate(), std::move(o))),
        epoch(options.epoch.value_or(UnixNanosNow())),
        next_sequence(options.first_sequence),
        participant(p),
        batch_topic(Guarded(options.robot, "publish demonstration batches",
                            [&] { return dds::Topic<attractor_msg_DemonstrationBatch>(p); })),
        ack_topic(Guarded(options.robot, "read batch acknowledgements",
                          [&] { return dds::Topic<attractor_msg_BatchAck>(p); })),
        ack_reader(Guarded(options.robot, "read batch acknowledgements",
                           // Its own acknowledgements only (dds::AckPartition).
                           [&] {
                             return dds::Reader<attractor_msg_BatchAck>(p, ack_topic,
                                                                        dds::AckQos(options.robot));
                           })),
        acks(ack_reader),
        waitset(p) {
    waitset.Attach(acks, 1);
    if (!options.outbox_dir.empty()) {
      std::error_code ec;
      fs::create_directories(options.outbox_dir, ec);
      ATTRACTOR_THROW_UNLESS(!ec && fs::is_directory(options.outbox_dir),
                             "BatchPublisherOptions.outbox_dir = \"" + options.outbox_dir.string() +
                                 "\": cannot create the folder" + (ec ? ": " + ec.message() : ""));
    }
  }

  // The writer of `skill`'s batches, in the partition of this robot and skill (made once).
  const dds::Writer<attractor_msg_DemonstrationBatch>& WriterOf(const std::string& skill) {
    auto it = writers.find(skill);
    if (it == writers.end()) {
      it = writers
               .try_emplace(skill,
                            Guarded(options.robot, "publish batches of skill \"" + skill + "\"",
                                    [&] {
                                      return dds::Writer<attractor_msg_DemonstrationBatch>(
                                          participant, batch_topic,
                                          dds::BatchWriterQos(options.robot, skill));
                                    }))
               .first;
    }
    return it->second;
  }

  void Send(Pending& p);
  void Complete(Pending& p, const attractor_msg_BatchAck& ack);
  void DrainAcks(std::vector<Pending>& pending);
  /// Keeps a follow-up (LEARNED, HELD, FAILED) for WaitForOutcome; false for any other answer.
  bool KeepOutcome(const attractor_msg_BatchAck& ack);
  void Exchange(std::vector<Pending>& pending, Clock::time_point deadline);

  const BatchPublisherOptions options;
  const std::uint64_t epoch;
  std::atomic<std::uint64_t> next_sequence;
  const dds::Participant& participant;
  dds::Topic<attractor_msg_DemonstrationBatch> batch_topic;
  std::map<std::string, dds::Writer<attractor_msg_DemonstrationBatch>> writers;  // per skill
  dds::Topic<attractor_msg_BatchAck> ack_topic;
  dds::Reader<attractor_msg_BatchAck> ack_reader;
  dds::ReadCondition acks;
  dds::WaitSet waitset;
  std::mutex mutex;  // serialises Submit / ResendOutbox (they share the ack reader)
  // Follow-ups received, by (skill, epoch, sequence): for WaitForOutcome (under `mutex`). At
  // most kKeptOutcomes, the oldest dropped first.
  std::map<std::tuple<std::string, std::uint64_t, std::uint64_t>, BatchOutcome> outcomes;
  std::deque<std::tuple<std::string, std::uint64_t, std::uint64_t>> outcome_order;
  static constexpr std::size_t kKeptOutcomes = 1024;
};

bool BatchPublisher::Impl::KeepOutcome(const attractor_msg_BatchAck& ack) {
  BatchOutcome o;
  switch (ack.status) {
    case attractor_msg_BATCH_STATUS_LEARNED:
      o.kind = BatchOutcome::Kind::kLearned;
      break;
    case attractor_msg_BATCH_STATUS_HELD:
      o.kind = BatchOutcome::Kind::kHeld;
      break;
    case attractor_msg_BATCH_STATUS_FAILED:
      o.kind = BatchOutcome::Kind::kFailed;
      break;
    default:
      return false;
  }
  o.version = ack.model_version;
  o.reason = std::string(dds::View(ack.reason));
  o.active = o.kind == BatchOutcome::Kind::kLearned && o.reason.empty();
  auto key = std::make_tuple(std::string(dds::View(ack.skill)), ack.epoch, ack.sequence_number);
  if (outcomes.insert_or_assign(key, std::move(o)).second) outcome_order.push_back(key);
  while (outcome_order.size() > kKeptOutcomes) {
    outcomes.erase(outcome_order.front());
    outcome_order.pop_front();
  }
  return true;
}

void BatchPublisher::Impl::Send(Pending& p) {
  try {
    WriterOf(p.batch.skill).Write(p.message.get());
    ++p.result.sends;
    spdlog::debug("BatchPublisher: sent {} (copy {})", Label(p.batch.skill, p.batch.id),
                  p.result.sends);
  } catch (const dds::DdsError& e) {
    if (e.code() != DDS_RETCODE_TIMEOUT) throw;
    // The readers are full (a busy daemon): not written this time; tried again at the next
    // re-send.
    spdlog::warn("BatchPublisher: {} not sent: {}", Label(p.batch.skill, p.batch.id), e.what());
  }
}

void BatchPublisher::Impl::Complete(Pending& p, const attractor_msg_BatchAck& ack) {
  AckResult& r = p.result;
  if (ack.status == attractor_msg_BATCH_STATUS_UNAVAILABLE) {
    // Not stored, not final: re-sent at the next interval until the deadline.
    p.unavailable = std::string(dds::View(ack.reason));
    spdlog::warn("BatchPublisher: {} not stored by the daemon (will re-send): {}",
                 Label(p.batch.skill, p.batch.id), p.unavailable);
    return;
  }
  r.reason = std::string(dds::View(ack.reason));
  r.model_version = ack.model_version;
  r.resent = r.sends > 1;
  switch (ack.status) {
    case attractor_msg_BATCH_STATUS_ACCEPTED:
    // A follow-up (its learning recorded) whose ACCEPTED answer was missed: it was stored.
    case attractor_msg_BATCH_STATUS_LEARNED:
    case attractor_msg_BATCH_STATUS_FAILED:
      r.status = AckStatus::kAccepted;
      break;
    case attractor_msg_BATCH_STATUS_DUPLICATE:
      r.answered_duplicate = true;
      // Sent more than once: the daemon stored an earlier copy of ours.
      r.status = r.resent ? AckStatus::kAccepted : AckStatus::kDuplicate;
      break;
    case attractor_msg_BATCH_STATUS_REJECTED:
    default:
      r.status = AckStatus::kRejected;
      if (ack.status != attractor_msg_BATCH_STATUS_REJECTED && r.reason.empty()) {
        r.reason = "unknown BatchStatus " + std::to_string(ack.status) + " in the ack";
      }
      break;
  }
  p.done = true;
  if (!p.file.empty()) {
    std::error_code ec;
    fs::remove(p.file, ec);
    if (ec) spdlog::warn("BatchPublisher: cannot remove {}: {}", p.file.string(), ec.message());
  }
  const std::string label = Label(p.batch.skill, p.batch.id);
  if (r.status == AckStatus::kRejected) {
    spdlog::error("BatchPublisher: {} rejected: {}", label, r.reason);
  } else {
    spdlog::info("BatchPublisher: {} {} after {} send(s), model version {}", label,
                 ToString(r.status), r.sends, r.model_version);
  }
}

void BatchPublisher::Impl::DrainAcks(std::vector<Pending>& pending) {
  for (;;) {
    auto samples = ack_reader.Take(kTakeBatch);
    if (samples.empty()) return;
    for (const auto& sample : samples) {
      if (!sample.valid_data()) continue;
      const attractor_msg_BatchAck& ack = sample.data();
      const std::string_view skill = dds::View(ack.skill);
      const std::string_view robot = dds::View(ack.robot);
      // A follow-up is kept; it also answers a batch whose first answer was missed.
      KeepOutcome(ack);
      auto it = std::find_if(pending.begin(), pending.end(), [&](const Pending& p) {
        return p.batch.skill == skill && p.batch.id.robot == robot &&
               p.batch.id.epoch == ack.epoch && p.batch.id.sequence == ack.sequence_number;
      });
      if (it != pending.end()) {
        if (!it->done) Complete(*it, ack);
        continue;
      }
      // A late ack of an earlier batch (one that timed out): it no longer needs re-sending.
      if (robot != options.robot || options.outbox_dir.empty()) continue;
      core::BatchId id{std::string(robot), ack.epoch, ack.sequence_number};
      const fs::path file = options.outbox_dir / OutboxFileName(std::string(skill), id);
      std::error_code ec;
      if (fs::remove(file, ec)) {
        spdlog::info("BatchPublisher: late ack for {}: removed it from the outbox",
                     core::BatchLabel(skill, robot, ack.epoch, ack.sequence_number));
      }
    }
  }
}

void BatchPublisher::Impl::Exchange(std::vector<Pending>& pending, Clock::time_point deadline) {
  const auto interval =
      std::chrono::duration_cast<std::chrono::nanoseconds>(options.resend_interval);
  // A write before the daemon's reader is matched goes nowhere: give discovery up to one
  // interval first (a re-send would cover it too, one interval later).
  for (const Pending& p : pending) {
    const auto& writer = WriterOf(p.batch.skill);
    if (writer.MatchedReaders() == 0) {
      dds::WaitForReaders(writer, 1, std::min(interval, internal::Remaining(deadline)));
    }
  }
  const auto send_all = [&] {
    for (Pending& p : pending) {
      if (!p.done) Send(p);
    }
    return Clock::now() + interval;
  };
  Clock::time_point next_send = send_all();
  for (;;) {
    DrainAcks(pending);
    if (std::all_of(pending.begin(), pending.end(), [](const Pending& p) { return p.done; })) {
      return;
    }
    const Clock::time_point now = Clock::now();
    if (now >= deadline) break;
    if (now >= next_send) {
      next_send = send_all();
      continue;
    }
    waitset.Wait(internal::Remaining(std::min(deadline, next_send)));
  }
  for (Pending& p : pending) {
    if (p.done) continue;
    p.result.resent = p.result.sends > 1;
    const std::string kept = p.file.empty() ? "" : "; kept in the outbox";
    if (!p.unavailable.empty()) {
      p.result.status = AckStatus::kUnavailable;
      p.result.reason = "the daemon could not store it until the timeout (" +
                        std::to_string(p.result.sends) + " send(s)): " + p.unavailable + kept;
    } else {
      p.result.status = AckStatus::kTimeout;
      p.result.reason = "no acknowledgement within the timeout (" + std::to_string(p.result.sends) +
                        " send(s))" + kept;
    }
    spdlog::warn("BatchPublisher: {}: {}", Label(p.batch.skill, p.batch.id), p.result.reason);
  }
}

BatchPublisher::BatchPublisher(const dds::Participant& participant, BatchPublisherOptions options)
    : impl_(std::make_unique<Impl>(participant, std::move(options))) {}

BatchPublisher::~BatchPublisher() = default;

AckResult BatchPublisher::Submit(const std::string& skill, const core::Demonstrations& demos,
                                 std::chrono::nanoseconds timeout,
                                 std::optional<core::BatchId> id) {
  const Clock::time_point deadline = internal::DeadlineAfter(timeout);
  std::lock_guard<std::mutex> lock(impl_->mutex);
  const BatchPublisherOptions& options = impl_->options;
  core::ValidateSkillName(skill);
  ATTRACTOR_THROW_UNLESS(!demos.empty(), "Submit: the batch of skill " + skill +
                                             " has no demonstrations: must have >= 1");
  if (id) {
    ATTRACTOR_THROW_UNLESS(id->robot == options.robot,
                           "Submit: id.robot = \"" + id->robot +
                               "\": must equal BatchPublisherOptions.robot = \"" + options.robot +
                               "\"");
  }
  std::vector<Impl::Pending> pending(1);
  Impl::Pending& p = pending.front();
  p.batch.skill = skill;
  p.batch.id = id.value_or(core::BatchId{options.robot, impl_->epoch, impl_->next_sequence});
  p.batch.demonstrations = demos;
  p.message = dds::ToWire(p.batch, options.send_velocities, options.frame_id);
  p.result.id = p.batch.id;
  p.result.skill = skill;
  if (p.batch.id.epoch == impl_->epoch && p.batch.id.sequence >= impl_->next_sequence) {
    impl_->next_sequence = p.batch.id.sequence + 1;
  }
  if (!options.outbox_dir.empty()) {
    p.file = options.outbox_dir / OutboxFileName(skill, p.batch.id);
    core::SaveDemonstrations(p.batch, p.file.string());
  }
  impl_->Exchange(pending, deadline);
  return std::move(p.result);
}

std::string_view ToString(BatchOutcome::Kind kind) {
  switch (kind) {
    case BatchOutcome::Kind::kLearned:
      return "learned";
    case BatchOutcome::Kind::kHeld:
      return "held";
    case BatchOutcome::Kind::kFailed:
      return "failed";
  }
  return "unknown";
}

std::optional<BatchOutcome> BatchPublisher::WaitForOutcome(const AckResult& ack,
                                                           std::chrono::nanoseconds timeout) {
  std::lock_guard lock(impl_->mutex);
  Impl& im = *impl_;
  const auto key = std::make_tuple(ack.skill, ack.id.epoch, ack.id.sequence);
  const auto deadline = Clock::now() + timeout;
  for (;;) {
    if (auto it = im.outcomes.find(key); it != im.outcomes.end()) return it->second;
    if (ack.answered_duplicate && ack.model_version > 0) {
      // Stored and learned before this answer (an earlier run, or our own first copy whose
      // answers were lost): its version is in the ack, and its follow-up is not sent again.
      BatchOutcome o;
      o.version = ack.model_version;
      o.reason = ack.reason;
      if (ack.reason.find(", failed)") != std::string::npos) o.kind = BatchOutcome::Kind::kFailed;
      return o;
    }
    if (Clock::now() >= deadline) return std::nullopt;
    im.waitset.Wait(deadline - Clock::now());
    std::vector<Impl::Pending> none;
    im.DrainAcks(none);
  }
}

std::vector<AckResult> BatchPublisher::ResendOutbox(std::chrono::nanoseconds timeout) {
  const Clock::time_point deadline = internal::DeadlineAfter(timeout);
  std::lock_guard<std::mutex> lock(impl_->mutex);
  const BatchPublisherOptions& options = impl_->options;
  if (options.outbox_dir.empty()) return {};

  std::vector<Impl::Pending> pending;
  std::error_code ec;
  for (const auto& entry : fs::directory_iterator(options.outbox_dir, ec)) {
    if (!IsOutboxFile(entry)) continue;
    Impl::Pending p;
    try {
      p.batch = core::LoadDemonstrations(entry.path().string());
      p.message = dds::ToWire(p.batch, options.send_velocities, options.frame_id);
    } catch (const core::Error& e) {
      spdlog::error("BatchPublisher: outbox file {} cannot be re-sent (left in place): {}",
                    entry.path().string(), e.what());
      continue;
    }
    p.file = entry.path();
    p.result.id = p.batch.id;
    p.result.skill = p.batch.skill;
    p.result.sends = 1;  // the earlier run's send
    pending.push_back(std::move(p));
  }
  if (ec) {
    spdlog::error("BatchPublisher: cannot list the outbox {}: {}", options.outbox_dir.string(),
                  ec.message());
  }
  std::sort(pending.begin(), pending.end(), [](const Impl::Pending& a, const Impl::Pending& b) {
    return std::tie(a.batch.id.epoch, a.batch.id.sequence, a.batch.skill, a.batch.id.robot) <
           std::tie(b.batch.id.epoch, b.batch.id.sequence, b.batch.skill, b.batch.id.robot);
  });
  if (!pending.empty()) {
    spdlog::info("BatchPublisher: re-sending {} batch(es) from the outbox {}", pending.size(),
                 options.outbox_dir.string());
    impl_->Exchange(pending, deadline);
  }
  std::vector<AckResult> results;
  results.reserve(pending.size());
  for (Impl::Pending& p : pending) results.push_back(std::move(p.result));
  return results;
}

const BatchPublisherOptions& BatchPublisher::options() const { return impl_->options; }

std::uint64_t BatchPublisher::epoch() const { return impl_->epoch; }

std::uint64_t BatchPublisher::next_sequence() const { return impl_->next_sequence.load(); }

}  // namespace attractor::client
