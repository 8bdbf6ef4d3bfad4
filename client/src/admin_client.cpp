#include "attractor/client/admin_client.hpp"

#include <attractor.h>
#include <unistd.h>

#include <algorithm>
#include <array>
#include <cstdint>
#include <mutex>
#include <optional>
#include <span>
#include <string>

#include "attractor/dds/convert.hpp"
#include "attractor/dds/security.hpp"
#include "attractor/dds/sequence.hpp"
#include "attractor/dds/waitset.hpp"
#include "attractor/model/names.hpp"

namespace attractor::client {

std::string_view ToString(AdminStatus status) {
  switch (status) {
    case AdminStatus::kOk:
      return "ok";
    case AdminStatus::kInvalidArgument:
      return "invalid_argument";
    case AdminStatus::kNotFound:
      return "not_found";
    case AdminStatus::kFailedPrecondition:
      return "failed_precondition";
    case AdminStatus::kUnimplemented:
      return "unimplemented";
    case AdminStatus::kInternal:
      return "internal";
    case AdminStatus::kPermissionDenied:
      return "permission_denied";
  }
  return "unknown";
}

namespace {

// The conversions between the API's enums and the wire's. A value outside the enum keeps its
// number both ways. (Verbs: the verb table's order is the IDL's, checked in admin_verbs.cpp.)
attractor_msg_AdminVerb ToWire(AdminVerb verb) {
  return static_cast<attractor_msg_AdminVerb>(dds::WireValue(verb));
}

AdminStatus FromWire(attractor_msg_AdminStatus status) {
  switch (status) {
    case attractor_msg_ADMIN_STATUS_OK:
      return AdminStatus::kOk;
    case attractor_msg_ADMIN_STATUS_INVALID_ARGUMENT:
      return AdminStatus::kInvalidArgument;
    case attractor_msg_ADMIN_STATUS_NOT_FOUND:
      return AdminStatus::kNotFound;
    case attractor_msg_ADMIN_STATUS_FAILED_PRECONDITION:
      return AdminStatus::kFailedPrecondition;
    case attractor_msg_ADMIN_STATUS_UNIMPLEMENTED:
      return AdminStatus::kUnimplemented;
    case attractor_msg_ADMIN_STATUS_INTERNAL:
      return AdminStatus::kInternal;
    case attractor_msg_ADMIN_STATUS_PERMISSION_DENIED:
      return AdminStatus::kPermissionDenied;
  }
  return static_cast<AdminStatus>(status);
}

// Waitset tokens.
constexpr dds_attach_t kReplyToken = 1;
constexpr dds_attach_t kWriterMatchedToken = 2;
constexpr dds_attach_t kReaderMatchedToken = 3;
constexpr dds_attach_t kWriteWriterMatchedToken = 4;

// Creating an entity that the identity's permissions do not allow fails with
// NOT_ALLOWED_BY_SECURITY: said as such, in one line, instead of a later time-out.
template <typename Make>
auto Guarded(const std::string& name, const std::string& what, Make make) {
  return dds::CreateOrExplain(make, [&] {
    return "not permitted: the DDS identity \"" + name + "\" may not " + what +
           " (its signed permissions do not grant it; an operator identity is made with "
           "deploy/security/make-identities.sh DIR --operator NAME, a read-only one with "
           "--viewer NAME)";
  });
}

std::string DefaultRequester() {
  std::array<char, 256> host{};
  std::string h;
  if (gethostname(host.data(), host.size() - 1) == 0) h = host.data();
  // Keep the id printable and free of spaces (core::ValidateId) whatever the host name holds.
  std::replace_if(
      h.begin(), h.end(), [](char c) { return c <= ' ' || c > '~'; }, '_');
  if (h.empty()) h = "unknown";
  if (h.size() > 64) h.resize(64);  // host names are at most 64 characters; ids at most 128
  return "attractorctl-" + h + "-" + std::to_string(getpid());
}

// The first request id of a process: the Unix time in nanoseconds. A requester id can repeat
// across runs (pid reuse; pid 1 in every container), and the daemon keeps recent replies by
// (requester, request_id): starting from the clock keeps a new run from being answered with
// an old run's reply.
std::uint64_t FirstRequestId() {
  const auto ns = std::chrono::duration_cast<std::chrono::nanoseconds>(
                      std::chrono::system_clock::now().time_since_epoch())
                      .count();
  return ns > 0 ? static_cast<std::uint64_t>(ns) : 1;
}

std::string Validated(std::string requester) {
  core::ValidateId(requester, "requester");
  return requester;
}

}  // namespace

// Members are destroyed in reverse order: the waitset goes before the entities attached to it.
struct AdminClient::Impl {
  // A read-only writer first (every operator and viewer may have one); the writer of requests
  // that change state is made when one is sent (WriteWriter): a viewer never has one.
  Impl(const dds::Participant& p, std::string r, std::string n)
      : participant(p),
        requester(Validated(r.empty() ? DefaultRequester() : std::move(r))),
        name(std::move(n)),
        request_topic(Guarded(name, "send admin requests",
                              [&] { return dds::Topic<attractor_msg_AdminRequest>(participant); })),
        reply_topic(Guarded(name, "read admin replies",
                            [&] { return dds::Topic<attractor_msg_AdminReply>(participant); })),
        writer(Guarded(name, "send admin requests",
                       [&] {
                         return dds::Writer<attractor_msg_AdminRequest>(
                             participant, request_topic, dds::AdminRequestWriterQos(false, name));
                       })),
        reader(Guarded(name, "read admin replies",
                       [&] {
                         // Its own replies only (dds::ReplyPartition).
                         return dds::Reader<attractor_msg_AdminReply>(participant, reply_topic,
                                                                      dds::ReplyQos(name));
                       })),
        reply_condition(reader),
        waitset(participant),
        next_id(FirstRequestId()) {
    // A newly matched peer on either topic is a reason to re-send at once: the request may
    // have been written before the daemon's reader was known, or the reply before ours was.
    writer.EnableMatchedStatus();
    reader.EnableMatchedStatus();
    waitset.Attach(reply_condition, kReplyToken);
    waitset.Attach(writer, kWriterMatchedToken);
    waitset.Attach(reader, kReaderMatchedToken);
  }

