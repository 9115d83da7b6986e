// episode shards on disk: a versioned, checksummed file of states, actions and optional pixels
// (layout in proto/shard.proto). Writers stream to a temporary name and rename when whole;
// readers memory-map, so pixels are paged in on demand and never all loaded into RAM.
#pragma once
#include <bit>
#include <cstdint>
#include <memory>
#include <stdexcept>
#include <string>
#include <vector>

#include "proto/shard.pb.h"

namespace mcil::replay {

static_assert(std::endian::native == std::endian::little, "shards store little-endian arrays");

inline constexpr uint32_t kShardVersion = 1;
inline constexpr int kShardStateDim = 19;  // sim::kStateDim
inline constexpr int kShardActionDim = 8;  // sim::kActionDim
inline constexpr const char* kShardSuffix = ".shard";
// the file `mcil collect` keeps in its output directory while the collection there is
// incomplete: written before the first shard of a run, removed once every shard of the plan is
// whole. ShardSet::open_dir refuses a directory holding it, so a collection stopped part-way (a
// signal, a failed actor) is never taken as the whole play set; rerunning `mcil collect` with
// the same settings (`mcil run` always does) finishes it.
inline constexpr const char* kPartialCollectionFile = ".collect.partial";

// a damaged, foreign, truncated or wrong-version shard; the message names the file.
struct ShardError : std::runtime_error {
  using std::runtime_error::runtime_error;
};

// writes one shard. Frames are appended episode by episode; pixels go straight to the
// temporary file, states/actions are kept (small) and written by finish(). Nothing appears at
// `path` until finish() renames the complete, fsynced file; a writer destroyed (or a process
// killed) before that leaves only "<path>.tmp.<pid>", which readers and collect ignore.
class ShardWriter {
 public:
  // image_size 0: no pixels. throws IoError if the temporary file cannot be created.
  ShardWriter(std::string path, int image_size);
  ~ShardWriter();
  ShardWriter(const ShardWriter&) = delete;
  ShardWriter& operator=(const ShardWriter&) = delete;

  // state [19], action [8], pixels [H*W*3] RGB (nullptr iff image_size == 0).
  void add_frame(const float* state, const float* action, const uint8_t* pixels);
  // closes the episode of the frames added since the previous end_episode(); the writer sets
  // meta.frame_begin and meta.frames. An episode needs at least one frame.
  void end_episode(proto::Episode meta);
  // writes header + footer, fsyncs and renames to `path`. `base` supplies the descriptive
  // fields (producer, sim, collect, shard_index, event_lookback); the writer fills the rest.
  void finish(proto::ShardHeader base);

  int64_t frames() const { return frames_; }
  int64_t episode_frames() const { return frames_ - episode_begin_; }  // in the open episode

 private:
  void write_bytes(const void* p, size_t n);
  void flush();
  std::string path_, tmp_;
  int image_size_ = 0;
  int fd_ = -1;
  bool finished_ = false;
  int64_t frames_ = 0, episode_begin_ = 0;
  uint64_t file_pos_ = 0;
  uint32_t pixel_crc_ = 0;
  std::vector<float> states_, actions_;  // [T][19], [T][8]
  std::vector<char> buf_;                // write buffer for the pixel stream
  std::vector<proto::Episode> episodes_;
};

// how much of a shard open() checks.
enum class Verify {
  kHeader,       // structure and header checksum only (fast, no bulk read)
  kStateAction,  // + states and actions checksums, all values finite (default: small next to pixels)
  kFull,         // + pixels checksum (reads the whole file)
};

// one memory-mapped shard, read-only.
class Shard {
 public:
  // throws ShardError naming `path` and what is wrong with it.
  static std::unique_ptr<Shard> open(const std::string& path, Verify verify = Verify::kStateAction);
  ~Shard();
  Shard(const Shard&) = delete;
  Shard& operator=(const Shard&) = delete;

  const std::string& path() const { return path_; }
  const proto::ShardHeader& header() const { return header_; }
  int64_t frames() const { return header_.frames(); }
  int num_episodes() const { return header_.episodes_size(); }
  const proto::Episode& episode(int i) const { return header_.episodes(i); }
  int image_size() const { return header_.image_size(); }
  bool has_pixels() const { return header_.image_size() > 0; }

