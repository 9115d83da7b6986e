#include "learner/learn.h"

#include <omp.h>

#include <algorithm>
#include <cerrno>
#include <chrono>
#include <cmath>
#include <csignal>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <memory>
#include <string>
#include <thread>

#include "common/checksum.h"
#include "common/flags.h"
#include "common/log.h"
#include "learner/checkpoints.h"
#include "learner/publish.h"
#include "nn/flops.h"
#include "proto/config.h"
#include "replay/batch_builder.h"
#include "replay/loader.h"

namespace mcil::learner {

bool data_parallel_step(model::Model& m, nn::Adam& adam, const Dist& dist, const model::Batch* const* batches, int K,
                        nn::Rng& rng, double clip, StepStats& out, const float* const* eps, bool inject_nan) {
  auto& p = m.params();
  out.terms.resize(K);
  double loss = eps ? m.loss_and_grad_eps(batches, K, eps, out.terms.data(), true)
                    : m.loss_and_grad(batches, K, rng, out.terms.data());
  if (inject_nan) {
    loss = std::nan("");
    p.grad()[0] = std::nanf("");
  }
  // the gradient: one collective over the whole contiguous buffer
  dist.allreduce_mean(p.grad(), p.size());
  // the loss terms of every rank: one small collective (for logs and the finiteness check)
  out.scratch.assign(size_t(K) * 4 + 2, 0.0);
  for (int k = 0; k < K; ++k) {
    out.scratch[k * 4 + 0] = out.terms[k].nll;
    out.scratch[k * 4 + 1] = out.terms[k].kl;
    out.scratch[k * 4 + 2] = out.terms[k].loss;
    out.scratch[k * 4 + 3] = out.terms[k].frames;
  }
  out.scratch[K * 4] = loss;
  out.scratch[K * 4 + 1] = std::isfinite(loss) ? 0.0 : 1.0;
  dist.allreduce_sum(out.scratch.data(), out.scratch.size());
  const double R = dist.size();
  out.frames = 0;
  for (int k = 0; k < K; ++k) {
    out.terms[k].nll = out.scratch[k * 4 + 0] / R;
    out.terms[k].kl = out.scratch[k * 4 + 1] / R;
    out.terms[k].loss = out.scratch[k * 4 + 2] / R;
    out.terms[k].frames = int(out.scratch[k * 4 + 3]);
    out.frames += int64_t(out.scratch[k * 4 + 3]);
  }
  out.loss = out.scratch[K * 4] / R;
  // the averaged gradient is identical on every rank, so is its norm: every rank decides alike
  out.grad_norm = nn::clip_grad_norm(p.grad(), p.size(), clip);
  if (out.scratch[K * 4 + 1] != 0.0 || !std::isfinite(out.loss) || !std::isfinite(out.grad_norm)) return false;
  adam.step(p.value(), p.grad());
  return true;
}

double scheduled_lr(const proto::TrainConfig& t, int64_t step, int64_t end_step) {
  const double lr = t.lr();
  const double end = double(end_step > 0 ? std::min(end_step, t.steps()) : t.steps());
  const double n = t.lr_decay_share() * end, start = end - n;
  if (n <= 0 || double(step) < start) return lr;
  const double x = std::min(1.0, (double(step) - start) / n);  // 0 at the decay's start, 1 at the end
  const double lo = lr * t.lr_final();
  return lo + (lr - lo) * 0.5 * (1 + std::cos(M_PI * x));
}

double average_decay(double decay, int64_t t) { return std::min(decay, (1.0 + double(t)) / (10.0 + double(t))); }

void update_average(float* avg, const float* params, size_t n, double decay, int64_t t) {
  const float w = float(1.0 - average_decay(decay, t));  // the weight of the new parameters
  const std::ptrdiff_t len = std::ptrdiff_t(n);
#pragma omp parallel for simd schedule(static)
  for (std::ptrdiff_t i = 0; i < len; ++i) avg[i] += w * (params[i] - avg[i]);
}

uint64_t param_checksum(const model::Model& m) { return crc32(m.params().value(), m.params().size() * sizeof(float)); }

namespace {

volatile std::sig_atomic_t g_stop_signal = 0;
void on_stop_signal(int sig) { g_stop_signal = sig; }

void install_stop_handlers() {
  struct sigaction sa = {};
  sa.sa_handler = on_stop_signal;
  sigemptyset(&sa.sa_mask);
  sigaction(SIGTERM, &sa, nullptr);
  sigaction(SIGINT, &sa, nullptr);
}

// what every rank throws together (on_all_ranks): each then leaves through MPI_Finalize, which
// needs them all. Anything else thrown on one rank aborts the job (cmd_learn).
struct RanksFailed : std::runtime_error {
  using std::runtime_error::runtime_error;
};

// runs `fn` on every rank; if it throws on any rank, every rank throws (no rank is left
// waiting in a collective). the failing rank's own message is kept.
template <class Fn>
void on_all_ranks(const Dist& dist, const char* what, Fn&& fn) {
  std::string err;
  try {
    fn();
  } catch (const std::exception& e) {
    err = e.what();
  }
  if (dist.any(!err.empty()))
    throw RanksFailed(err.empty() ? std::string(what) + " failed on another rank (see its log)" : err);
}

// test-only fault injection: MCIL_LEARN_TEST_NAN_AT_STEP=N makes rank 0's loss NaN at step N
// (tests/learner checks that training stops with a message and keeps the last checkpoint).
int64_t nan_injection_step() {
  const char* s = std::getenv("MCIL_LEARN_TEST_NAN_AT_STEP");
  return s && *s ? std::atoll(s) : -1;
}
// test-only fault injection: MCIL_LEARN_TEST_THROW_AT_STEP=N makes the last rank throw after
// step N, as a failure of one rank alone would (tests/learner checks that the job ends, not hangs).
int64_t throw_injection_step() {
  const char* s = std::getenv("MCIL_LEARN_TEST_THROW_AT_STEP");
  return s && *s ? std::atoll(s) : -1;
}

// test-only: MCIL_LEARN_TEST_STEP_DELAY_MS=N sleeps N ms per step, so that a test can kill a
// tiny run between two checkpoints.
int step_delay_ms() {
  const char* s = std::getenv("MCIL_LEARN_TEST_STEP_DELAY_MS");
  return s && *s ? std::atoi(s) : 0;
}

// "" when every row given to the metrics file so far has reached it (a full disk shows here, at
// the flush), else the error naming the file.
std::string metrics_write_error(std::FILE* f, const std::string& path) {
  errno = 0;
  if (std::fflush(f) == 0 && !std::ferror(f)) return "";
  return "cannot write the metrics file " + path + ": " + (errno ? std::strerror(errno) : "write error");
}

}  // namespace
}  // namespace mcil::learner