  // Reads (and so clears) both matched statuses; true when a new peer matched since last time.
  // Both are read (no short circuit), so that neither status stays "changed" and wakes the
  // next wait.
  bool NewMatches() const {
    const dds::MatchedStatus pub = writer.PublicationMatched();
    const dds::MatchedStatus sub = reader.SubscriptionMatched();
    const bool write_pub =
        write_writer && write_writer->PublicationMatched().current_count_change > 0;
    return pub.current_count_change > 0 || sub.current_count_change > 0 || write_pub;
  }

  // The attractorctl verb of a wire value, for messages.
  static std::string Command(attractor_msg_AdminVerb verb) {
    const auto spec = dds::FindAdminVerb(verb);
    return spec ? std::string(spec->command) : std::string("a verb that changes state");
  }

  // The writer for `verb`: the read-only one, or the one of requests that change state.
  const dds::Writer<attractor_msg_AdminRequest>& WriterFor(attractor_msg_AdminVerb verb) {
    if (!dds::AdminVerbWrites(verb)) return writer;
    if (!write_writer) {
      write_writer.emplace(
          Guarded(name, "send admin requests that change state (" + Command(verb) + ")", [&] {
            return dds::Writer<attractor_msg_AdminRequest>(participant, request_topic,
                                                           dds::AdminRequestWriterQos(true, name));
          }));
      write_writer->EnableMatchedStatus();
      waitset.Attach(*write_writer, kWriteWriterMatchedToken);
      // A new writer is matched with the daemon's reader after discovery: wait for it (up to
      // a second; re-sends cover a slower discovery).
      dds::WaitForReaders(*write_writer, 1, std::chrono::seconds(1));
    }
    return *write_writer;
  }

