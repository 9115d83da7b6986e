// `mcil dashboard`: binds the telemetry endpoints (net::TelemetryCollector), feeds every message
// into a DashboardModel and shows it: an ncurses screen when stdout is a terminal, else (or with
// --plain) a few plain lines every --every seconds. q (or Ctrl-C) quits. The publishers answer
// its attaching with their histories, so attached late it still shows the run from step 0.
#include <curses.h>
#include <unistd.h>

#include <chrono>
#include <csignal>
#include <cstdio>
#include <ctime>
#include <fstream>
#include <stdexcept>
#include <string>

#include "common/flags.h"
#include "evaluator/dashboard_view.h"
#include "net/telemetry.h"
#include "proto/config.h"

namespace mcil {

namespace {

volatile std::sig_atomic_t g_stop = 0;
void on_signal(int) { g_stop = 1; }

std::string utc_stamp() {
  const std::time_t t = std::time(nullptr);
  std::tm tm{};
  gmtime_r(&t, &tm);
  char b[32];
  std::strftime(b, sizeof b, "%H:%M:%SZ", &tm);
  return b;
}

// the ncurses screen for the lifetime of the object (endwin even when something throws).
class Curses {
 public:
  bool open() {
    screen_ = newterm(nullptr, stdout, stdin);
    if (!screen_) return false;
    set_term(screen_);
    cbreak();
    noecho();
    nodelay(stdscr, TRUE);
    keypad(stdscr, TRUE);
    curs_set(0);
    return true;
  }
  ~Curses() {
    if (!screen_) return;
    endwin();
    delscreen(screen_);
  }
  void draw(const eval::DashboardModel& m, eval::DashboardModel::Clock::time_point now) {
    int h = 0, w = 0;
    getmaxyx(stdscr, h, w);
    eval::TextGrid g(w, h);
    eval::render_screen(m, now, g);
    last_ = g.str();
    erase();
    for (int y = 0; y < h; ++y) {
      const std::string& row = g.row(y);
      // the bottom-right cell is left alone: writing it would scroll some terminals.
      mvaddnstr(y, 0, row.c_str(), y + 1 == h ? w - 1 : w);
      if (row.compare(0, 3, "-- ") == 0) mvchgat(y, 0, w, A_BOLD, 0, nullptr);
    }
    refresh();
  }
  // true when q was pressed.
  bool quit_key() {
    for (int c; (c = getch()) != ERR;)
      if (c == 'q' || c == 'Q') return true;
    return false;
  }
  const std::string& last() const { return last_; }  // the last screen drawn, as text

