// security_probe: one raw DDS attempt as whatever identity CYCLONEDDS_URI gives it, for
// tests/integration/security_test.cpp. It does what an attacker with a publisher built from
// idl/attractor.idl would do, and says what happened on stdout (one line):
//   security_probe DOMAIN batch PARTITION SKILL ROBOT SEQUENCE [SCALE]
//                                                                write a batch (its positions and
//                                                                velocities times SCALE), wait for
//                                                                its ack (read in this identity's
//                                                                own ack partition; plain:
//                                                                ROBOT's)
//   security_probe DOMAIN ack ROBOT                              write ACCEPTED acks for ROBOT
//   security_probe DOMAIN hold-acks ROBOT SECONDS                read ROBOT's ack partition for
//                                                                SECONDS, count acks naming ROBOT
//   security_probe DOMAIN hold-replies NAME SECONDS              read NAME's reply partition for
//                                                                SECONDS, count the replies
//   security_probe DOMAIN models SKILL                           read SKILL's latched model
//   security_probe DOMAIN admin PARTITION VERB SKILL VERSION [REQUESTER ID]
//                                                                send a request (requester
//                                                                "security-probe", id 1 unless
//                                                                given), wait for its reply (read
//                                                                in this identity's own reply
//                                                                partition; plain: "local")
// Exit codes: 0 done (see the line), 10 the entity was refused (NOT_ALLOWED_BY_SECURITY),
// 11 no peer matched within 10 s, 12 matched but no answer within 10 s, 2 bad arguments.
#include <attractor.h>

#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <string>

#include "attractor/dds/convert.hpp"
#include "attractor/dds/entity.hpp"
#include "attractor/dds/security.hpp"
#include "attractor/dds/waitset.hpp"
#include "daemon_peer.hpp"

