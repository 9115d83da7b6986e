// batches with deterministic pseudo-random content, for tests, benchmarks and `mcil batch-source`
// (the real loader builds them from shards in replay/).
#pragma once
#include <cstdint>
#include <string>
#include <vector>

#include "net/wire.h"

namespace mcil::net {

class SyntheticBatch {
 public:
  // shapes from the config: T = train.window_max, images sim.image_size, E model.pretrained_dim.
  SyntheticBatch(const proto::Config& cfg, std::string dataset, proto::GoalKind goal, proto::ObsKind obs, int B,
                 int L = 16);
  // refills every array from (seed, index); the same pair gives the same bytes.
  void fill(uint64_t seed, uint64_t batch_index);
  const BatchView& view() const { return view_; }

 private:
  std::string dataset_;
  BatchLimits lim_;
  BatchView view_;
  std::vector<int32_t> lengths_, tokens_, token_lengths_, task_ids_;
  std::vector<float> states_, proprio_, goal_state_, goal_proprio_, embeddings_;
  std::vector<uint8_t> pixels_, actions_, goal_image_;
};

}  // namespace mcil::net
