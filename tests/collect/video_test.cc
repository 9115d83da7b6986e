// the MP4 writer (actors/collect/video.h): real ffmpeg files read back by ffprobe (frames, size,
// colours); stand-in ffmpeg scripts for what must hold without one (a missing ffmpeg, one that
// dies mid-stream or fails at the end, a writer dropped unfinished, a rational frame rate); the
// SubRip captions beside a video (actors/collect/subtitles.h: cue times, order and text; written
// with the video or not at all); and `mcil render --video` on a freshly collected shard.
#include "actors/collect/video.h"

#include <gtest/gtest.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <functional>
#include <string>
#include <vector>

#include "actors/collect/subtitles.h"
#include "common/atomic_file.h"
#include "tests/common/run_mcil.h"
#include "tests/common/temp_dir.h"
#include "tests/common/video_probe.h"

namespace {

namespace fs = std::filesystem;
using mcil::IoError;
using mcil::collect::Subtitles;
using mcil::collect::VideoOptions;
using mcil::collect::VideoWriter;
using mcil::testing::TempDir;

#define SKIP_WITHOUT_FFMPEG()                                  \
  do {                                                         \
    const std::string why = mcil::testing::no_ffmpeg_reason(); \
    if (!why.empty()) GTEST_SKIP() << why;                     \
  } while (0)

// w x h RGB: four flat quadrants, red, green / blue, white (chroma subsampling keeps them).
std::vector<uint8_t> quadrants(int w, int h) {
  std::vector<uint8_t> px(size_t(w) * h * 3);
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) {
      const bool right = x >= w / 2, low = y >= h / 2;
      const uint8_t c[4][3] = {{220, 30, 30}, {30, 200, 30}, {30, 30, 220}, {235, 235, 235}};
      const uint8_t* q = c[(low ? 2 : 0) + (right ? 1 : 0)];
      std::copy(q, q + 3, &px[(size_t(y) * w + x) * 3]);
    }
  return px;
}

// a stand-in for ffmpeg: a shell script that gets ffmpeg's arguments.
std::string fake_ffmpeg(const TempDir& d, const std::string& body) {
  const std::string path = d / "fake-ffmpeg";
  mcil::write_file_atomic(path, "#!/bin/sh\n" + body);
  ::chmod(path.c_str(), 0755);
  return path;
}

// script lines that copy ffmpeg's input into the file ffmpeg was told to write; with `exec`, cat
// replaces the shell (one process: a SIGKILL leaves no orphan that could still open the file).
std::string cat_to_output(bool exec) {
  return std::string("for a in \"$@\"; do last=$a; done\n") + (exec ? "exec " : "") + "cat > \"${last#file:}\"\n";
}

std::string message_of(const std::function<void()>& f) {
  try {
    f();
  } catch (const IoError& e) {
    return e.what();
  }
  return "(no IoError)";
}

bool no_children_left() { return ::waitpid(-1, nullptr, WNOHANG) == -1 && errno == ECHILD; }

TEST(VideoWriter, FramesAndSizeReadBackByFfprobe) {
  SKIP_WITHOUT_FFMPEG();
  TempDir d("mcil_video");
  const std::string path = d / "a video's \"name\": here.mp4";  // spaces, quotes, a colon
  const auto px = quadrants(64, 48);
  {
    VideoWriter v(path, 64, 48, VideoOptions{10});
    for (int i = 0; i < 12; ++i) v.add(px.data());
    v.finish();
    EXPECT_EQ(v.frames(), 12);
  }
  ASSERT_TRUE(fs::exists(path));
  EXPECT_FALSE(fs::exists(path + ".part"));
  const auto info = mcil::testing::probe_video(path);
  EXPECT_EQ(info.frames, 12) << info.probe;
  EXPECT_EQ(info.w, 64) << info.probe;
  EXPECT_EQ(info.h, 48) << info.probe;
  // the first frame decoded back: the quadrants in their places, channels in RGB order
  const auto raw = mcil::testing::run_shell("ffmpeg -v error -i " + mcil::testing::shell_word(path) +
                                            " -frames:v 1 -f rawvideo -pix_fmt rgb24 -");
  ASSERT_EQ(raw.out.size(), px.size()) << raw.out.substr(0, 300);
  double diff = 0;
  for (size_t i = 0; i < px.size(); ++i) diff += std::abs(int(uint8_t(raw.out[i])) - int(px[i]));
  EXPECT_LT(diff / double(px.size()), 8.0);
  EXPECT_TRUE(no_children_left());
}

