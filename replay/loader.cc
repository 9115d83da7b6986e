// `mcil loader`, model::Batch <-> wire conversion, and the learner's LoaderFeed (replay/loader.h).
#include "replay/loader.h"

#include <time.h>

#include <algorithm>
#include <chrono>
#include <csignal>
#include <cstdio>
#include <stdexcept>

#include "common/flags.h"
#include "common/log.h"
#include "proto/config.h"
#include "replay/batch_builder.h"

namespace mcil::replay {

void BatchWire::to_view(const model::Batch& b, const std::string& dataset, net::BatchView* v) {
  *v = net::BatchView{};
  v->dataset = dataset;
  v->B = b.B;
  v->T = b.T;
  v->lengths = b.lengths;
  actions_.resize(b.actions.size());
  for (size_t i = 0; i < b.actions.size(); ++i) {
    if (b.actions[i] < 0 || b.actions[i] > 255)
      throw std::invalid_argument("dataset '" + dataset + "': action bin " + std::to_string(b.actions[i]) +
                                  " does not fit the wire's uint8 (model.action_bins must be <= 256)");
    actions_[i] = uint8_t(b.actions[i]);
  }
  v->actions = actions_;
  const bool px = b.image_size > 0;
  if (px) {
    v->obs = proto::OBS_PIXELS;
    v->H = v->W = b.image_size;
    v->pixels = b.pixels;
    v->proprio = b.proprio;
  } else {
    v->obs = proto::OBS_STATE;
    v->states = b.states;
  }
  switch (b.goal) {
    case model::GoalKind::kObs:
      if (px) {
        v->goal = proto::GOAL_IMAGE;
        v->goal_image = b.goal_pixels;
        v->goal_proprio = b.goal_proprio;
      } else {
        v->goal = proto::GOAL_STATE;
        v->goal_state = b.goal_states;
      }
      break;
    case model::GoalKind::kLangScratch:
      v->goal = proto::GOAL_LANG_TOKENS;
      v->L = b.L;
      v->tokens = b.tokens;
      v->token_lengths = b.token_lengths;
      break;
    case model::GoalKind::kLangPretrained:
      v->goal = proto::GOAL_LANG_EMBEDDING;
      v->E = b.B > 0 ? int32_t(b.lang_embed.size() / size_t(b.B)) : 0;
      v->embeddings = b.lang_embed;
      break;
    case model::GoalKind::kTaskId:
      v->goal = proto::GOAL_TASK_ID;
      v->task_ids = b.task_ids;
      break;
  }
}

std::string batch_from_view(const net::BatchView& v, model::Batch& out) {
  const bool px = v.obs == proto::OBS_PIXELS;
  if (!px && v.obs != proto::OBS_STATE) return "observation kind " + std::to_string(int(v.obs)) + " unknown";
  if (px && v.H != v.W) return "non-square images";
  out.resize(v.B, v.T, px, px ? v.H : 0);
  std::copy(v.lengths.begin(), v.lengths.end(), out.lengths.begin());
  std::copy(v.actions.begin(), v.actions.end(), out.actions.begin());  // uint8 -> int32 bins
  if (px) {
    std::copy(v.pixels.begin(), v.pixels.end(), out.pixels.begin());
    std::copy(v.proprio.begin(), v.proprio.end(), out.proprio.begin());
  } else {
    std::copy(v.states.begin(), v.states.end(), out.states.begin());
  }
  out.L = 0;
  switch (v.goal) {
    case proto::GOAL_STATE:
    case proto::GOAL_IMAGE:
      out.goal = model::GoalKind::kObs;
      out.goal_states.assign(v.goal_state.begin(), v.goal_state.end());
      out.goal_pixels.assign(v.goal_image.begin(), v.goal_image.end());
      out.goal_proprio.assign(v.goal_proprio.begin(), v.goal_proprio.end());
      break;
    case proto::GOAL_LANG_TOKENS:
      out.goal = model::GoalKind::kLangScratch;
      out.L = v.L;
      out.tokens.assign(v.tokens.begin(), v.tokens.end());
      out.token_lengths.assign(v.token_lengths.begin(), v.token_lengths.end());
      break;
    case proto::GOAL_LANG_EMBEDDING:
      out.goal = model::GoalKind::kLangPretrained;
      out.lang_embed.assign(v.embeddings.begin(), v.embeddings.end());
      break;
    case proto::GOAL_TASK_ID:
      out.goal = model::GoalKind::kTaskId;
      out.task_ids.assign(v.task_ids.begin(), v.task_ids.end());
      break;
    default:
      return "goal kind " + std::to_string(int(v.goal)) + " unknown";
  }
  return "";
}

LoaderFeed::LoaderFeed(const proto::Config& cfg, int rank, std::vector<std::string> datasets, model::BatchShape shape,
                       int B)
    : datasets_(std::move(datasets)), shape_(shape), B_(B) {
  net::ReceiverOptions opt;
  opt.datasets = datasets_;
  rx_ = std::make_unique<net::BatchReceiver>(cfg, rank, opt);
}

LoaderFeed::~LoaderFeed() = default;

bool LoaderFeed::fill(model::Batch* out, const std::function<bool()>& stop) {
  for (size_t k = 0; k < datasets_.size(); ++k) {
    const auto t0 = std::chrono::steady_clock::now();
    auto next_note = t0 + std::chrono::seconds(10);
    for (;;) {
      if (stop && stop()) return false;
      const net::BatchView* v = rx_->next(datasets_[k], 200);
      if (!v) {
        const auto now = std::chrono::steady_clock::now();
        if (now >= next_note) {
          next_note = now + std::chrono::seconds(10);
          MCIL_LOG(warn) << "no batch of '" << datasets_[k] << "' for "
                         << int(std::chrono::duration<double>(now - t0).count()) << " s on " << rx_->endpoint() << " ("
                         << rx_->alive_loaders() << " loader(s) alive); is `mcil loader` running with "
                         << "the same config and net.learner_ranks?";
        }
        continue;
      }
      std::string why = v->B == B_
                            ? batch_from_view(*v, out[k])
                            : "B = " + std::to_string(v->B) + " but train.batch_sequences = " + std::to_string(B_);
      if (why.empty()) {
        try {
          model::check_batch(out[k], shape_);
        } catch (const std::exception& e) {
          why = e.what();
        }
      }
      if (why.empty()) break;
      ++refused_;
      MCIL_LOG(error) << "dropped a batch of '" << datasets_[k] << "' from " << v->sender << ": " << why;
    }
  }
  return true;
}

}  // namespace mcil::replay

