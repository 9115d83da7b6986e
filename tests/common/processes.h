// the processes running now whose command line (NUL-separated arguments) contains `needle` and
// the whole argument `arg` (e.g. "learn"), other than the calling process: how a test finds the
// ranks an mpirun started, or the children a launcher left behind.
#pragma once
#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <iterator>
#include <string>
#include <vector>

namespace mcil::testing {

inline std::vector<pid_t> pids_with_arg(const std::string& needle, const std::string& arg) {
  std::vector<pid_t> pids;
  const std::string word = std::string(1, '\0') + arg + std::string(1, '\0');
  for (const auto& e : std::filesystem::directory_iterator("/proc")) {
    const std::string name = e.path().filename().string();
    if (name.find_first_not_of("0123456789") != std::string::npos) continue;
    const pid_t pid = pid_t(std::stol(name));
    if (pid == ::getpid()) continue;
    std::ifstream in(e.path() / "cmdline", std::ios::binary);
    const std::string cmd((std::istreambuf_iterator<char>(in)), {});
    if (cmd.find(needle) != std::string::npos && cmd.find(word) != std::string::npos) pids.push_back(pid);
  }
  return pids;
}

}  // namespace mcil::testing
