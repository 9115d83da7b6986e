// `mcil fit-check`: does a trained policy reproduce its own training windows? For relabeled play
// windows from the shards it reports (1) teacher-forced action error (the policy's mode action
// along the recorded states vs the recorded action, and the same for "hold still", the
// action = current pose baseline) and (2) closed-loop: the policy started from the window's
// first state with the window's last state as goal, run for 2x the window length; the distance
// of gripper, block and articulations to the goal before and after. --instructions checks the
// checkpoint's first language dataset instead: does the action NLL depend on the instruction?
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <functional>
#include <memory>
#include <numeric>
#include <optional>
#include <stdexcept>
#include <string>
#include <vector>

#include "common/flags.h"
#include "common/log.h"
#include "evaluator/trained_model.h"
#include "model/policy.h"
#include "nn/layers.h"
#include "proto/config.h"
#include "replay/batch_builder.h"
#include "sim/env.h"

namespace mcil {

namespace {
// gripper position (m), block position (m), door + drawer (m), buttons (m): what the tasks move.
double goal_dist(const float* s, const float* g) {
  double d = 0;
  for (int j : {0, 1, 2, 8, 9, 10, 14, 15, 16, 17, 18}) d += double(s[j] - g[j]) * (s[j] - g[j]);
  return std::sqrt(d);
}

// --instructions: at the start of a window only the instruction tells the task.
constexpr int kFirstSteps = 4;

struct PlanNll {
  double post = 0, prior = 0;  // action nll per frame, plan = posterior mean / prior mean
  int frames = 0;
};
PlanNll plan_nll(model::Model& m, const model::Batch& b) {
  model::LossTerms post, prior;
  m.plan_loss(b, false, &post);
  m.plan_loss(b, true, &prior);
  return {post.nll, prior.nll, post.frames};
}

// the checkpoint's first language dataset (windows and source as stored): the plan NLLs with each
// window's own instruction and with the instructions permuted so that a row gets one of another
// task, over whole windows and over their first kFirstSteps policy steps.
int check_instructions(eval::TrainedModel& tm, proto::Config cfg, int B, uint64_t seed) {
  if (B < 2) throw FlagError("--instructions needs --windows >= 2 (instructions are swapped between rows)");
  const proto::DatasetConfig* found = nullptr;
  std::string have;
  for (const auto& d : cfg.train().datasets()) {
    if (!found && (d.goal() == "lang_scratch" || d.goal() == "lang_pretrained")) found = &d;
    have += (have.empty() ? "" : ", ") + d.name() + " (goal " + d.goal() + ")";
  }
  if (!found)
    throw std::invalid_argument(tm.path +
                                " has no language dataset (goal lang_scratch or lang_pretrained) for --instructions; "
                                "its train.datasets: " +
                                (have.empty() ? std::string("none") : have));
  const proto::DatasetConfig dc = *found;  // copied: clear_datasets() frees it
  const std::string windows = replay::dataset_windows(dc);
  cfg.mutable_train()->clear_datasets();
  *cfg.mutable_train()->add_datasets() = dc;
  std::optional<lang::Tokenizer> own_tok;
  const lang::Tokenizer* tok = nullptr;
  if (dc.goal() == "lang_scratch") {
    if (!tm.tokenizer) {
      MCIL_LOG(warn) << tm.path << " carries no tokenizer: using its config's training tokenizer";
      own_tok = replay::training_tokenizer(cfg);
    }
    tok = tm.tokenizer ? &*tm.tokenizer : &*own_tok;
  }
  model::Batch batch;
  {
    replay::BatchBuilder bb(cfg, tok, seed, 0);
    bb.set_step(0);
    bb.build(0, B, batch);
  }
  // what tells rows apart: demo windows, their task (the same windows built with goal task_id);
  // otherwise (annotations) the instruction itself, key = the first row with an identical one
  std::vector<int> key(B);
  bool by_task = false;
  if (windows == "demos") {
    proto::Config tcfg = cfg;
    tcfg.mutable_train()->mutable_datasets(0)->set_goal("task_id");
    replay::BatchBuilder tb(tcfg, nullptr, seed, 0);
    model::Batch t;
    tb.set_step(0);
    tb.build(0, B, t);
    by_task = t.lengths == batch.lengths && t.actions == batch.actions && t.states == batch.states &&
              t.proprio == batch.proprio;
    if (by_task) {
      for (int b = 0; b < B; ++b) key[b] = t.task_ids[b];
    } else {
      MCIL_LOG(warn) << "dataset " << dc.name()
                     << " built with goal task_id drew other windows: rows told apart by instruction";
    }
  }
  const bool scratch = batch.goal == model::GoalKind::kLangScratch;
  const size_t L = size_t(batch.L), D = scratch ? 0 : batch.lang_embed.size() / size_t(B);
  if (!by_task) {
    auto same = [&](int a, int c) {
      if (scratch)
        return batch.token_lengths[a] == batch.token_lengths[c] &&
               std::equal(&batch.tokens[size_t(a) * L], &batch.tokens[size_t(a) * L] + batch.token_lengths[a],
                          &batch.tokens[size_t(c) * L]);
      return std::equal(&batch.lang_embed[size_t(a) * D], &batch.lang_embed[size_t(a) * D] + D,
                        &batch.lang_embed[size_t(c) * D]);
    };
    for (int b = 0; b < B; ++b) {
      key[b] = b;
      for (int a = 0; a < b; ++a)
        if (same(a, b)) {
          key[b] = key[a];
          break;
        }
    }
  }
  // rows sorted by key, each given the instruction of the row `shift` places on (cyclically):
  // with shift = the largest group and no group over half the rows, every row gets another key
  std::vector<int> order(B), src(B);
  std::iota(order.begin(), order.end(), 0);
  std::stable_sort(order.begin(), order.end(), [&](int a, int c) { return key[a] < key[c]; });
  int largest = 0;
  for (int i = 0, run = 0; i < B; ++i) {
    run = i > 0 && key[order[i]] == key[order[i - 1]] ? run + 1 : 1;
    largest = std::max(largest, run);
  }
  const int shift = largest < B ? largest : B / 2;
  for (int i = 0; i < B; ++i) src[order[i]] = order[(i + shift) % B];
  int moved = 0;
  for (int b = 0; b < B; ++b) moved += key[src[b]] != key[b];
  model::Batch swapped = batch;
  for (int b = 0; b < B; ++b) {
    const size_t r = size_t(src[b]);
    if (scratch) {
      std::copy_n(&batch.tokens[r * L], L, &swapped.tokens[size_t(b) * L]);
      swapped.token_lengths[b] = batch.token_lengths[r];
    } else {
      std::copy_n(&batch.lang_embed[r * D], D, &swapped.lang_embed[size_t(b) * D]);
    }
  }
  auto first_steps = [](model::Batch b) {
    for (int32_t& l : b.lengths) l = std::min<int32_t>(l, kFirstSteps);
    return b;
  };
  const PlanNll own = plan_nll(*tm.model, batch), swp = plan_nll(*tm.model, swapped);
  const PlanNll own_f = plan_nll(*tm.model, first_steps(batch)), swp_f = plan_nll(*tm.model, first_steps(swapped));

  const std::string from = !dc.source().empty() ? dc.source()
                           : windows == "demos" ? cfg.replay().demo_dir()
                                                : cfg.replay().annotations() + " over " + cfg.replay().play_dir();
  std::printf("instructions: dataset %s (goal %s, windows %s from %s), %d windows (seed %llu)\n", dc.name().c_str(),
              dc.goal().c_str(), windows.c_str(), from.c_str(), B, static_cast<unsigned long long>(seed));
  if (by_task)
    std::printf("swapped: each row gets the instruction of a row of another task where possible: %d/%d rows do\n",
                moved, B);
  else
    std::printf(
        "swapped: no per-row task for %s windows, rows told apart by instruction: %d/%d rows get a different "
        "instruction (possibly of the same task)\n",
        windows.c_str(), moved, B);
  std::printf("  %-26s %-23s    %s\n", "action nll per frame", "posterior mean plan", "prior mean plan");
  std::printf("  %-26s %7s %7s %7s    %7s %7s %7s\n", "", "own", "swapped", "change", "own", "swapped", "change");
  auto row = [](const char* what, const PlanNll& o, const PlanNll& s) {
    char label[64];
    std::snprintf(label, sizeof label, "%s (%d frames)", what, o.frames);
    std::printf("  %-26s %7.3f %7.3f %+7.3f    %7.3f %7.3f %+7.3f\n", label, o.post, s.post, s.post - o.post, o.prior,
                s.prior, s.prior - o.prior);
  };
  row("whole windows", own, swp);
  row("first 4 steps", own_f, swp_f);
  std::printf(
      "how to read: if the prior NLL barely changes when instructions are swapped (first 4 steps above all, "
      "where only the instruction tells the task), the policy and prior do not use the instruction; if the "
      "posterior NLL is far below the prior NLL, the posterior's plan carries what the instruction should.\n");
  return 0;
}
}  // namespace

int cmd_fit_check(int argc, char** argv) {
  Flags f("fit-check", "Teacher-forced and closed-loop checks of a checkpoint on relabeled play windows.");
  f.add("checkpoint", "", "model checkpoint");
  f.add("play", "", "play shard directory (default: the checkpoint's replay.play_dir)");
  f.add("windows", "64", "windows to check");
  f.add("seed", "7", "window sample seed");
  f.add("replan", "", "replan every k steps (default eval.replan_every)");
  f.add_bool("sample", "sample plans and actions (default: prior mean and mixture mode)");
  f.add_bool("reset-on-replan", "zero the policy LSTM at every replan");
  f.add_bool("instructions",
             "instead: the plan NLLs of the checkpoint's first language dataset with its own and with "
             "swapped instructions (whole windows and their first 4 steps)");
  if (!f.parse(argc, argv)) return 0;
  eval::TrainedModel tm = eval::load_trained_model(f.str("checkpoint"));
  proto::Config cfg = tm.cfg;
  if (!f.str("play").empty()) cfg.mutable_replay()->set_play_dir(f.str("play"));
  if (f.on("instructions")) return check_instructions(tm, cfg, int(f.i64("windows")), uint64_t(f.i64("seed")));
  cfg.mutable_train()->clear_datasets();
  auto* ds = cfg.mutable_train()->add_datasets();
  ds->set_name("play_goal");
  ds->set_goal("state");
  replay::BatchBuilder bb(cfg, nullptr, f.i64("seed"), 0);
  const int B = int(f.i64("windows"));
  model::Batch batch;
  bb.set_step(0);
  bb.build(0, B, batch);
  const auto& ab = sim::action_bounds();
  model::ActionQuantizer q = model::action_quantizer(cfg.model(), ab.lo, ab.hi);
  model::PolicyOptions po;
  po.replan_every = f.given("replan") ? int(f.i64("replan")) : cfg.eval().replan_every();
  po.sample_plan = po.sample_action = f.on("sample");
  po.reset_on_replan = f.on("reset-on-replan");
  model::Policy pol(*tm.model, q, po);  // teacher-forced: one call per policy step of the batch
  const int stride = std::max(1, cfg.model().control_stride());
  model::PolicyOptions po_cl = po;
  po_cl.control_stride = stride;  // closed loop: one call per control step
  model::Policy pol_cl(*tm.model, q, po_cl);
  auto scene = sim::Scene::load(cfg.sim());
  proto::SimConfig sc = cfg.sim();
  sc.set_pixels(false);
  sim::Env env(scene, sc);
  const int T = batch.T;
  double err[8] = {}, hold[8] = {}, dmax[8] = {};
  std::vector<float> dev[8];
  // the constant-velocity baseline: action - pose = c_j (pose_t - pose_{t-1}), c_j fitted by least
  // squares over the same frames (t >= 1): how much of the motion the last step already tells
  std::vector<float> vel_d[8], vel_v[8];
  // per-dimension NLL of the recorded bin under the acting policy's mixture (prior plan), and
  // per frame, to see whether a few frames carry most of it
  double nll_dim[8] = {};
  std::vector<float> nll_frame;
  long frames = 0;
  double d0 = 0, d1 = 0, dmin = 0;
  int closer = 0;
  for (int b = 0; b < B; ++b) {
    const float* st = &batch.states[size_t(b) * T * 19];
    const float* goal = &batch.goal_states[size_t(b) * 19];
    const int L = batch.lengths[b];
    pol.reset();
    pol.set_goal_state(goal);
    for (int t = 0; t < L; ++t) {
      float a[8], truth[8];
      pol.act(st + t * 19, nullptr, nullptr, a);
      q.dequantize(&batch.actions[(size_t(b) * T + t) * 8], st + t * 19, truth);
      {
        float lp[8];
        nn::logistic_mixture_forward<float>(lp, pol.last_mixture(), &batch.actions[(size_t(b) * T + t) * 8], 1, 8,
                                            tm.model->dims().M, tm.model->dims().NB, tm.model->dims().ls_min);
        float sum = 0;
        for (int j = 0; j < 8; ++j) nll_dim[j] -= lp[j], sum -= lp[j];
        nll_frame.push_back(sum);
      }
      for (int j = 0; j < 8; ++j)
        err[j] += std::fabs(a[j] - truth[j]), hold[j] += std::fabs(st[t * 19 + j] - truth[j]),
            dmax[j] = std::max(dmax[j], double(std::fabs(st[t * 19 + j] - truth[j]))),
            dev[j].push_back(std::fabs(st[t * 19 + j] - truth[j]));
      if (t > 0)
        for (int j = 0; j < 8; ++j)
          vel_d[j].push_back(truth[j] - st[t * 19 + j]), vel_v[j].push_back(st[t * 19 + j] - st[(t - 1) * 19 + j]);
      ++frames;
    }
    // closed loop
    env.pose(st);
    pol_cl.reset();
    pol_cl.set_goal_state(goal);
    float s[19], a[8];
    env.state(s);
    const double start = goal_dist(s, goal);
    double best = start;
    for (int t = 0; t < 2 * L * stride; ++t) {
      env.state(s);
      pol_cl.act(s, nullptr, nullptr, a);
      env.step(a);
      env.state(s);
      best = std::min(best, goal_dist(s, goal));
    }
    const double end = goal_dist(s, goal);
    d0 += start, d1 += end, dmin += best;
    closer += end < start;
  }
  {
    model::LossTerms post, prior;
    tm.model->plan_loss(batch, false, &post);
    tm.model->plan_loss(batch, true, &prior);
    std::printf(
        "action nll per frame with the posterior's mean plan %.3f, with the prior's mean plan %.3f "
        "(KL %.2f nats per window)\n",
        post.nll, prior.nll, post.kl);
  }
  std::printf(
      "teacher-forced mean |action error| per dim (policy / hold-still / constant-velocity baselines), %ld frames:\n",
      frames);
  const char* names[8] = {"x", "y", "z", "roll", "pitch", "yaw", "f1", "f2"};
  for (int j = 0; j < 8; ++j) {
    std::sort(dev[j].begin(), dev[j].end());
    double dv = 0, vv = 0, ve = 0;
    for (size_t i = 0; i < vel_d[j].size(); ++i)
      dv += double(vel_d[j][i]) * vel_v[j][i], vv += double(vel_v[j][i]) * vel_v[j][i];
    const double c = vv > 0 ? dv / vv : 0;
    for (size_t i = 0; i < vel_d[j].size(); ++i) ve += std::fabs(vel_d[j][i] - c * vel_v[j][i]);
    std::printf("  %-5s %.4f / %.4f / %.4f (c %.2f)   |action - pose| p99 %.4f p99.9 %.4f max %.4f\n", names[j],
                err[j] / frames, hold[j] / frames, vel_d[j].empty() ? 0.0 : ve / double(vel_d[j].size()), c,
                dev[j][dev[j].size() * 99 / 100], dev[j][dev[j].size() * 999 / 1000], dmax[j]);
  }
  {
    std::printf("acting policy's NLL per frame by dimension (prior plan):");
    double tot = 0;
    for (int j = 0; j < 8; ++j) std::printf(" %s %.2f", names[j], nll_dim[j] / frames), tot += nll_dim[j];
    std::sort(nll_frame.begin(), nll_frame.end(), std::greater<float>());
    double top = 0;
    const size_t k = std::max<size_t>(1, nll_frame.size() / 100);
    for (size_t i = 0; i < k; ++i) top += nll_frame[i];
    std::printf("; total %.2f; the worst 1%% of frames (%zu) carry %.1f%% of it (worst frame %.1f)\n", tot / frames, k,
                tot > 0 ? 100.0 * top / tot : 0.0, nll_frame.empty() ? 0.0 : nll_frame[0]);
  }
  std::printf(
      "closed loop over %d windows (2x window length): goal distance start %.4f -> end %.4f (best %.4f); "
      "%d/%d end closer than they started\n",
      B, d0 / B, d1 / B, dmin / B, closer, B);
  return 0;
}

}  // namespace mcil
