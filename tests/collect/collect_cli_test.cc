// end to end through the mcil binary: collect, inspect, render, and a collector killed with
// SIGKILL mid-write (its directory refused by readers until finished) then restarted.
#include <gtest/gtest.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <map>
#include <set>
#include <thread>
#include <vector>

#include "actors/collect/events.h"
#include "common/atomic_file.h"
#include "replay/shard.h"
#include "sim/env.h"

namespace mcil {
namespace {

namespace fs = std::filesystem;
const std::string kMcil = MCIL_BINARY_DIR "/mcil";

struct TempDir {
  fs::path p;
  TempDir() {
    p = fs::temp_directory_path() / ("mcil_collect_cli_" + std::to_string(::getpid()) + "_" +
                                     ::testing::UnitTest::GetInstance()->current_test_info()->name());
    fs::remove_all(p);
    fs::create_directories(p);
  }
  ~TempDir() { fs::remove_all(p); }
  std::string operator/(const std::string& n) const { return (p / n).string(); }
};

// runs a shell command; returns its exit status and stdout+stderr.
int run(const std::string& cmd, std::string* output = nullptr) {
  std::string out;
  FILE* f = ::popen((cmd + " 2>&1").c_str(), "r");
  if (!f) return -1;
  char buf[4096];
  size_t n;
  while ((n = std::fread(buf, 1, sizeof buf, f)) > 0) out.append(buf, n);
  const int st = ::pclose(f);
  if (output) *output = out;
  return WIFEXITED(st) ? WEXITSTATUS(st) : 128 + WTERMSIG(st);
}

std::set<std::string> files_in(const std::string& dir, bool shards_only) {
  std::set<std::string> s;
  for (const auto& e : fs::directory_iterator(dir)) {
    const std::string n = e.path().filename().string();
    if (n == ".collect.lock") continue;
    if (!shards_only || replay::is_shard_name(n)) s.insert(n);
  }
  return s;
}

// 2 actors x 4 shards of 120 frames, 32x32 pixels: a few seconds of work.
const std::string kPlayArgs = " --hours 0.008889 --actors 2 --shard-steps 120 --seed 5 --pixels --image-size 32";

TEST(CollectCli, PlayShardsInspectAndRender) {
  TempDir d;
  std::string out;
  ASSERT_EQ(run(kMcil + " collect --out " + d / "play" + " --hours 0.004 --actors 2 --shard-steps 64 --seed 9", &out),
            0)
      << out;
  const auto names = files_in(d / "play", false);
  // 0.004 h = 432 frames: 216 per actor = 64+64+64+24
  ASSERT_EQ(names.size(), 8u) << out;
  EXPECT_TRUE(names.count("play-a000-00000.shard"));
  EXPECT_TRUE(names.count("play-a001-00003.shard"));
  replay::ShardSet set = replay::ShardSet::open_dir(d / "play", {replay::Verify::kFull, false});
  EXPECT_EQ(set.total_frames(), 432);
  for (size_t e = 0; e < set.num_episodes(); ++e) {
    const auto& m = set.episode_meta(e);
    EXPECT_EQ(m.mode(), "play");
    EXPECT_EQ(m.final_state_size(), replay::kShardStateDim);
    EXPECT_GT(m.behaviours_size(), 0);
  }
  // the stream moves: the gripper does not stay at its first position
  const int n = std::min(60, set.episode(0).frames);
  const auto sp = set.frames(0, 0, n);
  float moved = 0;
  for (int t = 0; t < n; ++t) moved = std::max(moved, std::abs(sp.states[t * 19] - sp.states[0]));
  EXPECT_GT(moved, 1e-3f);

  // a second run finds everything whole and writes nothing
  ASSERT_EQ(run(kMcil + " collect --out " + d / "play" + " --hours 0.004 --actors 2 --shard-steps 64 --seed 9", &out),
            0)
      << out;
  EXPECT_NE(out.find("8 already whole"), std::string::npos) << out;
  // other settings into the same directory are refused, naming the field
  EXPECT_NE(run(kMcil + " collect --out " + d / "play" + " --hours 0.004 --actors 2 --shard-steps 64 --seed 10", &out),
            0);
  EXPECT_NE(out.find("seed"), std::string::npos) << out;

  ASSERT_EQ(run(kMcil + " inspect " + d / "play", &out), 0) << out;
  EXPECT_NE(out.find("8 file(s), 0 bad"), std::string::npos) << out;
  EXPECT_NE(out.find("oracle events"), std::string::npos) << out;

  // damage one shard, add a foreign one: both reported, exit status 1, no crash
  const std::string victim = d / "play/play-a000-00001.shard";
  {
    auto s = replay::Shard::open(victim);
    const uint64_t off = s->header().states().offset() + 40;
    s.reset();
    std::fstream f(victim, std::ios::in | std::ios::out | std::ios::binary);
    f.seekp(std::streamoff(off));
    f.put('\x7f');
  }
  write_file_atomic(d / "play/zz-foreign.shard", std::string(1000, 'q'));
  EXPECT_EQ(run(kMcil + " inspect " + d / "play", &out), 1) << out;
  EXPECT_NE(out.find("9 file(s), 2 bad"), std::string::npos) << out;
  EXPECT_NE(out.find("states checksum mismatch"), std::string::npos) << out;
  EXPECT_NE(out.find("not an mcil shard"), std::string::npos) << out;

  // render frames as PNG
  ASSERT_EQ(run(kMcil + " render " + d / "play/play-a001-00000.shard" +
                    " --from 3 --to 9 --every 2 --image-size 48 --out " + d / "frames",
                &out),
            0)
      << out;
  const auto frames = files_in(d / "frames", false);
  EXPECT_TRUE(frames.count("frame_00000.png") && frames.count("frame_00002.png") && !frames.count("frame_00003.png"))
      << out;
  const std::string png = read_file(d / "frames/frame_00000.png");
  ASSERT_GT(png.size(), 24u);
  EXPECT_EQ(png.substr(1, 3), "PNG");
  EXPECT_EQ(png[19], 48);  // IHDR width (big-endian u32 at byte 16)
  EXPECT_NE(run(kMcil + " render " + victim + " --out " + d / "frames2", &out), 0);
  EXPECT_NE(out.find("checksum"), std::string::npos) << out;
}

TEST(CollectCli, KilledCollectLeavesWholeShardsAndRestartCompletesWithoutDuplicates) {
  TempDir d;
  std::string out;
  // the reference: the same collection, never interrupted.
  ASSERT_EQ(run(kMcil + " collect --out " + d / "ref" + kPlayArgs, &out), 0) << out;
  const auto ref = files_in(d / "ref", false);
  ASSERT_EQ(ref.size(), 8u) << out;
  {
    // stored pixels are the frames of their states: re-rendering by pose (as mcil render does)
    // gives the same image up to edge pixels (float round trip of the poses).
    auto s = replay::Shard::open(d / "ref/play-a001-00002.shard", replay::Verify::kFull);
    ASSERT_EQ(s->image_size(), 32);
    proto::SimConfig sc = s->header().sim();
    sim::Env env(sim::Scene::load(sc), sc);
    const auto& e = s->episode(0);
    std::vector<uint32_t> lights(size_t(e.frames()));
    collect::track_lights(s->states(e.frame_begin()), e.frames(), e.lights(), lights.data());
    for (int t = 0; t < e.frames(); t += 17) {
      env.pose(s->states(e.frame_begin() + t));
      env.set_lights(lights[size_t(t)]);
      const uint8_t* a = env.pixels();
      const uint8_t* b = s->pixels(e.frame_begin() + t);
      int differ = 0;
      for (int i = 0; i < 32 * 32 * 3; ++i) differ += a[i] != b[i];
      EXPECT_LT(differ, 32 * 32 * 3 / 50) << "frame " << t << ": stored pixels do not show the stored state";
    }
  }

  // start the collector as a child, SIGKILL it once the first shard is whole.
  const std::string dir = d / "run";
  const pid_t pid = ::fork();
  ASSERT_GE(pid, 0);
  if (pid == 0) {
    const std::string log = d / "run.log";
    std::freopen(log.c_str(), "w", stderr);
    const std::string args = "collect --out " + dir + kPlayArgs;
    ::execl("/bin/sh", "sh", "-c", ("exec " + kMcil + " " + args).c_str(), static_cast<char*>(nullptr));
    ::_exit(127);
  }
  bool saw_shard = false;
  for (int i = 0; i < 6000 && !saw_shard; ++i) {
    std::this_thread::sleep_for(std::chrono::milliseconds(5));
    if (fs::is_directory(dir)) saw_shard = !files_in(dir, true).empty();
  }
  ::kill(pid, SIGKILL);
  int st = 0;
  ::waitpid(pid, &st, 0);
  ASSERT_TRUE(saw_shard) << "collector wrote no shard in 30 s";
  ASSERT_TRUE(WIFSIGNALED(st)) << "collector finished before it could be killed: make the workload larger";
  // the actors die with their collector (PR_SET_PDEATHSIG); give the kernel a moment.
  std::this_thread::sleep_for(std::chrono::milliseconds(300));
  const auto after_kill = files_in(dir, false);
  const auto whole = files_in(dir, true);
  EXPECT_LT(whole.size(), ref.size()) << "everything finished before the kill";
  EXPECT_TRUE(after_kill.count(replay::kPartialCollectionFile)) << "the directory should say it is incomplete";
  for (const auto& n : after_kill) {
    if (!replay::is_shard_name(n)) {
      EXPECT_TRUE(is_temp_file(n) || n == replay::kPartialCollectionFile) << "unexpected file " << n;
      continue;
    }
    EXPECT_NO_THROW(replay::Shard::open(dir + "/" + n, replay::Verify::kFull)) << n << " is not whole";
  }
  std::this_thread::sleep_for(std::chrono::milliseconds(300));
  EXPECT_EQ(files_in(dir, true), whole) << "an actor kept writing after its collector died";
  // the stopped collection is not taken as the play set: annotating it (as the learner and the
  // loaders would read it) is refused, naming the directory and what to do.
  EXPECT_NE(run(kMcil + " annotate --play " + dir + " --out " + d / "ann.bin" + " --count 5", &out), 0) << out;
  EXPECT_NE(out.find("incomplete"), std::string::npos) << out;
  EXPECT_NE(out.find("rerun"), std::string::npos) << out;
  EXPECT_FALSE(fs::exists(d / "ann.bin"));
  EXPECT_THROW(replay::ShardSet::open_dir(dir), replay::ShardError);

  // the restart completes the plan; shards are the reference's, none twice, no temporaries.
  ASSERT_EQ(run(kMcil + " collect --out " + dir + kPlayArgs, &out), 0) << out;
  EXPECT_NE(out.find(std::to_string(whole.size()) + " already whole"), std::string::npos) << out;
  EXPECT_EQ(files_in(dir, false), ref) << "the incomplete mark is gone once every shard is whole";
  EXPECT_EQ(replay::ShardSet::open_dir(dir).num_shards(), ref.size());
  for (const auto& n : ref) {
    auto a = replay::Shard::open(d / "ref/" + n, replay::Verify::kFull);
    auto b = replay::Shard::open(dir + "/" + n, replay::Verify::kFull);
    EXPECT_EQ(a->frames(), b->frames()) << n;
    EXPECT_EQ(a->header().states().crc32(), b->header().states().crc32()) << n << ": restart is not deterministic";
    EXPECT_EQ(a->header().actions().crc32(), b->header().actions().crc32()) << n;
    EXPECT_EQ(a->num_episodes(), b->num_episodes()) << n;
  }
}

// collect.noise_pos / noise_rot: the executed command is perturbed, the recorded one is the play
// agent's own. Same seed with and without noise: the first frame is the same; then the gripper
// ends up much further from the command recorded the step before (it followed another one).
TEST(CollectCli, CommandNoisePerturbsTheExecutedCommandNotTheRecordedOne) {
  TempDir d;
  std::string out;
  const std::string args = " --hours 0.002 --actors 1 --seed 9";
  ASSERT_EQ(run(kMcil + " collect --out " + d / "clean" + args + " --set collect.noise_pos=0 --set collect.noise_rot=0",
                &out),
            0)
      << out;
  ASSERT_EQ(
      run(kMcil + " collect --out " + d / "noisy" + args + " --set collect.noise_pos=0.02 --set collect.noise_rot=0.1",
          &out),
      0)
      << out;
  auto tracking = [](const std::string& dir, std::vector<float>* first) {
    replay::ShardSet set = replay::ShardSet::open_dir(dir, {replay::Verify::kFull, false});
    const int n = set.episode(0).frames;
    const auto sp = set.frames(0, 0, n);
    first->assign(sp.states, sp.states + 19);
    first->insert(first->end(), sp.actions, sp.actions + 8);
    double err = 0;
    for (int t = 0; t + 1 < n; ++t)
      for (int k = 0; k < 3; ++k) err += std::abs(sp.states[(t + 1) * 19 + k] - sp.actions[t * 8 + k]);
    return err / (n - 1);
  };
  std::vector<float> f_clean, f_noisy;
  const double e_clean = tracking(d / "clean", &f_clean), e_noisy = tracking(d / "noisy", &f_noisy);
  EXPECT_EQ(f_clean, f_noisy) << "the first state and the agent's first command do not depend on the noise";
  EXPECT_GT(e_noisy, e_clean + 0.01) << "mean |pos_{t+1} - recorded command_t| summed over x, y, z (m): clean "
                                     << e_clean << ", noisy " << e_noisy;
  // another noise into the same directory is refused (it is part of the collection plan)
  EXPECT_NE(run(kMcil + " collect --out " + d / "noisy" + args + " --set collect.noise_pos=0.01", &out), 0);
  EXPECT_NE(out.find("noise_pos"), std::string::npos) << out;
  EXPECT_NE(run(kMcil + " collect --out " + d / "x" + args + " --set collect.noise_corr=1", &out), 0);
  EXPECT_NE(out.find("collect.noise_corr"), std::string::npos) << out;
}

// demonstrations get the play's command noise the same way (recorded clean, executed perturbed),
// still succeed, and a demo directory of another noise is refused.
TEST(CollectCli, DemosAreExecutedWithTheCommandNoiseAndRecordedClean) {
  TempDir d;
  std::string out;
  const std::string args = " --mode demos --demos-per-task 1 --actors 1 --seed 4";
  ASSERT_EQ(run(kMcil + " collect --out " + d / "clean" + args + " --set collect.noise_pos=0 --set collect.noise_rot=0",
                &out),
            0)
      << out;
  ASSERT_EQ(
      run(kMcil + " collect --out " + d / "noisy" + args + " --set collect.noise_pos=0.02 --set collect.noise_rot=0.1",
          &out),
      0)
      << out;
  // mean |pos_{t+1} - recorded command_t| over x, y, z of every demo, and each demo's success;
  // `first`: the first state and recorded command of each demo that succeeded at its first attempt
  auto tracking = [](const std::string& dir, std::map<std::string, std::vector<float>>* first) {
    replay::ShardSet set = replay::ShardSet::open_dir(dir, {replay::Verify::kFull, false});
    double err = 0;
    int64_t n = 0;
    for (size_t e = 0; e < set.num_episodes(); ++e) {
      EXPECT_TRUE(set.episode_meta(e).success()) << dir << " demo " << e;
      const int T = set.episode(e).frames;
      const auto sp = set.frames(e, 0, T);
      if (set.episode_meta(e).attempts() == 1) {
        std::vector<float>& f = (*first)[set.episode_meta(e).task()];
        f.assign(sp.states, sp.states + 19);
        f.insert(f.end(), sp.actions, sp.actions + 8);
      }
      for (int t = 0; t + 1 < T; ++t, ++n)
        for (int k = 0; k < 3; ++k) err += std::abs(sp.states[(t + 1) * 19 + k] - sp.actions[t * 8 + k]);
    }
    EXPECT_EQ(set.num_episodes(), 18u) << dir;
    return err / double(std::max<int64_t>(1, n));
  };
  std::map<std::string, std::vector<float>> f_clean, f_noisy;
  const double e_clean = tracking(d / "clean", &f_clean), e_noisy = tracking(d / "noisy", &f_noisy);
  EXPECT_GT(e_noisy, e_clean + 0.01) << "clean " << e_clean << ", noisy " << e_noisy;
  // the start and the skill's first command do not depend on the noise (it only moves what runs)
  int compared = 0;
  for (const auto& [task, f] : f_clean)
    if (f_noisy.count(task)) {
      EXPECT_EQ(f, f_noisy[task]) << task;
      ++compared;
    }
  EXPECT_GE(compared, 9) << "demos that succeeded at their first attempt in both directories";
  EXPECT_NE(run(kMcil + " collect --out " + d / "noisy" + args + " --set collect.noise_pos=0.01", &out), 0);
  EXPECT_NE(out.find("noise_pos"), std::string::npos) << out;
  // demonstrations collected clean (as before session 14) are refused with the way on
  EXPECT_NE(run(kMcil + " collect --out " + d / "clean" + args + " --set collect.noise_pos=0.02", &out), 0);
  EXPECT_NE(out.find("collect them again into another replay.demo_dir"), std::string::npos) << out;
}

TEST(CollectCli, DemosOfEveryTask) {
  TempDir d;
  std::string out;
  ASSERT_EQ(run(kMcil + " collect --mode demos --demos-per-task 1 --actors 2 --seed 3 --out " + d / "demos", &out), 0)
      << out;
  replay::ShardSet set = replay::ShardSet::open_dir(d / "demos");
  ASSERT_EQ(set.num_shards(), 18u) << out;
  std::set<std::string> tasks;
  for (size_t i = 0; i < set.num_shards(); ++i) {
    const auto& s = set.shard(i);
    ASSERT_EQ(s.num_episodes(), 1) << set.shard_name(i);
    const auto& e = s.episode(0);
    EXPECT_EQ(e.mode(), "demo");
    EXPECT_TRUE(e.success());
    EXPECT_EQ(set.shard_name(i), "demo-" + e.task() + "-000.shard");
    tasks.insert(e.task());
  }
  EXPECT_EQ(tasks.size(), 18u);
  ASSERT_EQ(run(kMcil + " inspect --episodes " + d / "demos", &out), 0) << out;
  EXPECT_NE(out.find("demonstrated tasks: open_drawer"), std::string::npos) << out;
  // play into the demonstrations' directory: their shards are not part of that plan, refused.
  EXPECT_NE(run(kMcil + " collect --hours 0.002 --actors 1 --out " + d / "demos", &out), 0);
  EXPECT_NE(out.find("not part of this collection"), std::string::npos) << out;
  EXPECT_EQ(replay::ShardSet::open_dir(d / "demos").num_shards(), 18u) << "nothing written, nothing removed";
}

TEST(CollectCli, BadFlagsAreNamed) {
  std::string out;
  EXPECT_NE(run(kMcil + " collect --mode dance --out /tmp/never", &out), 0);
  EXPECT_NE(out.find("collect.mode"), std::string::npos) << out;
  EXPECT_NE(run(kMcil + " inspect", &out), 0);
  EXPECT_NE(run(kMcil + " inspect /nonexistent/x.shard", &out), 0);
  EXPECT_NE(out.find("/nonexistent/x.shard"), std::string::npos) << out;
}

}  // namespace
}  // namespace mcil
