// the dashboard's model and its drawing, apart from any terminal or socket (evaluator/README.md
// "mcil dashboard"). DashboardModel accumulates what telemetry messages say (loss curves,
// throughput, data wait, eval results per parameter version, who is alive), and the histories a
// dashboard that attached late gets from the learner and the evaluators (net/history.h), so it
// shows the run from step 0; render_screen draws it into a W x H grid of characters (the ncurses
// front end copies the grid to the terminal) and plain_lines writes it as a few log lines
// (stdout not a terminal, or --plain). Time is passed in, so tests script it.
#pragma once
#include <chrono>
#include <cstdint>
#include <map>
#include <set>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

#include "net/history.h"
#include "proto/messages.pb.h"
#include "sim/tasks.h"

namespace mcil::eval {

// a metric's history as (step, time, value) points, bounded: past `cap` points neighbours are
// merged (averaged) in pairs, so a long run keeps its whole shape at a coarser resolution.
class Series {
 public:
  explicit Series(size_t cap = 512) : cap_(cap < 4 ? 4 : cap) {}
  // `unix_ms`: when it was measured (Metrics.unix_ms; 0: not known).
  void add(int64_t step, double v, int64_t unix_ms = 0);
  // a publisher's history (steps increasing) replaces the points of the steps it covers: stored
  // points before its first step and after its last stay, the ones between go (they are in it).
  // Non-finite values are kept as gaps (NaN).
  void merge(const std::vector<net::HistoryPoint>& points);
  size_t size() const { return steps_.size(); }  // stored points (buckets)
  bool empty() const { return added_ == 0; }
  double last() const { return last_; }  // the newest value as it arrived
  int64_t last_step() const { return last_step_; }
  int64_t max_step() const;  // the largest step held (stored or newest)
  const std::vector<double>& values() const { return values_; }
  const std::vector<int64_t>& steps() const { return steps_; }
  const std::vector<int64_t>& times() const { return times_; }
  // the values resampled to `n` columns (bucket means over the whole history); fewer than n
  // points stay as they are.
  std::vector<double> resample(int n) const;
  // the values by step in `n` columns spanning steps [x0, x1] (x0 in the first, x1 in the
  // last): the mean of the finite values of each column, NaN where it has none.
  std::vector<double> by_step(int n, int64_t x0, int64_t x1) const;
  // minutes from the first stored point to the newest; < 0 when a time is not known.
  double minutes() const;

 private:
  void push(int64_t step, int64_t unix_ms, double v);
  void halve();  // pairs of stored points become one, the stride doubles

  size_t cap_;
  int64_t stride_ = 1, pend_n_ = 0, pend_finite_ = 0;  // points per stored bucket; the bucket being filled
  double pend_sum_ = 0, last_ = 0;
  int64_t last_step_ = 0;
  uint64_t added_ = 0;
  std::vector<int64_t> steps_, times_;  // a bucket's step and time are its newest point's
  std::vector<double> values_;
};

// success counts of one parameter version.
struct VersionResults {
  int64_t param_step = 0;
  int ok[sim::kNumTasks] = {}, n[sim::kNumTasks] = {};  // Multi-18 episodes per task
  double chain_score[5] = {};                           // Chain-N: sum over sequences of stages_done/N
  int chain_n[5] = {};                                  // Chain-N sequences (index N = 2..4)
  int episodes = 0;                                     // every result counted for this version
  double multi18() const;                               // mean over tasks that have episodes (< 0: none)
  int multi18_tasks() const;
};

struct PeerView {
  std::string sender, role, status, via;  // via: "" heard directly, else the reporter (loaders via the learner)
  uint32_t id = 0;
  bool alive = false;
  double last_heard_s = 0;  // seconds since last heard
  uint64_t messages = 0;
};

class DashboardModel {
 public:
  using Clock = std::chrono::steady_clock;
  // a peer is dead after `peer_timeout_ms` of silence (net.peer_timeout_ms); dead peers are shown
  // until silent for `forget_ms`.
  explicit DashboardModel(int peer_timeout_ms = 3000, int64_t forget_ms = 600000,
                          Clock::time_point start = Clock::now());

  // what a message says; `sender` is its envelope's sender ("learner-0", "evaluator-1").
  void on_metrics(std::string_view sender, const proto::Metrics& m, Clock::time_point now);
  void on_result(std::string_view sender, const proto::EvalResult& r, Clock::time_point now);
  void on_hello(std::string_view sender, const proto::Hello& h, Clock::time_point now);
  void on_heartbeat(std::string_view sender, const proto::Heartbeat& hb, Clock::time_point now);
  // the histories a publisher sends a dashboard that has just attached (net/history.h): a
  // metric's points merge into its series (Series::merge); a version's results from `sender`
  // count unless this sender's results of that version are here already (live or from an
  // earlier history), so nothing is counted twice.
  void on_metric_history(std::string_view sender, const proto::MetricHistory& h, Clock::time_point now);
  void on_result_history(std::string_view sender, const proto::ResultHistory& h, Clock::time_point now);
  void set_drops(uint64_t n) { drops_ = n; }

  // metrics by name, as published ("loss", "loss/play_goal", "frames_per_s", ...).
  const std::map<std::string, Series, std::less<>>& metrics() const { return metrics_; }
  const Series* metric(std::string_view name) const;
  // the roles the view gives names (see evaluator/README.md for the naming rules):
  const Series* total_loss() const;                                        // "loss" (or "loss/total", "total_loss")
  std::vector<std::pair<std::string, const Series*>> dataset_nll() const;  // "nll/<d>", else "loss/<d>"
  const Series* throughput() const;                                        // "frames_per_s" (or "fps")
  const Series* data_wait(std::string* name = nullptr) const;              // the first "data_wait*" metric
  int64_t step() const { return step_; }                                   // newest Metrics.step
  uint64_t metrics_messages() const { return metrics_messages_; }

