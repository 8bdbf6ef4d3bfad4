// libFuzzer target: the conversion of a received batch (dds::FromWire), the daemon's first look
// at a robot's data. The fuzz input chooses every field and length of the wire sample, including
// lengths that disagree; the conversion returns a valid batch or throws core::Error.
#include <fuzzer/FuzzedDataProvider.h>

#include <cstddef>
#include <cstdint>
#include <string>
#include <vector>

#include "attractor/dds/convert.hpp"
#include "attractor/model/error.hpp"

namespace {

template <typename T>
void Fill(FuzzedDataProvider& in, T& seq, std::size_t max) {
  const std::size_t n = in.ConsumeIntegralInRange<std::size_t>(0, max);
  seq._buffer =
      n == 0 ? nullptr : static_cast<decltype(seq._buffer)>(dds_alloc(n * sizeof(*seq._buffer)));
  for (std::size_t i = 0; i < n; ++i) {
    if constexpr (std::is_same_v<std::remove_pointer_t<decltype(seq._buffer)>, double>) {
      seq._buffer[i] = in.ConsumeBool() ? in.ConsumeFloatingPoint<double>()
                                        : in.ConsumeFloatingPointInRange<double>(-10.0, 10.0);
    }
  }
  seq._length = seq._maximum = static_cast<std::uint32_t>(n);
  seq._release = true;
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  FuzzedDataProvider in(data, size);
  attractor::dds::Message<attractor_msg_DemonstrationBatch> msg;
  attractor_msg_DemonstrationBatch& m = msg.get();
  m.header.frame_id = attractor::dds::DupString(in.ConsumeRandomLengthString(8));
  m.skill = attractor::dds::DupString(in.ConsumeRandomLengthString(80));
  m.robot = attractor::dds::DupString(in.ConsumeRandomLengthString(140));
  m.epoch = in.ConsumeIntegral<std::uint64_t>();
  m.sequence_number = in.ConsumeIntegral<std::uint64_t>();
  m.dim = in.ConsumeIntegralInRange<std::uint32_t>(0, 40);
  const std::size_t n = in.ConsumeIntegralInRange<std::size_t>(0, 4);
  m.trajectories._buffer =
      n == 0
          ? nullptr
          : static_cast<attractor_msg_Trajectory*>(dds_alloc(n * sizeof(attractor_msg_Trajectory)));
  m.trajectories._length = m.trajectories._maximum = static_cast<std::uint32_t>(n);
  m.trajectories._release = true;
  for (std::size_t t = 0; t < n; ++t) {
    attractor_msg_Trajectory& tr = m.trajectories._buffer[t];
    tr = attractor_msg_Trajectory{};
    tr.id = in.ConsumeIntegralInRange<std::int32_t>(-2, 5);
    Fill(in, tr.time, 64);
    Fill(in, tr.positions, 256);
    Fill(in, tr.velocities, 256);
  }
  attractor::dds::BatchLimits limits;
  limits.max_samples_per_trajectory = 64;
  try {
    const attractor::core::DemonstrationBatch batch = attractor::dds::FromWire(m, limits);
    (void)batch.demonstrations.Extent();
  } catch (const attractor::core::Error&) {
  }
  return 0;
}
