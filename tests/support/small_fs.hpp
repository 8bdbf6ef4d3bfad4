#pragma once
// A small filesystem for disk-full tests: a size-limited tmpfs mounted on a fresh folder (needs
// CAP_SYS_ADMIN, e.g. root; tests skip with the reason when the machine cannot mount one), with
// a filler file that takes every free block until it is removed.
#include <fcntl.h>
#include <sys/mount.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>
#include <filesystem>
#include <memory>
#include <string>
#include <vector>

namespace attractor::testing {

class SmallFilesystem {
 public:
  /// Mounts a tmpfs of `bytes` on a new folder; null (and `why`) when it cannot.
  static std::unique_ptr<SmallFilesystem> Make(std::size_t bytes, std::string* why) {
    std::string pattern =
        (std::filesystem::temp_directory_path() / "attractor_smallfs_XXXXXX").string();
    if (mkdtemp(pattern.data()) == nullptr) {
      *why = std::string("mkdtemp: ") + std::strerror(errno);
      return nullptr;
    }
    const std::string options = "size=" + std::to_string(bytes) + ",mode=0700";
    if (mount("tmpfs", pattern.c_str(), "tmpfs", 0, options.c_str()) != 0) {
      *why = "mount -t tmpfs -o " + options + " " + pattern + ": " + std::strerror(errno);
      std::filesystem::remove(pattern);
      return nullptr;
    }
    return std::unique_ptr<SmallFilesystem>(new SmallFilesystem(pattern));
  }

  ~SmallFilesystem() {
    umount2(dir_.c_str(), MNT_DETACH);
    std::error_code ec;
    std::filesystem::remove(dir_, ec);
  }
  SmallFilesystem(const SmallFilesystem&) = delete;
  SmallFilesystem& operator=(const SmallFilesystem&) = delete;

  const std::filesystem::path& dir() const { return dir_; }

  /// Writes the filler until the filesystem is full; returns the bytes it took.
  std::size_t Fill() {
    const std::string path = (dir_ / "filler").string();
    const int fd = open(path.c_str(), O_WRONLY | O_CREAT | O_APPEND, 0600);
    if (fd < 0) return 0;
    const std::vector<char> block(4096, 'x');
    std::size_t total = 0;
    for (;;) {
      const ssize_t n = write(fd, block.data(), block.size());
      if (n <= 0) break;
      total += static_cast<std::size_t>(n);
    }
    // Smaller writes take the last partial block.
    for (;;) {
      const ssize_t n = write(fd, block.data(), 1);
      if (n <= 0) break;
      total += 1;
    }
    close(fd);
    return total;
  }

  /// Makes the filesystem read-only (false when the remount fails).
  bool RemountReadOnly() {
    return mount("tmpfs", dir_.c_str(), "tmpfs", MS_REMOUNT | MS_RDONLY, nullptr) == 0;
  }

  /// Removes the filler: the space is free again.
  void Free() {
    std::error_code ec;
    std::filesystem::remove(dir_ / "filler", ec);
  }

 private:
  explicit SmallFilesystem(std::filesystem::path dir) : dir_(std::move(dir)) {}
  std::filesystem::path dir_;
};

}  // namespace attractor::testing
