// `mcil interact`: the incremental oracle events match collect::find_events, the line reader
// copes with odd input, and the command runs a piped script of odd instructions on an
// untrained checkpoint, saving frames and an MP4 of every step (--video, read back by ffprobe)
// with the instructions and events as SubRip subtitles beside it (F.srt).
#include "evaluator/interact.h"

#include <gtest/gtest.h>
#include <sys/wait.h>
#include <unistd.h>

#include <array>
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <string>

#include "actors/collect/events.h"
#include "actors/skills.h"
#include "common/atomic_file.h"
#include "proto/config.h"
#include "sim/env.h"
#include "sim/tasks.h"
#include "tests/common/run_mcil.h"
#include "tests/common/video_probe.h"

namespace {

namespace fs = std::filesystem;
using mcil::eval::LineReader;

std::string tmp(const std::string& name) {
  auto dir = fs::temp_directory_path() / ("mcil_interact_" + std::to_string(::getpid()));
  fs::create_directories(dir);
  return (dir / name).string();
}

TEST(EventTracker, MatchesFindEventsOnAScriptedStream) {
  const mcil::proto::Config cfg = mcil::load_config("cpu");
  auto scene = mcil::sim::Scene::load(cfg.sim());
  mcil::sim::Env env(scene, cfg.sim());
  mcil::sim::Rng rng(7);
  float s[mcil::sim::kStateDim], a[mcil::sim::kActionDim];
  mcil::sim::sample_valid_start(mcil::sim::Task::kOpenDrawer, rng, s);
  env.reset_to(s);
  std::vector<float> states;
  mcil::eval::EventTracker tracker;
  std::vector<std::pair<int64_t, std::string>> incremental;
  auto record = [&] {
    env.state(s);
    states.insert(states.end(), s, s + mcil::sim::kStateDim);
    for (auto t : tracker.push(s)) incremental.emplace_back(tracker.frame(), std::string(mcil::sim::task_name(t)));
  };
  record();
  // open the drawer, then push the red button: two skills, one stream
  for (auto task : {mcil::sim::Task::kOpenDrawer, mcil::sim::Task::kPushRed}) {
    auto skill = mcil::actors::make_skill(task, 3);
    for (int t = 0; t < 300; ++t) {
      env.state(s);
      if (!skill->act(s, a)) break;
      env.step(a);
      record();
    }
  }
  const int64_t T = static_cast<int64_t>(states.size()) / mcil::sim::kStateDim;
  const auto batch = mcil::collect::find_events(states.data(), T);
  ASSERT_GE(batch.size(), 2u) << "the scripted skills should open the drawer and push red";
  ASSERT_EQ(incremental.size(), batch.size());
  for (size_t i = 0; i < batch.size(); ++i) {
    EXPECT_EQ(incremental[i].first, batch[i].frame()) << i;
    EXPECT_EQ(incremental[i].second, batch[i].task()) << i;
  }
  // a reset starts a new stream: frame 0 never fires
  tracker.reset();
  EXPECT_TRUE(tracker.push(s).empty());
  EXPECT_EQ(tracker.frame(), 0);
}

TEST(LineReader, OddLinesFromAPipe) {
  int fds[2];
  ASSERT_EQ(::pipe(fds), 0);
  const std::string input =
      "open the drawer\n\n  b  \r\n" + std::string(5000, 'x') + "\nnext\n\xf0\x9f\xa4\x96 \xce\xbe\nlast";
  ASSERT_EQ(::write(fds[1], input.data(), input.size()), static_cast<ssize_t>(input.size()));
  ::close(fds[1]);
  LineReader r(fds[0], 100);
  std::string line;
  bool cut = true;
  auto next = [&] { return r.next(&line, 1000, &cut); };
  ASSERT_EQ(next(), LineReader::Got::kLine);
  EXPECT_EQ(line, "open the drawer");
  EXPECT_FALSE(cut);
  ASSERT_EQ(next(), LineReader::Got::kLine);
  EXPECT_EQ(line, "");
  ASSERT_EQ(next(), LineReader::Got::kLine);
  EXPECT_EQ(line, "  b  ");
  EXPECT_EQ(mcil::eval::trim(line), "b");
  ASSERT_EQ(next(), LineReader::Got::kLine);
  EXPECT_EQ(line, std::string(100, 'x'));
  EXPECT_TRUE(cut);
  ASSERT_EQ(next(), LineReader::Got::kLine);
  EXPECT_EQ(line, "next");
  EXPECT_FALSE(cut);
  ASSERT_EQ(next(), LineReader::Got::kLine);
  EXPECT_EQ(line, "\xf0\x9f\xa4\x96 \xce\xbe");
  ASSERT_EQ(next(), LineReader::Got::kLine);
  EXPECT_EQ(line, "last");  // no newline at the end
  EXPECT_EQ(next(), LineReader::Got::kEof);
  EXPECT_EQ(next(), LineReader::Got::kEof);
  ::close(fds[0]);
}

TEST(LineReader, TimesOutWithoutInput) {
  int fds[2];
  ASSERT_EQ(::pipe(fds), 0);
  LineReader r(fds[0]);
  std::string line;
  const auto t0 = std::chrono::steady_clock::now();
  EXPECT_EQ(r.next(&line, 50), LineReader::Got::kTimeout);
  EXPECT_GE(std::chrono::steady_clock::now() - t0, std::chrono::milliseconds(45));
  EXPECT_EQ(r.next(&line, 0), LineReader::Got::kTimeout);
  ASSERT_EQ(::write(fds[1], "half", 4), 4);
  EXPECT_EQ(r.next(&line, 20), LineReader::Got::kTimeout);  // no newline yet
  ASSERT_EQ(::write(fds[1], " done\n", 6), 6);
  EXPECT_EQ(r.next(&line, 1000), LineReader::Got::kLine);
  EXPECT_EQ(line, "half done");
  ::close(fds[1]);
  ::close(fds[0]);
}

using mcil::testing::CmdOut;
// a shell line with pipes and redirections (run_mcil takes only mcil's arguments)
CmdOut run(const std::string& shell) { return mcil::testing::run_shell(shell); }

int count(const std::string& s, const std::string& what) {
  int n = 0;
  for (size_t at = 0; (at = s.find(what, at)) != std::string::npos; at += what.size()) ++n;
  return n;
}

// writes an untrained checkpoint at `ckpt`; what `mcil eval --untrained` printed.
std::string make_untrained(const std::string& bin, const std::string& ckpt) {
  return run(bin + " eval --untrained " + ckpt + " --episodes-per-task 1 --tasks push_red --evaluators 1" +
             " --set eval.stage_timeout_steps=5 --results " + tmp("r.jsonl"))
      .out;
}

TEST(InteractCli, PipedScriptOfOddInstructionsOnAnUntrainedCheckpoint) {
  const std::string bin = std::string(MCIL_BINARY_DIR) + "/mcil";
  const std::string ckpt = tmp("untrained.ckpt"), frames = tmp("frames"), script = tmp("script.txt");
  const std::string made = make_untrained(bin, ckpt);
  ASSERT_TRUE(fs::exists(ckpt)) << made;
  {
    std::ofstream f(script, std::ios::binary);
    f << "open the drawer\n"
      << "\n"
      << "   \t \n"
      << "push the red button " << std::string(3000, 'z') << "\n"
      << "blorf the quux wibble\n"
      << "\xe6\x8a\xbd\xe5\xb1\x89\xe3\x82\x92\xe9\x96\x8b\xe3\x81\x91\xe3\x81\xa6 \xf0\x9f\xa4\x96\xf0\x9f\x94\xa5\n"
      << ":reset 5\n"
      << ":bogus\n"
      << "\x01\x02\xff\xfe\n"
      << "close the drawer";  // no newline at the end
  }
  fs::remove_all(frames);
  const CmdOut r = run(bin + " interact --checkpoint " + ckpt + " --steps 30 --frames " + frames +
                       " --frame-every 10 --frame-size 64 < " + script);
  ASSERT_EQ(r.rc, 0) << r.out;
  EXPECT_EQ(count(r.out, "(empty line skipped"), 2) << r.out;
  EXPECT_EQ(count(r.out, "(instruction cut to 1000 bytes)"), 1) << r.out;
  EXPECT_NE(r.out.find("scene reset (seed 5)"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("(unknown command ':bogus'"), std::string::npos) << r.out;
  EXPECT_EQ(count(r.out, "done after 30 steps"), 6) << r.out;
  EXPECT_NE(r.out.find("interact: 6 instruction(s), 3 skipped, 180 steps"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("19 frame(s) in " + frames), std::string::npos) << r.out;  // frame 0 + every 10 of 180
  int pngs = 0;
  for (const auto& e : fs::directory_iterator(frames)) {
    const std::string head = mcil::read_file(e.path().string()).substr(0, 8);
    EXPECT_EQ(head, "\x89PNG\r\n\x1a\n") << e.path();
    ++pngs;
  }
  EXPECT_EQ(pngs, 19);
}

TEST(InteractCli, VideoOfEveryStepWithTheInstructionsAsSubtitles) {
  const std::string why = mcil::testing::no_ffmpeg_reason();
  if (!why.empty()) GTEST_SKIP() << why;
  const std::string bin = std::string(MCIL_BINARY_DIR) + "/mcil";
  const std::string ckpt = tmp("untrained-v.ckpt"), video = tmp("the policy's video.mp4");
  const std::string srt = tmp("the policy's video.srt");
  const std::string made = make_untrained(bin, ckpt);
  ASSERT_TRUE(fs::exists(ckpt)) << made;
  fs::remove(video);
  fs::remove(srt);
  const std::string script = "printf 'open the drawer\\n:reset 3\\npush the red button\\n' | ";
  CmdOut r = run(script + bin + " interact --checkpoint " + ckpt + " --steps 20 --frame-size 64 --video " +
                 mcil::testing::shell_word(video));
  ASSERT_EQ(r.rc, 0) << r.out;
  EXPECT_NE(r.out.find("video of 41 frame(s)"), std::string::npos) << r.out;  // the first frame + 2 x 20 steps
  EXPECT_NE(r.out.find("its captions in " + srt), std::string::npos) << r.out;
  EXPECT_FALSE(fs::exists(video + ".part"));
  EXPECT_FALSE(fs::exists(srt + ".part"));
  const auto info = mcil::testing::probe_video(video);
  EXPECT_EQ(info.frames, 41) << info.probe;
  EXPECT_EQ(info.w, 64) << info.probe;
  EXPECT_EQ(info.h, 64) << info.probe;  // the frames as they are: the captions are subtitles
  // frame 0 (before any instruction) has none; the first instruction from frame 1 (1/30 s) to 21
  // (0.7 s), the second from 21 to 41 (1.367 s); an event the untrained policy happens to do
  // splits its instruction's cue where it fires, with a "done:" line under the instruction
  const std::string subs = mcil::read_file(srt);
  EXPECT_EQ(subs.rfind("1\n00:00:00,033 --> ", 0), 0u) << subs;
  EXPECT_NE(subs.find(" --> 00:00:00,700\n> open the drawer\n"), std::string::npos) << subs;
  const size_t second = subs.find("\n00:00:00,700 --> ");
  ASSERT_NE(second, std::string::npos) << subs;
  EXPECT_EQ(subs.find("> push the red button"), subs.find('\n', second + 1) + 1) << subs;
  EXPECT_NE(subs.find(" --> 00:00:01,367\n> push the red button"), std::string::npos) << subs;
  EXPECT_EQ(subs.find("open the drawer", second), std::string::npos)
      << "the second instruction's cues show only it: " << subs;

  // --no-captions: the video alone (and no .srt left from the run before)
  r = run(script + bin + " interact --checkpoint " + ckpt + " --steps 20 --frame-size 64 --no-captions --video " +
          mcil::testing::shell_word(video));
  ASSERT_EQ(r.rc, 0) << r.out;
  EXPECT_TRUE(fs::exists(video));
  EXPECT_FALSE(fs::exists(srt));
}

TEST(InteractCli, VideoWithoutFfmpegIsAClearErrorAndNoFile) {
  const std::string bin = std::string(MCIL_BINARY_DIR) + "/mcil";
  const std::string ckpt = tmp("untrained-nf.ckpt"), video = tmp("never.mp4"), empty_bin = tmp("empty-bin");
  const std::string made = make_untrained(bin, ckpt);
  ASSERT_TRUE(fs::exists(ckpt)) << made;
  fs::create_directories(empty_bin);
  fs::remove(video);
  const CmdOut r = run("echo 'open the drawer' | PATH=" + empty_bin + " " + bin + " interact --checkpoint " + ckpt +
                       " --steps 5 --video " + video);
  EXPECT_EQ(r.rc, 1) << r.out;
  EXPECT_NE(r.out.find("ffmpeg not found: install it with deploy/install-deps.sh"), std::string::npos) << r.out;
  EXPECT_EQ(r.out.find("done after"), std::string::npos) << r.out;  // stopped before acting
  EXPECT_FALSE(fs::exists(video));
  EXPECT_FALSE(fs::exists(video + ".part"));
  EXPECT_FALSE(fs::exists(tmp("never.srt")));
}

TEST(InteractCli, ClearErrors) {
  const std::string bin = std::string(MCIL_BINARY_DIR) + "/mcil";
  // refusals are exit 1 (cli/main.cc: an error thrown by the command), not any nonzero status: a
  // crash (128 + signal) is not a clear error
  CmdOut r = run("echo hi | " + bin + " interact");
  EXPECT_EQ(r.rc, 1) << r.out;
  EXPECT_NE(r.out.find("--checkpoint is required"), std::string::npos) << r.out;
  const std::string bad = tmp("damaged.ckpt");
  {
    std::ofstream f(bad);
    f << "not a checkpoint";
  }
  r = run("echo hi | " + bin + " interact --checkpoint " + bad);
  EXPECT_EQ(r.rc, 1) << r.out;
  EXPECT_NE(r.out.find(bad), std::string::npos) << r.out;
  r = run("echo hi | " + bin + " interact --checkpoint " + bad + " --steps 0");
  EXPECT_EQ(r.rc, 1) << r.out;
  EXPECT_NE(r.out.find("--steps must be >= 1"), std::string::npos) << r.out;
}

}  // namespace
