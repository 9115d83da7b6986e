// checkpoints: parameters + Adam state + a running average of the parameters + step (+ caller's
// extra state such as data cursors and rng state) in one file, written atomically.
//
// file layout (little-endian):
//   "MCILCKPT"            8 bytes magic
//   uint32 header_len     length of the header message
//   uint32 header_crc     crc32 of the header bytes
//   header                proto/checkpoint.proto CheckpointHeader (version, tensors, step, crcs)
//   payload               values [n] then, if present, adam m [n] and adam v [n], then, if
//                         present, the averaged values [n], as float32 (n = Params::size());
//                         its crc32 is in the header.
#pragma once
#include <cstdint>
#include <map>
#include <stdexcept>
#include <string>
#include <vector>

#include "nn/params.h"

namespace mcil::nn {

struct CheckpointError : std::runtime_error {
  using std::runtime_error::runtime_error;
};
// the file checks out (checksums, version) but holds other tensors than the model it is loaded
// into (names, shapes, order or count): a model of another config, not a damaged file.
struct CheckpointMismatch : CheckpointError {
  using CheckpointError::CheckpointError;
};

// current CheckpointHeader.version (2: the averaged values; a file without them is written as
// version 1, which older builds read); readers take versions 1..current and refuse newer ones.
inline constexpr uint32_t kCheckpointVersion = 2;

struct CheckpointState {
  int64_t step = 0;                          // training step of the caller
  std::map<std::string, std::string> extra;  // opaque caller state (bytes), e.g. "rng", "cursor"
  bool has_average = false;                  // the file holds averaged values (read back only)
};

// writes params (values only, not grads), the optimizer (may be null), the averaged values
// (`average`: params.size() floats laid out as params, or null) and state to `path` with
// write_file_atomic. throws CheckpointError / IoError naming the path.
void save_checkpoint(const std::string& path, const Params& params, const Adam* adam, const CheckpointState& state = {},
                     const float* average = nullptr);

// reads `path` into params (already registered and allocated with the same tensors) and adam
// (may be null: its state in the file is then ignored; if non-null and the file has none, it
// is an error), and, with `average` non-null, the file's averaged values into *average
// (params.size() floats; left empty when the file has none). throws CheckpointError naming the
// file and what is wrong: bad magic, truncated, checksum mismatch, unknown version;
// CheckpointMismatch for missing/extra tensor names, shape differences, another value count. a
// NaN or infinity among the stored values (parameters, moments or average) is an error naming
// the tensor. nothing is modified unless the whole file checks out.
CheckpointState load_checkpoint(const std::string& path, Params& params, Adam* adam,
                                std::vector<float>* average = nullptr);

// checks `path` without a model: magic, header length and checksum, version, dtype, payload size
// and checksum, a payload of num_values floats (x 3 with optimizer state, + 1 with an average),
// every one finite.
// returns its step and extra state; throws CheckpointError naming the file and what is wrong. a
// file that passes loads into any model of its tensors (load_checkpoint's remaining checks compare
// the file with the model).
CheckpointState verify_checkpoint(const std::string& path);

// throws CheckpointError naming `path` and the tensor of the first NaN or infinity in the
// parameters (or, with `adam`, in its moments; with `average`, in those values). save_checkpoint
// writes whatever it is given: the writers that must never store such a model (learner/,
// evaluator/) call this first.
void check_finite(const std::string& path, const Params& params, const Adam* adam = nullptr,
                  const float* average = nullptr);

}  // namespace mcil::nn