TEST(VideoWriter, OddSizesArePaddedToEven) {
  SKIP_WITHOUT_FFMPEG();
  TempDir d("mcil_video");
  const auto px = quadrants(33, 21);
  VideoWriter v(d / "odd.mp4", 33, 21, VideoOptions{30});
  for (int i = 0; i < 5; ++i) v.add(px.data());
  v.finish();
  const auto info = mcil::testing::probe_video(d / "odd.mp4");
  EXPECT_EQ(info.frames, 5) << info.probe;
  EXPECT_EQ(info.w, 34) << info.probe;
  EXPECT_EQ(info.h, 22) << info.probe;
}

TEST(VideoWriter, MissingFfmpegIsAClearErrorAndNoFile) {
  TempDir d("mcil_video");
  const std::string path = d / "never.mp4";
  std::string msg = message_of([&] { VideoWriter v(path, 64, 64, VideoOptions{30, d / "no-such-ffmpeg"}); });
  EXPECT_NE(msg.find("ffmpeg not found at " + d / "no-such-ffmpeg"), std::string::npos) << msg;
  EXPECT_NE(msg.find("install it with deploy/install-deps.sh"), std::string::npos) << msg;
  // not on PATH
  fs::create_directories(d / "empty-bin");
  const char* old = std::getenv("PATH");
  const std::string saved = old ? old : "";
  ::setenv("PATH", (d / "empty-bin").c_str(), 1);
  msg = message_of([&] { VideoWriter v(path, 64, 64); });
  ::setenv("PATH", saved.c_str(), 1);
  EXPECT_EQ(msg, "ffmpeg not found: install it with deploy/install-deps.sh");
  EXPECT_FALSE(fs::exists(path));
  EXPECT_FALSE(fs::exists(path + ".part"));
}

TEST(VideoWriter, ArgumentsAndRenameWithAStandInFfmpeg) {
  TempDir d("mcil_video");
  const std::string save_args = "printf '%s\\n' \"$@\" > \"$(dirname \"$0\")/args.txt\"\n";
  const std::string ffmpeg = fake_ffmpeg(d, save_args + cat_to_output(true));
  const std::string path = d / "-odd:name.mp4";
  const auto px = quadrants(31, 20);
  {
    VideoWriter v(path, 31, 20, VideoOptions{15, ffmpeg});
    for (int i = 0; i < 3; ++i) v.add(px.data());
    v.finish();
  }
  EXPECT_FALSE(fs::exists(path + ".part"));
  EXPECT_EQ(mcil::read_file(path).size(), 3 * px.size());
  const std::string args = mcil::read_file(d / "args.txt");
  for (const char* want : {"\n-f\nrawvideo\n-pix_fmt\nrgb24\n-s\n31x20\n-r\n15\n-i\n-\n", "\n-vf\npad=32:20\n",
                           "\n-c:v\nlibx264\n-pix_fmt\nyuv420p\n-movflags\n+faststart\n-f\nmp4\n"})
    EXPECT_NE(args.find(want), std::string::npos) << args;
  EXPECT_NE(args.find("\nfile:" + path + ".part\n"), std::string::npos) << args;
  EXPECT_TRUE(no_children_left());
}

TEST(VideoWriter, FfmpegDyingMidStreamIsReportedNotASigpipe) {
  TempDir d("mcil_video");
  const std::string ffmpeg = fake_ffmpeg(d, "echo 'fake ffmpeg: broken encoder' >&2\nexit 3\n");
  const std::string path = d / "dead.mp4";
  const auto px = quadrants(64, 48);
  const std::string msg = message_of([&] {
    VideoWriter v(path, 64, 48, VideoOptions{30, ffmpeg});
    for (int i = 0; i < 300; ++i) v.add(px.data());  // 2.7 MB: more than a pipe holds
    v.finish();
  });
  EXPECT_NE(msg.find("ffmpeg stopped reading frames"), std::string::npos) << msg;
  EXPECT_NE(msg.find("exited with status 3"), std::string::npos) << msg;
  EXPECT_NE(msg.find("fake ffmpeg: broken encoder"), std::string::npos) << msg;
  EXPECT_FALSE(fs::exists(path));
  EXPECT_TRUE(no_children_left());
}

