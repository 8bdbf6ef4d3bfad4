#include "acks.hpp"

#include <spdlog/spdlog.h>

#include <exception>

#include "attractor/dds/convert.hpp"
#include "attractor/model/names.hpp"

namespace attractor::server {

void Acknowledger::Send(const AckFields& f, bool wait_for_reader) {
  // A pattern would reach every robot's reader; a name longer than any robot's (core::ValidateId)
  // would make a writer of its own (the plain profile lets a writer claim any name).
  if (f.robot.size() > 128 || f.robot.find_first_of("*?[]\\") != std::string_view::npos) {
    spdlog::warn("batch {} not answered: \"{}\" is not a robot name",
                 core::BatchLabel(f.skill, f.robot, f.epoch, f.sequence), core::ShownName(f.robot));
    return;
  }
  dds::Message<attractor_msg_BatchAck> ack;
  ack->header.stamp = dds::WireNow();
  ack->header.frame_id = dds::DupString(f.frame_id);
  ack->skill = dds::DupString(core::EchoName(f.skill));
  ack->robot = dds::DupString(f.robot);
  ack->epoch = f.epoch;
  ack->sequence_number = f.sequence;
  ack->status = f.status;
  ack->reason = dds::DupString(f.reason);
  ack->model_version = f.model_version;
  writer_.Write(f.robot, ack.get(), wait_for_reader);
}

void Acknowledger::FollowUp(const AckFields& fields) noexcept {
  try {
    Send(fields, /*wait_for_reader=*/false);
  } catch (const std::exception& e) {
    spdlog::warn("batch {}: follow-up not sent: {}",
                 core::BatchLabel(fields.skill, fields.robot, fields.epoch, fields.sequence),
                 e.what());
  }
}

}  // namespace attractor::server
