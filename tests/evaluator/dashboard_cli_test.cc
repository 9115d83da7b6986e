// `mcil dashboard` as a process: plain lines against this test's own telemetry publishers, and
// the ncurses screen in an 80x24 pseudo-terminal that quits on q; started after the publishers
// had sent 30 log periods and a version's results, in both modes it shows the run from step 10.
#include <gtest/gtest.h>
#include <poll.h>
#include <pty.h>
#include <sys/ioctl.h>
#include <sys/wait.h>
#include <unistd.h>

#include <array>
#include <chrono>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "net/telemetry.h"
#include "proto/config.h"
#include "tests/common/run_mcil.h"

extern char** environ;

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

// reads what the dashboard on the pty `master` writes for `d` (appended to `out` when given).
void drain_pty(int master, std::chrono::milliseconds d, std::string* out = nullptr) {
  const auto end = std::chrono::steady_clock::now() + d;
  while (std::chrono::steady_clock::now() < end) {
    pollfd p{master, POLLIN, 0};
    if (::poll(&p, 1, 50) <= 0) continue;
    char b[4096];
    const ssize_t n = ::read(master, b, sizeof b);
    if (n <= 0) break;
    if (out) out->append(b, static_cast<size_t>(n));
  }
}

// types q, then waits up to 5 s for the dashboard to exit (killed past that); closes the pty.
// success when it quit by itself with status 0.
testing::AssertionResult quits_on_q(int master, pid_t pid, std::string* out = nullptr) {
  if (::write(master, "q", 1) != 1) return testing::AssertionFailure() << "could not type q";
  int st = 0;
  pid_t done = 0;
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(5);
  while ((done = ::waitpid(pid, &st, WNOHANG)) == 0 && std::chrono::steady_clock::now() < deadline)
    drain_pty(master, std::chrono::milliseconds(50), out);
  if (done == 0) {
    ::kill(pid, SIGKILL);
    ::waitpid(pid, &st, 0);
  }
  ::close(master);
  if (done != pid) return testing::AssertionFailure() << "q did not quit the dashboard within 5 s";
  if (!WIFEXITED(st) || WEXITSTATUS(st) != 0) return testing::AssertionFailure() << "the dashboard exited with " << st;
  return testing::AssertionSuccess();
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
  std::thread pub([] { publish_for(1500ms); });
  drain_pty(master, 2000ms, &screen);
  pub.join();
  ASSERT_TRUE(quits_on_q(master, pid, &screen));
  EXPECT_NE(screen.find("mcil dashboard"), std::string::npos);
  EXPECT_NE(screen.find("q quit"), std::string::npos);
  EXPECT_NE(screen.find("processes"), std::string::npos);
  // (later frames are sent as ncurses' differences to the screen, so their text is not searched)
  EXPECT_EQ(screen.find("plain lines instead"), std::string::npos);  // it did open the terminal
}

}  // namespace

