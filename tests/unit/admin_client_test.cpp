// Tests of client::AdminClient over loopback DDS, in process: a responder thread plays the
// daemon's side of the admin topics (answers every copy of a request with the same reply, may
// drop copies or send decoys). Covers reply matching by (requester, request_id), re-sending
// when a copy is lost, timeouts without a responder, the requester id, and the conversion of
// the API's verbs and statuses to and from the wire's.

#include "attractor/client/admin_client.hpp"

#include <attractor.h>
#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <unistd.h>

#include <array>
#include <atomic>
#include <chrono>
#include <functional>
#include <map>
#include <mutex>
#include <span>
#include <string>
#include <thread>
#include <utility>
#include <vector>

#include "attractor/dds/convert.hpp"
#include "attractor/dds/entity.hpp"
#include "attractor/dds/sequence.hpp"
#include "attractor/dds/waitset.hpp"
#include "attractor/model/error.hpp"
#include "dds_env.hpp"

namespace attractor::client {
namespace {

using ::testing::HasSubstr;
using ::testing::MatchesRegex;
using namespace std::chrono_literals;

constexpr auto kTimeout = 10s;

// What the responder saw of one request copy.
struct SeenRequest {
  std::string requester;
  std::uint64_t request_id = 0;
  attractor_msg_AdminVerb verb = attractor_msg_ADMIN_VERB_STATUS;
  std::string skill;
  std::uint64_t version = 0;
  std::string variant;
  std::string payload;
};

// A reply to write: who it goes to and what it says.
struct Answer {
  std::string requester;
  std::uint64_t request_id = 0;
  attractor_msg_AdminStatus status = attractor_msg_ADMIN_STATUS_OK;
  std::string message;
  std::string payload_json;
  std::string payload;
};

// Plays the daemon: its own participant, a request reader and a reply writer. For every request
// copy it calls `policy`, which returns the replies to write (none = drop the copy).
class Responder {
 public:
  using Policy = std::function<std::vector<Answer>(const SeenRequest&, int copy)>;

  Responder(dds_domainid_t domain, Policy policy)
      : participant_(domain),
        request_topic_(participant_),
        reply_topic_(participant_),
        reader_(participant_, request_topic_, dds::AdminRequestReaderQos()),
        writer_(participant_, reply_topic_, dds::ReplyQos("*")),  // every requester
        condition_(reader_),
        stop_(participant_),
        waitset_(participant_),
        policy_(std::move(policy)) {
    waitset_.Attach(condition_, 1);
    waitset_.Attach(stop_, 2);
    thread_ = std::thread([this] { Loop(); });
  }
  ~Responder() {
    stop_.Trigger();
    thread_.join();
  }

  std::vector<SeenRequest> seen() const {
    std::lock_guard<std::mutex> lock(mutex_);
    return seen_;
  }
  int copies(std::uint64_t request_id) const {
    std::lock_guard<std::mutex> lock(mutex_);
    int n = 0;
    for (const SeenRequest& r : seen_) n += r.request_id == request_id ? 1 : 0;
    return n;
  }

 private:
  void Loop() {
    while (!stopping_) {
      const dds::WaitResult w = waitset_.Wait(std::chrono::hours(1));
      for (const dds_attach_t token : w.triggered) {
        if (token == 2) stopping_ = true;
      }
      for (auto& sample : reader_.Take()) {
        if (!sample.valid_data()) continue;
        const attractor_msg_AdminRequest& r = sample.data();
        SeenRequest s;
        s.requester = std::string(dds::AsStringView(r.requester));
        s.request_id = r.request_id;
        s.verb = r.verb;
        s.skill = std::string(dds::AsStringView(r.skill));
        s.version = r.version;
        s.variant = std::string(dds::AsStringView(r.variant));
        const auto bytes = dds::AsSpan(r.payload);
        s.payload.assign(reinterpret_cast<const char*>(bytes.data()), bytes.size());
        int copy = 0;
        {
          std::lock_guard<std::mutex> lock(mutex_);
          seen_.push_back(s);
          copy = ++copies_[{s.requester, s.request_id}];
        }
        for (const Answer& a : policy_(s, copy)) Write(a);
      }
    }
  }

  void Write(const Answer& a) {
    const std::string frame_id;
    attractor_msg_AdminReply reply{};
    reply.header.stamp = dds::WireNow();
    reply.header.frame_id = dds::BorrowString(frame_id);
    reply.requester = dds::BorrowString(a.requester);
    reply.request_id = a.request_id;
    reply.status = a.status;
    reply.message = dds::BorrowString(a.message);
    reply.payload_json = dds::BorrowString(a.payload_json);
    reply.payload = dds::BorrowSequence<dds_sequence_octet>(std::span<const std::uint8_t>(
        reinterpret_cast<const std::uint8_t*>(a.payload.data()), a.payload.size()));
    writer_.Write(reply);
  }

