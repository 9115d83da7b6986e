#include "replay/annotations.h"

#include <gtest/gtest.h>
#include <unistd.h>

#include <algorithm>
#include <filesystem>
#include <set>

#include "common/atomic_file.h"
#include "tests/common/temp_dir.h"

namespace mcil::replay {
namespace {

namespace fs = std::filesystem;

struct TempDir : mcil::testing::TempDir {
  TempDir() : mcil::testing::TempDir("mcil_anno_test") {}
};

void write_play_shard(const std::string& path, std::vector<int> lengths, float bias) {
  ShardWriter w(path, 0);
  float s[kShardStateDim], a[kShardActionDim] = {};
  for (int T : lengths) {
    for (int t = 0; t < T; ++t) {
      for (int i = 0; i < kShardStateDim; ++i) s[i] = bias + t;
      w.add_frame(s, a, nullptr);
    }
    w.end_episode({});
  }
  w.finish({});
}

proto::AnnotationSet make_set(const ShardSet& shards) {
  proto::AnnotationSet set;
  set.set_annotator("test");
  set.set_seed(5);
  set.set_window_min(16);
  set.set_window_max(32);
  for (size_t i = 0; i < shards.num_shards(); ++i) {
    auto* r = set.add_shards();
    r->set_name(shards.shard_name(i));
    r->set_states_crc32(shards.shard(i).header().states().crc32());
    r->set_frames(shards.shard(i).frames());
  }
  const char* texts[] = {"open the drawer", "push the red button then grab the block", "ñandú ✓ do nothing"};
  for (int k = 0; k < 3; ++k) {
    auto* a = set.add_annotations();
    a->set_shard(k % 2);
    a->set_episode(0);
    a->set_start(k * 10);
    a->set_length(16 + k);
    a->set_instruction(texts[k]);
    a->set_label(k == 0 ? "open_drawer" : "none");
  }
  return set;
}

std::string error_of(const std::string& path) {
  try {
    read_annotations(path);
  } catch (const AnnotationError& e) {
    return e.what();
  }
  return "";
}

TEST(Annotations, RoundTripAndResolve) {
  TempDir d;
  write_play_shard(d / "p0.shard", {100}, 0);
  write_play_shard(d / "p1.shard", {80, 60}, 1000);
  ShardSet shards = ShardSet::open_dir(d.p.string());
  const std::string path = d / "lang/annotations.bin";
  write_annotations(path, make_set(shards));
  const proto::AnnotationSet got = read_annotations(path);
  EXPECT_EQ(got.version(), kAnnotationVersion);
  ASSERT_EQ(got.annotations_size(), 3);
  EXPECT_EQ(got.annotations(1).instruction(), "push the red button then grab the block");
  EXPECT_EQ(got.annotations(2).instruction(), "ñandú ✓ do nothing");
  EXPECT_EQ(got.annotations(0).label(), "open_drawer");
  const Window w = resolve_annotation(got, 1, shards);
  EXPECT_EQ(w.episode, 1);  // p1.shard episode 0 is the set's episode 1
  EXPECT_EQ(w.start, 10);
  EXPECT_EQ(w.length, 17);
  EXPECT_EQ(shards.frames(w.episode, w.start, w.length).states[0], 1010.f);
}

TEST(Annotations, DamagedForeignAndWrongVersionFilesAreRejected) {
  TempDir d;
  write_play_shard(d / "p0.shard", {100}, 0);
  write_play_shard(d / "p1.shard", {100}, 0);
  ShardSet shards = ShardSet::open_dir(d.p.string());
  const std::string path = d / "a.bin";
  write_annotations(path, make_set(shards));
  const std::string good = read_file(path);

  std::string b = good;
  b[b.size() - 5] ^= 0x20;
  write_file_atomic(path, b);
  EXPECT_NE(error_of(path).find("checksum"), std::string::npos) << error_of(path);
  EXPECT_NE(error_of(path).find(path), std::string::npos);

  write_file_atomic(path, good.substr(0, good.size() - 3));
  EXPECT_NE(error_of(path).find("truncated"), std::string::npos) << error_of(path);

  b = good;
  b[8] = 9;
  write_file_atomic(path, b);
  EXPECT_NE(error_of(path).find("version 9"), std::string::npos) << error_of(path);

  write_file_atomic(path, "MCILSHRD and then something else entirely");
  EXPECT_NE(error_of(path).find("not an mcil annotation file"), std::string::npos) << error_of(path);
  EXPECT_NE(error_of(d / "missing.bin"), "");
}

TEST(Annotations, ChangedOrMissingShardIsRefusedOnResolve) {
  TempDir d;
  write_play_shard(d / "p0.shard", {100}, 0);
  write_play_shard(d / "p1.shard", {100}, 0);
  proto::AnnotationSet set;
  {
    ShardSet shards = ShardSet::open_dir(d.p.string());
    set = make_set(shards);
  }
  write_play_shard(d / "p1.shard", {100}, 5);  // same name, other contents
  ShardSet changed = ShardSet::open_dir(d.p.string());
  EXPECT_NO_THROW(resolve_annotation(set, 0, changed));
  EXPECT_THROW(resolve_annotation(set, 1, changed), AnnotationError);
  set.mutable_annotations(0)->set_start(90);  // 90 + 16 > 100
  EXPECT_THROW(resolve_annotation(set, 0, changed), AnnotationError);
  set.mutable_shards(0)->set_name("gone.shard");
  EXPECT_THROW(resolve_annotation(set, 2, changed), AnnotationError);
}

// train.max_annotations (paper Fig. 15): a fixed subset of exactly N distinct annotations, in file
// order; every count's subset inside every larger count's; 0 or a count past the file keeps all.
TEST(Annotations, KeptAnnotationsAreNestedSubsetsOfExactlyTheCap) {
  const int n = 1000;
  std::vector<int> smaller;
  for (int64_t cap : {1, 10, 250, 999}) {
    const std::vector<int> kept = kept_annotations(n, cap, 0);
    ASSERT_EQ(kept.size(), size_t(cap));
    EXPECT_TRUE(std::is_sorted(kept.begin(), kept.end()));
    EXPECT_EQ(std::set<int>(kept.begin(), kept.end()).size(), size_t(cap)) << "distinct";
    EXPECT_TRUE(std::all_of(kept.begin(), kept.end(), [&](int i) { return i >= 0 && i < n; }));
    EXPECT_TRUE(std::includes(kept.begin(), kept.end(), smaller.begin(), smaller.end())) << "cap " << cap;
    EXPECT_EQ(kept, kept_annotations(n, cap, 0)) << "a function of (n, cap, seed)";
    smaller = kept;
  }
  EXPECT_NE(kept_annotations(n, 250, 0), kept_annotations(n, 250, 1)) << "the seed picks the subset";
  std::vector<int> all(n);
  for (int i = 0; i < n; ++i) all[size_t(i)] = i;
  EXPECT_EQ(kept_annotations(n, 0, 3), all);
  EXPECT_EQ(kept_annotations(n, n, 3), all);
  EXPECT_EQ(kept_annotations(n, 5 * n, 3), all);
  EXPECT_THROW(kept_annotations(n, -1, 0), std::invalid_argument);
  // a subset is a sample of the whole file, not of its start
  const std::vector<int> kept = kept_annotations(n, 100, 0);
  EXPECT_GT(kept.back(), n / 2);
  EXPECT_LT(kept.front(), n / 2);
}

}  // namespace
}  // namespace mcil::replay
