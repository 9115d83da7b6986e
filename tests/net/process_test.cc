// loaders as separate processes: killed with SIGKILL and restarted while the learner rank keeps
// receiving. The children are this test binary re-executed in "sender" mode (see main below), so
// the test does not depend on the whole mcil binary being built.
#include <gtest/gtest.h>
#include <signal.h>
#include <spawn.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <map>
#include <set>
#include <string>
#include <thread>

#include "net/batch_channel.h"
#include "net/synthetic.h"
#include "proto/config.h"

extern char** environ;

namespace mcil::net {
namespace {

using namespace std::chrono_literals;
using Clock = std::chrono::steady_clock;

proto::Config child_config(const std::string& endpoint) {
  return load_config("cpu", {"net.batch_endpoint=" + endpoint, "net.heartbeat_ms=50", "net.peer_timeout_ms=500"});
}

// the child: a loader sending synthetic batches until it is killed.
int run_sender(const std::string& endpoint, uint32_t id) {
  const auto cfg = child_config(endpoint);
  BatchSender tx(cfg, id);
  std::vector<std::unique_ptr<SyntheticBatch>> gens;
  for (const auto& d : cfg.train().datasets())
    gens.push_back(std::make_unique<SyntheticBatch>(cfg, d.name(), goal_kind_from_name(d.goal()), proto::OBS_STATE, 8));
  std::vector<uint64_t> index(gens.size(), 0);
  for (uint64_t n = 0;;) {
    const size_t k = n % gens.size();
    gens[k]->fill(id, index[k]);
    if (tx.send(gens[k]->view(), 100) >= 0) {
      ++index[k];
      ++n;
    }
    if (getppid() == 1) return 0;  // the test died: do not linger
  }
}

pid_t spawn_sender(const std::string& endpoint, uint32_t id) {
  std::vector<std::string> env_s;
  for (char** e = environ; *e; ++e) env_s.emplace_back(*e);
  env_s.push_back("MCIL_NET_CHILD_ENDPOINT=" + endpoint);
  env_s.push_back("MCIL_NET_CHILD_ID=" + std::to_string(id));
  std::vector<char*> envp;
  for (auto& s : env_s) envp.push_back(s.data());
  envp.push_back(nullptr);
  char name[] = "net_process_child";
  char* argv[] = {name, nullptr};
  pid_t pid = 0;
  const int rc = posix_spawn(&pid, "/proc/self/exe", nullptr, nullptr, argv, envp.data());
  EXPECT_EQ(rc, 0) << "posix_spawn failed";
  return pid;
}

void kill_and_reap(pid_t pid) {
  kill(pid, SIGKILL);
  int status = 0;
  waitpid(pid, &status, 0);
}

TEST(BatchProcesses, LoaderKilledAndRestartedWhileLearnerKeepsReceiving) {
  const std::string ep = "ipc:///tmp/mcil-net-" + std::to_string(getpid()) + "-proc-batch";
  const auto cfg = child_config(ep);
  // the loaders start before the learner binds.
  pid_t a = spawn_sender(ep, 1), b = spawn_sender(ep, 2);
  std::this_thread::sleep_for(200ms);
  BatchReceiver rx(cfg, 0);
  std::map<uint32_t, int> count;
  auto receive_until = [&](auto done, Clock::duration limit) {
    const auto until = Clock::now() + limit;
    while (!done() && Clock::now() < until)
      if (const BatchView* v = rx.next("", 100)) ++count[v->loader_id];
    return done();
  };
  ASSERT_TRUE(receive_until([&] { return count[1] >= 10 && count[2] >= 10; }, 15s)) << "both loaders should deliver";

  kill_and_reap(a);
  // batches already in flight from loader 1 may still arrive (at most its credit); then only loader 2.
  const int in_flight_limit = cfg.net().batch_credits() * cfg.train().datasets_size();
  const int c1 = count[1], c2 = count[2];
  ASSERT_TRUE(receive_until([&] { return count[2] >= c2 + 40; }, 15s)) << "learner starved after a loader died";
  EXPECT_LE(count[1] - c1, in_flight_limit);
  // net.peer_timeout_ms (500) without a message from loader 1: it counts as dead, loader 2 (heard
  // all along, as the learner keeps receiving) as alive. Waited for with a deadline: this used to
  // sleep 600 ms and then give loader 2 100 ms to be heard, which a loaded machine can miss.
  auto alive = [&](const std::string& sender) {
    for (const auto& peer : rx.peers())
      if (peer.sender() == sender) return peer.alive();
    return false;  // forgotten (silent for 10 timeouts) or never heard
  };
  ASSERT_TRUE(receive_until([&] { return !alive("loader-1") && alive("loader-2"); }, 15s))
      << "loader 1 still alive, or loader 2 not, 15 s after loader 1 was killed";
  EXPECT_EQ(rx.alive_loaders(), 1);

  const int before_restart = count[1];
  a = spawn_sender(ep, 1);
  ASSERT_TRUE(receive_until([&] { return count[1] >= before_restart + 10; }, 15s)) << "restarted loader not heard";
  EXPECT_EQ(rx.alive_loaders(), 2);
  EXPECT_EQ(rx.drops().total(), 0u);
  kill_and_reap(a);
  kill_and_reap(b);
}

}  // namespace
}  // namespace mcil::net

int main(int argc, char** argv) {
  if (const char* ep = std::getenv("MCIL_NET_CHILD_ENDPOINT")) {
    const char* id = std::getenv("MCIL_NET_CHILD_ID");
    return mcil::net::run_sender(ep, static_cast<uint32_t>(std::atoi(id ? id : "1")));
  }
  ::testing::InitGoogleTest(&argc, argv);
  const int rc = RUN_ALL_TESTS();
  std::remove(("/tmp/mcil-net-" + std::to_string(getpid()) + "-proc-batch").c_str());  // the ipc socket file
  return rc;
}
