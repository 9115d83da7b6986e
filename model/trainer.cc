#include "model/trainer.h"

#include <omp.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <stdexcept>
#include <string>

#include "common/flags.h"
#include "common/log.h"
#include "model/policy.h"
#include "model/synthetic.h"
#include "nn/checkpoint.h"
#include "proto/config.h"

namespace mcil::model {

Trainer::Trainer(Model& model, const proto::TrainConfig& cfg)
    : m_(model),
      adam_(model.params().size(), nn::AdamConfig{cfg.lr()}),
      rng_(cfg.seed() ^ 0x9e3779b97f4a7c15ull),
      clip_(cfg.grad_clip()) {}

const StepResult& Trainer::step(const Batch* const* batches, int K) {
  last_.terms.resize(K);
  auto& p = m_.params();
  last_.loss = m_.loss_and_grad(batches, K, rng_, last_.terms.data());
  last_.grad_norm = nn::clip_grad_norm(p.grad(), p.size(), clip_);
  adam_.step(p.value(), p.grad());
  return last_;
}

void normalization_from_batches(const Batch* const* batches, int K, bool pixels, float* mean, float* sd) {
  const int n = pixels ? kProprioDim : kStateDim;
  std::vector<double> s(n, 0.0), s2(n, 0.0);
  double count = 0;
  for (int k = 0; k < K; ++k) {
    const Batch& b = *batches[k];
    const std::vector<float>& x = pixels ? b.proprio : b.states;
    for (int i = 0; i < b.B; ++i)
      for (int t = 0; t < b.lengths[i]; ++t) {
        const float* f = &x[(size_t(i) * b.T + t) * n];
        for (int j = 0; j < n; ++j) s[j] += f[j], s2[j] += double(f[j]) * f[j];
        count += 1;
      }
  }
  if (count == 0) throw std::invalid_argument("normalization_from_batches: no valid frames");
  for (int j = 0; j < n; ++j) {
    const double m = s[j] / count;
    mean[j] = float(m);
    sd[j] = float(std::max(1e-3, std::sqrt(std::max(0.0, s2[j] / count - m * m))));
  }
}

}  // namespace mcil::model

