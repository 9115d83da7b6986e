// what a telemetry publisher keeps so that a dashboard attaching late still shows the whole run
// (net/README.md "History"): each metric's points since the process started, bounded and
// downsampled (History), and its results tallied per parameter version (ResultTallies); the
// messages they become (proto MetricHistory, ResultHistory) and the receiver's checks of them.
#pragma once
#include <cstddef>
#include <cstdint>
#include <map>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

#include "net/wire.h"
#include "proto/messages.pb.h"

namespace mcil::net {

struct HistoryPoint {
  int64_t step = 0;
  int64_t unix_ms = 0;  // when it was measured; 0: not known
  double value = 0;
};

// one metric's points in increasing step order, at most `cap` of them: while there is room every
// point is kept; when full, every other point is dropped (the first is always kept) and from
// then on only every stride-th point offered is kept (stride 1, 2, 4, ...). So memory is bounded
// and the whole run, from its first point, stays covered at a resolution that halves as it grows.
class History {
 public:
  // the default leaves room for the newest point in snapshot(): kMaxHistoryPoints in all.
  explicit History(size_t cap = kMaxHistoryPoints - 1);
  // ignored unless p.step is above the last step offered (the history stays increasing).
  void add(const HistoryPoint& p);
  const std::vector<HistoryPoint>& points() const { return points_; }
  // the kept points and then the newest point offered when it was not kept (at most cap + 1).
  std::vector<HistoryPoint> snapshot() const;
  int64_t stride() const { return stride_; }
  uint64_t offered() const { return offered_; }  // points taken by add() so far
  size_t cap() const { return cap_; }

 private:
  size_t cap_;
  int64_t stride_ = 1;
  uint64_t offered_ = 0;
  HistoryPoint newest_;
  std::vector<HistoryPoint> points_;
};

// the MetricHistory message of `h` (its snapshot) for metric `name`.
proto::MetricHistory metric_history_message(std::string_view name, const History& h);
// "" when `m` is a well-formed history, else what is wrong with it: count outside
// 0..kMaxHistoryPoints, byte arrays not count x 8 bytes (unix_ms may be empty), steps negative or
// not increasing, times negative, an empty name. Values may be anything (NaN and inf are gaps).
std::string check_metric_history(const proto::MetricHistory& m);
// the points of a history that passed check_metric_history (a malformed one gives what it can).
std::vector<HistoryPoint> history_points(const proto::MetricHistory& m);

// the results one evaluator process sent, tallied per parameter version and (suite, task):
// Multi-18 per task, chains per suite. At most kMaxVersions versions (past it every other one
// is dropped, the first and the newest kept) and kMaxKeys (suite, task) pairs per version.
class ResultTallies {
 public:
  static constexpr size_t kMaxVersions = 256;
  static constexpr size_t kMaxKeys = 64;  // 18 tasks and 3 chain lengths are 21

  // a result with a negative param_step is not tallied.
  void add(const proto::EvalResult& r);
  // one ResultHistory per version, oldest first.
  std::vector<proto::ResultHistory> messages() const;
  size_t versions() const { return by_step_.size(); }

 private:
  struct Tally {
    int32_t ok = 0, n = 0;
    double stages = 0;
  };
  using Key = std::pair<std::string, std::string>;  // suite, task ("" for chains)
  void thin();
  std::map<int64_t, std::map<Key, Tally>> by_step_;
};

// "" when `h` is a well-formed result history, else what is wrong: a negative param_step, more
// than kMaxRepeated tallies, a tally with n < 0, ok outside 0..n or stages not finite in 0..n.
std::string check_result_history(const proto::ResultHistory& h);

}  // namespace mcil::net
