// shared helpers for tests/net: configs with private ipc endpoints (tests run in parallel with
// other people's tests, so no fixed tcp ports).
#pragma once
#include <unistd.h>

#include <filesystem>
#include <string>
#include <vector>

#include "proto/config.h"

namespace mcil::net::testing {

inline proto::Config test_config(const std::string& tag, std::vector<std::string> sets = {}) {
  const std::string base = "ipc:///tmp/mcil-net-" + std::to_string(getpid()) + "-" + tag;
  sets.push_back("net.batch_endpoint=" + base + "-batch");
  sets.push_back("net.params_endpoint=" + base + "-params");
  sets.push_back("net.metrics_endpoint=" + base + "-metrics");
  sets.push_back("net.results_endpoint=" + base + "-results");
  sets.push_back("net.heartbeat_ms=50");
  sets.push_back("net.peer_timeout_ms=500");
  return load_config("cpu", sets);
}

// ipc sockets leave their files behind; remove this process's at exit.
struct IpcCleanup {
  ~IpcCleanup() {
    const std::string prefix = "mcil-net-" + std::to_string(getpid()) + "-";
    std::error_code ec;
    for (const auto& e : std::filesystem::directory_iterator("/tmp", ec))
      if (e.path().filename().string().rfind(prefix, 0) == 0) std::filesystem::remove_all(e.path(), ec);
  }
};
inline IpcCleanup ipc_cleanup;

}  // namespace mcil::net::testing
