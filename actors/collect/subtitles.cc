#include "actors/collect/subtitles.h"

#include <cstdio>
#include <filesystem>
#include <stdexcept>

namespace mcil::collect {

namespace {

// the lines of `text` that are not blank, control bytes (but the line breaks) as '?', '\r' dropped.
std::string cue_text(const std::string& text) {
  std::string out, line;
  auto flush = [&] {
    if (line.find_first_not_of(" \t") != std::string::npos) out += (out.empty() ? "" : "\n") + line;
    line.clear();
  };
  for (unsigned char c : text) {
    if (c == '\n') {
      flush();
    } else if (c == '\r') {
      continue;
    } else {
      line += (c < 32 || c == 127) ? '?' : static_cast<char>(c);
    }
  }
  flush();
  return out;
}

}  // namespace

Subtitles::Subtitles(int fps_num, int fps_den) : num_(fps_num), den_(fps_den) {
  if (num_ < 1 || den_ < 1)
    throw std::invalid_argument("subtitles: a frame rate of " + std::to_string(num_) + "/" + std::to_string(den_));
}

void Subtitles::frame(const std::string& text) {
  const std::string t = cue_text(text);
  const int64_t f = frames_++;
  if (t.empty()) return;
  if (!cues_.empty() && cues_.back().end == f && cues_.back().text == t) {
    cues_.back().end = f + 1;
    return;
  }
  cues_.push_back(Cue{f, f + 1, t});
}

std::string Subtitles::srt() const {
  std::string out;
  for (size_t i = 0; i < cues_.size(); ++i)
    out += std::to_string(i + 1) + "\n" + srt_time(cues_[i].first, num_, den_) + " --> " +
           srt_time(cues_[i].end, num_, den_) + "\n" + cues_[i].text + "\n\n";
  return out;
}

std::string srt_time(int64_t frame, int fps_num, int fps_den) {
  if (frame < 0) frame = 0;
  if (fps_num < 1) fps_num = 1;
  if (fps_den < 1) fps_den = 1;
  // frame * den / num seconds, in whole milliseconds rounded to the nearest
  const int64_t num = fps_num, ms = (frame * 1000 * fps_den * 2 + num) / (2 * num);
  char buf[48];
  std::snprintf(buf, sizeof buf, "%02lld:%02lld:%02lld,%03lld", static_cast<long long>(ms / 3600000),
                static_cast<long long>(ms / 60000 % 60), static_cast<long long>(ms / 1000 % 60),
                static_cast<long long>(ms % 1000));
  return buf;
}

std::string subtitles_path(const std::string& video) {
  return std::filesystem::path(video).replace_extension(".srt").string();
}

}  // namespace mcil::collect