  dds::Participant participant_;
  dds::Topic<attractor_msg_AdminRequest> request_topic_;
  dds::Topic<attractor_msg_AdminReply> reply_topic_;
  dds::Reader<attractor_msg_AdminRequest> reader_;
  dds::Writer<attractor_msg_AdminReply> writer_;
  dds::ReadCondition condition_;
  dds::GuardCondition stop_;
  dds::WaitSet waitset_;
  Policy policy_;
  std::atomic<bool> stopping_{false};
  mutable std::mutex mutex_;
  std::vector<SeenRequest> seen_;
  std::map<std::pair<std::string, std::uint64_t>, int> copies_;
  std::thread thread_;
};

// The reply a well-behaved daemon gives: echoes what it got.
Answer Echo(const SeenRequest& r) {
  Answer a;
  a.requester = r.requester;
  a.request_id = r.request_id;
  a.message = "echo " + r.skill + " v" + std::to_string(r.version) + " " + r.variant;
  a.payload_json = "{\"request_id\": " + std::to_string(r.request_id) + "}";
  a.payload = r.payload;
  return a;
}

class AdminClientTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() { attractor::testing::UseLoopbackConfig(); }

  dds_domainid_t domain_ = attractor::testing::UniqueTestDomain();
  dds::Participant participant_{domain_};
};

TEST_F(AdminClientTest, ReplyCarriesStatusMessageAndPayloads) {
  Responder responder(domain_, [](const SeenRequest& r, int) { return std::vector{Echo(r)}; });
  AdminClient client(participant_);
  AdminCall call;
  call.verb = AdminVerb::kShow;
  call.skill = "reach";
  call.version = 7;
  call.variant = "json";
  call.payload = std::string("a\0b\xff", 4);  // bytes, not a C string
  const AdminResult r = client.Call(call, kTimeout);
  ASSERT_TRUE(r.replied);
  EXPECT_EQ(r.status, AdminStatus::kOk);
  EXPECT_EQ(r.message, "echo reach v7 json");
  EXPECT_EQ(r.payload, call.payload);
  const std::vector<SeenRequest> seen = responder.seen();
  ASSERT_FALSE(seen.empty());
  EXPECT_EQ(seen.front().requester, client.requester());
  EXPECT_EQ(seen.front().verb, attractor_msg_ADMIN_VERB_SHOW);
  EXPECT_EQ(seen.front().skill, "reach");
  EXPECT_EQ(seen.front().version, 7u);
  EXPECT_EQ(seen.front().payload, call.payload);
  EXPECT_EQ(r.payload_json, "{\"request_id\": " + std::to_string(seen.front().request_id) + "}");
}

TEST_F(AdminClientTest, ReplyIsMatchedByRequesterAndRequestId) {
  // Before the real reply, the responder sends decoys: the same id to another requester, and
  // this requester with other ids (older and newer). Only the real one may be returned.
  Responder responder(domain_, [](const SeenRequest& r, int) {
    Answer other_requester = Echo(r);
    other_requester.requester = r.requester + "-other";
    other_requester.message = "decoy: other requester";
    Answer older = Echo(r);
    older.request_id = r.request_id - 1;
    older.message = "decoy: older id";
    Answer newer = Echo(r);
    newer.request_id = r.request_id + 1;
    newer.message = "decoy: newer id";
    return std::vector{other_requester, older, newer, Echo(r)};
  });
  AdminClient client(participant_);
  for (int i = 0; i < 3; ++i) {
    AdminCall call;
    call.skill = "skill" + std::to_string(i);
    const AdminResult r = client.Call(call, kTimeout);
    ASSERT_TRUE(r.replied) << "call " << i;
    EXPECT_EQ(r.message, "echo skill" + std::to_string(i) + " v0 ") << "call " << i;
  }
}

TEST_F(AdminClientTest, RequestIdsIncreasePerCallAndResendsKeepTheId) {
  Responder responder(domain_, [](const SeenRequest& r, int) { return std::vector{Echo(r)}; });
  AdminClient client(participant_);
  ASSERT_TRUE(client.Call({}, kTimeout).replied);
  ASSERT_TRUE(client.Call({}, kTimeout).replied);
  ASSERT_TRUE(client.Call({}, kTimeout).replied);
  std::vector<std::uint64_t> ids;
  for (const SeenRequest& s : responder.seen()) {
    if (ids.empty() || ids.back() != s.request_id) ids.push_back(s.request_id);
  }
  ASSERT_EQ(ids.size(), 3u);
  EXPECT_EQ(ids[1], ids[0] + 1);
  EXPECT_EQ(ids[2], ids[1] + 1);
  // Ids start from the clock, so a new process with the same requester id does not reuse them.
  const auto now_ns = std::chrono::duration_cast<std::chrono::nanoseconds>(
                          std::chrono::system_clock::now().time_since_epoch())
                          .count();
  EXPECT_LE(ids[0], static_cast<std::uint64_t>(now_ns));
  EXPECT_GT(ids[0], static_cast<std::uint64_t>(now_ns) - 600'000'000'000ULL);
}

TEST_F(AdminClientTest, ResendsTheSameRequestWhenTheFirstCopyIsDropped) {
  Responder responder(domain_, [](const SeenRequest& r, int copy) {
    return copy == 1 ? std::vector<Answer>{} : std::vector{Echo(r)};
  });
  AdminClient client(participant_);
  AdminCall call;
  call.skill = "reach";
  const auto start = std::chrono::steady_clock::now();
  const AdminResult r = client.Call(call, kTimeout, 50ms);
  const auto elapsed = std::chrono::steady_clock::now() - start;
  ASSERT_TRUE(r.replied);
  EXPECT_EQ(r.message, "echo reach v0 ");
  const std::vector<SeenRequest> seen = responder.seen();
  ASSERT_FALSE(seen.empty());
  EXPECT_GE(responder.copies(seen.front().request_id), 2);
  for (const SeenRequest& s : seen) {
    EXPECT_EQ(s.request_id, seen.front().request_id);
    EXPECT_EQ(s.skill, "reach");
  }
  EXPECT_LT(elapsed, kTimeout);
}

TEST_F(AdminClientTest, TimesOutWhenNobodyAnswers) {
  // A responder that drops everything proves the request was sent, and re-sent, meanwhile.
  Responder responder(domain_, [](const SeenRequest&, int) { return std::vector<Answer>{}; });
  AdminClient client(participant_);
  const auto start = std::chrono::steady_clock::now();
  const AdminResult r = client.Call({}, 600ms, 100ms);
  const auto elapsed = std::chrono::steady_clock::now() - start;
  EXPECT_FALSE(r.replied);
  EXPECT_GE(elapsed, 600ms);
  EXPECT_LT(elapsed, 5s);
  EXPECT_GE(responder.seen().size(), 2u);
}

TEST_F(AdminClientTest, TimesOutWithoutAnyResponder) {
  AdminClient client(participant_);
  const auto start = std::chrono::steady_clock::now();
  const AdminResult r = client.Call({}, 300ms);
  const auto elapsed = std::chrono::steady_clock::now() - start;
  EXPECT_FALSE(r.replied);
  EXPECT_GE(elapsed, 300ms);
  EXPECT_LT(elapsed, 5s);
}

TEST_F(AdminClientTest, ErrorStatusAndMessageArePassedThrough) {
  Responder responder(domain_, [](const SeenRequest& r, int) {
    Answer a = Echo(r);
    a.status = attractor_msg_ADMIN_STATUS_NOT_FOUND;
    a.message = "skill = \"" + r.skill + "\": not found";
    a.payload_json.clear();
    return std::vector{a};
  });
  AdminClient client(participant_);
  AdminCall call;
  call.verb = AdminVerb::kListVersions;
  call.skill = "nope";
  const AdminResult r = client.Call(call, kTimeout);
  ASSERT_TRUE(r.replied);
  EXPECT_EQ(r.status, AdminStatus::kNotFound);
  EXPECT_EQ(r.message, "skill = \"nope\": not found");
  EXPECT_EQ(r.payload_json, "");
  EXPECT_EQ(ToString(r.status), "not_found");
}

TEST_F(AdminClientTest, EveryVerbGoesOutAsTheWireVerbOfTheSameName) {
  Responder responder(domain_, [](const SeenRequest& r, int) { return std::vector{Echo(r)}; });
  AdminClient client(participant_);
  const std::vector<std::pair<AdminVerb, attractor_msg_AdminVerb>> verbs = {
      {AdminVerb::kStatus, attractor_msg_ADMIN_VERB_STATUS},
      {AdminVerb::kListSkills, attractor_msg_ADMIN_VERB_LIST_SKILLS},
      {AdminVerb::kListVersions, attractor_msg_ADMIN_VERB_LIST_VERSIONS},
      {AdminVerb::kShow, attractor_msg_ADMIN_VERB_SHOW},
      {AdminVerb::kPin, attractor_msg_ADMIN_VERB_PIN},
      {AdminVerb::kUnpin, attractor_msg_ADMIN_VERB_UNPIN},
      {AdminVerb::kRollback, attractor_msg_ADMIN_VERB_ROLLBACK},
      {AdminVerb::kExport, attractor_msg_ADMIN_VERB_EXPORT},
      {AdminVerb::kImport, attractor_msg_ADMIN_VERB_IMPORT},
      {AdminVerb::kRefit, attractor_msg_ADMIN_VERB_REFIT},
      {AdminVerb::kDelete, attractor_msg_ADMIN_VERB_DELETE},
      {AdminVerb::kAnnotate, attractor_msg_ADMIN_VERB_ANNOTATE},
  };
  for (std::size_t i = 0; i < verbs.size(); ++i) {
    AdminCall call;
    call.verb = verbs[i].first;
    call.skill = "verb" + std::to_string(i);
    ASSERT_TRUE(client.Call(call, kTimeout).replied) << call.skill;
  }
  // Every copy of call i (re-sends included) carries the wire verb i.
  std::size_t checked = 0;
  for (const SeenRequest& s : responder.seen()) {
    const std::size_t i = std::stoul(s.skill.substr(4));
    ASSERT_LT(i, verbs.size());
    EXPECT_EQ(s.verb, verbs[i].second) << s.skill;
    checked |= std::size_t{1} << i;
  }
  EXPECT_EQ(checked, (std::size_t{1} << verbs.size()) - 1);  // each verb was seen
}

TEST_F(AdminClientTest, EveryWireStatusComesBackAsTheStatusOfTheSameName) {
  // The responder answers call "status<n>" with wire status n.
  Responder responder(domain_, [](const SeenRequest& r, int) {
    Answer a = Echo(r);
    a.status = static_cast<attractor_msg_AdminStatus>(std::stoi(r.skill.substr(6)));
    return std::vector{a};
  });
  AdminClient client(participant_);
  const std::vector<std::pair<attractor_msg_AdminStatus, AdminStatus>> statuses = {
      {attractor_msg_ADMIN_STATUS_OK, AdminStatus::kOk},
      {attractor_msg_ADMIN_STATUS_INVALID_ARGUMENT, AdminStatus::kInvalidArgument},
      {attractor_msg_ADMIN_STATUS_NOT_FOUND, AdminStatus::kNotFound},
      {attractor_msg_ADMIN_STATUS_FAILED_PRECONDITION, AdminStatus::kFailedPrecondition},
      {attractor_msg_ADMIN_STATUS_UNIMPLEMENTED, AdminStatus::kUnimplemented},
      {attractor_msg_ADMIN_STATUS_INTERNAL, AdminStatus::kInternal},
  };
  for (const auto& [wire, expected] : statuses) {
    AdminCall call;
    call.skill = "status" + std::to_string(static_cast<int>(wire));
    const AdminResult r = client.Call(call, kTimeout);
    ASSERT_TRUE(r.replied) << call.skill;
    EXPECT_EQ(r.status, expected) << call.skill;
  }
}

TEST_F(AdminClientTest, DefaultRequesterIsCtlHostPid) {
  std::array<char, 256> host{};
  ASSERT_EQ(gethostname(host.data(), host.size() - 1), 0);
  AdminClient client(participant_);
  EXPECT_EQ(client.requester(),
            "attractorctl-" + std::string(host.data()) + "-" + std::to_string(getpid()));
  EXPECT_THAT(client.requester(), MatchesRegex("attractorctl-[^ ]+-[0-9]+"));
}

TEST_F(AdminClientTest, ExplicitRequesterIsKeptAndValidated) {
  AdminClient client(participant_, "ops-console-1");
  EXPECT_EQ(client.requester(), "ops-console-1");
  try {
    AdminClient bad(participant_, "has space");
    FAIL() << "a requester with a space was accepted";
  } catch (const core::InvalidArgument& e) {
    EXPECT_THAT(e.what(), HasSubstr("requester = \"has space\""));
    EXPECT_THAT(e.what(), HasSubstr("without spaces"));
  }
}

TEST(AdminStatusTest, ToStringNamesEveryStatus) {
  EXPECT_EQ(ToString(AdminStatus::kOk), "ok");
  EXPECT_EQ(ToString(AdminStatus::kInvalidArgument), "invalid_argument");
  EXPECT_EQ(ToString(AdminStatus::kNotFound), "not_found");
  EXPECT_EQ(ToString(AdminStatus::kFailedPrecondition), "failed_precondition");
  EXPECT_EQ(ToString(AdminStatus::kUnimplemented), "unimplemented");
  EXPECT_EQ(ToString(AdminStatus::kInternal), "internal");
  EXPECT_EQ(ToString(static_cast<AdminStatus>(99)), "unknown");  // a newer daemon's status
}

}  // namespace
}  // namespace attractor::client