  const dds::Participant& participant;
  const std::string requester;
  const std::string name;  // the identity's name in the admin partitions
  dds::Topic<attractor_msg_AdminRequest> request_topic;
  dds::Topic<attractor_msg_AdminReply> reply_topic;
  dds::Writer<attractor_msg_AdminRequest> writer;
  dds::Reader<attractor_msg_AdminReply> reader;
  std::optional<dds::Writer<attractor_msg_AdminRequest>> write_writer;
  dds::ReadCondition reply_condition;
  dds::WaitSet waitset;
  std::mutex mutex;
  std::uint64_t next_id;
};

AdminClient::AdminClient(const dds::Participant& participant, std::string requester)
    : impl_(std::make_unique<Impl>(participant, std::move(requester),
                                   dds::ReadSecurityProfile().PartitionName())) {}

AdminClient::~AdminClient() = default;

const std::string& AdminClient::requester() const { return impl_->requester; }

bool AdminClient::MayChangeState() {
  std::lock_guard<std::mutex> lock(impl_->mutex);
  try {
    impl_->WriterFor(attractor_msg_ADMIN_VERB_PIN);
    return true;
  } catch (const dds::PermissionError&) {
    return false;
  }
}

AdminResult AdminClient::Call(const AdminCall& call, std::chrono::nanoseconds timeout,
                              std::chrono::milliseconds resend_interval) {
  using Clock = std::chrono::steady_clock;
  std::lock_guard<std::mutex> lock(impl_->mutex);
  Impl& im = *impl_;
  const std::uint64_t id = im.next_id++;
  const auto deadline = Clock::now() + timeout;
  const std::chrono::nanoseconds interval =
      std::max<std::chrono::nanoseconds>(resend_interval, std::chrono::milliseconds(1));

  // The request borrows these strings and bytes (sequence.hpp); they outlive every write.
  const std::string frame_id;
  attractor_msg_AdminRequest request{};
  request.header.frame_id = dds::BorrowString(frame_id);
  request.requester = dds::BorrowString(im.requester);
  request.request_id = id;
  request.verb = ToWire(call.verb);
  request.skill = dds::BorrowString(call.skill);
  request.version = call.version;
  request.variant = dds::BorrowString(call.variant);
  request.format = dds::BorrowString(call.format);
  request.annotation = dds::BorrowString(call.annotation);
  request.payload = dds::BorrowSequence<dds_sequence_octet>(std::span<const std::uint8_t>(
      reinterpret_cast<const std::uint8_t*>(call.payload.data()), call.payload.size()));
  const dds::Writer<attractor_msg_AdminRequest>& writer = im.WriterFor(request.verb);
  const auto send = [&] {
    request.header.stamp = dds::WireNow();
    writer.Write(request);
  };

  // Replies left from earlier calls (answers to their re-sends) are dropped unseen.
  while (!im.reader.Take().empty()) {
  }
  im.NewMatches();
  send();
  auto next_send = Clock::now() + interval;

  AdminResult result;
  while (true) {
    for (auto& sample : im.reader.Take()) {
      if (!sample.valid_data()) continue;
      const attractor_msg_AdminReply& reply = sample.data();
      if (dds::AsStringView(reply.requester) != im.requester || reply.request_id != id) continue;
      result.replied = true;
      result.status = FromWire(reply.status);
      result.message = std::string(dds::AsStringView(reply.message));
      result.payload_json = std::string(dds::AsStringView(reply.payload_json));
      const auto bytes = dds::AsSpan(reply.payload);
      result.payload.assign(reinterpret_cast<const char*>(bytes.data()), bytes.size());
      return result;
    }
    const auto now = Clock::now();
    if (now >= deadline) return result;
    if (now >= next_send) {
      send();
      next_send = now + interval;
    }
    im.waitset.Wait(std::min(deadline, next_send) - now);
    if (im.NewMatches()) {
      send();
      next_send = Clock::now() + interval;
    }
  }
}

}  // namespace attractor::client
