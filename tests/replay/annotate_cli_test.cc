// `mcil annotate` end to end: collect a little play, annotate it, read the file back.
#include <gtest/gtest.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cstdio>
#include <filesystem>
#include <set>
#include <tuple>

#include "common/atomic_file.h"
#include "lang/annotator.h"
#include "proto/config.h"
#include "replay/annotations.h"

namespace mcil::replay {
namespace {

namespace fs = std::filesystem;
const std::string kMcil = MCIL_BINARY_DIR "/mcil";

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

class AnnotateCli : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    dir_ = new fs::path(fs::temp_directory_path() / ("mcil_annotate_cli_" + std::to_string(::getpid())));
    fs::remove_all(*dir_);
    std::string out;
    // 2 x 1800 frames of play
    ASSERT_EQ(
        run(kMcil + " collect --out " + play() + " --hours 0.0333334 --actors 2 --shard-steps 1800 --seed 4", &out), 0)
        << out;
  }
  static void TearDownTestSuite() {
    fs::remove_all(*dir_);
    delete dir_;
  }
  static std::string play() { return (*dir_ / "play").string(); }
  static std::string file(const std::string& n) { return (*dir_ / n).string(); }
  static fs::path* dir_;
};
fs::path* AnnotateCli::dir_ = nullptr;

TEST_F(AnnotateCli, WritesDistinctWindowsWithAgreeingLabels) {
  std::string out;
  ASSERT_EQ(run(kMcil + " annotate --play " + play() + " --out " + file("a.bin") + " --count 300 --seed 2", &out), 0)
      << out;
  const proto::AnnotationSet set = read_annotations(file("a.bin"));
  ASSERT_EQ(set.annotations_size(), 300);
  // windows in recorded frames: the cpu config's 16..32 policy steps x model.control_stride
  const proto::Config cfg = load_config("cpu");
  const int N = std::max(1, cfg.model().control_stride());
  const int wmin = cfg.train().window_min() * N, wmax = cfg.train().window_max() * N;
  EXPECT_EQ(set.window_min(), wmin);
  EXPECT_EQ(set.window_max(), wmax);
  ShardSet shards = ShardSet::open_dir(play());
  // windows of wmin..wmax inside 1800-frame episodes: (1800 - w + 1) summed over w, per episode
  uint64_t expect_total = 0;
  for (size_t e = 0; e < shards.num_episodes(); ++e)
    for (int w = wmin; w <= wmax; ++w) expect_total += std::max(0, shards.episode(e).frames - w + 1);
  EXPECT_EQ(set.total_windows(), expect_total);
  std::set<std::tuple<int64_t, int, int>> seen;
  int agree = 0, tasks = 0;
  for (int i = 0; i < set.annotations_size(); ++i) {
    const Window w = resolve_annotation(set, i, shards);
    EXPECT_GE(w.length, wmin);
    EXPECT_LE(w.length, wmax);
    EXPECT_TRUE(seen.insert({w.episode, w.start, w.length}).second) << "window annotated twice";
    const auto& a = set.annotations(i);
    EXPECT_FALSE(a.instruction().empty());
    // the label is what the annotator says for this window's states
    const FrameSpan sp = shards.frames(size_t(w.episode), w.start, w.length);
    // the file holds the annotator's output for exactly this window (per-window seed, README)
    const uint64_t wseed = derive_seed({2, uint64_t(w.episode), uint64_t(w.start), uint64_t(w.length)});
    const lang::Annotation again = lang::annotate(sp.states, w.length, wseed);
    EXPECT_EQ(again.text, a.instruction());
    EXPECT_EQ(again.label, a.label());
    agree += lang::label_agrees(again, sp.states, w.length);
    tasks += sim::task_from_name(a.label()).has_value();
  }
  EXPECT_GE(agree, 297) << "labels should agree with the oracles";
  EXPECT_NE(out.find("annotated 300 of"), std::string::npos) << out;

  // deterministic in the seed
  ASSERT_EQ(run(kMcil + " annotate --play " + play() + " --out " + file("b.bin") + " --count 300 --seed 2", &out), 0)
      << out;
  EXPECT_EQ(read_file(file("a.bin")), read_file(file("b.bin")));
  ASSERT_EQ(run(kMcil + " annotate --play " + play() + " --out " + file("c.bin") + " --count 300 --seed 3", &out), 0)
      << out;
  EXPECT_NE(read_file(file("a.bin")), read_file(file("c.bin")));
}

TEST_F(AnnotateCli, DefaultShareAndBadRequests) {
  std::string out;
  ASSERT_EQ(run(kMcil + " annotate --play " + play() + " --out " + file("s.bin") + " --share 0.002", &out), 0) << out;
  const proto::AnnotationSet set = read_annotations(file("s.bin"));
  EXPECT_EQ(uint64_t(set.annotations_size()), uint64_t(std::llround(0.002 * double(set.total_windows()))));
  EXPECT_NE(run(kMcil + " annotate --play " + play() + " --out " + file("x.bin") + " --count 100000000", &out), 0);
  EXPECT_NE(out.find("windows"), std::string::npos) << out;
  EXPECT_NE(run(kMcil + " annotate --play " + file("nowhere") + " --out " + file("x.bin"), &out), 0);
  EXPECT_NE(out.find("nowhere"), std::string::npos) << out;
  EXPECT_NE(run(kMcil + " annotate --play " + play() + " --out " + file("x.bin") + " --phrases klingon", &out), 0);
  EXPECT_FALSE(fs::exists(file("x.bin")));
}

}  // namespace
}  // namespace mcil::replay
