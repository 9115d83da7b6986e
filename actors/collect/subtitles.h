// captions of a video as a SubRip subtitle file beside it (`mcil render --video`, `mcil interact
// --video`): F.srt next to F.mp4, which mpv and VLC load by themselves. Text stays text: no font
// and no drawing into the frames.
#pragma once
#include <cstdint>
#include <string>
#include <vector>

namespace mcil::collect {

class Subtitles {
 public:
  // for frames at fps_num / fps_den frames a second (30; `mcil render --every 4`: 30/4 = 7.5).
  // throws std::invalid_argument unless both are >= 1.
  explicit Subtitles(int fps_num = 30, int fps_den = 1);

  // the text over the next frame of the video (frames counted from 0, one call per frame, in
  // order): lines separated by '\n' (blank lines dropped: a blank line ends a SubRip cue; other
  // control bytes shown as '?'); "" for none. Frames in a row with the same text make one cue.
  void frame(const std::string& text);
  int64_t frames() const { return frames_; }
  int64_t cues() const { return static_cast<int64_t>(cues_.size()); }

  // the SubRip text: for each cue its number (from 1), "HH:MM:SS,mmm --> HH:MM:SS,mmm" (the start
  // of its first frame to the start of the frame after its last), its lines, a blank line.
  std::string srt() const;

 private:
  struct Cue {
    int64_t first = 0, end = 0;  // frames [first, end)
    std::string text;
  };
  int num_, den_;
  int64_t frames_ = 0;
  std::vector<Cue> cues_;
};

// HH:MM:SS,mmm of the start of `frame` at fps_num / fps_den frames a second, to the nearest
// millisecond (hours grow past 99 if need be).
std::string srt_time(int64_t frame, int fps_num, int fps_den);

// the subtitle file a player looks for beside `video`: its name with the extension replaced by
// .srt (a/clip.mp4: a/clip.srt; a/clip: a/clip.srt).
std::string subtitles_path(const std::string& video);

}  // namespace mcil::collect
