#include "common/log.h"

#include <chrono>
#include <cstdio>
#include <ctime>
#include <mutex>
#include <string>

namespace mcil {

namespace {
std::mutex& mu() {
  static std::mutex m;
  return m;
}
std::string& tag() {
  static std::string t = "mcil";
  return t;
}
}  // namespace

void set_log_tag(std::string t) {
  std::lock_guard<std::mutex> l(mu());
  tag() = std::move(t);
}

void log_line(std::string_view level, std::string_view msg) {
  const auto now = std::chrono::system_clock::now();
  const std::time_t t = std::chrono::system_clock::to_time_t(now);
  std::tm tm{};
  localtime_r(&t, &tm);
  char ts[32];
  std::strftime(ts, sizeof ts, "%H:%M:%S", &tm);
  std::lock_guard<std::mutex> l(mu());
  std::fprintf(stderr, "[%s] [%s] %.*s%s%.*s\n", ts, tag().c_str(),
               static_cast<int>(level == "info" ? 0 : level.size()), level.data(), level == "info" ? "" : ": ",
               static_cast<int>(msg.size()), msg.data());
}

bool LogLimiter::allow(Clock::time_point now) {
  if (used_ == 0 || now - window_ >= std::chrono::minutes(1)) {
    window_ = now;
    used_ = 0;
  }
  if (used_ < per_minute_) {
    ++used_;
    return true;
  }
  ++held_;
  return false;
}

std::string LogLimiter::held_back() {
  if (held_ == 0) return "";
  std::string s = " (" + std::to_string(held_) + " more such line(s) not logged: at most " +
                  std::to_string(per_minute_) + " a minute)";
  held_ = 0;
  return s;
}

}  // namespace mcil
