// runs the built `mcil` (MCIL_BINARY_DIR/mcil) with `args` (or any shell line), stderr folded into
// stdout, and returns its exit status and output. A death by a signal reads as 128 + the signal (as a shell reports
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

// runs a shell line (pipes and redirections allowed), stderr folded into stdout.
inline CmdOut run_shell(const std::string& shell) {
  FILE* p = ::popen((shell + " 2>&1").c_str(), "r");
  if (!p) return {-1, "popen failed: " + shell};
  std::string out;
  std::array<char, 4096> buf;
  size_t n;
  while ((n = std::fread(buf.data(), 1, buf.size(), p)) > 0) out.append(buf.data(), n);
  const int st = ::pclose(p);
  if (WIFEXITED(st)) return {WEXITSTATUS(st), out};
  return {WIFSIGNALED(st) ? 128 + WTERMSIG(st) : -1, out};
}

inline CmdOut run_mcil(const std::string& args) { return run_shell(std::string(MCIL_BINARY_DIR) + "/mcil " + args); }

}  // namespace mcil::testing
