// runs the built `mcil` (MCIL_BINARY_DIR/mcil) with `args`, stderr folded into stdout, and returns
// its exit status and output. A death by a signal reads as 128 + the signal (as a shell reports
// it), never as a clean exit.
#pragma once
#include <sys/wait.h>

#include <array>
#include <cstdio>
#include <string>

namespace mcil::testing {

struct CmdOut {
  int rc;
  std::string out;
};

inline CmdOut run_mcil(const std::string& args) {
  const std::string cmd = std::string(MCIL_BINARY_DIR) + "/mcil " + args + " 2>&1";
  FILE* p = ::popen(cmd.c_str(), "r");
  if (!p) return {-1, "popen failed: " + cmd};
  std::string out;
  std::array<char, 4096> buf;
  size_t n;
  while ((n = std::fread(buf.data(), 1, buf.size(), p)) > 0) out.append(buf.data(), n);
  const int st = ::pclose(p);
  if (WIFEXITED(st)) return {WEXITSTATUS(st), out};
  return {WIFSIGNALED(st) ? 128 + WTERMSIG(st) : -1, out};
}

}  // namespace mcil::testing
