// training throughput of the MCIL model: frames (sequences x steps, summed over the context
// datasets) per second of one full training step (forward, backward, clipping, Adam).
// bench/model/run_vs_torch.sh runs it next to bench/model/torch_bench.py with the same sizes.
//
//   bench_model_train --size cpu|paper --obs state|pixels [--iters N] [--warmup N] [--batch B]
//                     [--posterior-hidden H]
// (--batch: sequences per dataset instead of train.batch_sequences, e.g. a smaller paper run)
// prints one line: "ours size=.. obs=.. B=.. T=.. datasets=2 params=.. step_s=.. frames_per_s=.."
#include <chrono>
#include <cstdio>
#include <stdexcept>
#include <string>
#include <vector>

#include "common/flags.h"
#include "model/model.h"
#include "model/trainer.h"
#include "nn/flops.h"
#include "proto/config.h"

using namespace mcil;
using namespace mcil::model;

namespace {

// full-length windows with random content (the same recipe as torch_bench.py: the content
// does not change the work done).
Batch make_batch(const ModelDims& d, GoalKind kind, int B, int T, nn::Rng& rng) {
  Batch b;
  b.resize(B, T, d.pixels, d.image_size);
  for (auto& l : b.lengths) l = T;
  for (auto& a : b.actions) a = int32_t(rng.next_u64() % d.NB);
  if (d.pixels) {
    for (auto& p : b.pixels) p = uint8_t(rng.next_u64());
    rng.fill_normal(b.proprio.data(), b.proprio.size());
  } else {
    rng.fill_normal(b.states.data(), b.states.size());
  }
  if (kind == GoalKind::kObs) {
    b.fill_obs_goal_from_last();
  } else {
    b.goal = GoalKind::kLangScratch;
    b.L = 8;
    b.tokens.resize(size_t(B) * b.L);
    for (auto& t : b.tokens) t = int32_t(rng.next_u64() % d.vocab);
    b.token_lengths.assign(B, b.L);
  }
  return b;
}

}  // namespace

int main(int argc, char** argv) {
  try {
    Flags f("bench_model_train", "MCIL model training throughput (frames/s)");
    f.add("size", "cpu", "cpu or paper (configs/*.pbtxt model and batch sizes)");
    f.add("obs", "state", "state or pixels (64x64)");
    f.add("iters", "10", "timed steps");
    f.add("warmup", "2", "untimed steps first");
    f.add("batch", "0", "sequences per dataset (0: train.batch_sequences of the config)");
    f.add("posterior-hidden", "0", "model.posterior_hidden: the posterior LSTM width (0: rnn_hidden)");
    if (!f.parse(argc, argv)) return 0;
    const std::string size = f.str("size"), obs = f.str("obs");
    if (size != "cpu" && size != "paper") throw FlagError("--size must be cpu or paper");
    if (obs != "state" && obs != "pixels") throw FlagError("--obs must be state or pixels");
    proto::Config cfg = load_config(
        size, {"model.obs=" + obs, "sim.image_size=64", "model.posterior_hidden=" + f.str("posterior-hidden")});
    cfg.mutable_train()->clear_datasets();
    auto* d0 = cfg.mutable_train()->add_datasets();
    d0->set_name("play_goal");
    d0->set_goal(obs == "pixels" ? "image" : "state");
    auto* d1 = cfg.mutable_train()->add_datasets();
    d1->set_name("play_lang");
    d1->set_goal("lang_scratch");
    if (f.i64("batch") < 0 || f.i64("batch") > 4096) throw FlagError("--batch must be in 0..4096");
    if (f.i64("batch") > 0) cfg.mutable_train()->set_batch_sequences(int(f.i64("batch")));
    const ModelDims d = dims_from_config(cfg);
    Model m(d, 1);
    Trainer tr(m, cfg.train());
    const int B = cfg.train().batch_sequences(), T = cfg.train().window_max();
    nn::Rng rng(5);
    Batch g = make_batch(d, GoalKind::kObs, B, T, rng), l = make_batch(d, GoalKind::kLangScratch, B, T, rng);
    const Batch* bs[2] = {&g, &l};
    for (int i = 0; i < f.i64("warmup"); ++i) tr.step(bs, 2);
    const int iters = int(f.i64("iters"));
    const auto t0 = std::chrono::steady_clock::now();
    const uint64_t flops0 = nn::gemm_flops();
    double loss = 0;
    for (int i = 0; i < iters; ++i) loss = tr.step(bs, 2).loss;
    const double sec = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count() / iters;
    const double gflop = 1e-9 * double(nn::gemm_flops() - flops0) / iters;  // GEMM work of one step
    std::printf(
        "ours size=%s obs=%s posterior_hidden=%d B=%d T=%d datasets=2 params=%zu step_s=%.4f frames_per_s=%.1f "
        "gemm_gflop_per_step=%.3f "
        "gemm_gflop_per_s=%.1f loss=%.3f\n",
        size.c_str(), obs.c_str(), d.post_H(), B, T, m.params().num_elements() - 2 * size_t(d.norm_dim()), sec,
        2.0 * B * T / sec, gflop, gflop / sec, loss);
    return 0;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "bench_model_train: error: %s\n", e.what());
    return 1;
  }
}
