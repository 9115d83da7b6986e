// `mcil overfit`: can the model fit a handful of real play windows? Trains a fresh model (sizes,
// lr, clip from --config/--set) on ONE fixed batch of relabeled play windows (goal = the last
// state) for --steps steps, printing the loss, the gradient norm before clipping and the tensors
// that carry most of it, then the teacher-forced mode-action error on the same windows against
// holding still. With --fresh every step draws new windows instead (ordinary training on one
// dataset, for comparison). A network and recipe that cannot push this far below the
// hold-still baseline cannot learn the task from the whole play set either (docs/learning.md).
#include <omp.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <string>
#include <utility>
#include <vector>

#include "common/atomic_file.h"
#include "common/flags.h"
#include "common/log.h"
#include "model/model.h"
#include "model/policy.h"
#include "model/trainer.h"
#include "proto/config.h"
#include "replay/batch_builder.h"
#include "sim/env.h"

namespace mcil {

namespace {

// the share of the squared gradient norm each tensor carries, largest first.
std::vector<std::pair<double, std::string>> grad_shares(const model::Model& m) {
  const auto& p = m.params();
  std::vector<std::pair<double, std::string>> out;
  double total = 0;
  for (int i = 0; i < p.count(); ++i) {
    const auto& t = p.info(i);
    const float* g = p.grad(i);
    double s = 0;
    for (size_t k = 0; k < t.size; ++k) s += double(g[k]) * g[k];
    out.emplace_back(s, t.name);
    total += s;
  }
  for (auto& e : out) e.first = total > 0 ? e.first / total : 0;
  std::sort(out.begin(), out.end(), [](const auto& a, const auto& b) { return a.first > b.first; });
  return out;
}

}  // namespace

int cmd_overfit(int argc, char** argv) {
  Flags f("overfit",
          "Train a fresh model on one fixed batch of play windows (goal = last state) and report how far below "
          "holding still it gets: the overfitting check of docs/learning.md.");
  f.add_config_flags("cpu");
  f.add("play", "", "play shard directory (default: the config's replay.play_dir)");
  f.add("windows", "32", "windows in the fixed batch");
  f.add("steps", "1000", "training steps");
  f.add("print-every", "100", "print every N steps");
  f.add("seed", "7", "window sample seed");
  f.add("threads", "0", "OpenMP threads (0: OMP_NUM_THREADS or all cores)");
  f.add("dump", "",
        "write the fixed batch here (int32 B, T; float states [B,T,19]; int32 actions [B,T,8]; int32 lengths [B]; "
        "float goals [B,19]) and stop");
  f.add_bool("fresh", "draw new windows every step (ordinary training) instead of one fixed batch");
  if (!f.parse(argc, argv)) return 0;
  proto::Config cfg = load_config(f.str("config"), f.overrides());
  if (!f.str("play").empty()) cfg.mutable_replay()->set_play_dir(f.str("play"));
  if (cfg.model().obs() != "state") throw FlagError("overfit checks state models (model.obs: state)");
  if (f.i64("threads") > 0) omp_set_num_threads(int(f.i64("threads")));
  const int64_t steps = f.i64("steps");
  const int B = int(f.i64("windows"));
  if (steps <= 0 || B <= 0) throw FlagError("--steps and --windows must be positive");
  const int every = int(std::max<int64_t>(1, f.i64("print-every")));
  cfg.mutable_train()->clear_datasets();
  auto* ds = cfg.mutable_train()->add_datasets();
  ds->set_name("play_goal");
  ds->set_goal("state");
  cfg.mutable_train()->set_batch_sequences(std::max(B, cfg.train().batch_sequences()));

  replay::BatchBuilder bb(cfg, nullptr, f.i64("seed"), 0);
  model::ModelDims dims = model::dims_from_config(cfg);
  model::Model m(dims, cfg.model().seed());
  {
    float mean[model::kStateDim], sd[model::kStateDim];
    replay::state_normalization(bb.play_shards(), mean, sd);
    m.set_normalization(mean, sd);
  }
  model::Trainer trainer(m, cfg.train());
  model::Batch batch;
  bb.set_step(0);
  bb.build(0, B, batch);
  const auto& ab = sim::action_bounds();
  const model::ActionQuantizer q = model::action_quantizer(cfg.model(), ab.lo, ab.hi);

  // the hold-still baseline's bin error on the fixed batch: bins of the current pose
  auto bin_errors = [&](bool policy, double* out8) {
    std::fill_n(out8, 8, 0.0);
    model::PolicyOptions po;
    po.sample_plan = po.sample_action = false;
    po.replan_every = 1 << 30;
    model::Policy pol(m, q, po);
    long n = 0;
    for (int b = 0; b < batch.B; ++b) {
      const float* st = &batch.states[size_t(b) * batch.T * model::kStateDim];
      pol.reset();
      pol.set_goal_state(&batch.goal_states[size_t(b) * model::kStateDim]);
      for (int t = 0; t < batch.lengths[b]; ++t, ++n) {
        const int32_t* truth = &batch.actions[(size_t(b) * batch.T + t) * 8];
        int32_t bins[8];
        if (policy) {
          float a[8];
          pol.act(st + t * model::kStateDim, nullptr, nullptr, a);
          std::copy_n(pol.last_bins(), 8, bins);
        } else {
          q.quantize(st + t * model::kStateDim, st + t * model::kStateDim, bins);
        }
        for (int j = 0; j < 8; ++j) out8[j] += std::abs(bins[j] - truth[j]);
      }
    }
    for (int j = 0; j < 8; ++j) out8[j] /= double(std::max(1L, n));
  };
  double hold[8];
  bin_errors(false, hold);
  if (!f.str("dump").empty()) {
    std::string bytes;
    auto put = [&bytes](const void* p, size_t n) { bytes.append(static_cast<const char*>(p), n); };
    const int32_t bt[2] = {batch.B, batch.T};
    put(bt, sizeof bt);
    put(batch.states.data(), 4 * size_t(batch.B) * batch.T * model::kStateDim);
    put(batch.actions.data(), 4 * size_t(batch.B) * batch.T * 8);
    put(batch.lengths.data(), 4 * size_t(batch.B));
    put(batch.goal_states.data(), 4 * size_t(batch.B) * model::kStateDim);
    write_file_atomic(f.str("dump"), bytes);  // throws naming the path
    std::printf("wrote %s; hold-still |bin error| x %.2f y %.2f z %.2f\n", f.str("dump").c_str(), hold[0], hold[1],
                hold[2]);
    return 0;
  }

  MCIL_LOG(info) << "overfit: config " << cfg.name() << ", " << m.params().summary() << ", " << B
                 << " windows of up to " << batch.T << " steps, " << (f.on("fresh") ? "fresh" : "one fixed")
                 << " batch, lr " << cfg.train().lr() << ", clip " << cfg.train().grad_clip();
  std::printf("%6s %9s %9s %8s %11s  %s\n", "step", "loss", "nll", "kl", "grad_norm", "largest gradient shares");
  for (int64_t s = 1; s <= steps; ++s) {
    if (f.on("fresh")) {
      bb.set_step(s);
      bb.build(0, B, batch);
    }
    const model::Batch* bs[1] = {&batch};
    const model::StepResult& r = trainer.step(bs, 1);
    if (!std::isfinite(r.loss)) throw std::runtime_error("loss is not finite at step " + std::to_string(s));
    if (s == 1 || s % every == 0 || s == steps) {
      const auto sh = grad_shares(m);  // clipping scales every tensor alike: the shares hold
      std::printf("%6lld %9.3f %9.3f %8.3f %11.1f ", (long long)s, r.loss, r.terms[0].nll, r.terms[0].kl, r.grad_norm);
      for (int i = 0; i < 3 && i < int(sh.size()); ++i)
        std::printf(" %s %.0f%%", sh[i].second.c_str(), 100 * sh[i].first);
      std::printf("\n");
      std::fflush(stdout);
    }
  }
  if (f.on("fresh")) {
    bb.set_step(0);
    bb.build(0, B, batch);
    bin_errors(false, hold);
  }
  double pol[8];
  bin_errors(true, pol);
  model::LossTerms post, prior;
  m.plan_loss(batch, false, &post);
  m.plan_loss(batch, true, &prior);
  std::printf("on the %s batch: nll with the posterior's mean plan %.3f, with the prior's %.3f\n",
              f.on("fresh") ? "first" : "fixed", post.nll, prior.nll);
  const char* names[8] = {"x", "y", "z", "roll", "pitch", "yaw", "f1", "f2"};
  std::printf("mean |bin error| of the mode action (prior plan) / holding still:");
  for (int j = 0; j < 8; ++j) std::printf("  %s %.2f/%.2f", names[j], pol[j], hold[j]);
  std::printf("\n");
  return 0;
}

}  // namespace mcil
