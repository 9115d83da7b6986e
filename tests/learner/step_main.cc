// run under mpirun by learner_test (or alone as 1 rank): every rank builds the SAME fixed batch
// of B sequences (synthetic play, every window full length so that each half has the same
// number of valid frames) and the same plan noise, keeps its own B/R rows, and runs `steps`
// learner::data_parallel_step updates. rank 0 writes the gradient of the first step and the
// final parameters to <out>.grad / <out>.params (raw float32), and the tensors of that flat
// buffer to <out>.tensors (see write_tensors) so the test can compare per tensor. the test
// compares R = 1 with R = 2 (half batches), and checks replicas are identical (exit code 1
// otherwise). R is passed explicitly: a communicator of another size (mpirun launching
// singletons) fails.
//
// usage: step_main OUT R [steps]
#include <cstdio>
#include <cstdlib>
#include <string>
#include <vector>

#include "learner/dist.h"
#include "learner/learn.h"
#include "model/model.h"
#include "model/synthetic.h"
#include "nn/params.h"
#include "proto/config.h"

using namespace mcil;

namespace {
void write_floats(const std::string& path, const float* x, size_t n) {
  std::FILE* f = std::fopen(path.c_str(), "wb");
  if (!f || std::fwrite(x, sizeof(float), n, f) != n) {
    std::fprintf(stderr, "cannot write %s\n", path.c_str());
    std::exit(2);
  }
  std::fclose(f);
}
// one line per tensor: name offset size frozen (frozen: 1 for norm.*, which never get a gradient)
void write_tensors(const std::string& path, const model::Model& m) {
  std::FILE* f = std::fopen(path.c_str(), "w");
  if (!f) {
    std::fprintf(stderr, "cannot write %s\n", path.c_str());
    std::exit(2);
  }
  for (int i = 0; i < m.params().count(); ++i) {
    const nn::TensorInfo& t = m.params().info(i);
    std::fprintf(f, "%s %zu %zu %d\n", t.name.c_str(), t.offset, t.size, m.is_frozen(i) ? 1 : 0);
  }
  if (std::fclose(f) != 0) {
    std::fprintf(stderr, "cannot write %s\n", path.c_str());
    std::exit(2);
  }
}
// rows [r0, r0 + n) of a [B, ...] batch.
void take_rows(const model::Batch& full, int r0, int n, model::Batch& out) {
  const int T = full.T;
  out.resize(n, T, false);
  out.goal = full.goal;
  for (int b = 0; b < n; ++b) {
    const int s = r0 + b;
    out.lengths[b] = full.lengths[s];
    std::copy_n(&full.states[size_t(s) * T * model::kStateDim], size_t(T) * model::kStateDim,
                &out.states[size_t(b) * T * model::kStateDim]);
    std::copy_n(&full.actions[size_t(s) * T * model::kActionDim], size_t(T) * model::kActionDim,
                &out.actions[size_t(b) * T * model::kActionDim]);
  }
  if (full.goal == model::GoalKind::kObs) {
    out.goal_states.assign(&full.goal_states[size_t(r0) * model::kStateDim],
                           &full.goal_states[size_t(r0 + n) * model::kStateDim]);
  } else {
    out.L = full.L;
    out.tokens.assign(&full.tokens[size_t(r0) * full.L], &full.tokens[size_t(r0 + n) * full.L]);
    out.token_lengths.assign(&full.token_lengths[r0], &full.token_lengths[r0 + n]);
  }
}
}  // namespace

int main(int argc, char** argv) {
  learner::Dist dist(&argc, &argv);
  if (argc < 3) {
    std::fprintf(stderr, "usage: step_main OUT R [steps]\n");
    return 2;
  }
  const std::string out = argv[1];
  const int steps = argc > 3 ? std::atoi(argv[3]) : 3;
  const int B = 8, T = 20, R = dist.size();
  if (R != std::atoi(argv[2])) {
    std::fprintf(stderr, "communicator has %d rank(s), expected %s (singletons?)\n", R, argv[2]);
    return 2;
  }
  if (B % R) {
    std::fprintf(stderr, "B = %d is not divisible by %d ranks\n", B, R);
    return 2;
  }
  proto::Config cfg = load_config("cpu", {"model.mlp_hidden=32", "model.rnn_hidden=32", "train.batch_sequences=8",
                                          "train.window_min=16", "train.window_max=20"});
  model::ModelDims dims = model::dims_from_config(cfg);
  model::SyntheticOptions so;
  so.episodes = 16;
  so.episode_steps = 40;
  so.window_min = so.window_max = T;  // every window full length
  model::SyntheticPlay play(so);
  dims.vocab = std::max(dims.vocab, play.vocab());
  model::Model m(dims, 5);
  nn::Rng data_rng(11);
  model::Batch full[2], mine[2];
  play.sample_goal_batch(full[0], B, data_rng);
  play.sample_lang_batch(full[1], B, data_rng);
  const int n = B / R, r0 = dist.rank() * n;
  for (int k = 0; k < 2; ++k) take_rows(full[k], r0, n, mine[k]);
  const model::Batch* bp[2] = {&mine[0], &mine[1]};
  // the same noise as the full batch's rows r0.. (eps[k] is [B_k, P])
  std::vector<float> eps_full[2], eps_mine[2];
  nn::Rng noise(3);
  for (int k = 0; k < 2; ++k) {
    eps_full[k].resize(size_t(B) * dims.P);
    noise.fill_normal(eps_full[k].data(), eps_full[k].size());
    eps_mine[k].assign(&eps_full[k][size_t(r0) * dims.P], &eps_full[k][size_t(r0 + n) * dims.P]);
  }
  const float* ep[2] = {eps_mine[0].data(), eps_mine[1].data()};

  nn::Adam adam(m.params().size());
  nn::Rng rng(1);
  learner::StepStats st;
  int bad = 0;
  for (int s = 0; s < steps; ++s) {
    // no clipping: compare the raw averaged gradient
    if (!learner::data_parallel_step(m, adam, dist, bp, 2, rng, 0.0, st, ep)) ++bad;
    if (s == 0 && dist.rank() == 0) write_floats(out + ".grad", m.params().grad(), m.params().size());
    if (!dist.all_equal(learner::param_checksum(m))) ++bad;
  }
  if (dist.rank() == 0) {
    write_floats(out + ".params", m.params().value(), m.params().size());
    write_tensors(out + ".tensors", m);
  }
  std::printf("rank %d/%d: loss %.6f, %d bad\n", dist.rank(), R, st.loss, bad);
  return bad == 0 ? 0 : 1;
}
