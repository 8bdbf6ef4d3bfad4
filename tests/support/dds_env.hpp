#pragma once
// DDS test environment: the loopback Cyclone configuration and a domain id of this process's
// own, so that tests running in parallel (ctest -j, several checkouts on one machine) never meet.
//
// UniqueTestDomain() takes an exclusive lock on /tmp/attractor-test-domain-<id>.lock for the
// first free id in [20, 220) (starting at an offset from the pid) and holds it until the process
// exits; processes it starts (a daemon, attractorctl) are given the id on their command line.
#include <dds/dds.h>
#include <fcntl.h>
#include <sys/file.h>
#include <unistd.h>

#include <cstdlib>
#include <mutex>
#include <string>
#include <vector>

namespace attractor::testing {

/// Sets CYCLONEDDS_URI to the loopback configuration (before the first participant).
inline void UseLoopbackConfig() {
  setenv("CYCLONEDDS_URI", "file://" ATTRACTOR_DDS_LOOPBACK_CONFIG, 1);
}

/// A domain id no other process on this machine holds (see the file comment): the `n`th of
/// this process (0 for most tests; a test that needs a daemon of its own beside a suite's asks
/// for 1). The same n gives the same id for the life of the process. Aborts when all 200 are
/// taken.
inline dds_domainid_t UniqueTestDomain(int n = 0) {
  static std::vector<dds_domainid_t> taken;  // the ids locked so far, in the order asked for
  static std::mutex mu;
  std::lock_guard lock(mu);
  constexpr int kFirst = 20;
  constexpr int kCount = 200;
  const int start = static_cast<int>(getpid() % kCount);
  int i = 0;
  while (static_cast<int>(taken.size()) <= n) {
    for (; i < kCount; ++i) {
      const int id = kFirst + (start + i) % kCount;
      bool mine = false;
      for (const dds_domainid_t t : taken) mine = mine || t == static_cast<dds_domainid_t>(id);
      if (mine) continue;
      const std::string path = "/tmp/attractor-test-domain-" + std::to_string(id) + ".lock";
      const int fd = open(path.c_str(), O_RDWR | O_CREAT | O_CLOEXEC, 0666);
      if (fd < 0) continue;
      if (flock(fd, LOCK_EX | LOCK_NB) == 0) {  // fd kept: the lock lasts as long as the process
        taken.push_back(static_cast<dds_domainid_t>(id));
        break;
      }
      close(fd);
    }
    if (i >= kCount) std::abort();
  }
  return taken[static_cast<std::size_t>(n)];
}

}  // namespace attractor::testing