namespace mcil {

namespace {
volatile std::sig_atomic_t g_loader_stop = 0;
void on_loader_signal(int) { g_loader_stop = 1; }

double cpu_seconds() {
  timespec ts{};
  clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &ts);
  return double(ts.tv_sec) + ts.tv_nsec * 1e-9;
}
}  // namespace

// `mcil loader`: samples batches of every context dataset from the shards (memory-mapped) and
// streams them to the learner ranks under credit flow control, until a signal or --max-batches.
int cmd_loader(int argc, char** argv) {
  Flags f("loader",
          "Build training batches for every context dataset (train.datasets) from the play shards and the "
          "annotation file, and send them to the learner ranks (net.batch_endpoint port + rank, net.learner_ranks) "
          "under credit flow control. Runs until SIGTERM/SIGINT or --max-batches.");
  f.add_config_flags("cpu");
  f.add("loader-id", "0", "this loader's id: its sampling stream (distinct batches per loader) and its name");
  f.add("play", "", "play shard directory (replay.play_dir)");
  f.add("annotations", "", "annotation file from `mcil annotate` (replay.annotations)");
  f.add("seed", "",
        "sampling seed (train.seed); with --loader-id and the process's restart nonce (new at every "
        "start, logged, carried in every batch) it fixes every batch this loader sends");
  f.add("max-batches", "0", "send this many batches (all datasets together), then exit; 0 = until a signal");
  f.add("every", "10", "seconds between progress lines (0: none)");
  if (!f.parse(argc, argv)) return 0;
  proto::Config cfg = load_config(f.str("config"), f.overrides());
  if (f.given("play")) cfg.mutable_replay()->set_play_dir(f.str("play"));
  if (f.given("annotations")) cfg.mutable_replay()->set_annotations(f.str("annotations"));
  validate_config(cfg);
  const int64_t id = f.i64("loader-id");
  if (id < 0 || id > 0xffffffffll) throw FlagError("--loader-id must be in 0..4294967295");
  const int64_t max_batches = f.i64("max-batches");
  if (max_batches < 0) throw FlagError("--max-batches must be >= 0");
  const uint64_t seed = f.given("seed") ? uint64_t(f.i64("seed")) : cfg.train().seed();
  const double every = f.f64("every");
  const int B = cfg.train().batch_sequences();
  set_log_tag("loader-" + std::to_string(id));
  std::signal(SIGTERM, on_loader_signal);
  std::signal(SIGINT, on_loader_signal);

  std::unique_ptr<lang::Tokenizer> tok;
  for (const auto& d : cfg.train().datasets())
    if (d.goal() == "lang_scratch" && !tok) tok = std::make_unique<lang::Tokenizer>(replay::training_tokenizer(cfg));
  // a restart (Slurm restarts loaders with the same id and seed) gets a new nonce and so a new
  // stream: it does not send the batches of the process before it again.
  const uint64_t nonce = net::process_nonce();
  replay::BatchBuilder data(cfg, tok.get(), seed, replay::loader_stream(uint32_t(id), nonce));
  const int K = data.num_datasets();
  if (K == 0) throw FlagError("the config has no train.datasets to build batches for");
  net::SenderOptions opt;
  opt.nonce = nonce;
  for (int k = 0; k < K; ++k) opt.datasets.push_back(data.name(k));
  net::BatchSender tx(cfg, uint32_t(id), opt);
  {
    char nonce_hex[24];
    std::snprintf(nonce_hex, sizeof nonce_hex, "%016llx", static_cast<unsigned long long>(nonce));
    std::string ds;
    for (int k = 0; k < K; ++k)
      ds += std::string(k ? ", " : "") + data.name(k) + " (" + std::to_string(data.num_windows(k)) + " windows)";
    MCIL_LOG(info) << "sending " << B << " x " << cfg.train().window_max() << " batches of " << ds << " to "
                   << cfg.net().learner_ranks() << " rank(s) at " << cfg.net().batch_endpoint() << " (seed " << seed
                   << ", restart nonce " << nonce_hex << ")";
  }

  std::vector<model::Batch> batches(K);
  replay::BatchWire wire;
  net::BatchView view;
  uint64_t n = 0;  // batches sent; batch n is round n / K of dataset n % K
  double build_s = 0;
  const auto start = std::chrono::steady_clock::now();
  const double cpu0 = cpu_seconds();
  auto next_report = start + std::chrono::duration<double>(every);
  uint64_t last_n = 0;
  auto last_t = start;
  bool built = false;
  while (!g_loader_stop && (max_batches == 0 || int64_t(n) < max_batches)) {
    const int k = int(n % uint64_t(K));
    const uint64_t round = n / uint64_t(K);
    if (!built) {
      const auto t0 = std::chrono::steady_clock::now();
      if (k == 0) data.set_step(int64_t(round));
      data.build(k, B, batches[k]);
      wire.to_view(batches[k], data.name(k), &view);
      view.loader_seed = seed;
      view.loader_nonce = nonce;
      view.batch_index = round;
      build_s += std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
      built = true;
    }
    // short waits so that signals and progress lines still happen while blocked on credit
    if (tx.send(view, 200) >= 0) {
      ++n;
      built = false;
    }
    const auto now = std::chrono::steady_clock::now();
    if (every > 0 && now >= next_report) {
      next_report = now + std::chrono::duration<double>(every);
      const double dt = std::chrono::duration<double>(now - last_t).count();
      MCIL_LOG(info) << "sent " << n << " batches (" << int((n - last_n) / dt * 10) / 10.0 << "/s), blocked on credit "
                     << int(tx.blocked_seconds()) << " s, " << tx.drops().total() << " message(s) dropped";
      last_n = n;
      last_t = now;
    }
  }
  // sockets close with linger 0: give the I/O thread a moment to put the last batches on the wire
  if (!g_loader_stop) tx.poll(200);
  const double wall = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  const double cpu = cpu_seconds() - cpu0;
  std::printf(
      "loader %lld: sent %llu batches in %.1f s (%.1f/s); cpu %.2f s (%.1f batches per cpu-second), building %.2f s, "
      "blocked on credit %.1f s\n",
      static_cast<long long>(id), static_cast<unsigned long long>(n), wall, wall > 0 ? n / wall : 0.0, cpu,
      cpu > 0 ? n / cpu : 0.0, build_s, tx.blocked_seconds());
  std::fflush(stdout);
  return 0;
}

}  // namespace mcil
