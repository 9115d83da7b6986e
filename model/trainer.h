// single-process training: one combined gradient step over one batch per context dataset
// (MCIL, paper Algorithm 1): loss, backward into the one gradient buffer, global-norm
// clipping, Adam. The distributed learner (learner/) does the same with an allreduce between
// backward and clipping; this is the one-rank path and the way to show the model learns.
#pragma once
#include <cstdint>
#include <vector>

#include "model/batch.h"
#include "model/model.h"
#include "nn/params.h"
#include "proto/config.pb.h"

namespace mcil::model {

struct StepResult {
  double loss = 0;               // MCIL loss (mean over datasets) before the update
  double grad_norm = 0;          // global gradient norm before clipping
  std::vector<LossTerms> terms;  // per dataset
};

class Trainer {
 public:
  // Adam with cfg.lr, clipping at cfg.grad_clip (0: none), plan noise from cfg.seed.
  Trainer(Model& model, const proto::TrainConfig& cfg);
  // one step on K batches (one per context dataset). no allocation after the first call
  // with the largest batches.
  const StepResult& step(const Batch* const* batches, int K);
  const StepResult& step(const std::vector<const Batch*>& batches) { return step(batches.data(), int(batches.size())); }

  Model& model() { return m_; }
  nn::Adam& adam() { return adam_; }
  nn::Rng& rng() { return rng_; }
  int64_t steps() const { return adam_.t(); }

 private:
  Model& m_;
  nn::Adam adam_;
  nn::Rng rng_;
  double clip_;
  StepResult last_;
};

// mean and std of the observations that the model normalizes (19 state floats, or the 8
// proprio floats for pixel batches) over the valid frames of `batches`; std is floored at
// 1e-3 so that a constant dimension does not blow up. throws std::invalid_argument when there
// are no frames.
void normalization_from_batches(const Batch* const* batches, int K, bool pixels, float* mean, float* std);

}  // namespace mcil::model