  // pointers at shard frame `frame` (rows of consecutive frames follow contiguously).
  const float* states(int64_t frame) const { return states_ + frame * kShardStateDim; }     // [19]
  const float* actions(int64_t frame) const { return actions_ + frame * kShardActionDim; }  // [8]
  const uint8_t* pixels(int64_t frame) const {                                              // [H][W][3]
    return pixels_ ? pixels_ + frame * pixel_bytes_per_frame_ : nullptr;
  }
  // checks the pixels checksum (reads every pixel page); throws ShardError on mismatch.
  void verify_pixels() const;
  // checks the states+actions checksums and that every value is finite; throws ShardError
  // naming the file (and the frame of a NaN or infinity).
  void verify_state_action() const;

 private:
  Shard() = default;
  std::string path_;
  const uint8_t* map_ = nullptr;
  size_t map_size_ = 0;
  proto::ShardHeader header_;
  const float* states_ = nullptr;
  const float* actions_ = nullptr;
  const uint8_t* pixels_ = nullptr;
  int64_t pixel_bytes_per_frame_ = 0;
};

// contiguous frames [from, from + count) of one episode: row t of each array is frame from + t.
struct FrameSpan {
  const float* states = nullptr;    // [count][19]
  const float* actions = nullptr;   // [count][8]
  const uint8_t* pixels = nullptr;  // [count][H][W][3], nullptr if the shard has none
  int32_t count = 0;
  int32_t image_size = 0;
};

// an episode of a ShardSet.
struct EpisodeRef {
  int32_t shard = 0;        // index into the set's shards
  int32_t index = 0;        // episode index inside that shard
  int64_t frame_begin = 0;  // shard frame of the episode's first frame
  int32_t frames = 0;
};

struct OpenOptions {
  Verify verify = Verify::kStateAction;
  bool skip_bad = false;       // false: the first bad shard throws; true: it is logged and left out
  bool allow_partial = false;  // open_dir: also a directory whose collection is incomplete
};

// a directory (or list) of shards, episodes numbered 0.. in file-name order.
class ShardSet {
 public:
  ShardSet() = default;
  ShardSet(ShardSet&&) = default;
  ShardSet& operator=(ShardSet&&) = default;

  // every "*.shard" file in `dir` (not recursive, temporaries ignored), sorted by name.
  // throws ShardError if the directory cannot be read, holds no shard, or (unless
  // opt.allow_partial) holds kPartialCollectionFile: its collection was stopped part-way.
  static ShardSet open_dir(const std::string& dir, const OpenOptions& opt = {});
  static ShardSet open_files(const std::vector<std::string>& paths, const OpenOptions& opt = {});

  size_t num_shards() const { return shards_.size(); }
  const Shard& shard(size_t i) const { return *shards_[i]; }
  // shard index by file name (basename, e.g. "play-a00-0003.shard"); -1 if absent.
  int find_shard(const std::string& name) const;
  std::string shard_name(size_t i) const;
  const std::vector<std::string>& skipped() const { return skipped_; }  // "path: why" per bad file

  size_t num_episodes() const { return episodes_.size(); }
  const EpisodeRef& episode(size_t i) const { return episodes_[i]; }
  const proto::Episode& episode_meta(size_t i) const;
  // global episode index of (shard, index in shard); -1 if out of range.
  int64_t episode_index(int shard, int index) const;
  int64_t total_frames() const { return total_frames_; }
  // frames [from, from + count) of episode `e`; throws std::out_of_range naming the bounds.
  FrameSpan frames(size_t e, int32_t from, int32_t count) const;

 private:
  void add(std::unique_ptr<Shard> s);
  std::vector<std::unique_ptr<Shard>> shards_;
  std::vector<EpisodeRef> episodes_;
  std::vector<int64_t> first_episode_;  // per shard: global index of its first episode
  std::vector<std::string> skipped_;
  int64_t total_frames_ = 0;
};

// true if `name` ends with ".shard" and is not a temporary of an interrupted write.
bool is_shard_name(const std::string& name);

}  // namespace mcil::replay