TEST(VideoWriter, FfmpegFailingAtTheEndLeavesNoFile) {
  TempDir d("mcil_video");
  const std::string ffmpeg = fake_ffmpeg(d, cat_to_output(false) + "echo 'fake ffmpeg: cannot finish' >&2\nexit 1\n");
  const std::string path = d / "failed.mp4";
  const auto px = quadrants(16, 16);
  VideoWriter v(path, 16, 16, VideoOptions{30, ffmpeg});
  for (int i = 0; i < 4; ++i) v.add(px.data());
  const std::string msg = message_of([&] { v.finish(); });
  EXPECT_NE(msg.find("exited with status 1"), std::string::npos) << msg;
  EXPECT_NE(msg.find("fake ffmpeg: cannot finish"), std::string::npos) << msg;
  EXPECT_FALSE(fs::exists(path));
  EXPECT_FALSE(fs::exists(path + ".part"));  // the stand-in wrote it; the writer removed it
  EXPECT_NE(message_of([&] { v.add(px.data()); }).find("already finished"), std::string::npos);
}

TEST(VideoWriter, DroppedUnfinishedLeavesNoFileAndNoZombie) {
  TempDir d("mcil_video");
  const std::string ffmpeg = fake_ffmpeg(d, cat_to_output(true));
  const std::string path = d / "dropped.mp4";
  const auto px = quadrants(16, 16);
  {
    VideoWriter v(path, 16, 16, VideoOptions{30, ffmpeg});
    for (int i = 0; i < 4; ++i) v.add(px.data());
  }
  EXPECT_FALSE(fs::exists(path));
  EXPECT_FALSE(fs::exists(path + ".part"));
  EXPECT_TRUE(no_children_left());
  // and a video of no frames is refused, not written
  VideoWriter empty(path, 16, 16, VideoOptions{30, ffmpeg});
  EXPECT_NE(message_of([&] { empty.finish(); }).find("no frames"), std::string::npos);
  EXPECT_FALSE(fs::exists(path));
}

// a short scripted sequence of captions: no cue for uncaptioned frames, one per run of frames with
// the same text, in order, each from the start of its first frame to the start of the frame
// after its last (30 frames/s: frame k at k/30 s, to the nearest millisecond).
TEST(Subtitles, CuesOfAScriptedSequenceTimesOrderAndText) {
  Subtitles s(30);
  s.frame("");                     // frame 0: before any instruction
  s.frame("> open the drawer\n");  // 1, 2: the instruction (an empty second line)
  s.frame("> open the drawer\n");
  s.frame("> open the drawer\ndone: open_drawer");  // 3, 4: its event fired at frame 3
  s.frame("> open the drawer\ndone: open_drawer");
  s.frame("\n");                                   // 5: a reset, nothing shown
  s.frame("> push\x01 the red button\r\n\n  \n");  // 6: a control byte, a CR, blank lines
  EXPECT_EQ(s.frames(), 7);
  EXPECT_EQ(s.cues(), 3);
  EXPECT_EQ(s.srt(),
            "1\n00:00:00,033 --> 00:00:00,100\n> open the drawer\n\n"
            "2\n00:00:00,100 --> 00:00:00,167\n> open the drawer\ndone: open_drawer\n\n"
            "3\n00:00:00,200 --> 00:00:00,233\n> push? the red button\n\n");
  EXPECT_EQ(Subtitles(30).srt(), "");
  // the same text again after a gap is a new cue
  Subtitles gap(10);
  for (const char* t : {"a", "", "a"}) gap.frame(t);
  EXPECT_EQ(gap.srt(), "1\n00:00:00,000 --> 00:00:00,100\na\n\n2\n00:00:00,200 --> 00:00:00,300\na\n\n");
  EXPECT_THROW(Subtitles(0), std::invalid_argument);
  EXPECT_THROW(Subtitles(30, 0), std::invalid_argument);
}

TEST(Subtitles, TimesAtRationalRatesAndTheFileNextToTheVideo) {
  EXPECT_EQ(mcil::collect::srt_time(0, 30, 1), "00:00:00,000");
  EXPECT_EQ(mcil::collect::srt_time(2, 30, 1), "00:00:00,067");  // 66.67 ms rounds up
  EXPECT_EQ(mcil::collect::srt_time(1, 30, 4), "00:00:00,133");  // 7.5 frames/s (render --every 4)
  EXPECT_EQ(mcil::collect::srt_time(15, 30, 4), "00:00:02,000");
  EXPECT_EQ(mcil::collect::srt_time(30 * 3661 + 15, 30, 1), "01:01:01,500");
  EXPECT_EQ(mcil::collect::srt_time(int64_t{30} * 3600 * 100, 30, 1), "100:00:00,000");
  EXPECT_EQ(mcil::collect::subtitles_path("a/clip.mp4"), "a/clip.srt");
  EXPECT_EQ(mcil::collect::subtitles_path("a.b/clip"), "a.b/clip.srt");
  EXPECT_EQ(mcil::collect::subtitles_path("x.tar.mp4"), "x.tar.srt");
}

