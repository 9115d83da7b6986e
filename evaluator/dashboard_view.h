// the dashboard's model and its drawing, apart from any terminal or socket (evaluator/README.md
// "mcil dashboard"). DashboardModel accumulates what telemetry messages say (loss curves,
// throughput, data wait, eval results per parameter version, who is alive); render_screen draws
// it into a W x H grid of characters (the ncurses front end copies the grid to the terminal) and
// plain_lines writes it as a few log lines (stdout not a terminal, or --plain). Time is passed
// in, so tests script it.
#pragma once
#include <chrono>
#include <cstdint>
#include <map>
#include <string>
#include <string_view>
#include <vector>

#include "proto/messages.pb.h"
#include "sim/tasks.h"

namespace mcil::eval {

// a metric's history as (step, value) points, bounded: past `cap` points neighbours are merged
// (averaged) in pairs, so a long run keeps its whole shape at a coarser resolution.
class Series {
 public:
  explicit Series(size_t cap = 512) : cap_(cap < 4 ? 4 : cap) {}
  void add(int64_t step, double v);
  size_t size() const { return steps_.size(); }  // stored points (buckets)
  bool empty() const { return added_ == 0; }
  double last() const { return last_; }  // the newest value as it arrived
  int64_t last_step() const { return last_step_; }
  const std::vector<double>& values() const { return values_; }
  const std::vector<int64_t>& steps() const { return steps_; }
  // the values resampled to `n` columns (bucket means over the whole history); fewer than n
  // points stay as they are.
  std::vector<double> resample(int n) const;

 private:
  size_t cap_;
  int64_t stride_ = 1, pend_n_ = 0, pend_finite_ = 0;  // points per stored bucket; the bucket being filled
  double pend_sum_ = 0, last_ = 0;
  int64_t last_step_ = 0;
  uint64_t added_ = 0;
  std::vector<int64_t> steps_;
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

  // eval results by parameter version (the newest kept_versions versions).
  const VersionResults* newest() const;
  const VersionResults* previous() const;  // the version before the newest, if any
  const std::map<int64_t, VersionResults>& versions() const { return versions_; }
  uint64_t results() const { return results_; }
  uint64_t results_refused() const { return refused_; }  // unknown suite or task

  // everyone heard directly, then loaders the learner reports (Metrics.peers); sorted by role, id.
  std::vector<PeerView> peers(Clock::time_point now) const;
  uint64_t drops() const { return drops_; }
  double uptime_s(Clock::time_point now) const;

  static constexpr int kKeptVersions = 8;
  // bounded tables (net/README.md "Limits"): at most kMaxMetrics metric names (a new name past it
  // is ignored, counted in metrics_refused()) and kMaxPeers senders heard directly (a new one when
  // full replaces the one silent longest if that one is dead, else its message is ignored, counted
  // in peers_refused()); at most kMaxPeers loaders kept per learner report.
  static constexpr size_t kMaxMetrics = 256;
  static constexpr size_t kMaxPeers = 256;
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

  Clock::duration timeout_, forget_;
  Clock::time_point start_;
  std::map<std::string, Series, std::less<>> metrics_;
  int64_t step_ = -1;
  uint64_t metrics_messages_ = 0, results_ = 0, refused_ = 0, drops_ = 0;
  uint64_t metrics_refused_ = 0, peers_refused_ = 0;
  std::map<int64_t, VersionResults> versions_;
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

// the whole dashboard in the grid (any size; 80x24 is the designed minimum).
void render_screen(const DashboardModel& m, DashboardModel::Clock::time_point now, TextGrid& g,
                   const std::string& title = "mcil dashboard");
// the plain-text form: one "train", one "eval" and one "peers" line (a section with no data yet
// says so), each starting with `stamp`.
std::vector<std::string> plain_lines(const DashboardModel& m, DashboardModel::Clock::time_point now,
                                     const std::string& stamp);

}  // namespace mcil::eval
