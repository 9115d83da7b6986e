// pieces of `mcil interact` (evaluator/README.md): oracle events found as the states arrive, and
// instruction lines read from a file descriptor (a terminal or a pipe) without ever blocking the
// acting loop longer than asked.
#pragma once
#include <cstddef>
#include <cstdint>
#include <deque>
#include <string>
#include <utility>
#include <vector>

#include "sim/env.h"
#include "sim/tasks.h"

namespace mcil::eval {

// the oracle events of collect::find_events, one state at a time: an event of task k at frame t
// means task_valid(k, s[t0]) and task_success(k, s[t0], s[t]) with t0 = max(0, t - lookback),
// and a task fires again only `lookback` frames after its previous event.
class EventTracker {
 public:
  explicit EventTracker(int lookback = 32);
  // the next state of the stream (19 floats); returns the tasks whose event fires at it.
  const std::vector<sim::Task>& push(const float* state19);
  void reset();                             // a new stream (the scene was reset)
  int64_t frame() const { return t_ - 1; }  // frame index of the last pushed state

 private:
  int lookback_;
  int64_t t_ = 0;
  std::deque<std::vector<float>> window_;  // states [max(0, t - lookback), t]
  int64_t last_[sim::kNumTasks];
  std::vector<sim::Task> fired_;
};

// lines from a file descriptor. a line longer than max_bytes is cut there (the rest up to the
// newline is dropped and `truncated` says so); a last line without a newline still counts.
class LineReader {
 public:
  enum class Got { kLine, kTimeout, kEof };
  explicit LineReader(int fd, size_t max_bytes = 1000);
  // waits up to timeout_ms (< 0: forever) for a complete line; "\r\n" endings lose the "\r".
  Got next(std::string* line, int timeout_ms, bool* truncated = nullptr);

 private:
  bool fill(int timeout_ms);  // false on timeout

  int fd_;
  size_t max_;
  std::deque<std::pair<std::string, bool>> done_;  // complete lines and whether each was cut
  std::string cur_;                                // the line being read
  bool eof_ = false, cut_ = false;
};

// trims ASCII whitespace at both ends.
std::string trim(const std::string& s);

}  // namespace mcil::eval