 private:
  SCREEN* screen_ = nullptr;
  std::string last_;
};

// feeds one message into the model.
void take(eval::DashboardModel& model, const net::Telemetry& t, eval::DashboardModel::Clock::time_point at) {
  switch (t.kind) {
    case proto::METRICS:
      model.on_metrics(t.sender, t.metrics, at);
      break;
    case proto::EVAL_RESULT:
      model.on_result(t.sender, t.result, at);
      break;
    case proto::METRICS_HISTORY:
      model.on_metric_history(t.sender, t.metric_history, at);
      break;
    case proto::RESULTS_HISTORY:
      model.on_result_history(t.sender, t.result_history, at);
      break;
    case proto::HELLO:
      model.on_hello(t.sender, t.hello, at);
      break;
    case proto::HEARTBEAT:
      model.on_heartbeat(t.sender, t.heartbeat, at);
      break;
    default:
      break;
  }
}

// --dump-screen: the screen as text (the terminal's last frame; in plain mode an 80x24 one now).
void dump_screen(const std::string& path, const std::string& text) {
  std::ofstream out(path, std::ios::trunc);
  out << text << '\n';
  out.close();
  if (!out) throw std::runtime_error("cannot write the screen to " + path + " (--dump-screen)");
}

}  // namespace

int cmd_dashboard(int argc, char** argv) {
  Flags f("dashboard",
          "Live view of training and evaluation: binds net.metrics_endpoint and net.results_endpoint and shows loss "
          "curves, throughput, data wait, Multi-18 / Chain-N success of the newest parameters and process health.");
  f.add_config_flags();
  f.add_bool("plain", "plain periodic lines instead of the terminal UI (the default when stdout is not a terminal)");
  f.add("every", "5", "seconds between plain lines");
  f.add("refresh-ms", "500", "screen refresh period of the terminal UI");
  f.add("seconds", "0", "stop after this many seconds (0: until q or Ctrl-C)");
  f.add("metrics-endpoint", "", "bind here for metrics (default net.metrics_endpoint)");
  f.add("results-endpoint", "", "bind here for eval results (default net.results_endpoint)");
  f.add("dump-screen", "", "at exit, write the last screen drawn, as text, to this file (plain mode: an 80x24 one)");
  if (!f.parse(argc, argv)) return 0;
  const proto::Config cfg = load_config(f.str("config"), f.overrides());
  const double every = f.f64("every"), seconds = f.f64("seconds");
  const int64_t refresh_ms = f.i64("refresh-ms");
  if (!(every > 0)) throw FlagError("--every must be > 0 seconds");
  if (!(seconds >= 0)) throw FlagError("--seconds must be >= 0");
  if (refresh_ms < 10) throw FlagError("--refresh-ms must be >= 10");

  net::TelemetryCollector collector(cfg, f.str("metrics-endpoint"), f.str("results-endpoint"));
  using Clock = eval::DashboardModel::Clock;
  const auto t0 = Clock::now();
  eval::DashboardModel model(cfg.net().peer_timeout_ms(), 600000, t0);

  std::signal(SIGINT, on_signal);
  std::signal(SIGTERM, on_signal);
  Curses curses;
  bool tui = !f.on("plain") && ::isatty(STDOUT_FILENO) && ::isatty(STDIN_FILENO);
  if (tui && !curses.open()) {
    std::fprintf(stderr, "mcil dashboard: cannot open the terminal (TERM=%s); plain lines instead\n",
                 getenv("TERM") ? getenv("TERM") : "unset");
    tui = false;
  }
  if (!tui) {
    std::printf("%s dashboard: metrics on %s, results on %s\n", utc_stamp().c_str(),
                (f.str("metrics-endpoint").empty() ? cfg.net().metrics_endpoint() : f.str("metrics-endpoint")).c_str(),
                (f.str("results-endpoint").empty() ? cfg.net().results_endpoint() : f.str("results-endpoint")).c_str());
    std::fflush(stdout);
  }

  const auto period = tui ? std::chrono::milliseconds(refresh_ms)
                          : std::chrono::duration_cast<Clock::duration>(std::chrono::duration<double>(every));
  const auto end = seconds > 0
                       ? t0 + std::chrono::duration_cast<Clock::duration>(std::chrono::duration<double>(seconds))
                       : Clock::time_point::max();
  auto next_show = tui ? t0 : t0 + period;
  // history messages the last "history:" line told of, and those there at the print before
  uint64_t history_told = 0, history_before = 0;
  auto print = [&](bool last) {
    const std::string stamp = utc_stamp();
    for (const auto& line : eval::plain_lines(model, Clock::now(), stamp)) std::printf("%s\n", line.c_str());
    // what attaching brought, in one line rather than every point: once no more came for a
    // period (the learner's and each evaluator's come apart), or at the end
    const uint64_t n = model.history().messages();
    if (n != history_told && (n == history_before || last)) {
      history_told = n;
      if (const std::string h = eval::history_line(model, stamp); !h.empty()) std::printf("%s\n", h.c_str());
    }
    history_before = n;
    std::fflush(stdout);
  };
  while (!g_stop) {
    const auto now = Clock::now();
    if (now >= end) break;
    if (now >= next_show) {
      model.set_drops(collector.drops().total());
      if (tui)
        curses.draw(model, now);
      else
        print(false);
      next_show = now + period;
    }
    if (tui && curses.quit_key()) break;
    // wait for messages until the next frame (at most 50 ms, so keys stay responsive).
    const auto wait = std::min(std::min(next_show, end) - Clock::now(), Clock::duration(std::chrono::milliseconds(50)));
    const int wait_ms =
        std::max<int>(0, static_cast<int>(std::chrono::duration_cast<std::chrono::milliseconds>(wait).count()));
    for (const net::Telemetry* t = collector.next(wait_ms); t; t = collector.next(0)) {
      take(model, *t, Clock::now());
      if (Clock::now() >= next_show) break;
    }
  }
  if (!tui) {
    model.set_drops(collector.drops().total());
    print(true);
  }
  if (!f.str("dump-screen").empty()) {
    std::string text = curses.last();
    if (!tui) {
      eval::TextGrid g(80, 24);
      eval::render_screen(model, Clock::now(), g);
      text = g.str();
    }
    dump_screen(f.str("dump-screen"), text);
  }
  return 0;
}

}  // namespace mcil
