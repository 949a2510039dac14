#pragma once
// Runs the built `vision-nav` binary (VN_CLI_PATH, set by the test's CMake) with arguments through
// the shell and captures its combined stdout+stderr and exit code: the CLI tests' one helper.
#include <sys/wait.h>

#include <array>
#include <cstdio>
#include <string>

namespace vn::testing {

/// What one CLI run printed and returned.
struct CliRun {
  int exit_code{-1};   ///< the process's exit status; -1 when it did not exit normally
  std::string output;  ///< stdout and stderr, interleaved as written
};

/// `vision-nav <args> 2>&1`; args are passed to the shell as written (quote paths yourself).
inline CliRun run_cli(const std::string& args) {
  const std::string cmd = std::string(VN_CLI_PATH) + " " + args + " 2>&1";
  CliRun r;
  FILE* pipe = ::popen(cmd.c_str(), "r");
  if (pipe == nullptr) return r;
  std::array<char, 4096> buf{};
  size_t n = 0;
  while ((n = std::fread(buf.data(), 1, buf.size(), pipe)) > 0) r.output.append(buf.data(), n);
  const int status = ::pclose(pipe);
  r.exit_code = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  return r;
}

}  // namespace vn::testing