// with subtitles, finish() leaves the video and F.srt (and no .part) when ffmpeg succeeds; when it
// fails neither is left; a video finished without subtitles removes a F.srt of an earlier one;
// subtitles that would take the video's own name are refused, leaving nothing.
TEST(VideoWriter, SubtitlesAreWrittenWithTheVideoOrNotAtAll) {
  TempDir d("mcil_video");
  const auto px = quadrants(16, 16);
  Subtitles subs(30);
  for (const char* t : {"", "> open the drawer", "> open the drawer\ndone: open_drawer"}) subs.frame(t);
  const std::string good = fake_ffmpeg(d, cat_to_output(true));
  const std::string path = d / "clip.mp4", srt = d / "clip.srt";
  {
    VideoWriter v(path, 16, 16, VideoOptions{30, good});
    for (int i = 0; i < 3; ++i) v.add(px.data());
    v.finish(&subs);
  }
  EXPECT_EQ(mcil::read_file(path).size(), 3 * px.size());
  ASSERT_TRUE(fs::exists(srt));
  EXPECT_EQ(mcil::read_file(srt), subs.srt());
  EXPECT_EQ(mcil::read_file(srt),
            "1\n00:00:00,033 --> 00:00:00,067\n> open the drawer\n\n"
            "2\n00:00:00,067 --> 00:00:00,100\n> open the drawer\ndone: open_drawer\n\n");
  EXPECT_FALSE(fs::exists(path + ".part"));
  EXPECT_FALSE(fs::exists(srt + ".part"));

  // the same name again without captions (--no-captions): the old F.srt would caption it, so it goes
  {
    VideoWriter v(path, 16, 16, VideoOptions{30, good});
    v.add(px.data());
    v.finish();
  }
  EXPECT_TRUE(fs::exists(path));
  EXPECT_FALSE(fs::exists(srt));

  // ffmpeg failing at the end: no video, no subtitles, no part files
  const std::string bad = fake_ffmpeg(d, cat_to_output(false) + "echo 'fake ffmpeg: cannot finish' >&2\nexit 1\n");
  const std::string failed = d / "failed.mp4", failed_srt = d / "failed.srt";
  {
    VideoWriter v(failed, 16, 16, VideoOptions{30, bad});
    for (int i = 0; i < 3; ++i) v.add(px.data());
    EXPECT_NE(message_of([&] { v.finish(&subs); }).find("exited with status 1"), std::string::npos);
  }
  for (const std::string& p : {failed, failed + ".part", failed_srt, failed_srt + ".part"})
    EXPECT_FALSE(fs::exists(p)) << p;
  // dropped unfinished: nothing either
  {
    VideoWriter v(failed, 16, 16, VideoOptions{30, good});
    v.add(px.data());
  }
  for (const std::string& p : {failed, failed + ".part", failed_srt, failed_srt + ".part"})
    EXPECT_FALSE(fs::exists(p)) << p;
  // a video named *.srt cannot have its subtitles beside it
  const std::string odd = d / "odd.srt";
  {
    VideoWriter v(odd, 16, 16, VideoOptions{30, good});
    v.add(px.data());
    EXPECT_NE(message_of([&] { v.finish(&subs); }).find("its own name"), std::string::npos);
  }
  EXPECT_FALSE(fs::exists(odd));
  EXPECT_FALSE(fs::exists(odd + ".part"));
  EXPECT_TRUE(no_children_left());
}