namespace mcil {
using namespace mcil::model;

// `mcil train-synthetic`: the model learning in-memory synthetic play with two context datasets
// (goal state/image and language), the loss curve printed, and a policy rollout check.
int cmd_train_synthetic(int argc, char** argv) {
  Flags f("train-synthetic",
          "Train the MCIL model (sizes from --config) on small synthetic in-memory play with a goal dataset and a "
          "language dataset; print the loss curve and how well the small dataset is fitted.");
  f.add_config_flags("cpu");
  f.add("steps", "300", "training steps");
  f.add("episodes", "64", "synthetic episodes (the whole dataset)");
  f.add("batch", "0", "sequences per dataset batch (0: train.batch_sequences)");
  f.add("print-every", "25", "print the loss every N steps");
  f.add("save", "", "write a checkpoint here at the end (nn/checkpoint.h)");
  f.add("threads", "0", "OpenMP threads (0: OMP_NUM_THREADS or all cores)");
  if (!f.parse(argc, argv)) return 0;
  proto::Config cfg = load_config(f.str("config"), f.overrides());
  const int64_t steps = f.i64("steps");
  if (steps <= 0) throw FlagError("--steps must be positive");
  if (f.i64("threads") > 0) omp_set_num_threads(int(f.i64("threads")));
  const int B = f.i64("batch") > 0 ? int(f.i64("batch")) : cfg.train().batch_sequences();
  const int every = std::max<int64_t>(1, f.i64("print-every"));

  SyntheticOptions so;
  so.episodes = int(f.i64("episodes"));
  so.window_min = cfg.train().window_min();
  so.window_max = cfg.train().window_max();
  so.episode_steps = std::max(so.window_max + 8, 40);
  so.pixels = cfg.model().obs() == "pixels";
  so.image_size = cfg.sim().image_size();
  so.seed = cfg.train().seed() + 1;
  SyntheticPlay play(so);

  // the two context datasets of LangLfP, whatever the config lists
  cfg.mutable_train()->clear_datasets();
  auto* d0 = cfg.mutable_train()->add_datasets();
  d0->set_name("play_goal");
  d0->set_goal(so.pixels ? "image" : "state");
  auto* d1 = cfg.mutable_train()->add_datasets();
  d1->set_name("play_lang");
  d1->set_goal("lang_scratch");
  ModelDims dims = dims_from_config(cfg);
  dims.vocab = std::max(dims.vocab, play.vocab());
  Model model(dims, cfg.model().seed());
  MCIL_LOG(info) << "train-synthetic: config " << cfg.name() << ", obs " << cfg.model().obs() << ", "
                 << model.params().summary() << ", " << B << " x " << so.window_max << " per dataset";

  nn::Rng data_rng(cfg.train().seed() + 7);
  Batch goal_b, lang_b;
  {
    // normalization statistics from a large sample of the training data
    play.sample_goal_batch(goal_b, 256, data_rng);
    const Batch* bs[1] = {&goal_b};
    float mean[kStateDim], sd[kStateDim];
    normalization_from_batches(bs, 1, so.pixels, mean, sd);
    model.set_normalization(mean, sd);
  }
  Trainer trainer(model, cfg.train());
  std::printf("%6s %10s %10s %10s %10s %9s %8s\n", "step", "loss", "nll_goal", "nll_lang", "kl_goal", "grad_norm",
              "sec");
  const auto t0 = std::chrono::steady_clock::now();
  double first = 0, last = 0, smooth = 0;
  for (int64_t s = 1; s <= steps; ++s) {
    play.sample_goal_batch(goal_b, B, data_rng);
    play.sample_lang_batch(lang_b, B, data_rng);
    const Batch* bs[2] = {&goal_b, &lang_b};
    const StepResult& r = trainer.step(bs, 2);
    if (!std::isfinite(r.loss)) throw std::runtime_error("loss is not finite at step " + std::to_string(s));
    smooth = s == 1 ? r.loss : 0.9 * smooth + 0.1 * r.loss;
    if (s == 1) first = r.loss;
    last = smooth;
    if (s == 1 || s % every == 0 || s == steps) {
      const double sec = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
      std::printf("%6lld %10.4f %10.4f %10.4f %10.4f %9.3f %8.1f\n", (long long)s, r.loss, r.terms[0].nll,
                  r.terms[1].nll, r.terms[0].kl, r.grad_norm, sec);
      std::fflush(stdout);
    }
  }
  const double sec = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  std::printf("loss %.4f -> %.4f (smoothed), %.1fx lower; %.1f s, %.0f frames/s\n", first, last, first / last, sec,
              double(steps) * 2 * B * so.window_max / sec);

  // closed loop in the toy world is not simulated; instead: does the policy's mode action on
  // held-out windows match the data? (per-dimension bin error, from language goals)
  ActionQuantizer q = SyntheticPlay::quantizer(dims.NB);
  PolicyOptions po;
  po.sample_action = false;
  po.sample_plan = false;
  Policy pol(model, q, po);
  nn::Rng eval_rng(12345);
  play.sample_lang_batch(lang_b, 32, eval_rng);
  double err = 0;
  int n = 0;
  for (int i = 0; i < lang_b.B; ++i) {
    pol.reset();
    pol.set_goal_tokens(&lang_b.tokens[size_t(i) * 2], 2);
    for (int t = 0; t < lang_b.lengths[i]; ++t) {
      float a[kActionDim];
      const size_t r = size_t(i) * lang_b.T + t;
      pol.act(so.pixels ? nullptr : &lang_b.states[r * kStateDim],
              so.pixels ? &lang_b.pixels[r * so.image_size * so.image_size * 3] : nullptr,
              so.pixels ? &lang_b.proprio[r * kProprioDim] : nullptr, a);
      for (int d = 0; d < kActionDim; ++d) err += std::abs(pol.last_bins()[d] - lang_b.actions[r * kActionDim + d]);
      n += kActionDim;
    }
  }
  std::printf("policy (language goal, mode action, replan every %d) on 32 windows: mean |bin error| %.2f of %d bins\n",
              po.replan_every, err / n, dims.NB);
  if (!f.str("save").empty()) {
    nn::CheckpointState st;
    st.step = trainer.steps();
    nn::save_checkpoint(f.str("save"), model.params(), &trainer.adam(), st);
    std::printf("checkpoint written to %s\n", f.str("save").c_str());
  }
  return 0;
}

}  // namespace mcil
