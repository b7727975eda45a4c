// Runs a project binary as a child process with its stderr captured, for tests of
// the real executables (signals, exit codes, log lines).
#pragma once

#include <sys/types.h>

#include <chrono>
#include <string>
#include <vector>

namespace olivia::test {

class ChildProcess {
 public:
  ChildProcess(const std::string& exe, const std::vector<std::string>& args);
  ~ChildProcess();  // SIGKILLs the child if still running
  ChildProcess(const ChildProcess&) = delete;
  ChildProcess& operator=(const ChildProcess&) = delete;

  // Reads stderr lines until one contains needle or the timeout passes; returns that line or "".
  std::string wait_for_line(const std::string& needle, std::chrono::milliseconds timeout);
  void signal(int sig);
  // Waits for exit; returns the exit status, or -signal when killed, or -1000 on timeout.
  int wait(std::chrono::milliseconds timeout);
  const std::string& output() const { return output_; }  // everything read from stderr so far
  pid_t pid() const { return pid_; }

 private:
  pid_t pid_ = -1;
  int err_fd_ = -1;
  std::string output_;
  std::size_t scanned_ = 0;
  bool exited_ = false;
};

// Runs a command to completion, returning (exit status, stdout).
std::pair<int, std::string> run_capture(const std::string& exe, const std::vector<std::string>& args);

}  // namespace olivia::test