namespace mcil {
using namespace mcil::learner;

namespace {
// the flags of `mcil learn` that are not config fields, parsed before MPI starts (an error in
// them is one process's, not a rank's)
struct LearnRun {
  int64_t log_every, check_every;
  int keep;
  std::string metrics_path;
  int threads;  // OpenMP threads per rank, 0: cores / ranks
  int loaders;  // 0: batches built in-process
  bool resume;
};
int train_on_ranks(const Dist& dist, const proto::Config& cfg, const LearnRun& run);
}  // namespace

// `mcil learn`: data-parallel MCIL training from the play shards and the annotation file.
int cmd_learn(int argc, char** argv) {
  Flags f("learn",
          "Train the MCIL model on play shards (relabeled goal windows) and hindsight-language annotations. "
          "Data parallel over MPI: `mpirun -np R mcil learn ...`; a single process without mpirun.");
  f.add_config_flags("cpu");
  f.add("play", "", "play shard directory (replay.play_dir)");
  f.add("annotations", "", "annotation file from `mcil annotate` (replay.annotations)");
  f.add("steps", "", "train until this step (train.steps)");
  f.add("minutes", "", "stop after this wall time, 0 = no limit (train.minutes)");
  f.add("checkpoint-dir", "", "where checkpoints go (train.checkpoint_dir)");
  f.add("checkpoint-every", "", "checkpoint period in steps (train.checkpoint_every)");
  f.add_bool("resume", "continue from the newest good checkpoint in the checkpoint directory");
  f.add("keep", "3", "checkpoints kept (the newest)");
  f.add("log-every", "50", "print loss terms, gradient norm and frames/s every N steps");
  f.add("check-every", "100", "compare a parameter checksum across ranks every N steps");
  f.add("threads", "0", "OpenMP threads per rank (0: cores / ranks)");
  f.add("metrics", "", "loss curve as TSV (default: <checkpoint-dir>/metrics.tsv)");
  f.add("loaders", "0",
        "data source: 0 = build batches in-process (bitwise resumable); N > 0 = take them from N `mcil loader` "
        "processes (each rank binds net.batch_endpoint port + rank; loaders need net.learner_ranks = ranks)");
  if (!f.parse(argc, argv)) return 0;
  proto::Config cfg = load_config(f.str("config"), f.overrides());
  if (f.given("play")) cfg.mutable_replay()->set_play_dir(f.str("play"));
  if (f.given("annotations")) cfg.mutable_replay()->set_annotations(f.str("annotations"));
  if (f.given("steps")) cfg.mutable_train()->set_steps(f.i64("steps"));
  if (f.given("minutes")) cfg.mutable_train()->set_minutes(float(f.f64("minutes")));
  if (f.given("checkpoint-dir")) cfg.mutable_train()->set_checkpoint_dir(f.str("checkpoint-dir"));
  if (f.given("checkpoint-every")) cfg.mutable_train()->set_checkpoint_every(int(f.i64("checkpoint-every")));
  validate_config(cfg);
  const proto::TrainConfig& tc = cfg.train();
  if (tc.steps() <= 0) throw FlagError("--steps (train.steps) must be positive");
  if (tc.checkpoint_every() <= 0) throw FlagError("--checkpoint-every (train.checkpoint_every) must be positive");
  const int64_t log_every = std::max<int64_t>(1, f.i64("log-every"));
  const int64_t check_every = std::max<int64_t>(1, f.i64("check-every"));
  const int keep = int(std::max<int64_t>(1, f.i64("keep")));
  const std::string dir = tc.checkpoint_dir();
  const std::string metrics_path =
      f.str("metrics").empty() ? (std::filesystem::path(dir) / "metrics.tsv").string() : f.str("metrics");
  const int64_t threads = f.i64("threads"), loaders = f.i64("loaders");
  if (threads < 0 || threads > 4096) throw FlagError("--threads must be in 0..4096");
  if (loaders < 0 || loaders > 4096) throw FlagError("--loaders must be in 0..4096");

  Dist dist(nullptr, nullptr);
  try {
    return train_on_ranks(dist, cfg,
                          {log_every, check_every, keep, metrics_path, int(threads), int(loaders), f.on("resume")});
  } catch (const RanksFailed&) {
    throw;  // every rank is here: MPI_Finalize (the Dist destructor) returns
  } catch (const std::exception& e) {
    if (dist.size() == 1) throw;
    // the other ranks wait in a collective and MPI_Finalize would wait for them: end them all
    std::fprintf(stderr, "mcil learn: error on rank %d: %s; aborting every rank\n", dist.rank(), e.what());
    std::fflush(stderr);
    dist.abort(1);
  }
}

namespace {

// the training itself, on every rank (cmd_learn has parsed the flags and the config)
int train_on_ranks(const Dist& dist, const proto::Config& cfg, const LearnRun& run) {
  const proto::TrainConfig& tc = cfg.train();
  const std::string& dir = tc.checkpoint_dir();
  const int64_t log_every = run.log_every, check_every = run.check_every;
  const int keep = run.keep;
  const std::string& metrics_path = run.metrics_path;
  const int rank = dist.rank(), R = dist.size();
  set_log_tag(R > 1 ? "learner-" + std::to_string(rank) : "learner");
  install_stop_handlers();
  {
    const int threads = run.threads > 0 ? run.threads : std::max(1, omp_get_num_procs() / R);
    omp_set_num_threads(threads);
  }

  // ---- setup: tokenizer, data, model, optimizer (identical construction on every rank)
  const int B = tc.batch_sequences();
  std::unique_ptr<lang::Tokenizer> tok;
  std::unique_ptr<replay::BatchBuilder> data;
  std::unique_ptr<model::Model> m;
  std::unique_ptr<nn::Adam> adam;
  int64_t step = 0;
  std::vector<float> resumed_average;  // rank 0: the resumed checkpoint's running average, if any
  on_all_ranks(dist, "setup", [&] {
    bool lang = false;
    for (const auto& d : tc.datasets()) lang |= d.goal() == "lang_scratch";
    const model::ModelDims dims = model::dims_from_config(cfg);
    if (lang) {
      tok = std::make_unique<lang::Tokenizer>(replay::training_tokenizer(cfg));
      if (tok->vocab_size() > dims.vocab)
        throw std::invalid_argument("tokenizer has " + std::to_string(tok->vocab_size()) +
                                    " ids but the model's vocabulary is " + std::to_string(dims.vocab) +
                                    " (model.vocab_size / lang.vocab_size)");
    }
    data = std::make_unique<replay::BatchBuilder>(cfg, tok.get(), tc.seed(), uint64_t(rank));
    m = std::make_unique<model::Model>(dims, cfg.model().seed());
    adam = std::make_unique<nn::Adam>(m->params().size(), nn::AdamConfig{tc.lr()});
  });
  // with --loaders, batches come over the network (replay/loader.h); the builder above still
  // names the datasets and gives the normalization statistics.
  const int loaders = run.loaders;
  std::unique_ptr<replay::LoaderFeed> feed;
  on_all_ranks(dist, "loader endpoint", [&] {
    if (loaders == 0) return;
    if (cfg.net().learner_ranks() != R)
      throw std::invalid_argument(
          "--loaders: net.learner_ranks is " + std::to_string(cfg.net().learner_ranks()) + " but there are " +
          std::to_string(R) + " ranks; set --set net.learner_ranks=" + std::to_string(R) + " here and on the loaders");
    std::vector<std::string> names;
    for (int k = 0; k < data->num_datasets(); ++k) names.push_back(data->name(k));
    feed = std::make_unique<replay::LoaderFeed>(cfg, rank, names, m->batch_shape(), B);
    MCIL_LOG(info) << "taking batches from " << loaders << " loader(s) on " << feed->endpoint();
  });
  if (rank == 0) {
    std::string ds;
    for (int k = 0; k < data->num_datasets(); ++k)
      ds += std::string(k ? ", " : "") + data->name(k) + " (" + model::goal_kind_name(data->goal(k)) + ", " +
            std::to_string(data->num_windows(k)) + " windows)";
    MCIL_LOG(info) << "config " << cfg.name() << ": " << m->params().summary() << "; " << R << " rank(s) x " << B
                   << " sequences x " << tc.window_max() << " steps per dataset; datasets: " << ds;
  }

  // ---- initial state on rank 0 (fresh or resumed), then broadcast to every rank
  on_all_ranks(dist, "resume", [&] {
    if (rank != 0) return;
    const std::vector<std::string> existing = list_checkpoints(dir);
    if (run.resume) {
      // the checkpoint's config against this run's (learner/checkpoints.h: a change that matters,
      // a shape change included, is refused naming the field; steps, budget, paths may change)
      std::optional<Resumed> r;
      try {
        r = load_latest_checkpoint(dir, *m, *adam, &cfg, &resumed_average);
      } catch (const ConfigDiffers& e) {
        throw std::runtime_error(std::string("--resume: ") + e.what());
      }
      if (r) {
        step = r->step;
        for (const auto& s : r->skipped) std::fprintf(stderr, "mcil learn: skipped damaged checkpoint %s\n", s.c_str());
        MCIL_LOG(info) << "resumed from " << r->path << " at step " << step;
        return;
      }
      if (!existing.empty())
        throw std::runtime_error("--resume: every checkpoint in " + dir + " is damaged (" +
                                 std::to_string(existing.size()) + " tried); move them away to start afresh");
      MCIL_LOG(info) << "--resume: no checkpoint in " << dir << ", starting from step 0";
    } else if (!existing.empty()) {
      throw std::runtime_error(dir + " already holds checkpoints (newest " + existing.front() +
                               "); pass --resume to continue, or another --checkpoint-dir");
    }
    // fresh start: normalization statistics from the training shards
    float mean[model::kStateDim], sd[model::kStateDim];
    replay::state_normalization(data->play_shards(), mean, sd);
    m->set_normalization(mean, sd);
  });
  {
    auto& p = m->params();
    dist.broadcast(p.value(), p.size(), 0);
    dist.broadcast(adam->m(), adam->size(), 0);
    dist.broadcast(adam->v(), adam->size(), 0);
    int64_t st[2] = {step, adam->t()};
    dist.broadcast(st, sizeof st, 0);
    step = st[0];
    adam->set_t(st[1]);
    if (!dist.all_equal(param_checksum(*m))) throw RanksFailed("ranks disagree on the initial parameters");
  }

  // rank 0 keeps the running average of the parameters (train.ema_decay), from the resumed
  // checkpoint's or, fresh or resumed from a file without one, from the parameters themselves
  std::unique_ptr<nn::Params> average;
  if (rank == 0 && tc.ema_decay() > 0) {
    average = std::make_unique<nn::Params>(m->params());
    if (resumed_average.size() == average->size())
      std::copy(resumed_average.begin(), resumed_average.end(), average->value());
    else if (step > 0)
      MCIL_LOG(info) << "the resumed checkpoint has no parameter average: it starts from the step-" << step
                     << " parameters";
  }
  resumed_average = {};
  const nn::Params& acting = average ? *average : m->params();  // what evaluators get

  // rank 0 publishes parameters (evaluators) and metrics (dashboard); never blocks (learner/publish.h)
  std::unique_ptr<Publisher> pub = make_publisher(cfg, acting, rank);
  // resumed: the rows logged so far go into the dashboard history, which then starts at step 0
  if (pub && step > 0) pub->seed_history(metrics_path, step);

  // the metrics file (rank 0). every write is checked at its flush: a failure before training
  // (the header) is an error on every rank; one during training stops it like a signal, with a
  // final checkpoint, and the run exits 1 naming the file (metrics_error).
  std::FILE* metrics = nullptr;
  std::string metrics_error;
  on_all_ranks(dist, "metrics file", [&] {
    if (rank != 0) return;
    std::filesystem::create_directories(std::filesystem::path(metrics_path).parent_path().empty()
                                            ? std::filesystem::path(".")
                                            : std::filesystem::path(metrics_path).parent_path());
    const bool fresh = !std::filesystem::exists(metrics_path) || step == 0;
    metrics = std::fopen(metrics_path.c_str(), fresh ? "w" : "a");
    if (!metrics)
      throw std::runtime_error("cannot write the metrics file " + metrics_path + ": " + std::strerror(errno));
    if (fresh) {
      std::fprintf(metrics, "step\tloss");
      for (int k = 0; k < data->num_datasets(); ++k)
        std::fprintf(metrics, "\tnll_%s\tkl_%s", data->name(k).c_str(), data->name(k).c_str());
      std::fprintf(metrics, "\tgrad_norm\tframes_per_s\tseconds\tdata_ms\tlr\n");
    }
    if (const std::string e = metrics_write_error(metrics, metrics_path); !e.empty()) {
      std::fclose(metrics);
      metrics = nullptr;
      throw std::runtime_error(e);
    }
  });

  // ---- the training loop
  const int K = data->num_datasets();
  std::vector<model::Batch> batches(K);
  std::vector<const model::Batch*> bp(K);
  for (int k = 0; k < K; ++k) bp[k] = &batches[k];
  StepStats stats;
  nn::Rng plan_rng;
  const int64_t nan_at = nan_injection_step(), throw_at = throw_injection_step();
  const int delay_ms = step_delay_ms();
  std::string last_ckpt = list_checkpoints(dir).empty() ? "" : list_checkpoints(dir).front();
  int64_t last_written = step;
  const auto t_start = std::chrono::steady_clock::now();
  const uint64_t flops0 = nn::gemm_flops();
  const int64_t steps_before = step;
  auto t_log = t_start;
  int64_t frames_since_log = 0;
  double step_data_wait_s = 0, data_wait_since_log = 0;  // time getting the step's batches
  double smooth_loss = 0;
  std::vector<double> mean_terms(size_t(K) * 2, 0.0);
  int64_t since_log = 0;
  const double minutes = tc.minutes();
  const int64_t step0 = step;  // this process's first step (a resumed run starts later)
  int64_t end_step = tc.steps();
  double lr_now = tc.lr();
  auto save = [&] {
    if (rank == 0) {
      last_ckpt = write_checkpoint(dir, step, *m, *adam, cfg, tok.get(), R, keep, average ? average->value() : nullptr);
      MCIL_LOG(info) << "checkpoint " << last_ckpt;
    }
    last_written = step;
  };

  if (rank == 0)
    std::printf("%8s %9s %s %9s %10s %8s %8s\n", "step", "loss", "per-dataset nll / kl", "grad_norm", "frames/s", "min",
                "data_ms");
  const auto budget_spent = [&] {
    return minutes > 0 &&
           std::chrono::duration<double>(std::chrono::steady_clock::now() - t_start).count() / 60 >= minutes;
  };
  while (step < tc.steps()) {
    const auto t_data = std::chrono::steady_clock::now();
    bool starved = false;  // a stop signal or the time budget came while this rank waited for loaders
    if (!feed) {
      data->set_step(step);
      for (int k = 0; k < K; ++k) data->build(k, B, batches[k]);
    } else {
      starved = !feed->fill(batches.data(), [&] { return g_stop_signal != 0 || budget_spent(); });
    }
    step_data_wait_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t_data).count();
    // stop on a signal (any rank's), when the wall-time budget is spent, or when rank 0 cannot
    // write the metrics file. Every rank agrees here, before the step's collectives: a rank that
    // stopped on its own while waiting for loaders would leave the others in the allreduce.
    const bool signalled = g_stop_signal != 0, spent = budget_spent();
    if (dist.any(starved || signalled || spent || !metrics_error.empty())) {
      // why, over all ranks (a signal or the budget may reach another rank first; a rank starves
      // only on a signal or the budget)
      const bool any_signal = dist.any(signalled), any_metrics = dist.any(!metrics_error.empty()),
                 any_starved = dist.any(starved);
      if (rank == 0)
        MCIL_LOG(info) << (any_signal    ? "stop signal"
                           : any_metrics ? "metrics write error"
                                         : "time budget")
                       << (any_starved ? " while waiting for loaders" : "") << ": stopped at step " << step;
      break;
    }
    data_wait_since_log += step_data_wait_s;
    // with a wall-time budget, the step it will stop at (from this process's speed so far, every
    // 100 steps, rank 0's estimate for all): the lr decay ends there. never rises once lowered.
    if (minutes > 0 && step > step0 && (step - step0) % 100 == 0) {
      int64_t est = end_step;
      if (rank == 0) {
        const double el = std::chrono::duration<double>(std::chrono::steady_clock::now() - t_start).count() / 60.0;
        const double rate = double(step - step0) / std::max(1e-9, el);  // steps per minute
        est = std::min<int64_t>(tc.steps(), step + int64_t(rate * std::max(0.0, minutes - el)));
      }
      dist.broadcast(&est, sizeof est, 0);
      if (rank == 0 && est < tc.steps() && end_step == tc.steps())
        MCIL_LOG(info) << "the " << minutes << "-minute budget will stop training near step " << est << " (train.steps "
                       << tc.steps() << "): the learning-rate decay ends there";
      end_step = est;
    }
    lr_now = std::min(lr_now, scheduled_lr(tc, step, end_step));
    adam->set_lr(lr_now);
    plan_rng = nn::Rng(replay::derive_seed({tc.seed(), uint64_t(rank), uint64_t(step), 0x706c616eull}));
    const bool ok = data_parallel_step(*m, *adam, dist, bp.data(), K, plan_rng, tc.grad_clip(), stats, nullptr,
                                       step == nan_at && rank == 0);
    if (!ok) {
      if (rank == 0) {
        std::string terms;
        for (int k = 0; k < K; ++k)
          terms += " " + data->name(k) + ": nll " + std::to_string(stats.terms[k].nll) + " kl " +
                   std::to_string(stats.terms[k].kl) + ";";
        std::fprintf(
            stderr,
            "mcil learn: non-finite loss or gradient at step %lld (loss %g, grad norm %g;%s); stopping without "
            "an update. last good checkpoint: %s\n",
            static_cast<long long>(step), stats.loss, stats.grad_norm, terms.c_str(),
            last_ckpt.empty() ? "(none yet)" : last_ckpt.c_str());
      }
      if (metrics) std::fclose(metrics);
      return 3;
    }
    ++step;
    if (average) update_average(average->value(), m->params().value(), average->size(), tc.ema_decay(), adam->t());
    if (delay_ms > 0) std::this_thread::sleep_for(std::chrono::milliseconds(delay_ms));
    frames_since_log += stats.frames;
    ++since_log;
    for (int k = 0; k < K; ++k) mean_terms[k * 2] += stats.terms[k].nll, mean_terms[k * 2 + 1] += stats.terms[k].kl;
    smooth_loss += stats.loss;
    if (pub) pub->after_step(step, acting);
    if (step == throw_at && rank == R - 1)
      throw std::runtime_error("test fault after step " + std::to_string(step) + " (MCIL_LEARN_TEST_THROW_AT_STEP)");

    if (step % check_every == 0 && !dist.all_equal(param_checksum(*m)))
      throw RanksFailed("replicas diverged: parameter checksums differ across ranks at step " + std::to_string(step));
    const auto now = std::chrono::steady_clock::now();
    const double elapsed_min = std::chrono::duration<double>(now - t_start).count() / 60.0;
    if (step % log_every == 0 || step == tc.steps()) {
      const double sec = std::chrono::duration<double>(now - t_log).count();
      const double fps = sec > 0 ? frames_since_log / sec : 0;
      if (rank == 0) {
        std::string terms;
        char buf[96];
        for (int k = 0; k < K; ++k) {
          std::snprintf(buf, sizeof buf, " %s %.3f / %.3f", data->name(k).c_str(), mean_terms[k * 2] / since_log,
                        mean_terms[k * 2 + 1] / since_log);
          terms += buf;
        }
        std::printf("%8lld %9.4f%s %9.3f %10.0f %8.2f %8.2f\n", static_cast<long long>(step), smooth_loss / since_log,
                    terms.c_str(), stats.grad_norm, fps, elapsed_min, 1e3 * data_wait_since_log / since_log);
        std::fflush(stdout);
        std::fprintf(metrics, "%lld\t%.6f", static_cast<long long>(step), smooth_loss / since_log);
        for (int k = 0; k < K; ++k)
          std::fprintf(metrics, "\t%.6f\t%.6f", mean_terms[k * 2] / since_log, mean_terms[k * 2 + 1] / since_log);
        std::fprintf(metrics, "\t%.6f\t%.1f\t%.1f\t%.3f\t%.3g\n", stats.grad_norm, fps, elapsed_min * 60,
                     1e3 * data_wait_since_log / since_log, lr_now);
        if (metrics_error.empty()) {
          metrics_error = metrics_write_error(metrics, metrics_path);
          if (!metrics_error.empty())
            MCIL_LOG(error) << metrics_error << "; stopping at step " << step << " with a final checkpoint";
        }
        if (pub) {
          LogPeriod lp;
          lp.step = step;
          lp.loss = smooth_loss / since_log;
          lp.grad_norm = stats.grad_norm;
          lp.frames_per_s = fps;
          lp.elapsed_s = elapsed_min * 60;
          lp.data_wait_s = data_wait_since_log;
          if (feed) lp.peers = feed->receiver().peers();
          for (int k = 0; k < K; ++k) {
            lp.datasets.push_back(data->name(k));
            lp.nll.push_back(mean_terms[k * 2] / since_log);
            lp.kl.push_back(mean_terms[k * 2 + 1] / since_log);
          }
          pub->metrics(lp);
        }
      }
      t_log = now;
      frames_since_log = 0;
      data_wait_since_log = 0;
      since_log = 0;
      smooth_loss = 0;
      std::fill(mean_terms.begin(), mean_terms.end(), 0.0);
    }
    if (step % tc.checkpoint_every() == 0) save();
  }
  if (last_written != step || last_ckpt.empty()) save();  // the stop checkpoint (step 0 if stopped before any)
  if (pub) pub->after_step(step, acting, true);           // the final parameters, for live evaluators
  if (metrics) {
    if (metrics_error.empty()) metrics_error = metrics_write_error(metrics, metrics_path);
    if (std::fclose(metrics) != 0 && metrics_error.empty())
      metrics_error = "cannot write the metrics file " + metrics_path + ": " + std::strerror(errno);
    metrics = nullptr;
  }
  if (rank == 0) {
    // this rank's GEMM work over its wall time (data waits, checkpoints and collectives included).
    const double sec = std::chrono::duration<double>(std::chrono::steady_clock::now() - t_start).count();
    const double gflop = 1e-9 * double(nn::gemm_flops() - flops0);
    MCIL_LOG(info) << "rank 0: " << (step - steps_before) << " steps in " << sec / 60 << " min, GEMM "
                   << gflop / std::max<int64_t>(1, step - steps_before) << " GFLOP/step, "
                   << gflop / std::max(1e-9, sec) << " GFLOP/s";
    std::printf("final checkpoint: %s (step %lld)\n", last_ckpt.c_str(), static_cast<long long>(step));
  }
  dist.barrier();
  if (!metrics_error.empty()) {
    std::fprintf(stderr, "mcil learn: error: %s (training stopped at step %lld, checkpoint %s)\n",
                 metrics_error.c_str(), static_cast<long long>(step), last_ckpt.c_str());
    return 1;
  }
  return 0;
}

}  // namespace

}  // namespace mcil
