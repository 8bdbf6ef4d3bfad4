// libFuzzer target: the CSV loader. Any input is read to Demonstrations or rejected with
// core::Error; nothing else (a crash, another exception, an ASan or UBSan report) is allowed.
#include <cstddef>
#include <cstdint>
#include <sstream>
#include <string>

#include "attractor/model/demonstrations.hpp"
#include "attractor/model/error.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  std::istringstream in(std::string(reinterpret_cast<const char*>(data), size));
  attractor::core::CsvOptions options;
  options.max_bytes = 1 << 20;
  try {
    const attractor::core::Demonstrations demos = attractor::core::ParseCsv(in, "fuzz", options);
    (void)demos.Extent();
  } catch (const attractor::core::Error&) {
  }
  return 0;
}
