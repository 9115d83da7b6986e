#include "actors/collect/video.h"

#include <fcntl.h>
#include <signal.h>
#include <spawn.h>
#include <sys/mman.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cerrno>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <numeric>
#include <utility>
#include <vector>

#include "common/atomic_file.h"

extern char** environ;

namespace mcil::collect {

namespace {

std::string errno_text(int e) { return std::strerror(e); }

bool is_executable_file(const std::string& p) {
  struct stat st;
  return ::stat(p.c_str(), &st) == 0 && S_ISREG(st.st_mode) && ::access(p.c_str(), X_OK) == 0;
}

// writes all n bytes with SIGPIPE blocked in this thread, so a reader that is gone gives EPIPE
// instead of killing the process; returns 0 or the errno.
int write_all(int fd, const uint8_t* p, size_t n) {
  sigset_t pipe_only, old;
  sigemptyset(&pipe_only);
  sigaddset(&pipe_only, SIGPIPE);
  pthread_sigmask(SIG_BLOCK, &pipe_only, &old);
  int err = 0;
  while (n > 0 && err == 0) {
    const ssize_t r = ::write(fd, p, n);
    if (r >= 0) {
      p += r;
      n -= static_cast<size_t>(r);
    } else if (errno != EINTR) {
      err = errno;
    }
  }
  if (err == EPIPE && !sigismember(&old, SIGPIPE)) {
    const timespec now{0, 0};
    sigtimedwait(&pipe_only, nullptr, &now);  // take the SIGPIPE that write raised
  }
  pthread_sigmask(SIG_SETMASK, &old, nullptr);
  return err;
}

std::string wait_status_text(int st) {
  if (WIFEXITED(st)) return "exited with status " + std::to_string(WEXITSTATUS(st));
  if (WIFSIGNALED(st))
    return "was killed by signal " + std::to_string(WTERMSIG(st)) + " (" + strsignal(WTERMSIG(st)) + ")";
  return "ended with wait status " + std::to_string(st);
}

// ffmpeg's -r: "30", or a rational rate in lowest terms, "15/2" for 30/4 frames a second.
std::string rate_text(int num, int den) {
  const int g = std::gcd(num, den);
  num /= g;
  den /= g;
  return den == 1 ? std::to_string(num) : std::to_string(num) + "/" + std::to_string(den);
}

std::vector<std::string> ffmpeg_args(const std::string& exe, int w, int h, const std::string& rate,
                                     const std::string& out) {
  std::vector<std::string> a = {exe,
                                "-hide_banner",
                                "-loglevel",
                                "error",
                                "-y",
                                "-f",
                                "rawvideo",
                                "-pix_fmt",
                                "rgb24",
                                "-s",
                                std::to_string(w) + "x" + std::to_string(h),
                                "-r",
                                rate,
                                "-i",
                                "-"};
  if (w % 2 || h % 2)  // yuv420p needs even sizes: one black column or row more
    a.insert(a.end(), {"-vf", "pad=" + std::to_string(w + w % 2) + ":" + std::to_string(h + h % 2)});
  // "file:": a name with a ':' or a leading '-' is still a file name to ffmpeg
  a.insert(a.end(), {"-c:v", "libx264", "-pix_fmt", "yuv420p", "-movflags", "+faststart", "-f", "mp4", "file:" + out});
  return a;
}

void sync_file(const std::string& path) {
  const int fd = ::open(path.c_str(), O_RDONLY | O_CLOEXEC);
  if (fd < 0) return;
  ::fsync(fd);
  ::close(fd);
}

// writes `text` to `path` (created or emptied) and fsyncs it; "" or what failed.
std::string write_synced(const std::string& path, const std::string& text) {
  const int fd = ::open(path.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
  if (fd < 0) return "cannot create " + path + ": " + errno_text(errno);
  size_t done = 0;
  while (done < text.size()) {
    const ssize_t w = ::write(fd, text.data() + done, text.size() - done);
    if (w < 0 && errno == EINTR) continue;
    if (w < 0) {
      const int e = errno;
      ::close(fd);
      return "cannot write " + path + ": " + errno_text(e);
    }
    done += static_cast<size_t>(w);
  }
  if (::fsync(fd) != 0) {
    const int e = errno;
    ::close(fd);
    return "cannot flush " + path + ": " + errno_text(e);
  }
  if (::close(fd) != 0) return "cannot close " + path + ": " + errno_text(errno);
  return "";
}

}  // namespace

std::string find_executable(const std::string& name) {
  if (name.empty()) return "";
  if (name.find('/') != std::string::npos) return is_executable_file(name) ? name : "";
  const char* env = std::getenv("PATH");
  const std::string path = env ? env : "";
  size_t from = 0;
  while (from <= path.size()) {
    size_t to = path.find(':', from);
    if (to == std::string::npos) to = path.size();
    const std::string dir = path.substr(from, to - from);
    if (!dir.empty() && is_executable_file(dir + "/" + name)) return dir + "/" + name;
    from = to + 1;
  }
  return "";
}

VideoWriter::VideoWriter(std::string path, int w, int h, const VideoOptions& opt)
    : path_(std::move(path)), part_(path_ + ".part"), w_(w), h_(h), fps_(opt.fps), fps_den_(opt.fps_den) {
  if (path_.empty()) throw IoError("video: no output file named");
  if (w < 1 || h < 1 || w > 8192 || h > 8192)
    throw IoError(path_ + ": video frames of " + std::to_string(w) + "x" + std::to_string(h) + " pixels");
  if (fps_ < 1 || fps_den_ < 1 || fps_den_ > 1000000 || fps_ > 1000 * int64_t{fps_den_})
    throw IoError(path_ + ": video rate of " + std::to_string(fps_) + "/" + std::to_string(fps_den_) +
                  " frames/s (from 1/1000000 to 1000 frames a second)");
  const std::string exe = find_executable(opt.ffmpeg);
  if (exe.empty()) {
    const std::string where = opt.ffmpeg == "ffmpeg" ? "" : " at " + opt.ffmpeg;
    throw IoError("ffmpeg not found" + where + ": install it with deploy/install-deps.sh");
  }
  const std::filesystem::path parent = std::filesystem::path(path_).parent_path();
  std::error_code ec;
  if (!parent.empty()) std::filesystem::create_directories(parent, ec);  // ffmpeg reports what still fails
  start(exe);
}

void VideoWriter::start(const std::string& exe) {
  int fds[2];
  if (::pipe2(fds, O_CLOEXEC) != 0) throw IoError(path_ + ": cannot make a pipe to ffmpeg: " + errno_text(errno));
  err_fd_ = ::memfd_create("mcil-ffmpeg-stderr", MFD_CLOEXEC);
  if (err_fd_ < 0) {
    const int e = errno;
    ::close(fds[0]);
    ::close(fds[1]);
    throw IoError(path_ + ": cannot make a file for ffmpeg's messages: " + errno_text(e));
  }
  posix_spawn_file_actions_t fa;
  posix_spawn_file_actions_init(&fa);
  posix_spawn_file_actions_adddup2(&fa, fds[0], STDIN_FILENO);
  posix_spawn_file_actions_addopen(&fa, STDOUT_FILENO, "/dev/null", O_WRONLY, 0);
  posix_spawn_file_actions_adddup2(&fa, err_fd_, STDERR_FILENO);
  posix_spawnattr_t attr;  // ffmpeg starts with no signal blocked and SIGPIPE as by default
  posix_spawnattr_init(&attr);
  sigset_t none, pipe_only;
  sigemptyset(&none);
  sigemptyset(&pipe_only);
  sigaddset(&pipe_only, SIGPIPE);
  posix_spawnattr_setsigmask(&attr, &none);
  posix_spawnattr_setsigdefault(&attr, &pipe_only);
  posix_spawnattr_setflags(&attr, POSIX_SPAWN_SETSIGMASK | POSIX_SPAWN_SETSIGDEF);

  std::vector<std::string> args = ffmpeg_args(exe, w_, h_, rate_text(fps_, fps_den_), part_);
  std::vector<char*> argv;
  for (auto& a : args) argv.push_back(a.data());
  argv.push_back(nullptr);
  const int rc = ::posix_spawn(&pid_, exe.c_str(), &fa, &attr, argv.data(), environ);
  posix_spawn_file_actions_destroy(&fa);
  posix_spawnattr_destroy(&attr);
  ::close(fds[0]);
  if (rc != 0) {
    pid_ = -1;
    ::close(fds[1]);
    ::close(err_fd_);
    err_fd_ = -1;
    throw IoError(path_ + ": cannot start " + exe + ": " + errno_text(rc));
  }
  in_fd_ = fds[1];
}

VideoWriter::~VideoWriter() {
  if (pid_ >= 0) {
    ::kill(pid_, SIGKILL);
    stop_ffmpeg();
    std::error_code ec;
    std::filesystem::remove(part_, ec);
  }
  if (err_fd_ >= 0) ::close(err_fd_);
}

void VideoWriter::add(const uint8_t* rgb) {
  if (pid_ < 0) throw IoError(path_ + ": the video is already finished");
  const int err = write_all(in_fd_, rgb, size_t(w_) * size_t(h_) * 3);
  if (err != 0) fail("ffmpeg stopped reading frames: " + errno_text(err));
  ++frames_;
}

void VideoWriter::finish(const Subtitles* subs) {
  if (pid_ < 0) throw IoError(path_ + ": the video is already finished");
  if (frames_ == 0) fail("no frames to write");
  const std::string srt = subtitles_path(path_), srt_part = srt + ".part";
  const bool own_name = srt == path_;  // a video named *.srt
  if (subs && own_name) fail("its subtitles would be written to its own name; give the video another extension");
  stop_ffmpeg();
  if (!ended_.empty()) fail("ffmpeg failed");
  ::close(err_fd_);
  err_fd_ = -1;
  sync_file(part_);
  std::error_code ec;
  if (subs) {
    const std::string why = write_synced(srt_part, subs->srt());
    if (!why.empty()) {
      std::filesystem::remove(srt_part, ec);
      std::filesystem::remove(part_, ec);
      throw IoError(path_ + ": its subtitles: " + why);
    }
  }
  std::filesystem::rename(part_, path_, ec);
  if (ec) {
    const std::string why = ec.message();
    std::filesystem::remove(part_, ec);
    if (subs) std::filesystem::remove(srt_part, ec);
    throw IoError(path_ + ": cannot rename " + part_ + ": " + why);
  }
  if (subs) {
    std::filesystem::rename(srt_part, srt, ec);
    if (ec) {  // not a video without its captions: neither is left
      const std::string why = ec.message();
      std::filesystem::remove(srt_part, ec);
      std::filesystem::remove(path_, ec);
      throw IoError(path_ + ": cannot rename " + srt_part + " to " + srt + ": " + why + " (the video is removed too)");
    }
  } else if (!own_name) {
    std::filesystem::remove(srt, ec);  // captions of an earlier video of this name
  }
  sync_parent_dir(path_);
}

void VideoWriter::stop_ffmpeg() {
  if (in_fd_ >= 0) ::close(in_fd_);  // end of input: ffmpeg finishes the file and exits
  in_fd_ = -1;
  int st = 0;
  pid_t r;
  do r = ::waitpid(pid_, &st, 0);
  while (r < 0 && errno == EINTR);
  pid_ = -1;
  if (r < 0)
    ended_ = "could not be waited for: " + errno_text(errno);
  else if (!WIFEXITED(st) || WEXITSTATUS(st) != 0)
    ended_ = wait_status_text(st);
}

void VideoWriter::fail(const std::string& what) {
  if (pid_ >= 0) stop_ffmpeg();
  std::string msg = path_ + ": " + what;
  if (!ended_.empty()) msg += " (ffmpeg " + ended_ + ")";
  const std::string said = ffmpeg_said();
  if (!said.empty()) msg += ": " + said;
  std::error_code ec;
  std::filesystem::remove(part_, ec);
  throw IoError(msg);
}

std::string VideoWriter::ffmpeg_said() {
  std::string s;
  char buf[4096];
  off_t at = 0;
  ssize_t n;
  while (err_fd_ >= 0 && (n = ::pread(err_fd_, buf, sizeof buf, at)) > 0) {
    s.append(buf, size_t(n));
    at += n;
  }
  for (char& c : s)
    if (c == '\n' || c == '\r') c = ' ';
  while (!s.empty() && s.back() == ' ') s.pop_back();
  if (s.size() > 2000) s = "..." + s.substr(s.size() - 2000);
  return s;
}

}  // namespace mcil::collect
