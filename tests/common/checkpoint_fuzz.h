// crafted copies of a valid nn checkpoint (nn/checkpoint.h) for the checkpoint readers' fuzz
// tests (learner resume, evaluator model files).
#pragma once
#include <gtest/gtest.h>

#include <cstdint>
#include <cstring>
#include <functional>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

#include "common/checksum.h"
#include "proto/checkpoint.pb.h"
#include "tests/common/fuzz.h"

namespace mcil::testing {

inline constexpr size_t kCheckpointPrefix = 16;  // "MCILCKPT", u32 header length, u32 header crc32

inline uint32_t checkpoint_header_length(const std::string& file) {
  uint32_t n;
  std::memcpy(&n, file.data() + 8, 4);
  return n;
}

inline proto::CheckpointHeader checkpoint_header(const std::string& file) {
  proto::CheckpointHeader h;
  EXPECT_TRUE(h.ParseFromArray(file.data() + kCheckpointPrefix, int(checkpoint_header_length(file))));
  return h;
}

// `good` with its header replaced by `h`, the prefix's length and checksum made to match.
inline std::string with_checkpoint_header(const std::string& good, const proto::CheckpointHeader& h) {
  std::string hb;
  h.SerializeToString(&hb);
  std::string pre = with_field(good.substr(0, kCheckpointPrefix), 8, 4, hb.size());
  pre = with_field(pre, 12, 4, crc32(hb));
  return pre + hb + good.substr(kCheckpointPrefix + checkpoint_header_length(good));
}

// `good` with each prefix and header field set to each crafted value (the header re-checksummed,
// so that the checks behind the checksum are reached), and once with a NaN among the parameters
// (the payload's checksum fixed).
inline std::vector<std::string> crafted_checkpoints(const std::string& good) {
  const proto::CheckpointHeader h0 = checkpoint_header(good);
  using Set = std::function<void(proto::CheckpointHeader&, uint64_t)>;
  const std::vector<Set> fields = {
      [](proto::CheckpointHeader& h, uint64_t v) { h.set_version(uint32_t(v)); },
      [](proto::CheckpointHeader& h, uint64_t v) { h.set_num_values(v); },
      [](proto::CheckpointHeader& h, uint64_t v) { h.set_payload_bytes(v); },
      [](proto::CheckpointHeader& h, uint64_t v) { h.set_payload_crc32(uint32_t(v)); },
      [](proto::CheckpointHeader& h, uint64_t v) { h.set_has_adam(v & 1); },
      [](proto::CheckpointHeader& h, uint64_t v) { h.set_adam_t(int64_t(v)); },
      [](proto::CheckpointHeader& h, uint64_t v) { h.set_step(int64_t(v)); },
      [](proto::CheckpointHeader& h, uint64_t v) { h.mutable_tensors(0)->set_offset(v); },
      [](proto::CheckpointHeader& h, uint64_t v) {
        if (h.tensors(0).shape_size() > 0) h.mutable_tensors(0)->set_shape(0, int64_t(v));
      },
      [](proto::CheckpointHeader& h, uint64_t v) { h.mutable_tensors(h.tensors_size() - 1)->add_shape(int64_t(v)); },
  };
  std::vector<std::string> out;
  for (uint64_t v : crafted_values(good.size())) {
    for (auto [at, width] : std::vector<std::pair<size_t, size_t>>{{8, 4}, {12, 4}})
      out.push_back(with_field(good, at, width, v));
    for (const Set& set : fields) {
      proto::CheckpointHeader h = h0;
      set(h, v);
      out.push_back(with_checkpoint_header(good, h));
    }
  }
  const size_t payload = good.size() - h0.payload_bytes();
  const size_t first = payload + h0.tensors(0).offset() * sizeof(float);  // tensor 0's first value
  const std::string nan = with_field(good, first, 4, 0x7fc00000);
  proto::CheckpointHeader h = h0;
  h.set_payload_crc32(crc32(std::string_view(nan).substr(payload)));
  out.push_back(with_checkpoint_header(nan, h));
  return out;
}

}  // namespace mcil::testing
