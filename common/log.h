// one-line logs to stderr: "[time] [component] message". thread-safe.
#pragma once
#include <chrono>
#include <cstdint>
#include <sstream>
#include <string>
#include <string_view>

namespace mcil {

// sets the component tag printed on every line of this process (e.g. "loader-1").
void set_log_tag(std::string tag);
void log_line(std::string_view level, std::string_view msg);

// usage: MCIL_LOG(info) << "loaded " << n << " shards";
class LogStream {
 public:
  explicit LogStream(std::string_view level) : level_(level) {}
  ~LogStream() { log_line(level_, os_.str()); }
  template <class T>
  LogStream& operator<<(const T& v) {
    os_ << v;
    return *this;
  }

 private:
  std::string_view level_;
  std::ostringstream os_;
};

// at most `per_minute` lines of one kind a minute, so that a peer cannot flood the log (one line
// per reconnect, say). Not thread-safe: one per thread that logs them.
class LogLimiter {
 public:
  using Clock = std::chrono::steady_clock;
  explicit LogLimiter(int per_minute) : per_minute_(per_minute) {}
  // true: log this line, ending it with held_back(); false: it is counted as held back.
  bool allow(Clock::time_point now = Clock::now());
  // "" or " (N more such line(s) not logged: at most M a minute)"; then the count starts again.
  std::string held_back();

 private:
  int per_minute_;
  int used_ = 0;
  uint64_t held_ = 0;
  Clock::time_point window_{};
};

}  // namespace mcil

#define MCIL_LOG(level) ::mcil::LogStream(#level)
