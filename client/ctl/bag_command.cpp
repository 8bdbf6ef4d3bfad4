// attractorctl bag-info BAG: what a ROS 2 bag holds, before learning from it.
#include <cstdio>
#include <memory>
#include <nlohmann/json.hpp>
#include <string>

#include "attractor/bag/bag.hpp"
#include "commands.hpp"
#include "common.hpp"
#include "daemon_common.hpp"

namespace attractor::ctl {
namespace {

int RunBagInfo(const GlobalOptions& g, const std::string& path) {
  const core::BagInfo info = core::ReadBagInfo(path);
  if (g.json) {
    json topics = json::array();
    for (const core::BagTopic& t : info.topics) {
      topics.push_back(json{{"topic", t.name},
                            {"type", t.type},
                            {"messages", t.messages},
                            {"first_s", t.first_s},
                            {"last_s", t.last_s},
                            {"duration_s", t.messages > 0 ? t.last_s - t.first_s : 0.0},
                            {"supported", t.supported}});
    }
    PrintJson(json{{"bag", info.path},
                   {"storage", info.storage},
                   {"files", info.files},
                   {"messages", info.messages},
                   {"duration_s", info.duration_s},
                   {"topics", topics}});
    return kExitOk;
  }
  std::printf("bag %s: %s storage, %zu file(s), %lld messages over %.3f s\n", info.path.c_str(),
              info.storage.c_str(), info.files.size(), static_cast<long long>(info.messages),
              info.duration_s);
  std::printf("  %-32s %-36s %9s %10s  %s\n", "TOPIC", "TYPE", "MESSAGES", "DURATION", "READ");
  for (const core::BagTopic& t : info.topics) {
    std::printf("  %-32s %-36s %9lld %9.3fs  %s\n", t.name.c_str(), t.type.c_str(),
                static_cast<long long>(t.messages), t.messages > 0 ? t.last_s - t.first_s : 0.0,
                t.supported ? "yes" : "no (type not read)");
  }
  return kExitOk;
}

}  // namespace

void RegisterBagInfo(CLI::App& app, int* exit_code, const GlobalOptions* globals) {
  auto path = std::make_shared<std::string>();
  CLI::App* cmd = app.add_subcommand(
      "bag-info",
      "List a ROS 2 bag's topics (a folder with metadata.yaml, a .db3 or an .mcap file): type, "
      "messages, duration, and whether --data reads it");
  cmd->add_option("BAG", *path, "The bag")->required();
  cmd->callback([exit_code, globals, path] { *exit_code = RunBagInfo(*globals, *path); });
}

}  // namespace attractor::ctl
