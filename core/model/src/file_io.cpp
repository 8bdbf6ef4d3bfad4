// Whole-file reads with a size limit and atomic writes (file_io_internal.hpp).
#include <fcntl.h>
#include <unistd.h>

#include <cerrno>
#include <cstdint>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <string>
#include <system_error>

#include "attractor/model/error.hpp"
#include "attractor/model/model_io.hpp"
#include "file_io_internal.hpp"
#include "model_internal.hpp"

namespace attractor::core::internal {

std::string ReadFile(const std::string& path, const LoadOptions& options) {
  options.Validate();
  std::error_code ec;
  const auto status = std::filesystem::status(path, ec);
  if (ec || !std::filesystem::exists(status)) {
    Fail(path, "cannot open file: " + (ec ? ec.message() : std::string("no such file")));
  }
  if (!std::filesystem::is_regular_file(status)) Fail(path, "cannot open file: not a regular file");
  const std::uintmax_t size = std::filesystem::file_size(path, ec);
  if (ec) Fail(path, "cannot read file size: " + ec.message());
  if (size > static_cast<std::uintmax_t>(options.max_bytes)) {
    Fail(path, "size " + std::to_string(size) +
                   " bytes exceeds LoadOptions.max_bytes = " + std::to_string(options.max_bytes));
  }
  std::ifstream in(path, std::ios::binary);
  if (!in) Fail(path, "cannot open file for reading");
  std::string content(static_cast<size_t>(size), '\0');
  in.read(content.data(), static_cast<std::streamsize>(size));
  if (in.gcount() != static_cast<std::streamsize>(size)) Fail(path, "read error");
  return content;
}

void WriteFileAtomic(const std::string& path, const std::string& content) {
  // Write a temporary file, fsync it, rename it into place and fsync the folder: after a crash
  // (or a power cut) the path holds either the old content or the whole new one.
  const std::string tmp = path + ".tmp";
  auto fail = [&](const std::string& what) {
    const std::string reason = std::strerror(errno);
    std::error_code ignored;
    std::filesystem::remove(tmp, ignored);
    throw Error("cannot write '" + path + "': " + what + ": " + reason);
  };
  const int fd = ::open(tmp.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
  if (fd < 0) fail("cannot create '" + tmp + "'");
  std::size_t done = 0;
  while (done < content.size()) {
    const ssize_t n = ::write(fd, content.data() + done, content.size() - done);
    if (n < 0 && errno == EINTR) continue;
    if (n <= 0) {
      ::close(fd);
      fail("write to '" + tmp + "' failed");
    }
    done += static_cast<std::size_t>(n);
  }
  if (::fsync(fd) != 0) {
    ::close(fd);
    fail("fsync of '" + tmp + "' failed");
  }
  if (::close(fd) != 0) fail("close of '" + tmp + "' failed");
  if (::rename(tmp.c_str(), path.c_str()) != 0) fail("rename from '" + tmp + "' failed");
  std::string folder = std::filesystem::path(path).parent_path().string();
  // Assigned from a temporary: GCC 12 at -O3 gives a false -Wrestrict for folder = "." here.
  if (folder.empty()) folder = std::string(".");
  const int dir = ::open(folder.c_str(), O_RDONLY | O_DIRECTORY | O_CLOEXEC);
  if (dir >= 0) {
    ::fsync(dir);  // best effort: some file systems cannot fsync a folder
    ::close(dir);
  }
}

}  // namespace attractor::core::internal