// a rate that is not a whole number of frames a second reaches ffmpeg as a fraction in lowest
// terms (mcil render --every 4 of a 30 Hz recording: 7.5 frames/s, "-r 15/2"), a whole one as it is.
TEST(VideoWriter, RationalFrameRatesReachFfmpegExactly) {
  TempDir d("mcil_video");
  const std::string save_args = "printf '%s\\n' \"$@\" > \"$(dirname \"$0\")/args.txt\"\n";
  const std::string ffmpeg = fake_ffmpeg(d, save_args + cat_to_output(true));
  const auto px = quadrants(16, 16);
  for (const auto& [den, want] : std::vector<std::pair<int, std::string>>{{4, "15/2"}, {2, "15"}, {7, "30/7"}}) {
    VideoOptions opt{30, ffmpeg};
    opt.fps_den = den;
    VideoWriter v(d / "r.mp4", 16, 16, opt);
    EXPECT_DOUBLE_EQ(v.fps(), 30.0 / den);
    v.add(px.data());
    v.finish();
    EXPECT_NE(mcil::read_file(d / "args.txt").find("\n-r\n" + want + "\n-i\n"), std::string::npos)
        << den << ": " << mcil::read_file(d / "args.txt");
  }
  VideoOptions zero{30, ffmpeg};
  zero.fps_den = 0;
  EXPECT_NE(message_of([&] { VideoWriter v(d / "z.mp4", 16, 16, zero); }).find("video rate of 30/0"),
            std::string::npos);
}

TEST(RenderCli, VideoOfAShardSpan) {
  TempDir d("mcil_render_video");
  const std::string mcil = std::string(MCIL_BINARY_DIR) + "/mcil";
  auto r = mcil::testing::run_shell(mcil + " collect --out " + d / "play" +
                                    " --hours 0.004 --actors 1 --shard-steps 64 --seed 9");
  ASSERT_EQ(r.rc, 0) << r.out;
  std::vector<std::string> shards;
  for (const auto& e : fs::directory_iterator(d / "play"))
    if (e.path().extension() == ".shard") shards.push_back(e.path().string());
  ASSERT_FALSE(shards.empty()) << r.out;
  std::sort(shards.begin(), shards.end());
  const std::string video = d / "play video.mp4", render = mcil + " render " + shards[0] + " --to 12 --every 2";

  // without ffmpeg: a clear error before any frame, and no file
  fs::create_directories(d / "empty-bin");
  r = mcil::testing::run_shell("PATH=" + d / "empty-bin" + " " + render + " --video " +
                               mcil::testing::shell_word(video));
  EXPECT_EQ(r.rc, 1) << r.out;
  EXPECT_NE(r.out.find("ffmpeg not found: install it with deploy/install-deps.sh"), std::string::npos) << r.out;
  EXPECT_FALSE(fs::exists(video));
  EXPECT_FALSE(fs::exists(video + ".part"));
  r = mcil::testing::run_shell(render);
  EXPECT_EQ(r.rc, 1) << r.out;
  EXPECT_NE(r.out.find("--out DIR (PNG frames) and/or --video"), std::string::npos) << r.out;

  SKIP_WITHOUT_FFMPEG();
  r = mcil::testing::run_shell(render + " --image-size 64 --out " + d / "frames" + " --video " +
                               mcil::testing::shell_word(video));
  ASSERT_EQ(r.rc, 0) << r.out;
  auto info = mcil::testing::probe_video(video);
  EXPECT_EQ(info.frames, 6) << info.probe;
  EXPECT_EQ(info.w, 64) << info.probe;
  EXPECT_EQ(info.h, 64) << info.probe;  // the frames as they are: the captions are subtitles
  EXPECT_EQ(std::distance(fs::directory_iterator(d / "frames"), fs::directory_iterator()), 6);
  // every 2nd frame of a 30 Hz recording: 15 frames/s; a cue per rendered frame (its number)
  const std::string srt = mcil::read_file(d / "play video.srt");
  EXPECT_EQ(srt.rfind("1\n00:00:00,000 --> 00:00:00,067\nframe 0", 0), 0u) << srt;
  EXPECT_NE(srt.find("\n2\n00:00:00,067 --> 00:00:00,133\nframe 2"), std::string::npos) << srt;
  EXPECT_NE(srt.find("\n6\n00:00:00,333 --> 00:00:00,400\nframe 10"), std::string::npos) << srt;
  EXPECT_EQ(srt.find("\n7\n"), std::string::npos) << srt;
  EXPECT_NE(r.out.find("wrote " + d / "play video.srt" + ": 6 caption(s)"), std::string::npos) << r.out;
  r = mcil::testing::run_shell(render + " --image-size 64 --no-captions --video " + d / "plain.mp4");
  ASSERT_EQ(r.rc, 0) << r.out;
  info = mcil::testing::probe_video(d / "plain.mp4");
  EXPECT_EQ(info.frames, 6) << info.probe;
  EXPECT_EQ(info.h, 64) << info.probe;
  EXPECT_FALSE(fs::exists(d / "plain.srt"));
}

}  // namespace
