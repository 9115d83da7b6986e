// `mcil dashboard` as a process: plain lines against this test's own telemetry publishers, and
// the ncurses screen in an 80x24 pseudo-terminal that quits on q.
#include <gtest/gtest.h>
#include <poll.h>
#include <pty.h>
#include <sys/ioctl.h>
#include <sys/wait.h>
#include <unistd.h>

#include <array>
#include <chrono>
#include <cstdio>
#include <string>
#include <thread>

#include "net/telemetry.h"
#include "proto/config.h"
#include "tests/common/run_mcil.h"

namespace {

using namespace std::chrono_literals;

std::string endpoint(const char* what) {
  return "ipc:///tmp/mcil-dash-test-" + std::to_string(::getpid()) + "-" + what;
}

std::string endpoint_flags() { return " --metrics-endpoint " + endpoint("m") + " --results-endpoint " + endpoint("r"); }

// publishes a few metrics and results for `d`, as the learner and an evaluator would.
void publish_for(std::chrono::milliseconds d) {
  const mcil::proto::Config cfg = mcil::load_config("cpu");
  mcil::net::TelemetryPublisher learner(cfg, mcil::net::Stream::kMetrics, "learner", 0, endpoint("m"));
  mcil::net::TelemetryPublisher evaluator(cfg, mcil::net::Stream::kResults, "evaluator", 3, endpoint("r"));
  evaluator.set_status("multi18 1/18");
  const auto end = std::chrono::steady_clock::now() + d;
  for (int64_t step = 1; std::chrono::steady_clock::now() < end; ++step) {
    mcil::proto::Metrics m;
    m.set_step(step * 10);
    auto* v = m.add_values();
    v->set_name("loss");
    v->set_value(4.25);
    v = m.add_values();
    v->set_name("frames_per_s");
    v->set_value(777);
    learner.send(m);
    mcil::proto::EvalResult r;
    r.set_param_step(40);
    r.set_suite("multi18");
    r.set_task("push_blue");
    r.set_success(step % 2 == 0);
    evaluator.send(r);
    std::this_thread::sleep_for(100ms);
  }
}

TEST(DashboardCli, PlainLinesFromLivePublishers) {
  const std::string cmd =
      std::string(MCIL_BINARY_DIR) + "/mcil dashboard --plain --seconds 4 --every 1" + endpoint_flags() + " 2>&1";
  FILE* p = ::popen(cmd.c_str(), "r");
  ASSERT_NE(p, nullptr);
  publish_for(3000ms);
  std::string out;
  std::array<char, 4096> buf;
  size_t n;
  while ((n = std::fread(buf.data(), 1, buf.size(), p)) > 0) out.append(buf.data(), n);
  const int st = ::pclose(p);
  ASSERT_TRUE(WIFEXITED(st)) << out;
  EXPECT_EQ(WEXITSTATUS(st), 0) << out;
  EXPECT_NE(out.find("dashboard: metrics on " + endpoint("m")), std::string::npos) << out;
  EXPECT_NE(out.find("train step"), std::string::npos) << out;
  EXPECT_NE(out.find("loss 4.250"), std::string::npos) << out;
  EXPECT_NE(out.find("frames/s 777"), std::string::npos) << out;
  EXPECT_NE(out.find("eval params 40: multi18"), std::string::npos) << out;
  EXPECT_NE(out.find("learner-0 ok"), std::string::npos) << out;
  EXPECT_NE(out.find("evaluator-3 ok"), std::string::npos) << out;
  // the last lines are printed after the publishers stopped: 4 s run, 3 s of publishing, so
  // both were still within the 3 s peer timeout; the line count shows the periodic printing.
  int train_lines = 0;
  for (size_t at = 0; (at = out.find(" train", at)) != std::string::npos; ++at) ++train_lines;
  EXPECT_GE(train_lines, 3) << out;
}

// a refusal is exit 1 (cli/main.cc); run_mcil reads a death by a signal as 128 + the signal,
// where WEXITSTATUS alone read a crash as 0.
TEST(DashboardCli, BadFlagsAreErrors) {
  const mcil::testing::CmdOut r = mcil::testing::run_mcil("dashboard --every 0 --plain");
  EXPECT_EQ(r.rc, 1) << r.out;
  EXPECT_NE(r.out.find("--every must be > 0"), std::string::npos) << r.out;
}

TEST(DashboardCli, TerminalScreenIn80x24QuitsOnQ) {
  int master = -1;
  winsize ws{};
  ws.ws_row = 24;
  ws.ws_col = 80;
  const std::string bin = std::string(MCIL_BINARY_DIR) + "/mcil";
  const std::string me = endpoint("m"), re = endpoint("r");
  const pid_t pid = ::forkpty(&master, nullptr, nullptr, &ws);
  ASSERT_GE(pid, 0);
  if (pid == 0) {
    ::setenv("TERM", "xterm", 1);
    ::execl(bin.c_str(), bin.c_str(), "dashboard", "--refresh-ms", "100", "--seconds", "20", "--metrics-endpoint",
            me.c_str(), "--results-endpoint", re.c_str(), static_cast<char*>(nullptr));
    ::_exit(127);
  }
  std::string screen;
  auto drain = [&](std::chrono::milliseconds d) {
    const auto end = std::chrono::steady_clock::now() + d;
    while (std::chrono::steady_clock::now() < end) {
      pollfd p{master, POLLIN, 0};
      if (::poll(&p, 1, 50) <= 0) continue;
      char b[4096];
      const ssize_t n = ::read(master, b, sizeof b);
      if (n <= 0) break;
      screen.append(b, static_cast<size_t>(n));
    }
  };
  std::thread pub([] { publish_for(1500ms); });
  drain(2000ms);
  pub.join();
  ASSERT_EQ(::write(master, "q", 1), 1);
  int st = 0;
  pid_t done = 0;
  const auto deadline = std::chrono::steady_clock::now() + 5s;
  while ((done = ::waitpid(pid, &st, WNOHANG)) == 0 && std::chrono::steady_clock::now() < deadline) drain(50ms);
  if (done == 0) {
    ::kill(pid, SIGKILL);
    ::waitpid(pid, &st, 0);
  }
  ::close(master);
  ASSERT_EQ(done, pid) << "q did not quit the dashboard within 5 s";
  ASSERT_TRUE(WIFEXITED(st));
  EXPECT_EQ(WEXITSTATUS(st), 0);
  EXPECT_NE(screen.find("mcil dashboard"), std::string::npos);
  EXPECT_NE(screen.find("q quit"), std::string::npos);
  EXPECT_NE(screen.find("processes"), std::string::npos);
  // (later frames are sent as ncurses' differences to the screen, so their text is not searched)
  EXPECT_EQ(screen.find("plain lines instead"), std::string::npos);  // it did open the terminal
}

}  // namespace
