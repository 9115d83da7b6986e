// the annotation file: windows of play paired with hindsight instructions (proto/annotation.proto).
#pragma once
#include <cstdint>
#include <stdexcept>
#include <string>
#include <vector>

#include "proto/annotation.pb.h"
#include "replay/shard.h"
#include "replay/windows.h"

namespace mcil::replay {

inline constexpr uint32_t kAnnotationVersion = 1;

// a damaged, foreign or wrong-version annotation file, or one that does not match the shards.
struct AnnotationError : std::runtime_error {
  using std::runtime_error::runtime_error;
};

// sets set.version and writes the file atomically (write_file_atomic). throws IoError.
void write_annotations(const std::string& path, proto::AnnotationSet set);
// reads and checks magic, version and checksum; throws AnnotationError naming `path`.
proto::AnnotationSet read_annotations(const std::string& path);

// the window of annotation `i` inside `shards` (episode = global index in the ShardSet).
// throws AnnotationError if its shard is missing, has other contents than when annotated, or the
// window lies outside the episode.
Window resolve_annotation(const proto::AnnotationSet& set, int i, const ShardSet& shards);

// which of a file's `n` annotations a language dataset trains on under train.max_annotations =
// `cap` (proto/config.proto): every index 0..n-1 when cap is 0 or at least n; else the first
// `cap` of a permutation of 0..n-1 drawn from `subset_seed` alone. Ascending (file order). For
// one n and seed, the subset of a smaller cap lies inside that of a larger one (nested).
// throws std::invalid_argument for a negative cap or n.
std::vector<int> kept_annotations(int n, int64_t cap, uint64_t subset_seed);

}  // namespace mcil::replay
