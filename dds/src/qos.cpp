#include "attractor/dds/qos.hpp"

#include <new>
#include <utility>

namespace attractor::dds {
namespace {

dds_duration_t ToDuration(std::chrono::nanoseconds d) {
  return static_cast<dds_duration_t>(d.count());
}

Qos Reliable() {
  Qos qos;
  dds_qset_reliability(qos.get(), DDS_RELIABILITY_RELIABLE, ToDuration(kMaxBlockingTime));
  return qos;
}

Qos ReliableVolatileKeepAll() {
  Qos qos = Reliable();
  dds_qset_durability(qos.get(), DDS_DURABILITY_VOLATILE);
  dds_qset_history(qos.get(), DDS_HISTORY_KEEP_ALL, DDS_LENGTH_UNLIMITED);
  return qos;
}

// Latched: the newest sample per instance is kept and given to late joiners. Cyclone sizes the
// history it replays to late joiners by the durability service history (not by the writer's
// history), so both are KEEP_LAST 1; dds_test proves a late reader sees only the newest.
Qos ReliableLatched() {
  Qos qos = Reliable();
  dds_qset_durability(qos.get(), DDS_DURABILITY_TRANSIENT_LOCAL);
  dds_qset_history(qos.get(), DDS_HISTORY_KEEP_LAST, 1);
  dds_qset_durability_service(qos.get(), 0, DDS_HISTORY_KEEP_LAST, 1, DDS_LENGTH_UNLIMITED,
                              DDS_LENGTH_UNLIMITED, DDS_LENGTH_UNLIMITED);
  return qos;
}

}  // namespace

Qos::Qos() : qos_(dds_create_qos()) {
  if (qos_ == nullptr) throw std::bad_alloc();
}

Qos::~Qos() {
  if (qos_ != nullptr) dds_delete_qos(qos_);
}

Qos::Qos(Qos&& other) noexcept : qos_(std::exchange(other.qos_, nullptr)) {}

Qos& Qos::operator=(Qos&& other) noexcept {
  if (this != &other) {
    if (qos_ != nullptr) dds_delete_qos(qos_);
    qos_ = std::exchange(other.qos_, nullptr);
  }
  return *this;
}

Qos::Qos(const Qos& other) : Qos() { dds_copy_qos(qos_, other.qos_); }

Qos& Qos::operator=(const Qos& other) {
  if (this != &other) {
    if (qos_ == nullptr) qos_ = dds_create_qos();
    if (qos_ == nullptr) throw std::bad_alloc();
    dds_copy_qos(qos_, other.qos_);
  }
  return *this;
}

std::string BatchPartition(std::string_view robot, std::string_view skill) {
  std::string p(kBatchPartitionPrefix);
  p.append(robot).append("/").append(skill);
  return p;
}

std::string AckPartition(std::string_view robot) {
  return std::string(kAckPartitionPrefix) + std::string(robot);
}

std::string ReplyPartition(std::string_view name) {
  return std::string(kReplyPartitionPrefix) + std::string(name);
}

std::string ModelPartition(std::string_view skill) {
  return std::string(kModelPartitionPrefix) + std::string(skill);
}

std::string AdminPartition(bool writes, std::string_view name) {
  return std::string(writes ? kAdminWritePrefix : kAdminReadPrefix) + std::string(name);
}

Qos WithPartition(Qos qos, std::string_view partition) {
  const std::string name(partition);
  dds_qset_partition1(qos.get(), name.c_str());
  return qos;
}

Qos BatchQos() { return ReliableVolatileKeepAll(); }

Qos BatchAckQos() { return ReliableVolatileKeepAll(); }

Qos AckQos(std::string_view robot) { return WithPartition(BatchAckQos(), AckPartition(robot)); }

Qos ReplyQos(std::string_view name) { return WithPartition(AdminReplyQos(), ReplyPartition(name)); }

Qos BatchWriterQos(std::string_view robot, std::string_view skill) {
  return WithPartition(BatchQos(), BatchPartition(robot, skill));
}

Qos BatchReaderQos() { return WithPartition(BatchQos(), std::string(kBatchPartitionPrefix) + "*"); }

Qos ModelSkillQos(std::string_view skill) {
  return WithPartition(ModelQos(), ModelPartition(skill));
}

Qos AdminRequestWriterQos(bool writes, std::string_view name) {
  return WithPartition(AdminRequestQos(), AdminPartition(writes, name));
}

Qos AdminRequestReaderQos() { return WithPartition(AdminRequestQos(), "attractor/admin/*"); }

Qos ModelQos() {
  Qos qos = ReliableLatched();
  dds_qset_writer_data_lifecycle(qos.get(), false);
  dds_qset_ownership(qos.get(), DDS_OWNERSHIP_EXCLUSIVE);
  return qos;
}

Qos ModelWriterQos(std::string_view skill, std::int32_t strength) {
  Qos qos = ModelSkillQos(skill);
  dds_qset_ownership_strength(qos.get(), strength);
  return qos;
}

Qos ModelKeepAllQos() {
  Qos qos = ModelQos();
  dds_qset_history(qos.get(), DDS_HISTORY_KEEP_ALL, 0);
  return qos;
}

Qos AdminRequestQos() { return ReliableVolatileKeepAll(); }

Qos AdminReplyQos() { return ReliableVolatileKeepAll(); }

Qos StatusQos() { return WithPartition(ReliableLatched(), kStatusPartition); }

}  // namespace attractor::dds
