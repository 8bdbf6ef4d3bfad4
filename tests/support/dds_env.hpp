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
#include <string>

namespace attractor::testing {

/// Sets CYCLONEDDS_URI to the loopback configuration (before the first participant).
inline void UseLoopbackConfig() {
  setenv("CYCLONEDDS_URI", "file://" ATTRACTOR_DDS_LOOPBACK_CONFIG, 1);
}

/// A domain id no other process on this machine holds (see the file comment). Aborts when all
/// 200 are taken.
inline dds_domainid_t UniqueTestDomain() {
  static const dds_domainid_t domain = [] {
    constexpr int kFirst = 20;
    constexpr int kCount = 200;
    const int start = static_cast<int>(getpid() % kCount);
    for (int i = 0; i < kCount; ++i) {
      const int id = kFirst + (start + i) % kCount;
      const std::string path = "/tmp/attractor-test-domain-" + std::to_string(id) + ".lock";
      const int fd = open(path.c_str(), O_RDWR | O_CREAT | O_CLOEXEC, 0666);
      if (fd < 0) continue;
      if (flock(fd, LOCK_EX | LOCK_NB) == 0) return static_cast<dds_domainid_t>(id);  // fd kept
      close(fd);
    }
    std::abort();
  }();
  return domain;
}

}  // namespace attractor::testing
