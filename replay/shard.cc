#include "replay/shard.h"

#include <fcntl.h>
#include <sys/mman.h>
#include <sys/stat.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <limits>

#include "common/atomic_file.h"
#include "common/checksum.h"
#include "common/log.h"

namespace mcil::replay {

namespace {

constexpr char kMagic[8] = {'M', 'C', 'I', 'L', 'S', 'H', 'R', 'D'};
constexpr char kEndMagic[8] = {'M', 'C', 'I', 'L', 'S', 'E', 'N', 'D'};
constexpr size_t kPreamble = 64;  // magic, version, zero padding: keeps bulk arrays aligned
constexpr size_t kFooter = 32;
constexpr size_t kAlign = 64;
constexpr size_t kWriteBuffer = 1 << 20;

uint64_t align_up(uint64_t x) { return (x + kAlign - 1) / kAlign * kAlign; }

std::string errno_text() { return std::strerror(errno); }

template <class T>
void put(char* p, T v) {
  std::memcpy(p, &v, sizeof v);
}
template <class T>
T get(const uint8_t* p) {
  T v;
  std::memcpy(&v, p, sizeof v);
  return v;
}

[[noreturn]] void fail(const std::string& path, const std::string& why) { throw ShardError(path + ": " + why); }

// bytes of `frames` frames of `per_frame` bytes each, refused before the product can wrap: it
// must fit in `room`, the data area of the file.
uint64_t frames_bytes(const std::string& path, uint64_t frames, uint64_t per_frame, uint64_t room, const char* what) {
  if (frames > room / per_frame)
    fail(path, std::to_string(frames) + " frames of " + what + " do not fit in the file: damaged header");
  return frames * per_frame;
}

// the first NaN or infinity of a [frames][dim] array, named by frame and dimension.
void check_finite(const std::string& path, const char* what, const float* v, int64_t frames, int dim) {
  for (int64_t i = 0; i < frames * dim; ++i)
    if (!std::isfinite(v[i]))
      fail(path, std::string("non-finite ") + what + " value " + std::to_string(v[i]) + " at frame " +
                     std::to_string(i / dim) + ", dimension " + std::to_string(i % dim) +
                     ": the recording is unusable; re-collect it");
}

}  // namespace

// ---------------------------------------------------------------------------------------------
// writer

ShardWriter::ShardWriter(std::string path, int image_size) : path_(std::move(path)), image_size_(image_size) {
  if (image_size_ < 0) throw IoError(path_ + ": negative image size");
  namespace fs = std::filesystem;
  const fs::path p(path_);
  std::error_code ec;
  if (p.has_parent_path()) fs::create_directories(p.parent_path(), ec);
  // same temporary naming as write_file_atomic, so is_temp_file() recognises leftovers.
  tmp_ = path_ + ".tmp." + std::to_string(::getpid());
  fd_ = ::open(tmp_.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
  if (fd_ < 0) throw IoError("cannot create " + tmp_ + ": " + errno_text());
  buf_.reserve(kWriteBuffer);
  char pre[kPreamble] = {};
  std::memcpy(pre, kMagic, 8);
  put<uint32_t>(pre + 8, kShardVersion);
  write_bytes(pre, kPreamble);
}

ShardWriter::~ShardWriter() {
  if (fd_ >= 0) ::close(fd_);
  if (!finished_) ::unlink(tmp_.c_str());
}

void ShardWriter::write_bytes(const void* p, size_t n) {
  const char* c = static_cast<const char*>(p);
  file_pos_ += n;
  while (n > 0) {
    const size_t room = kWriteBuffer - buf_.size();
    const size_t k = std::min(room, n);
    buf_.insert(buf_.end(), c, c + k);
    c += k;
    n -= k;
    if (buf_.size() == kWriteBuffer) flush();
  }
}

void ShardWriter::flush() {
  size_t done = 0;
  while (done < buf_.size()) {
    const ssize_t w = ::write(fd_, buf_.data() + done, buf_.size() - done);
    if (w < 0) {
      if (errno == EINTR) continue;
      throw IoError("cannot write " + tmp_ + ": " + errno_text());
    }
    done += static_cast<size_t>(w);
  }
  buf_.clear();
}

void ShardWriter::add_frame(const float* state, const float* action, const uint8_t* pixels) {
  if (finished_) throw IoError(path_ + ": add_frame after finish");
  if ((pixels != nullptr) != (image_size_ > 0))
    throw IoError(
        path_ + (image_size_ > 0 ? ": frame without pixels in a pixel shard" : ": pixels given to a state-only shard"));
  states_.insert(states_.end(), state, state + kShardStateDim);
  actions_.insert(actions_.end(), action, action + kShardActionDim);
  if (pixels) {
    const size_t n = size_t(image_size_) * image_size_ * 3;
    pixel_crc_ = crc32(pixels, n, pixel_crc_);
    write_bytes(pixels, n);
  }
  ++frames_;
}

void ShardWriter::end_episode(proto::Episode meta) {
  if (frames_ == episode_begin_) throw IoError(path_ + ": episode with no frames");
  meta.set_frame_begin(episode_begin_);
  meta.set_frames(static_cast<int32_t>(frames_ - episode_begin_));
  episodes_.push_back(std::move(meta));
  episode_begin_ = frames_;
}

void ShardWriter::finish(proto::ShardHeader h) {
  if (finished_) throw IoError(path_ + ": finish called twice");
  if (frames_ != episode_begin_) throw IoError(path_ + ": finish with an open episode (call end_episode)");
  if (episodes_.empty()) throw IoError(path_ + ": shard with no episodes");
  static const char zeros[kAlign] = {};
  h.set_version(kShardVersion);
  h.set_frames(frames_);
  h.set_state_dim(kShardStateDim);
  h.set_action_dim(kShardActionDim);
  h.set_image_size(image_size_);
  h.clear_episodes();
  for (auto& e : episodes_) *h.add_episodes() = e;
  h.clear_pixels();
  if (image_size_ > 0) {
    auto* a = h.mutable_pixels();
    a->set_offset(kPreamble);
    a->set_bytes(file_pos_ - kPreamble);
    a->set_crc32(pixel_crc_);
  }
  auto put_array = [&](proto::ShardArray* a, const std::vector<float>& v) {
    write_bytes(zeros, align_up(file_pos_) - file_pos_);
    a->set_offset(file_pos_);
    a->set_bytes(v.size() * sizeof(float));
    a->set_crc32(crc32(v.data(), v.size() * sizeof(float)));
    write_bytes(v.data(), v.size() * sizeof(float));
  };
  put_array(h.mutable_states(), states_);
  put_array(h.mutable_actions(), actions_);
  std::string hb;
  if (!h.SerializeToString(&hb)) throw IoError(path_ + ": cannot serialize shard header");
  const uint64_t header_offset = file_pos_;
  write_bytes(hb.data(), hb.size());
  char foot[kFooter] = {};
  put<uint64_t>(foot, header_offset);
  put<uint32_t>(foot + 8, static_cast<uint32_t>(hb.size()));
  put<uint32_t>(foot + 12, crc32(hb));
  put<uint32_t>(foot + 16, kShardVersion);
  std::memcpy(foot + 24, kEndMagic, 8);
  write_bytes(foot, kFooter);
  flush();
  if (::fsync(fd_) != 0) throw IoError("cannot flush " + tmp_ + ": " + errno_text());
  ::close(fd_);
  fd_ = -1;
  if (::rename(tmp_.c_str(), path_.c_str()) != 0) {
    const std::string why = errno_text();
    ::unlink(tmp_.c_str());
    throw IoError("cannot rename " + tmp_ + " to " + path_ + ": " + why);
  }
  finished_ = true;
  sync_parent_dir(path_);  // make the rename durable too
  states_ = {};
  actions_ = {};
}

// ---------------------------------------------------------------------------------------------
// reader

std::unique_ptr<Shard> Shard::open(const std::string& path, Verify verify) {
  std::unique_ptr<Shard> s(new Shard());
  s->path_ = path;
  const int fd = ::open(path.c_str(), O_RDONLY | O_CLOEXEC);
  if (fd < 0) fail(path, "cannot open: " + errno_text());
  struct stat st {};
  if (::fstat(fd, &st) != 0) {
    ::close(fd);
    fail(path, "cannot stat: " + errno_text());
  }
  if (!S_ISREG(st.st_mode)) {
    ::close(fd);
    fail(path, "not a regular file");
  }
  const size_t size = static_cast<size_t>(st.st_size);
  if (size < kPreamble + kFooter) {
    ::close(fd);
    fail(path, "only " + std::to_string(size) + " bytes: not an mcil shard, or a truncated one");
  }
  void* m = ::mmap(nullptr, size, PROT_READ, MAP_SHARED, fd, 0);
  ::close(fd);  // the mapping keeps the file open
  if (m == MAP_FAILED) fail(path, "cannot mmap: " + errno_text());
  s->map_ = static_cast<const uint8_t*>(m);
  s->map_size_ = size;
  const uint8_t* b = s->map_;

  if (std::memcmp(b, kMagic, 8) != 0) fail(path, "not an mcil shard (bad magic bytes at the start)");
  const uint32_t version = get<uint32_t>(b + 8);
  if (version != kShardVersion)
    fail(path, "shard format version " + std::to_string(version) + ", this build reads version " +
                   std::to_string(kShardVersion));
  const uint8_t* foot = b + size - kFooter;
  if (std::memcmp(foot + 24, kEndMagic, 8) != 0)
    fail(path, "incomplete or truncated shard (no footer at the end); re-collect it");
  const uint64_t hoff = get<uint64_t>(foot);
  const uint32_t hsize = get<uint32_t>(foot + 8);
  const uint32_t hcrc = get<uint32_t>(foot + 12);
  if (get<uint32_t>(foot + 16) != kShardVersion) fail(path, "footer version differs from preamble version: damaged");
  // no sum that a crafted offset could wrap: the header must end exactly where the footer starts.
  if (hoff < kPreamble || hoff > size - kFooter || hsize != size - kFooter - hoff ||
      hsize > uint32_t(std::numeric_limits<int>::max()))
    fail(path, "damaged footer (header offset/size out of the file)");
  if (crc32(b + hoff, hsize) != hcrc) fail(path, "header checksum mismatch: the file is damaged");
  proto::ShardHeader& h = s->header_;
  if (!h.ParseFromArray(b + hoff, static_cast<int>(hsize))) fail(path, "header does not parse: damaged");
  if (h.version() != kShardVersion)
    fail(path, "header version " + std::to_string(h.version()) + " differs from the file's");
  if (h.state_dim() != kShardStateDim || h.action_dim() != kShardActionDim)
    fail(path, "state/action dims " + std::to_string(h.state_dim()) + "/" + std::to_string(h.action_dim()) +
                   ", expected " + std::to_string(kShardStateDim) + "/" + std::to_string(kShardActionDim));
  if (h.frames() <= 0) fail(path, "holds no frames");
  if (h.image_size() < 0 || h.image_size() > 4096) fail(path, "bad image size " + std::to_string(h.image_size()));

  auto check_array = [&](const proto::ShardArray& a, uint64_t want, const char* what) {
    if (a.bytes() != want)
      fail(path,
           std::string(what) + " array is " + std::to_string(a.bytes()) + " bytes, expected " + std::to_string(want));
    if (a.offset() % kAlign != 0 || a.offset() < kPreamble || a.offset() > hoff || a.bytes() > hoff - a.offset())
      fail(path, std::string(what) + " array lies outside the data area: damaged");
  };
  const uint64_t T = static_cast<uint64_t>(h.frames());
  const uint64_t room = hoff - kPreamble;
  check_array(h.states(), frames_bytes(path, T, kShardStateDim * sizeof(float), room, "states"), "states");
  check_array(h.actions(), frames_bytes(path, T, kShardActionDim * sizeof(float), room, "actions"), "actions");
  s->states_ = reinterpret_cast<const float*>(b + h.states().offset());
  s->actions_ = reinterpret_cast<const float*>(b + h.actions().offset());
  if (h.image_size() > 0) {
    s->pixel_bytes_per_frame_ = int64_t(h.image_size()) * h.image_size() * 3;
    check_array(h.pixels(), frames_bytes(path, T, s->pixel_bytes_per_frame_, room, "pixels"), "pixels");
    s->pixels_ = b + h.pixels().offset();
    // windows are read here and there: do not read ahead whole files of pixels.
    ::madvise(const_cast<uint8_t*>(b), size, MADV_RANDOM);
  }
  int64_t next = 0;
  for (int i = 0; i < h.episodes_size(); ++i) {
    const auto& e = h.episodes(i);
    if (e.frame_begin() != next || e.frames() <= 0 || e.frame_begin() + e.frames() > h.frames())
      fail(path, "episode " + std::to_string(i) + " has a bad frame range");
    next += e.frames();
  }
  if (h.episodes_size() == 0 || next != h.frames()) fail(path, "episodes do not cover the shard's frames");
  if (verify >= Verify::kStateAction) s->verify_state_action();
  if (verify >= Verify::kFull) s->verify_pixels();
  return s;
}

Shard::~Shard() {
  if (map_) ::munmap(const_cast<uint8_t*>(map_), map_size_);
}

void Shard::verify_state_action() const {
  const auto& h = header_;
  if (crc32(map_ + h.states().offset(), h.states().bytes()) != h.states().crc32())
    fail(path_, "states checksum mismatch: the file is damaged");
  if (crc32(map_ + h.actions().offset(), h.actions().bytes()) != h.actions().crc32())
    fail(path_, "actions checksum mismatch: the file is damaged");
  // NaN in a recording would reach the normalization and the loss far from here: name it now.
  check_finite(path_, "state", states_, frames(), kShardStateDim);
  check_finite(path_, "action", actions_, frames(), kShardActionDim);
}

void Shard::verify_pixels() const {
  if (!pixels_) return;
  const auto& a = header_.pixels();
  // in 64 MiB steps, dropping pages behind us so a full check does not fill RAM.
  constexpr uint64_t kStep = 64ull << 20;
  uint32_t c = 0;
  for (uint64_t o = 0; o < a.bytes(); o += kStep) {
    const uint64_t n = std::min(kStep, a.bytes() - o);
    c = crc32(map_ + a.offset() + o, n, c);
    const uintptr_t page = static_cast<uintptr_t>(::sysconf(_SC_PAGESIZE));
    const uintptr_t lo = reinterpret_cast<uintptr_t>(map_ + a.offset() + o) & ~(page - 1);
    const uintptr_t hi = reinterpret_cast<uintptr_t>(map_ + a.offset() + o + n) & ~(page - 1);
    if (hi > lo) ::madvise(reinterpret_cast<void*>(lo), hi - lo, MADV_DONTNEED);
  }
  if (c != a.crc32()) fail(path_, "pixels checksum mismatch: the file is damaged");
}

// ---------------------------------------------------------------------------------------------
// sets of shards

bool is_shard_name(const std::string& name) {
  const std::string suf = kShardSuffix;
  return name.size() > suf.size() && name.compare(name.size() - suf.size(), suf.size(), suf) == 0 &&
         !is_temp_file(name);
}

ShardSet ShardSet::open_dir(const std::string& dir, const OpenOptions& opt) {
  namespace fs = std::filesystem;
  std::error_code ec;
  if (!fs::is_directory(dir, ec)) throw ShardError(dir + ": not a directory of shards");
  const std::string partial = (fs::path(dir) / kPartialCollectionFile).string();
  if (!opt.allow_partial && fs::exists(partial, ec)) {
    std::string note;
    try {
      note = read_file(partial);
    } catch (const IoError&) {
    }
    note = note.substr(0, std::min(note.find('\n'), size_t(300)));
    throw ShardError(dir + ": the collection there is incomplete (" + (note.empty() ? partial : note) +
                     "): `mcil collect` was stopped part-way or failed; rerun it with the same settings to finish it "
                     "(mcil run does)");
  }
  std::vector<std::string> paths;
  for (const auto& ent : fs::directory_iterator(dir, ec)) {
    const std::string name = ent.path().filename().string();
    if (is_shard_name(name)) paths.push_back(ent.path().string());
  }
  if (ec) throw ShardError(dir + ": cannot list: " + ec.message());
  if (paths.empty()) throw ShardError(dir + ": holds no *" + std::string(kShardSuffix) + " files");
  std::sort(paths.begin(), paths.end());
  return open_files(paths, opt);
}

ShardSet ShardSet::open_files(const std::vector<std::string>& paths, const OpenOptions& opt) {
  ShardSet set;
  for (const auto& p : paths) {
    try {
      set.add(Shard::open(p, opt.verify));
    } catch (const ShardError& e) {
      if (!opt.skip_bad) throw;
      MCIL_LOG(warn) << "skipping " << e.what();
      set.skipped_.push_back(e.what());
    }
  }
  if (set.shards_.empty()) throw ShardError("no usable shard among " + std::to_string(paths.size()) + " file(s)");
  return set;
}

void ShardSet::add(std::unique_ptr<Shard> s) {
  const int32_t idx = static_cast<int32_t>(shards_.size());
  first_episode_.push_back(static_cast<int64_t>(episodes_.size()));
  for (int i = 0; i < s->num_episodes(); ++i) {
    const auto& e = s->episode(i);
    episodes_.push_back(EpisodeRef{idx, i, e.frame_begin(), e.frames()});
  }
  total_frames_ += s->frames();
  shards_.push_back(std::move(s));
}

int ShardSet::find_shard(const std::string& name) const {
  for (size_t i = 0; i < shards_.size(); ++i)
    if (shard_name(i) == name) return static_cast<int>(i);
  return -1;
}

std::string ShardSet::shard_name(size_t i) const {
  return std::filesystem::path(shards_[i]->path()).filename().string();
}

const proto::Episode& ShardSet::episode_meta(size_t i) const {
  const auto& r = episodes_[i];
  return shards_[r.shard]->episode(r.index);
}

int64_t ShardSet::episode_index(int shard, int index) const {
  if (shard < 0 || size_t(shard) >= shards_.size() || index < 0 || index >= shards_[shard]->num_episodes()) return -1;
  return first_episode_[shard] + index;
}

FrameSpan ShardSet::frames(size_t e, int32_t from, int32_t count) const {
  if (e >= episodes_.size())
    throw std::out_of_range("episode " + std::to_string(e) + " of " + std::to_string(episodes_.size()));
  const EpisodeRef& r = episodes_[e];
  if (from < 0 || count <= 0 || from + int64_t(count) > r.frames)
    throw std::out_of_range("frames [" + std::to_string(from) + ", " + std::to_string(int64_t(from) + count) +
                            ") outside episode " + std::to_string(e) + " of " + std::to_string(r.frames) + " frames");
  const Shard& s = *shards_[r.shard];
  const int64_t f = r.frame_begin + from;
  return FrameSpan{s.states(f), s.actions(f), s.pixels(f), count, s.image_size()};
}

}  // namespace mcil::replay
