#pragma once
// Child processes for integration tests: start a program with arguments, its stdout and stderr
// in a log file; wait for it with a timeout (pidfd + poll: no sleeping); signal it.
#include <fcntl.h>
#include <poll.h>
#include <signal.h>
#include <spawn.h>
#include <sys/syscall.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <fstream>
#include <optional>
#include <sstream>
#include <stdexcept>
#include <string>
#include <vector>

extern char** environ;

namespace attractor::testing {

class Process {
 public:
  /// Starts `program` with `args`; stdout and stderr go to `log_path` (appended).
  Process(const std::string& program, const std::vector<std::string>& args,
          const std::string& log_path)
      : log_path_(log_path) {
    std::vector<std::string> argv_s;
    argv_s.push_back(program);
    argv_s.insert(argv_s.end(), args.begin(), args.end());
    std::vector<char*> argv;
    for (auto& a : argv_s) argv.push_back(a.data());
    argv.push_back(nullptr);
    posix_spawn_file_actions_t actions;
    posix_spawn_file_actions_init(&actions);
    posix_spawn_file_actions_addopen(&actions, 1, log_path.c_str(), O_WRONLY | O_CREAT | O_APPEND,
                                     0644);
    posix_spawn_file_actions_adddup2(&actions, 1, 2);
    const int rc = posix_spawn(&pid_, program.c_str(), &actions, nullptr, argv.data(), environ);
    posix_spawn_file_actions_destroy(&actions);
    if (rc != 0) throw std::runtime_error("posix_spawn " + program + ": " + std::to_string(rc));
    pidfd_ = static_cast<int>(syscall(SYS_pidfd_open, pid_, 0));
    if (pidfd_ < 0) throw std::runtime_error("pidfd_open failed");
  }
  Process(const Process&) = delete;
  Process& operator=(const Process&) = delete;
  ~Process() {
    if (!exit_status_) {
      Signal(SIGKILL);
      Wait(std::chrono::seconds(30));
    }
    if (pidfd_ >= 0) close(pidfd_);
  }

  pid_t pid() const { return pid_; }
  void Signal(int sig) const {
    if (!exit_status_) kill(pid_, sig);
  }

  /// Waits for the process to exit; its wait status, or none on timeout.
  std::optional<int> Wait(std::chrono::milliseconds timeout) {
    if (exit_status_) return exit_status_;
    pollfd fd{pidfd_, POLLIN, 0};
    if (poll(&fd, 1, static_cast<int>(timeout.count())) <= 0) return std::nullopt;
    int status = 0;
    if (waitpid(pid_, &status, 0) == pid_) exit_status_ = status;
    return exit_status_;
  }
  /// The exit code after a normal exit, -signal after a signal, none while running/timeout.
  std::optional<int> WaitExitCode(std::chrono::milliseconds timeout) {
    const auto status = Wait(timeout);
    if (!status) return std::nullopt;
    if (WIFEXITED(*status)) return WEXITSTATUS(*status);
    if (WIFSIGNALED(*status)) return -WTERMSIG(*status);
    return std::nullopt;
  }

  std::string Log() const {
    std::ifstream in(log_path_);
    std::stringstream s;
    s << in.rdbuf();
    return s.str();
  }
  const std::string& log_path() const { return log_path_; }

 private:
  std::string log_path_;
  pid_t pid_ = -1;
  int pidfd_ = -1;
  std::optional<int> exit_status_;
};

/// Runs a program to completion (timeout: killed); returns {exit code, output}.
inline std::pair<int, std::string> RunProgram(
    const std::string& program, const std::vector<std::string>& args, const std::string& log_path,
    std::chrono::milliseconds timeout = std::chrono::minutes(2)) {
  { std::ofstream truncate(log_path); }
  Process p(program, args, log_path);
  const auto code = p.WaitExitCode(timeout);
  if (!code) {
    p.Signal(SIGKILL);
    p.Wait(std::chrono::seconds(10));
    return {-1000, p.Log()};
  }
  return {*code, p.Log()};
}

}  // namespace attractor::testing