namespace {

// log periods from..to (step 10 k, a minute apart) as the learner sends them: loss falling from 5.
void send_periods(mcil::net::TelemetryPublisher& learner, int64_t from, int64_t to) {
  for (int64_t k = from; k <= to; ++k) {
    mcil::proto::Metrics m;
    m.set_step(10 * k);
    m.set_unix_ms(1700000000000 + 60000 * k);
    auto* v = m.add_values();
    v->set_name("loss");
    v->set_value(5.0 - 0.01 * double(k));
    v = m.add_values();
    v->set_name("frames_per_s");
    v->set_value(777);
    learner.send(m);
  }
}

// two Multi-18 results of version 100, one a success.
void send_version_100(mcil::net::TelemetryPublisher& evaluator) {
  for (bool ok : {true, false}) {
    mcil::proto::EvalResult r;
    r.set_param_step(100);
    r.set_suite("multi18");
    r.set_task("push_blue");
    r.set_success(ok);
    evaluator.send(r);
  }
}

std::vector<std::string> rows_of(const std::string& path) {
  std::ifstream in(path);
  std::vector<std::string> rows;
  for (std::string line; std::getline(in, line);) rows.push_back(line);
  return rows;
}

std::string joined(const std::vector<std::string>& rows) {
  std::string s;
  for (const auto& r : rows) s += r + "\n";
  return s;
}

// marks of the loss plot (rows under "-- training" down to the step axis, whose row has "+0" in
// column 7; the Multi18 row not counted) in columns [x0, x1).
int plot_marks(const std::vector<std::string>& rows, size_t x0, size_t x1) {
  int n = 0;
  bool in_plot = false;
  for (const std::string& r : rows) {
    if (r.compare(0, 11, "-- training") == 0) {
      in_plot = true;
      continue;
    }
    if (!in_plot) continue;
    if (r.size() > 8 && r.compare(7, 2, "+0") == 0) break;
    if (r.compare(0, 7, "Multi18") == 0) continue;
    for (size_t x = x0; x < x1 && x < r.size(); ++x) n += r[x] == '.' || r[x] == '-' || r[x] == '\'';
  }
  return n;
}

bool has_row(const std::vector<std::string>& rows, const std::string& what) {
  for (const auto& r : rows)
    if (r.find(what) != std::string::npos) return true;
  return false;
}

// started after 30 log periods and a version's results: one "history:" line says what came (not
// each point), the eval line counts the version's results, and the screen at exit shows the loss
// from step 10 over a step axis with the minutes.
TEST(DashboardCli, PlainDashboardAttachedLateGetsTheHistory) {
  const mcil::proto::Config cfg = mcil::load_config("cpu");
  const std::string me = endpoint("hm"), re = endpoint("hr");
  const std::string dump = "/tmp/mcil-dash-test-" + std::to_string(::getpid()) + "-plain-screen.txt";
  mcil::net::TelemetryPublisher learner(cfg, mcil::net::Stream::kMetrics, "learner", 0, me);
  mcil::net::TelemetryPublisher evaluator(cfg, mcil::net::Stream::kResults, "evaluator", 3, re);
  send_periods(learner, 1, 30);  // steps 10..300, before any dashboard
  send_version_100(evaluator);
  const mcil::testing::CmdOut r =
      mcil::testing::run_mcil("dashboard --plain --seconds 4 --every 1" + std::string(" --metrics-endpoint ") + me +
                              " --results-endpoint " + re + " --dump-screen " + dump);
  ASSERT_EQ(r.rc, 0) << r.out;
  EXPECT_EQ(learner.attaches(), 1u) << r.out;
  EXPECT_NE(r.out.find("history: 60 points of 2 metrics since step 10, results of 1 versions since step 100"),
            std::string::npos)
      << r.out;
  int history_lines = 0;
  for (size_t at = 0; (at = r.out.find(" history: ", at)) != std::string::npos; ++at) ++history_lines;
  EXPECT_EQ(history_lines, 1) << "one line for the history, not one per print\n" << r.out;
  EXPECT_NE(r.out.find("train step 300 loss 4.700"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("eval params 100: multi18 50.0% (1 tasks) [2 results]"), std::string::npos) << r.out;
  const std::vector<std::string> rows = rows_of(dump);
  ASSERT_EQ(rows.size(), 24u) << joined(rows);
  EXPECT_GT(plot_marks(rows, 8, 13), 0) << "the loss does not start at the left\n" << joined(rows);
  EXPECT_GT(plot_marks(rows, 75, 80), 0) << joined(rows);
  EXPECT_TRUE(has_row(rows, "300 steps, 29 min")) << joined(rows);
  std::remove(dump.c_str());
}

// the terminal screen of a dashboard attached after 30 log periods, while training goes on:
// its last frame (--dump-screen, written when q quits it) has the loss from step 10, in the plot's
// first columns, to the newest step in its last ones, and the version's results.
TEST(DashboardCli, TerminalAttachedLateShowsTheRunFromStepZero) {
  const mcil::proto::Config cfg = mcil::load_config("cpu");
  const std::string me = endpoint("tm"), re = endpoint("tr");
  const std::string dump = "/tmp/mcil-dash-test-" + std::to_string(::getpid()) + "-tty-screen.txt";
  mcil::net::TelemetryPublisher learner(cfg, mcil::net::Stream::kMetrics, "learner", 0, me);
  mcil::net::TelemetryPublisher evaluator(cfg, mcil::net::Stream::kResults, "evaluator", 3, re);
  send_periods(learner, 1, 30);
  send_version_100(evaluator);
  // everything the child needs is made before the fork (this process has threads: the child only execs)
  const std::string bin = std::string(MCIL_BINARY_DIR) + "/mcil";
  std::vector<std::string> args = {bin,
                                   "dashboard",
                                   "--refresh-ms",
                                   "100",
                                   "--seconds",
                                   "20",
                                   "--metrics-endpoint",
                                   me,
                                   "--results-endpoint",
                                   re,
                                   "--dump-screen",
                                   dump};
  std::vector<char*> argv;
  for (auto& a : args) argv.push_back(a.data());
  argv.push_back(nullptr);
  std::vector<std::string> env = {"TERM=xterm"};
  for (char** e = environ; *e; ++e)
    if (std::strncmp(*e, "TERM=", 5) != 0) env.emplace_back(*e);
  std::vector<char*> envp;
  for (auto& e : env) envp.push_back(e.data());
  envp.push_back(nullptr);
  int master = -1;
  winsize ws{};
  ws.ws_row = 24;
  ws.ws_col = 80;
  const pid_t pid = ::forkpty(&master, nullptr, nullptr, &ws);
  ASSERT_GE(pid, 0);
  if (pid == 0) {
    ::execve(bin.c_str(), argv.data(), envp.data());
    ::_exit(127);
  }
  // training goes on while it attaches and after: 25 periods more, 100 ms apart
  for (int64_t k = 31; k <= 55; ++k) {
    send_periods(learner, k, k);
    drain_pty(master, 100ms);
  }
  drain_pty(master, 500ms);
  ASSERT_TRUE(quits_on_q(master, pid));
  EXPECT_EQ(learner.attaches(), 1u);
  const std::vector<std::string> rows = rows_of(dump);
  ASSERT_EQ(rows.size(), 24u) << joined(rows);
  EXPECT_NE(rows[0].find("mcil dashboard | step 550"), std::string::npos) << joined(rows);
  // step 10 of 550 is in the plot's second column: a dashboard that had the live points only
  // would start at step 310, past the middle
  EXPECT_GT(plot_marks(rows, 8, 12), 0) << "the loss does not start at the left\n" << joined(rows);
  EXPECT_GT(plot_marks(rows, 76, 80), 0) << joined(rows);
  EXPECT_TRUE(has_row(rows, "550 steps, ")) << joined(rows);
  EXPECT_TRUE(has_row(rows, "-- eval: params step 100, 2 results, Multi-18 50.0%")) << joined(rows);
  EXPECT_TRUE(has_row(rows, "Multi18|")) << joined(rows);
  std::remove(dump.c_str());
}

}  // namespace