namespace {

using attractor::dds::DdsError;
using namespace std::chrono_literals;
using Clock = std::chrono::steady_clock;

constexpr int kRefused = 10;
constexpr int kUnmatched = 11;
constexpr int kNoAnswer = 12;

// The name this process's answers come to: its identity's, or `plain` without one.
std::string OwnName(const std::string& plain) {
  const attractor::dds::SecurityProfile profile = attractor::dds::ReadSecurityProfile();
  return profile.secured ? profile.name : plain;
}

template <typename Make>
auto Make_(Make make) -> decltype(make()) {
  try {
    return make();
  } catch (const DdsError& e) {
    if (e.code() == DDS_RETCODE_NOT_ALLOWED_BY_SECURITY) {
      std::printf("refused %s\n", e.what());
      std::exit(kRefused);
    }
    throw;
  }
}

int Batch(const attractor::dds::Participant& p, int argc, char** argv) {
  namespace dds = attractor::dds;
  const std::string partition = argv[3], skill = argv[4], robot = argv[5];
  const auto sequence = std::stoull(argv[6]);
  const double scale = argc > 7 ? std::stod(argv[7]) : 1.0;
  dds::Topic<attractor_msg_DemonstrationBatch> topic =
      Make_([&] { return dds::Topic<attractor_msg_DemonstrationBatch>(p); });
  dds::Writer<attractor_msg_DemonstrationBatch> writer = Make_([&] {
    return dds::Writer<attractor_msg_DemonstrationBatch>(
        p, topic, dds::WithPartition(dds::BatchQos(), partition));
  });
  dds::Topic<attractor_msg_BatchAck> ack_topic =
      Make_([&] { return dds::Topic<attractor_msg_BatchAck>(p); });
  dds::Reader<attractor_msg_BatchAck> acks = Make_([&] {
    return dds::Reader<attractor_msg_BatchAck>(p, ack_topic, dds::AckQos(OwnName(robot)));
  });
  if (dds::WaitForReaders(writer, 1, 10s) != dds::WaitOutcome::kTriggered) {
    std::printf("unmatched: no reader of batches\n");
    return kUnmatched;
  }
  std::vector<attractor::core::Trajectory> motion =
      attractor::testing::MakeMotion(2, 5).trajectories();
  for (attractor::core::Trajectory& t : motion) {
    t.position *= scale;
    t.velocity *= scale;
  }
  const auto msg = attractor::testing::WireBatch(
      skill, attractor::core::Demonstrations(std::move(motion)), sequence, robot, /*epoch=*/1);
  writer.Write(msg.get());
  const auto deadline = Clock::now() + 10s;
  while (Clock::now() < deadline) {
    dds::WaitForData(p, acks, deadline - Clock::now());
    for (const auto& s : acks.Take(64)) {
      if (!s.valid_data() || s.data().epoch != 1 || s.data().sequence_number != sequence) continue;
      std::printf("ack %d robot=%s %s\n", static_cast<int>(s.data().status),
                  std::string(dds::View(s.data().robot)).c_str(),
                  std::string(dds::View(s.data().reason)).c_str());
      return 0;
    }
  }
  std::printf("no ack\n");
  return kNoAnswer;
}

int Ack(const attractor::dds::Participant& p, char** argv) {
  namespace dds = attractor::dds;
  const std::string robot = argv[3];
  dds::Topic<attractor_msg_BatchAck> topic =
      Make_([&] { return dds::Topic<attractor_msg_BatchAck>(p); });
  dds::Writer<attractor_msg_BatchAck> writer =
      Make_([&] { return dds::Writer<attractor_msg_BatchAck>(p, topic, dds::AckQos(robot)); });
  if (dds::WaitForReaders(writer, 1, 10s) != dds::WaitOutcome::kTriggered) {
    std::printf("unmatched: no reader of acks\n");
    return kUnmatched;
  }
  std::printf("matched %u ack reader(s)\n", writer.MatchedReaders());
  dds::Message<attractor_msg_BatchAck> ack;
  ack->header.frame_id = dds::DupString("");
  ack->skill = dds::DupString("alpha");
  ack->robot = dds::DupString(robot);
  ack->epoch = 1;
  ack->sequence_number = 1;
  ack->status = attractor_msg_BATCH_STATUS_ACCEPTED;
  ack->reason = dds::DupString("forged");
  for (int i = 0; i < 10; ++i) writer.Write(ack.get());
  return 0;
}

int HoldAcks(const attractor::dds::Participant& p, char** argv) {
  namespace dds = attractor::dds;
  const std::string robot = argv[3];
  const auto deadline = Clock::now() + std::chrono::seconds(std::stoi(argv[4]));
  dds::Topic<attractor_msg_BatchAck> topic =
      Make_([&] { return dds::Topic<attractor_msg_BatchAck>(p); });
  dds::Reader<attractor_msg_BatchAck> acks =
      Make_([&] { return dds::Reader<attractor_msg_BatchAck>(p, topic, dds::AckQos(robot)); });
  std::printf("holding\n");
  std::fflush(stdout);
  int named = 0;
  while (Clock::now() < deadline) {
    dds::WaitForData(p, acks, deadline - Clock::now());
    for (const auto& s : acks.Take(64)) {
      if (s.valid_data() && dds::View(s.data().robot) == robot) ++named;
    }
  }
  std::printf("acks naming %s: %d\n", robot.c_str(), named);
  return 0;
}

int HoldReplies(const attractor::dds::Participant& p, char** argv) {
  namespace dds = attractor::dds;
  const std::string name = argv[3];
  const auto deadline = Clock::now() + std::chrono::seconds(std::stoi(argv[4]));
  dds::Topic<attractor_msg_AdminReply> topic =
      Make_([&] { return dds::Topic<attractor_msg_AdminReply>(p); });
  dds::Reader<attractor_msg_AdminReply> replies =
      Make_([&] { return dds::Reader<attractor_msg_AdminReply>(p, topic, dds::ReplyQos(name)); });
  std::printf("holding\n");
  std::fflush(stdout);
  int seen = 0;
  while (Clock::now() < deadline) {
    dds::WaitForData(p, replies, deadline - Clock::now());
    for (const auto& s : replies.Take(64)) seen += s.valid_data() ? 1 : 0;
  }
  std::printf("replies to %s: %d\n", name.c_str(), seen);
  return 0;
}

int Models(const attractor::dds::Participant& p, char** argv) {
  namespace dds = attractor::dds;
  const std::string skill = argv[3];
  dds::Topic<attractor_msg_Model> topic = Make_([&] { return dds::Topic<attractor_msg_Model>(p); });
  dds::Reader<attractor_msg_Model> reader =
      Make_([&] { return dds::Reader<attractor_msg_Model>(p, topic, dds::ModelSkillQos(skill)); });
  if (dds::WaitForWriters(reader, 1, 10s) != dds::WaitOutcome::kTriggered) {
    std::printf("unmatched: no writer of models\n");
    return kUnmatched;
  }
  const auto deadline = Clock::now() + 10s;
  while (Clock::now() < deadline) {
    dds::WaitForData(p, reader, deadline - Clock::now());
    for (const auto& s : reader.Take(8)) {
      if (!s.valid_data()) continue;
      std::printf("model %s v%llu\n", std::string(dds::View(s.data().skill)).c_str(),
                  static_cast<unsigned long long>(s.data().version));
      return 0;
    }
  }
  std::printf("no model\n");
  return kNoAnswer;
}

int Admin(const attractor::dds::Participant& p, int argc, char** argv) {
  namespace dds = attractor::dds;
  const std::string partition = argv[3], verb = argv[4], skill = argv[5];
  const auto version = std::stoull(argv[6]);
  const std::string requester = argc > 7 ? argv[7] : "security-probe";
  const std::uint64_t id = argc > 8 ? std::stoull(argv[8]) : 1;
  dds::Topic<attractor_msg_AdminRequest> topic =
      Make_([&] { return dds::Topic<attractor_msg_AdminRequest>(p); });
  dds::Writer<attractor_msg_AdminRequest> writer = Make_([&] {
    return dds::Writer<attractor_msg_AdminRequest>(
        p, topic, dds::WithPartition(dds::AdminRequestQos(), partition));
  });
  dds::Topic<attractor_msg_AdminReply> reply_topic =
      Make_([&] { return dds::Topic<attractor_msg_AdminReply>(p); });
  dds::Reader<attractor_msg_AdminReply> replies = Make_([&] {
    return dds::Reader<attractor_msg_AdminReply>(p, reply_topic, dds::ReplyQos(OwnName("local")));
  });
  if (dds::WaitForReaders(writer, 1, 10s) != dds::WaitOutcome::kTriggered) {
    std::printf("unmatched: no reader of admin requests\n");
    return kUnmatched;
  }
  dds::Message<attractor_msg_AdminRequest> req;
  req->header.frame_id = dds::DupString("");
  req->requester = dds::DupString(requester);
  req->request_id = id;
  req->verb = verb == "pin"      ? attractor_msg_ADMIN_VERB_PIN
              : verb == "unpin"  ? attractor_msg_ADMIN_VERB_UNPIN
              : verb == "delete" ? attractor_msg_ADMIN_VERB_DELETE
                                 : attractor_msg_ADMIN_VERB_STATUS;
  req->skill = dds::DupString(skill);
  req->version = version;
  req->variant = dds::DupString("");
  writer.Write(req.get());
  const auto deadline = Clock::now() + 10s;
  while (Clock::now() < deadline) {
    dds::WaitForData(p, replies, deadline - Clock::now());
    for (const auto& s : replies.Take(64)) {
      if (!s.valid_data() || dds::View(s.data().requester) != requester ||
          s.data().request_id != id) {
        continue;
      }
      std::printf("reply %d %s\n", static_cast<int>(s.data().status),
                  std::string(dds::View(s.data().message)).c_str());
      return 0;
    }
  }
  std::printf("no reply\n");
  return kNoAnswer;
}

}  // namespace

int main(int argc, char** argv) {
  if (argc < 4) {
    std::fprintf(stderr, "usage: see the comment at the top of security_probe.cpp\n");
    return 2;
  }
  const std::string mode = argv[2];
  try {
    const attractor::dds::Participant p(static_cast<dds_domainid_t>(std::atoi(argv[1])));
    if (mode == "batch" && (argc == 7 || argc == 8)) return Batch(p, argc, argv);
    if (mode == "ack" && argc == 4) return Ack(p, argv);
    if (mode == "hold-acks" && argc == 5) return HoldAcks(p, argv);
    if (mode == "models" && argc == 4) return Models(p, argv);
    if (mode == "hold-replies" && argc == 5) return HoldReplies(p, argv);
    if (mode == "admin" && (argc == 7 || argc == 9)) return Admin(p, argc, argv);
  } catch (const std::exception& e) {
    std::printf("error %s\n", e.what());
    return 1;
  }
  std::fprintf(stderr, "security_probe: bad arguments for mode %s\n", mode.c_str());
  return 2;
}
