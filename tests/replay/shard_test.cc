#include "replay/shard.h"

#include <gtest/gtest.h>
#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <limits>

#include "common/atomic_file.h"
#include "tests/common/temp_dir.h"

namespace mcil::replay {
namespace {

namespace fs = std::filesystem;

struct TempDir : mcil::testing::TempDir {
  TempDir() : mcil::testing::TempDir("mcil_shard_test") {}
};

// synthetic frame contents that differ per frame and per dimension.
float state_value(int64_t f, int i) { return float(f) * 0.5f + float(i) * 0.01f; }
float action_value(int64_t f, int i) { return -float(f) - float(i) * 0.1f; }
uint8_t pixel_value(int64_t f, size_t i) { return static_cast<uint8_t>((f * 31 + i * 7) & 0xff); }

// writes episodes of the given lengths; frame numbers run across the shard.
void write_shard(const std::string& path, const std::vector<int>& lengths, int image_size) {
  ShardWriter w(path, image_size);
  std::vector<float> s(kShardStateDim), a(kShardActionDim);
  std::vector<uint8_t> px(size_t(image_size) * image_size * 3);
  int64_t f = 0;
  for (size_t e = 0; e < lengths.size(); ++e) {
    for (int t = 0; t < lengths[e]; ++t, ++f) {
      for (int i = 0; i < kShardStateDim; ++i) s[i] = state_value(f, i);
      for (int i = 0; i < kShardActionDim; ++i) a[i] = action_value(f, i);
      for (size_t i = 0; i < px.size(); ++i) px[i] = pixel_value(f, i);
      w.add_frame(s.data(), a.data(), image_size ? px.data() : nullptr);
    }
    proto::Episode m;
    m.set_seed(100 + e);
    m.set_actor(3);
    m.set_mode(e % 2 ? "demo" : "play");
    m.set_task(e % 2 ? "open_drawer" : "");
    auto* ev = m.add_events();
    ev->set_frame(5);
    ev->set_start_frame(1);
    ev->set_task("push_red");
    w.end_episode(m);
  }
  proto::ShardHeader h;
  h.set_producer("shard_test");
  h.set_shard_index(7);
  h.mutable_sim()->set_image_size(image_size ? image_size : 64);
  w.finish(h);
}

std::string error_of(const std::string& path, Verify v = Verify::kStateAction) {
  try {
    Shard::open(path, v);
  } catch (const ShardError& e) {
    return e.what();
  }
  return "";
}

void flip_byte(const std::string& path, uint64_t offset) {
  std::fstream f(path, std::ios::in | std::ios::out | std::ios::binary);
  f.seekg(static_cast<std::streamoff>(offset));
  char c;
  f.get(c);
  f.seekp(static_cast<std::streamoff>(offset));
  f.put(static_cast<char>(c ^ 0x5a));
}

TEST(Shard, RoundTripStatesActionsPixelsAndMetadata) {
  TempDir d;
  const std::string p = d / "a.shard";
  write_shard(p, {40, 25, 3}, 16);
  auto s = Shard::open(p, Verify::kFull);
  EXPECT_EQ(s->frames(), 68);
  ASSERT_EQ(s->num_episodes(), 3);
  EXPECT_EQ(s->episode(1).frame_begin(), 40);
  EXPECT_EQ(s->episode(1).frames(), 25);
  EXPECT_EQ(s->episode(1).seed(), 101u);
  EXPECT_EQ(s->episode(1).mode(), "demo");
  EXPECT_EQ(s->episode(1).task(), "open_drawer");
  ASSERT_EQ(s->episode(2).events_size(), 1);
  EXPECT_EQ(s->episode(2).events(0).task(), "push_red");
  EXPECT_EQ(s->header().producer(), "shard_test");
  EXPECT_EQ(s->header().shard_index(), 7);
  EXPECT_EQ(s->image_size(), 16);
  for (int64_t f : {0, 39, 40, 67}) {
    for (int i = 0; i < kShardStateDim; ++i) EXPECT_EQ(s->states(f)[i], state_value(f, i));
    for (int i = 0; i < kShardActionDim; ++i) EXPECT_EQ(s->actions(f)[i], action_value(f, i));
    for (size_t i = 0; i < 16 * 16 * 3; i += 37) EXPECT_EQ(s->pixels(f)[i], pixel_value(f, i));
  }
  // arrays are aligned for vector loads
  EXPECT_EQ(reinterpret_cast<uintptr_t>(s->states(0)) % 64, 0u);
  EXPECT_EQ(reinterpret_cast<uintptr_t>(s->actions(0)) % 64, 0u);
}

TEST(Shard, StateOnlyShardHasNoPixels) {
  TempDir d;
  write_shard(d / "s.shard", {10}, 0);
  auto s = Shard::open(d / "s.shard", Verify::kFull);
  EXPECT_FALSE(s->has_pixels());
  EXPECT_EQ(s->pixels(0), nullptr);
  EXPECT_EQ(s->states(9)[18], state_value(9, 18));
}

TEST(Shard, WriterMisuseIsAnError) {
  TempDir d;
  ShardWriter w(d / "m.shard", 8);
  float s[kShardStateDim] = {}, a[kShardActionDim] = {};
  EXPECT_THROW(w.add_frame(s, a, nullptr), IoError);  // pixel shard needs pixels
  EXPECT_THROW(w.end_episode({}), IoError);           // empty episode
  EXPECT_THROW(w.finish({}), IoError);                // no episodes
}

TEST(Shard, UnfinishedWriterLeavesNothing) {
  TempDir d;
  {
    ShardWriter w(d / "u.shard", 0);
    float s[kShardStateDim] = {}, a[kShardActionDim] = {};
    w.add_frame(s, a, nullptr);
  }
  EXPECT_TRUE(fs::is_empty(d.p));
}

TEST(Shard, FlippedBytesAreDetected) {
  TempDir d;
  const std::string p = d / "f.shard";
  write_shard(p, {30}, 8);
  auto good = Shard::open(p, Verify::kFull);
  const auto h = good->header();
  good.reset();
  const std::string backup = read_file(p);
  auto restore = [&] { write_file_atomic(p, backup); };

  flip_byte(p, h.states().offset() + 13);
  EXPECT_NE(error_of(p).find("states checksum"), std::string::npos) << error_of(p);
  EXPECT_NE(error_of(p).find(p), std::string::npos);
  // the header-only check is structural and does not read states
  EXPECT_EQ(error_of(p, Verify::kHeader), "");
  restore();

  flip_byte(p, h.actions().offset() + h.actions().bytes() - 1);
  EXPECT_NE(error_of(p).find("actions checksum"), std::string::npos) << error_of(p);
  restore();

  flip_byte(p, h.pixels().offset() + 100);
  EXPECT_EQ(error_of(p, Verify::kStateAction), "");  // pixels are checked only on request
  EXPECT_NE(error_of(p, Verify::kFull).find("pixels checksum"), std::string::npos) << error_of(p, Verify::kFull);
  restore();

  const uint64_t size = fs::file_size(p);
  flip_byte(p, size - 40);  // inside the header protobuf
  EXPECT_NE(error_of(p, Verify::kHeader).find("header checksum"), std::string::npos) << error_of(p, Verify::kHeader);
  restore();

  flip_byte(p, size - 30);  // inside the footer's header offset
  EXPECT_NE(error_of(p, Verify::kHeader), "");
  restore();
  EXPECT_EQ(error_of(p, Verify::kFull), "");
}

TEST(Shard, TruncatedShardsAreRejected) {
  TempDir d;
  const std::string p = d / "t.shard";
  write_shard(p, {20}, 8);
  const std::string full = read_file(p);
  for (size_t keep : {size_t(0), size_t(10), size_t(95), full.size() / 2, full.size() - 1}) {
    write_file_atomic(p, full.substr(0, keep));
    const std::string e = error_of(p, Verify::kHeader);
    EXPECT_NE(e, "") << "kept " << keep;
    EXPECT_NE(e.find(p), std::string::npos) << e;
  }
  write_file_atomic(p, full.substr(0, full.size() - 1));
  EXPECT_NE(error_of(p).find("truncated"), std::string::npos) << error_of(p);
}

TEST(Shard, ForeignAndWrongVersionFilesAreRejected) {
  TempDir d;
  const std::string foreign = d / "foreign.shard";
  write_file_atomic(foreign, std::string(4096, 'x'));
  EXPECT_NE(error_of(foreign).find("not an mcil shard"), std::string::npos) << error_of(foreign);

  const std::string p = d / "v.shard";
  write_shard(p, {10}, 0);
  std::string b = read_file(p);
  b[8] = 2;  // preamble version field
  write_file_atomic(p, b);
  EXPECT_NE(error_of(p).find("version 2"), std::string::npos) << error_of(p);

  EXPECT_NE(error_of(d / "missing.shard").find("cannot open"), std::string::npos);
  EXPECT_NE(error_of(d.p.string()).find("not a regular file"), std::string::npos);
}

// a state-only shard of 10 zero frames but for `value` at frame 7, dimension `dim` of the
// states (or the actions).
void write_with_value(const std::string& path, bool in_states, int dim, float value) {
  ShardWriter w(path, 0);
  for (int f = 0; f < 10; ++f) {
    float s[kShardStateDim] = {}, a[kShardActionDim] = {};
    if (f == 7 && in_states) s[dim] = value;
    if (f == 7 && !in_states) a[dim] = value;
    w.add_frame(s, a, nullptr);
  }
  w.end_episode({});
  w.finish({});
}

// NaN or infinity in a recording is found when the shard is opened with the default check,
// named with the file, the array and the frame, and not first by the normalization.
TEST(Shard, NonFiniteValuesAreFoundWhenOpened) {
  TempDir d;
  const std::string nan = d / "nan.shard", inf = d / "inf.shard";
  write_with_value(nan, true, 3, std::numeric_limits<float>::quiet_NaN());
  write_with_value(inf, false, 5, -std::numeric_limits<float>::infinity());
  std::string e = error_of(nan);
  EXPECT_NE(e.find(nan), std::string::npos) << e;
  EXPECT_NE(e.find("non-finite state"), std::string::npos) << e;
  EXPECT_NE(e.find("frame 7, dimension 3"), std::string::npos) << e;
  e = error_of(inf);
  EXPECT_NE(e.find(inf), std::string::npos) << e;
  EXPECT_NE(e.find("non-finite action"), std::string::npos) << e;
  EXPECT_NE(e.find("frame 7, dimension 5"), std::string::npos) << e;
  EXPECT_EQ(error_of(nan, Verify::kHeader), "");  // the structural check reads no values
  write_shard(d / "a.shard", {20}, 0);
  try {
    ShardSet::open_dir(d.p.string());
    FAIL() << "a set with a non-finite shard opened";
  } catch (const ShardError& x) {
    EXPECT_NE(std::string(x.what()).find("inf.shard"), std::string::npos) << x.what();
  }
}

TEST(ShardSet, OpensDirectoryInNameOrderAndSkipsTemporaries) {
  TempDir d;
  write_shard(d / "b.shard", {12, 8}, 0);
  write_shard(d / "a.shard", {20}, 0);
  write_file_atomic(d / "c.shard.tmp.123", "partial");
  write_file_atomic(d / "notes.txt", "hello");
  ShardSet set = ShardSet::open_dir(d.p.string());
  ASSERT_EQ(set.num_shards(), 2u);
  EXPECT_EQ(set.shard_name(0), "a.shard");
  EXPECT_EQ(set.find_shard("b.shard"), 1);
  EXPECT_EQ(set.find_shard("c.shard"), -1);
  ASSERT_EQ(set.num_episodes(), 3u);
  EXPECT_EQ(set.total_frames(), 40);
  EXPECT_EQ(set.episode(2).shard, 1);
  EXPECT_EQ(set.episode(2).index, 1);
  EXPECT_EQ(set.episode_index(1, 1), 2);
  EXPECT_EQ(set.episode_index(1, 2), -1);
  // episode 2 is b.shard's second episode: shard frames 12..19
  FrameSpan sp = set.frames(2, 3, 5);
  EXPECT_EQ(sp.count, 5);
  EXPECT_EQ(sp.states[0], state_value(15, 0));
  EXPECT_EQ(sp.states[4 * kShardStateDim + 2], state_value(19, 2));
  EXPECT_EQ(sp.actions[kShardActionDim], action_value(16, 0));
  EXPECT_EQ(sp.pixels, nullptr);
  EXPECT_THROW(set.frames(2, 4, 5), std::out_of_range);
  EXPECT_THROW(set.frames(3, 0, 1), std::out_of_range);
}

TEST(ShardSet, BadShardThrowsOrIsSkipped) {
  TempDir d;
  write_shard(d / "a.shard", {20}, 0);
  write_file_atomic(d / "b.shard", "garbage that is not a shard but long enough to have a preamble and footer .....");
  try {
    ShardSet::open_dir(d.p.string());
    FAIL() << "a bad shard must throw";
  } catch (const ShardError& e) {
    EXPECT_NE(std::string(e.what()).find("b.shard"), std::string::npos) << e.what();
  }
  ShardSet set = ShardSet::open_dir(d.p.string(), {Verify::kStateAction, true});
  EXPECT_EQ(set.num_shards(), 1u);
  ASSERT_EQ(set.skipped().size(), 1u);
  EXPECT_NE(set.skipped()[0].find("b.shard"), std::string::npos);
  EXPECT_THROW(ShardSet::open_dir((d.p / "nope").string()), ShardError);
}

}  // namespace
}  // namespace mcil::replay
