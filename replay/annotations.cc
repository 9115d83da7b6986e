#include "replay/annotations.h"

#include <algorithm>
#include <cstring>
#include <limits>
#include <numeric>

#include "common/atomic_file.h"
#include "common/checksum.h"

namespace mcil::replay {

namespace {
constexpr char kMagic[8] = {'M', 'C', 'I', 'L', 'A', 'N', 'N', 'O'};
constexpr size_t kPreamble = 24;                        // magic 8, version 4, crc 4, payload size 8
constexpr uint64_t kSubsetTag = 0x6c616e6773756273ull;  // "langsubs"

[[noreturn]] void fail(const std::string& path, const std::string& why) { throw AnnotationError(path + ": " + why); }
}  // namespace

void write_annotations(const std::string& path, proto::AnnotationSet set) {
  set.set_version(kAnnotationVersion);
  std::string payload;
  if (!set.SerializeToString(&payload)) throw IoError(path + ": cannot serialize annotations");
  std::string bytes(kPreamble, '\0');
  const uint32_t version = kAnnotationVersion, crc = crc32(payload);
  const uint64_t size = payload.size();
  std::memcpy(bytes.data(), kMagic, 8);
  std::memcpy(bytes.data() + 8, &version, 4);
  std::memcpy(bytes.data() + 12, &crc, 4);
  std::memcpy(bytes.data() + 16, &size, 8);
  bytes += payload;
  write_file_atomic(path, bytes);
}

proto::AnnotationSet read_annotations(const std::string& path) {
  std::string bytes;
  try {
    bytes = read_file(path);
  } catch (const IoError& e) {
    throw AnnotationError(e.what());
  }
  if (bytes.size() < kPreamble || std::memcmp(bytes.data(), kMagic, 8) != 0)
    fail(path, "not an mcil annotation file (bad magic bytes at the start)");
  uint32_t version, crc;
  uint64_t size;
  std::memcpy(&version, bytes.data() + 8, 4);
  std::memcpy(&crc, bytes.data() + 12, 4);
  std::memcpy(&size, bytes.data() + 16, 8);
  if (version != kAnnotationVersion)
    fail(path, "annotation format version " + std::to_string(version) + ", this build reads version " +
                   std::to_string(kAnnotationVersion));
  if (size != bytes.size() - kPreamble)
    fail(path, "payload is " + std::to_string(bytes.size() - kPreamble) + " bytes, the preamble says " +
                   std::to_string(size) + ": truncated or damaged");
  if (size > uint64_t(std::numeric_limits<int>::max())) fail(path, "payload over 2 GiB: not an annotation file");
  if (crc32(bytes.data() + kPreamble, size) != crc) fail(path, "checksum mismatch: the file is damaged");
  proto::AnnotationSet set;
  if (!set.ParseFromArray(bytes.data() + kPreamble, static_cast<int>(size)))
    fail(path, "payload does not parse: damaged");
  if (set.version() != kAnnotationVersion) fail(path, "payload version differs from the preamble's");
  for (int i = 0; i < set.annotations_size(); ++i) {
    const auto& a = set.annotations(i);
    if (a.shard() < 0 || a.shard() >= set.shards_size())
      fail(path, "annotation " + std::to_string(i) + " names shard #" + std::to_string(a.shard()) + " of " +
                     std::to_string(set.shards_size()));
    if (a.length() <= 0 || a.start() < 0)
      fail(path, "annotation " + std::to_string(i) + " has an empty or negative window");
  }
  return set;
}

Window resolve_annotation(const proto::AnnotationSet& set, int i, const ShardSet& shards) {
  const auto& a = set.annotations(i);
  const auto& ref = set.shards(a.shard());
  const int s = shards.find_shard(ref.name());
  const std::string what = "annotation " + std::to_string(i) + " (" + ref.name() + ")";
  if (s < 0) throw AnnotationError(what + ": shard not in the play set");
  if (shards.shard(s).header().states().crc32() != ref.states_crc32())
    throw AnnotationError(what + ": the shard's contents changed since it was annotated (re-run mcil annotate)");
  const int64_t e = shards.episode_index(s, a.episode());
  if (e < 0) throw AnnotationError(what + ": no episode " + std::to_string(a.episode()));
  if (int64_t(a.start()) + a.length() > shards.episode(e).frames)
    throw AnnotationError(what + ": window outside the episode's " + std::to_string(shards.episode(e).frames) +
                          " frames");
  return Window{e, a.start(), a.length()};
}

std::vector<int> kept_annotations(int n, int64_t cap, uint64_t subset_seed) {
  if (n < 0) throw std::invalid_argument("kept_annotations: negative annotation count " + std::to_string(n));
  if (cap < 0)
    throw std::invalid_argument("train.max_annotations must be >= 0 (0: every annotation), got " + std::to_string(cap));
  std::vector<int> order(static_cast<size_t>(n));
  std::iota(order.begin(), order.end(), 0);
  if (cap == 0 || cap >= n) return order;
  // forward Fisher-Yates: position i is settled by the i-th draw alone, so the first k entries
  // are the same whatever k is (a smaller cap keeps a prefix of a larger cap's subset).
  Rng rng(derive_seed({kSubsetTag, subset_seed}));
  const int k = static_cast<int>(cap);
  for (int i = 0; i < k; ++i) std::swap(order[size_t(i)], order[size_t(i) + rng.below(uint64_t(n - i))]);
  order.resize(size_t(k));
  std::sort(order.begin(), order.end());
  return order;
}

}  // namespace mcil::replay
