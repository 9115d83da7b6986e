// MP4 video (H.264) of RGB frames, through an ffmpeg child process fed on a pipe, and its
// captions as a SubRip file beside it (actors/collect/subtitles.h). The files appear at their
// paths only when ffmpeg finished the video; until then they are written as PATH.part (and
// F.srt.part).
#pragma once
#include <sys/types.h>

#include <cstdint>
#include <string>

#include "actors/collect/subtitles.h"

namespace mcil::collect {

struct VideoOptions {
  int fps = 30;                   // frames a second: fps / fps_den (30 / 4 = 7.5), passed to ffmpeg as is
  std::string ffmpeg = "ffmpeg";  // a name looked up on PATH, or a path (with a '/')
  int fps_den = 1;
};

// the executable `name` resolves to (a name with a '/' is taken as a path), "" if none.
std::string find_executable(const std::string& name);

class VideoWriter {
 public:
  // starts ffmpeg writing `path` from w x h frames. An odd width or height is padded by one
  // pixel (yuv420p needs even sizes). Throws IoError: "ffmpeg not found: install it with
  // deploy/install-deps.sh" when there is no ffmpeg, or why it could not start.
  VideoWriter(std::string path, int w, int h, const VideoOptions& opt = VideoOptions());
  // without finish(): ffmpeg is killed and reaped, PATH.part removed, nothing at PATH.
  ~VideoWriter();
  VideoWriter(const VideoWriter&) = delete;
  VideoWriter& operator=(const VideoWriter&) = delete;

  // one frame, rgb: [h][w][3], row 0 at the top. Throws IoError with ffmpeg's message if it
  // stopped (the writer is then done: nothing at PATH).
  void add(const uint8_t* rgb);
  // ends the stream and waits for ffmpeg; on success renames PATH.part to PATH. With `subs`, its
  // SubRip text goes to subtitles_path(PATH) the same way (F.srt.part, fsynced, renamed after
  // the video); without, a subtitles_path(PATH) left by an earlier video of that name is
  // removed (it would caption this one). Throws IoError with ffmpeg's exit status and stderr
  // otherwise (and on a video of no frames, or subtitles that would have the video's own name);
  // after a failure neither file nor a .part is left.
  void finish(const Subtitles* subs = nullptr);

  int64_t frames() const { return frames_; }
  double fps() const { return double(fps_) / fps_den_; }  // frames a second
  int fps_num() const { return fps_; }
  int fps_den() const { return fps_den_; }
  const std::string& path() const { return path_; }

 private:
  void start(const std::string& exe);
  void stop_ffmpeg();  // closes its input and waits for it; ended_ says how it ended unless with status 0
  [[noreturn]] void fail(const std::string& what);  // stops ffmpeg, removes PATH.part, throws IoError
  std::string ffmpeg_said();                        // its stderr on one line, shortened

  std::string path_, part_;
  int w_, h_, fps_, fps_den_;
  pid_t pid_ = -1;
  int in_fd_ = -1, err_fd_ = -1;  // the pipe to ffmpeg's stdin; an in-memory file for its stderr
  int64_t frames_ = 0;
  std::string ended_;
};

}  // namespace mcil::collect
