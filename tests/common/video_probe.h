// for the video tests: whether ffmpeg and ffprobe are on PATH, and what ffprobe reads back from a
// file (the frames it decodes, the size).
#pragma once
#include <cstdint>
#include <exception>
#include <sstream>
#include <string>

#include "tests/common/run_mcil.h"

namespace mcil::testing {

// the reason to skip a video test, "" when ffmpeg and ffprobe are there (CI: deploy/install-deps.sh).
inline std::string no_ffmpeg_reason() {
  if (run_shell("command -v ffmpeg && command -v ffprobe").rc == 0) return "";
  return "ffmpeg/ffprobe not on PATH (deploy/install-deps.sh installs them)";
}

// a single-quoted shell word: any path (spaces, quotes) reaches the command as it is.
inline std::string shell_word(const std::string& s) {
  std::string q = "'";
  for (char c : s) q += c == '\'' ? std::string("'\\''") : std::string(1, c);
  return q + "'";
}

struct VideoInfo {
  int64_t frames = -1;  // decoded frames of the first video stream
  int w = -1, h = -1;
  std::string probe;  // what ffprobe printed, for failure messages
};

inline VideoInfo probe_video(const std::string& path) {
  const CmdOut r = run_shell(
      "ffprobe -v error -count_frames -select_streams v:0 -show_entries stream=nb_read_frames,width,height "
      "-of default=noprint_wrappers=1 " +
      shell_word(path));
  VideoInfo v;
  v.probe = r.out;
  if (r.rc != 0) return v;
  std::istringstream in(r.out);
  std::string line;
  while (std::getline(in, line)) {
    const size_t eq = line.find('=');
    if (eq == std::string::npos) continue;
    const std::string key = line.substr(0, eq), value = line.substr(eq + 1);
    try {
      if (key == "width") v.w = std::stoi(value);
      if (key == "height") v.h = std::stoi(value);
      if (key == "nb_read_frames") v.frames = std::stoll(value);
    } catch (const std::exception&) {
    }
  }
  return v;
}

}  // namespace mcil::testing