  // eval results by parameter version: every version from the first, at most kMaxVersions
  // (past it every other one is dropped, the first and the newest two kept).
  const VersionResults* newest() const;
  const VersionResults* previous() const;  // the version before the newest, if any
  const std::map<int64_t, VersionResults>& versions() const { return versions_; }
  // (param step, Multi-18 share) of every version with Multi-18 results, oldest first.
  std::vector<std::pair<int64_t, double>> success_curve() const;

  // what histories brought (the plain mode's "history:" line).
  struct HistoryStats {
    uint64_t metrics = 0, points = 0;             // MetricHistory messages, their points
    uint64_t versions = 0, skipped = 0;           // ResultHistory messages counted, and not (results here already)
    int64_t first_step = -1, first_version = -1;  // the earliest of each (-1: none)
    uint64_t messages() const { return metrics + versions + skipped; }
  };
  const HistoryStats& history() const { return history_; }
  uint64_t results() const { return results_; }
  uint64_t results_refused() const { return refused_; }  // unknown suite or task

  // everyone heard directly, then loaders the learner reports (Metrics.peers); sorted by role, id.
  std::vector<PeerView> peers(Clock::time_point now) const;
  uint64_t drops() const { return drops_; }
  double uptime_s(Clock::time_point now) const;

  // bounded tables (net/README.md "Limits"): at most kMaxMetrics metric names (a new name past it
  // is ignored, counted in metrics_refused()) and kMaxPeers senders heard directly (a new one when
  // full replaces the one silent longest if that one is dead, else its message is ignored, counted
  // in peers_refused()); at most kMaxPeers loaders kept per learner report; at most kMaxVersions
  // parameter versions (and so at most kMaxPeers x kMaxVersions entries of who sent which).
  static constexpr size_t kMaxMetrics = 256;
  static constexpr size_t kMaxPeers = 256;
  static constexpr size_t kMaxVersions = 256;
  uint64_t metrics_refused() const { return metrics_refused_; }
  uint64_t peers_refused() const { return peers_refused_; }

 private:
  struct Peer {
    std::string role, status;
    uint32_t id = 0;
    Clock::time_point last;
    uint64_t messages = 0;
  };
  // the sender's entry, made if new; nullptr when the table is full of live peers (refused).
  Peer* heard(std::string_view sender, Clock::time_point now);
  Series* series(const std::string& name);  // made if new; nullptr past kMaxMetrics (counted)
  VersionResults& version(int64_t param_step);
  void thin_versions();

  Clock::duration timeout_, forget_;
  Clock::time_point start_;
  std::map<std::string, Series, std::less<>> metrics_;
  int64_t step_ = -1;
  uint64_t metrics_messages_ = 0, results_ = 0, refused_ = 0, drops_ = 0;
  uint64_t metrics_refused_ = 0, peers_refused_ = 0;
  std::map<int64_t, VersionResults> versions_;
  // the versions (of versions_) each sender's results of are counted in, from live results or a
  // history: a history of one of them is not counted again.
  std::map<std::string, std::set<int64_t>, std::less<>> seen_;
  HistoryStats history_;
  std::map<std::string, Peer, std::less<>> peers_;
  // what each learner last said about its loaders, and when.
  struct Reported {
    std::vector<proto::PeerStatus> peers;
    Clock::time_point at;
    Clock::duration interval{};  // between its last two reports (the learner's log period)
  };
  std::map<std::string, Reported, std::less<>> reported_;
};

// a W x H grid of characters (ASCII; anything written outside it is clipped).
class TextGrid {
 public:
  TextGrid(int w, int h);
  int width() const { return w_; }
  int height() const { return h_; }
  // writes `s` at (x, y), clipped to the grid and to max_len characters (< 0: to the right edge);
  // bytes outside printable ASCII are drawn as '?'.
  void put(int x, int y, std::string_view s, int max_len = -1);
  void set(int x, int y, char c);
  char at(int x, int y) const;
  const std::string& row(int y) const { return rows_[y]; }
  std::string str() const;  // rows joined with '\n'

 private:
  int w_, h_;
  std::vector<std::string> rows_;
};

// a one-line sparkline of `v` in `width` characters (ASCII ramp from '_' low to '#' high).
std::string sparkline(const std::vector<double>& v, int width);
// compact numbers: 3.142, 12.3, 1234, 12.3k, 1.2M; "-" for NaN.
std::string fmt_num(double v);
// steps for an axis: 0, 950, 1.5k, 18k, 2.5M.
std::string fmt_steps(int64_t steps);

// the whole dashboard in the grid (any size; 80x24 is the designed minimum). The loss plot spans
// steps 0 to the newest, with the Multi-18 success of each version under it ("Multi18", the
// sparkline ramp from 0% '_' to 100% '#') and a step axis ("0 ... 9k ... 18k steps, 25 min").
void render_screen(const DashboardModel& m, DashboardModel::Clock::time_point now, TextGrid& g,
                   const std::string& title = "mcil dashboard");
// the plain-text form: one "train", one "eval" and one "peers" line (a section with no data yet
// says so), each starting with `stamp`.
std::vector<std::string> plain_lines(const DashboardModel& m, DashboardModel::Clock::time_point now,
                                     const std::string& stamp);
// one line saying what histories brought, "" when none came: "history: 1840 points of 10 metrics
// since step 100, results of 9 versions since step 2000" (the plain mode prints it once, rather
// than every point).
std::string history_line(const DashboardModel& m, const std::string& stamp);

}  // namespace mcil::eval
