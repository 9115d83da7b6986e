// one-line logs to stderr: "[time] [component] message". thread-safe.
#pragma once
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

}  // namespace mcil

#define MCIL_LOG(level) ::mcil::LogStream(#level)
