// the data-parallel training step and `mcil learn` (learner/README.md).
//
// every rank: loss and gradient of its own batches → Dist::allreduce_mean over the ONE
// contiguous gradient buffer → global-norm clipping → Adam. the averaged gradient is the same
// bytes on every rank, so the identical Adam update keeps every replica identical (checked
// with Dist::all_equal(param_checksum) every --check-every steps).
#pragma once
#include <cstdint>
#include <vector>

#include "learner/dist.h"
#include "model/batch.h"
#include "model/model.h"
#include "nn/params.h"
#include "proto/config.pb.h"

namespace mcil::learner {

struct StepStats {
  double loss = 0;                      // MCIL loss, mean over ranks
  double grad_norm = 0;                 // norm of the averaged gradient before clipping
  std::vector<model::LossTerms> terms;  // per dataset, nll/kl/loss averaged over ranks, frames summed
  int64_t frames = 0;                   // valid frames of this step over all ranks and datasets
  std::vector<double> scratch;          // [K*4 + 2] for the one allreduce of the terms
};

// one data-parallel step over K local batches (one per context dataset). plan noise from `rng`,
// or from eps[k] ([B_k, P] each) when eps is given (tests). returns false, leaving the
// parameters and Adam untouched, when the loss or the averaged gradient is not finite on any
// rank (every rank returns the same). `inject_nan` (tests only) poisons this rank's loss and gradient.
bool data_parallel_step(model::Model& m, nn::Adam& adam, const Dist& dist, const model::Batch* const* batches, int K,
                        nn::Rng& rng, double clip, StepStats& out, const float* const* eps = nullptr,
                        bool inject_nan = false);

// the learning rate of update `step` (0-based) of a run that ends at `end_step` (train.steps,
// or the earlier step where the wall-time budget is expected to run out; <= 0: train.steps):
// train.lr, then over the last train.lr_decay_share of [0, end_step) a cosine from train.lr down
// to train.lr_final * train.lr, which it keeps beyond end_step.
double scheduled_lr(const proto::TrainConfig& t, int64_t step, int64_t end_step = 0);

// the running average of the parameters (train.ema_decay): after update t (1-based, Adam's t),
// avg = d * avg + (1 - d) * params with d = min(decay, (1 + t) / (10 + t)), so the early updates
// are not averaged with the initial values for ~1 / (1 - decay) updates. OpenMP over the buffer.
double average_decay(double decay, int64_t t);
void update_average(float* avg, const float* params, size_t n, double decay, int64_t t);

// crc32 of the parameter values (replica identity check).
uint64_t param_checksum(const model::Model& m);

}  // namespace mcil::learner
