// the shard and annotation readers on fuzzed files: footer, preamble and header fields set to
// crafted values (headers and payloads re-checksummed, so the checks behind the checksum are
// reached too), random truncations and random bit flips. Every case either opens with
// consistent contents or throws the reader's error naming the file; none crashes.
#include "tests/common/fuzz.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <functional>
#include <random>
#include <string>
#include <vector>

#include "common/atomic_file.h"
#include "common/checksum.h"
#include "replay/annotations.h"
#include "replay/shard.h"
#include "tests/common/temp_dir.h"

namespace mcil::replay {
namespace {

using mcil::testing::crafted_values;
using mcil::testing::damaged;
using mcil::testing::with_field;
using mcil::testing::write_raw;

constexpr size_t kFooter = 32;        // replay/shard.cc: u64 header offset, u32 size, u32 crc, u32 version, ...
constexpr size_t kAnnoPreamble = 24;  // replay/annotations.cc: magic, u32 version, u32 crc, u64 size
constexpr int kImage = 4;
constexpr int kRandomCases = 3000;

struct TempDir : mcil::testing::TempDir {
  TempDir() : mcil::testing::TempDir("mcil_replay_fuzz") {}
};

// a small pixel shard of two episodes (5 and 7 frames); returns its bytes.
std::string write_good_shard(const std::string& path) {
  ShardWriter w(path, kImage);
  float s[kShardStateDim], a[kShardActionDim];
  std::vector<uint8_t> px(kImage * kImage * 3);
  for (int f = 0; f < 12; ++f) {
    for (int i = 0; i < kShardStateDim; ++i) s[i] = 0.1f * f + i;
    for (int i = 0; i < kShardActionDim; ++i) a[i] = -0.1f * f - i;
    std::fill(px.begin(), px.end(), uint8_t(f));
    w.add_frame(s, a, px.data());
    if (f == 4 || f == 11) w.end_episode({});
  }
  w.finish({});
  return read_file(path);
}

uint64_t header_offset(const std::string& shard) {
  uint64_t v;
  std::memcpy(&v, shard.data() + shard.size() - kFooter, 8);
  return v;
}

proto::ShardHeader header_of(const std::string& shard) {
  uint32_t n;
  std::memcpy(&n, shard.data() + shard.size() - kFooter + 8, 4);
  proto::ShardHeader h;
  EXPECT_TRUE(h.ParseFromArray(shard.data() + header_offset(shard), int(n)));
  return h;
}

// `good` with its header replaced by `h`, the footer's size and checksum made to match.
std::string with_header(const std::string& good, const proto::ShardHeader& h) {
  std::string hb;
  h.SerializeToString(&hb);
  std::string foot = good.substr(good.size() - kFooter);
  foot = with_field(foot, 8, 4, hb.size());
  foot = with_field(foot, 12, 4, crc32(hb));
  return good.substr(0, header_offset(good)) + hb + foot;
}

// what an opened shard holds whatever was done to its file: episodes that tile the frames, and
// values (the last frame's pixels too) that can all be read and are finite.
void expect_consistent(const Shard& s) {
  ASSERT_GT(s.frames(), 0);
  int64_t next = 0;
  for (int e = 0; e < s.num_episodes(); ++e) {
    ASSERT_EQ(s.episode(e).frame_begin(), next);
    next += s.episode(e).frames();
  }
  ASSERT_EQ(next, s.frames());
  int non_finite = 0;
  for (int64_t f = 0; f < s.frames(); ++f) {
    for (int i = 0; i < kShardStateDim; ++i) non_finite += !std::isfinite(s.states(f)[i]);
    for (int i = 0; i < kShardActionDim; ++i) non_finite += !std::isfinite(s.actions(f)[i]);
  }
  EXPECT_EQ(non_finite, 0);
  if (s.has_pixels()) {
    const uint8_t* last = s.pixels(s.frames() - 1);
    uint32_t sum = 0;
    for (int i = 0; i < s.image_size() * s.image_size() * 3; ++i) sum += last[i];
    volatile uint32_t sink = sum;  // the reads happen
    (void)sink;
  }
}

// writes `bytes` to `path` and opens it fully verified: true if it opened (and is consistent),
// false if it was refused with a ShardError naming the file. Anything else fails the test.
bool shard_opens(const std::string& path, const std::string& bytes) {
  write_raw(path, bytes);
  try {
    const auto s = Shard::open(path, Verify::kFull);
    expect_consistent(*s);
    return true;
  } catch (const ShardError& e) {
    EXPECT_NE(std::string(e.what()).find(path), std::string::npos) << e.what();
    return false;
  }
}

// the crafted footer of the issue: offset + size wraps around to the footer's position.
TEST(ShardFuzz, WrappingHeaderOffsetIsRefused) {
  TempDir d;
  const std::string p = d / "wrap.shard";
  const std::string good = write_good_shard(p);
  const uint64_t size = good.size();
  std::string b = with_field(good, size - kFooter, 8, uint64_t(0) - (uint64_t(1) << 30));  // 2^64 - 2^30
  b = with_field(b, size - kFooter + 8, 4, size - kFooter + (uint64_t(1) << 30));
  write_raw(p, b);
  try {
    Shard::open(p, Verify::kHeader);
    FAIL() << "a header offset that wraps around was accepted";
  } catch (const ShardError& e) {
    EXPECT_NE(std::string(e.what()).find(p), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("footer"), std::string::npos) << e.what();
  }
}

TEST(ShardFuzz, CraftedFooterAndPreambleFields) {
  TempDir d;
  const std::string p = d / "f.shard";
  const std::string good = write_good_shard(p);
  const uint64_t size = good.size(), foot = size - kFooter;
  const std::vector<uint64_t> values = crafted_values(size);
  int opened = 0, cases = 0;
  // each field alone: header offset, size, crc, footer version, footer padding, preamble version
  const std::vector<std::pair<size_t, size_t>> fields = {{foot, 8},      {foot + 8, 4},  {foot + 12, 4},
                                                         {foot + 16, 4}, {foot + 20, 4}, {8, 4}};
  for (auto [at, width] : fields)
    for (uint64_t v : values) {
      opened += shard_opens(p, with_field(good, at, width, v));
      ++cases;
    }
  // header offset and size together, with the size that makes offset + size land on the footer
  // (modulo 2^64: the sum wraps for offsets near 2^64)
  for (uint64_t off : values) {
    std::vector<uint64_t> sizes = values;
    sizes.push_back(foot - off);
    for (uint64_t n : sizes) {
      opened += shard_opens(p, with_field(with_field(good, foot, 8, off), foot + 8, 4, n));
      ++cases;
    }
  }
  EXPECT_GT(opened, 0) << "the unchanged values (and the unchecked padding) open";
  EXPECT_LT(opened, cases);
}

TEST(ShardFuzz, CraftedHeaderFieldsBehindAValidChecksum) {
  TempDir d;
  const std::string p = d / "h.shard";
  const std::string good = write_good_shard(p);
  const proto::ShardHeader h0 = header_of(good);
  ASSERT_EQ(h0.episodes_size(), 2);
  using Set = std::function<void(proto::ShardHeader&, uint64_t)>;
  const std::vector<Set> fields = {
      [](proto::ShardHeader& h, uint64_t v) { h.set_version(uint32_t(v)); },
      [](proto::ShardHeader& h, uint64_t v) { h.set_frames(int64_t(v)); },
      [](proto::ShardHeader& h, uint64_t v) { h.set_state_dim(int32_t(v)); },
      [](proto::ShardHeader& h, uint64_t v) { h.set_image_size(int32_t(v)); },
      [](proto::ShardHeader& h, uint64_t v) { h.mutable_states()->set_offset(v); },
      [](proto::ShardHeader& h, uint64_t v) { h.mutable_states()->set_bytes(v); },
      [](proto::ShardHeader& h, uint64_t v) { h.mutable_actions()->set_offset(v); },
      [](proto::ShardHeader& h, uint64_t v) { h.mutable_actions()->set_bytes(v); },
      [](proto::ShardHeader& h, uint64_t v) { h.mutable_pixels()->set_offset(v); },
      [](proto::ShardHeader& h, uint64_t v) { h.mutable_pixels()->set_bytes(v); },
      [](proto::ShardHeader& h, uint64_t v) { h.mutable_episodes(0)->set_frame_begin(int64_t(v)); },
      [](proto::ShardHeader& h, uint64_t v) { h.mutable_episodes(0)->set_frames(int32_t(v)); },
      [](proto::ShardHeader& h, uint64_t v) { h.mutable_episodes(1)->set_frames(int32_t(v)); },
      [](proto::ShardHeader& h, uint64_t v) {  // every array sized for v frames, as the products wrap
        h.set_frames(int64_t(v));
        h.mutable_states()->set_bytes(v * kShardStateDim * sizeof(float));
        h.mutable_actions()->set_bytes(v * kShardActionDim * sizeof(float));
        h.mutable_pixels()->set_bytes(v * kImage * kImage * 3);
      },
  };
  int opened = 0, cases = 0;
  for (const Set& set : fields)
    for (uint64_t v : crafted_values(good.size())) {
      proto::ShardHeader h = h0;
      set(h, v);
      opened += shard_opens(p, with_header(good, h));
      ++cases;
    }
  EXPECT_GT(opened, 0);      // values that change nothing (or only unchecked fields) open
  EXPECT_LT(opened, cases);  // and the crafted ones are refused
}

TEST(ShardFuzz, RandomTruncationsAndBitFlips) {
  TempDir d;
  const std::string p = d / "r.shard";
  const std::string good = write_good_shard(p);
  ASSERT_TRUE(shard_opens(p, good));
  std::mt19937_64 rng(17);
  int opened = 0;
  for (int k = 0; k < kRandomCases; ++k) {
    // half anywhere, half in the header and footer where the structure is
    const std::string b = k % 2 ? damaged(good, rng) : damaged(good, rng, header_offset(good));
    opened += shard_opens(p, b);
  }
  EXPECT_LT(opened, kRandomCases);
}

// ---------------------------------------------------------------------------------------------
// annotations

// four annotations into the episodes of `shards` (5 and 7 frames).
proto::AnnotationSet annotation_set(const ShardSet& shards) {
  proto::AnnotationSet set;
  auto* r = set.add_shards();
  r->set_name(shards.shard_name(0));
  r->set_states_crc32(shards.shard(0).header().states().crc32());
  r->set_frames(shards.shard(0).frames());
  for (int k = 0; k < 4; ++k) {
    auto* a = set.add_annotations();
    a->set_shard(0);
    a->set_episode(k % 2);
    a->set_start(k);
    a->set_length(2);
    a->set_instruction("open the drawer");
  }
  return set;
}

// `good` with its payload replaced by `set`, the preamble's size and checksum made to match.
std::string with_payload(const std::string& good, const proto::AnnotationSet& set) {
  std::string payload;
  set.SerializeToString(&payload);
  std::string pre = good.substr(0, kAnnoPreamble);
  pre = with_field(pre, 12, 4, crc32(payload));
  pre = with_field(pre, 16, 8, payload.size());
  return pre + payload;
}

// writes `bytes` to `path` and reads it: true if it was read (then each annotation resolves to
// a window inside its episode, or is refused with an AnnotationError), false if it was refused
// with an AnnotationError naming the file. Anything else fails the test.
bool annotations_read(const std::string& path, const std::string& bytes, const ShardSet& shards) {
  write_raw(path, bytes);
  try {
    const proto::AnnotationSet set = read_annotations(path);
    for (int i = 0; i < set.annotations_size(); ++i) {
      try {
        const Window w = resolve_annotation(set, i, shards);
        EXPECT_LE(w.start + int64_t(w.length), shards.episode(size_t(w.episode)).frames);
      } catch (const AnnotationError&) {
      }
    }
    return true;
  } catch (const AnnotationError& e) {
    EXPECT_NE(std::string(e.what()).find(path), std::string::npos) << e.what();
    return false;
  }
}

TEST(AnnotationsFuzz, CraftedFieldsTruncationsAndBitFlips) {
  TempDir d;
  write_good_shard(d / "play.shard");
  const ShardSet shards = ShardSet::open_dir(d.p.string());
  const std::string p = d / "annotations.bin";
  const proto::AnnotationSet set0 = annotation_set(shards);
  write_annotations(p, set0);
  const std::string good = read_file(p);
  ASSERT_TRUE(annotations_read(p, good, shards));
  const std::vector<uint64_t> values = crafted_values(good.size());
  int opened = 0, cases = 0;
  for (auto [at, width] : std::vector<std::pair<size_t, size_t>>{{8, 4}, {12, 4}, {16, 8}})
    for (uint64_t v : values) {
      opened += annotations_read(p, with_field(good, at, width, v), shards);
      ++cases;
    }
  using Set = std::function<void(proto::AnnotationSet&, uint64_t)>;
  const std::vector<Set> fields = {
      [](proto::AnnotationSet& s, uint64_t v) { s.set_version(uint32_t(v)); },
      [](proto::AnnotationSet& s, uint64_t v) { s.mutable_annotations(0)->set_shard(int32_t(v)); },
      [](proto::AnnotationSet& s, uint64_t v) { s.mutable_annotations(1)->set_episode(int32_t(v)); },
      [](proto::AnnotationSet& s, uint64_t v) { s.mutable_annotations(2)->set_start(int32_t(v)); },
      [](proto::AnnotationSet& s, uint64_t v) { s.mutable_annotations(3)->set_length(int32_t(v)); },
      [](proto::AnnotationSet& s, uint64_t v) { s.mutable_shards(0)->set_frames(int64_t(v)); },
      [](proto::AnnotationSet& s, uint64_t v) { s.mutable_shards(0)->set_states_crc32(uint32_t(v)); },
  };
  for (const Set& set : fields)
    for (uint64_t v : values) {
      proto::AnnotationSet s = set0;
      s.set_version(kAnnotationVersion);
      set(s, v);
      opened += annotations_read(p, with_payload(good, s), shards);
      ++cases;
    }
  std::mt19937_64 rng(17);
  for (int k = 0; k < kRandomCases; ++k) {
    opened += annotations_read(p, damaged(good, rng), shards);
    ++cases;
  }
  EXPECT_GT(opened, 0);
  EXPECT_LT(opened, cases);
}

}  // namespace
}  // namespace mcil::replay
