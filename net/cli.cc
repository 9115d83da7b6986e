// `mcil batch-sink` (a stand-in learner rank) and `mcil batch-source` (a stand-in loader) for
// testing the batch transport end to end before the real learner and loader exist.
#include <csignal>
#include <cstdio>
#include <cstring>
#include <map>
#include <memory>
#include <set>
#include <string>
#include <thread>

#include "cli/commands.h"
#include "common/flags.h"
#include "common/log.h"
#include "net/batch_channel.h"
#include "net/curve.h"
#include "net/synthetic.h"
#include "proto/config.h"

namespace mcil {

namespace {

volatile std::sig_atomic_t g_stop = 0;
void on_signal(int) { g_stop = 1; }
void catch_signals() {
  std::signal(SIGINT, on_signal);
  std::signal(SIGTERM, on_signal);
}

std::string drop_summary(const net::DropCounter& d) {
  std::string s;
  for (int i = 1; i < static_cast<int>(net::Drop::kCount); ++i) {
    const auto r = static_cast<net::Drop>(i);
    if (!d.count(r)) continue;
    s += std::string(s.empty() ? "" : " ") + net::drop_name(r) + "=" + std::to_string(d.count(r));
  }
  return s.empty() ? "none" : s;
}

// `a` and `b` hold the same values (for --verify against the synthetic generator).
bool same(const net::BatchView& a, const net::BatchView& b) {
  auto eq = [](auto x, auto y) { return x.size() == y.size() && std::memcmp(x.data(), y.data(), x.size_bytes()) == 0; };
  return a.B == b.B && a.T == b.T && eq(a.lengths, b.lengths) && eq(a.states, b.states) && eq(a.pixels, b.pixels) &&
         eq(a.proprio, b.proprio) && eq(a.actions, b.actions) && eq(a.goal_state, b.goal_state) &&
         eq(a.goal_image, b.goal_image) && eq(a.goal_proprio, b.goal_proprio) && eq(a.tokens, b.tokens) &&
         eq(a.token_lengths, b.token_lengths) && eq(a.embeddings, b.embeddings) && eq(a.task_ids, b.task_ids);
}

proto::ObsKind obs_kind(const std::string& s) {
  if (s == "state") return proto::OBS_STATE;
  if (s == "pixels") return proto::OBS_PIXELS;
  throw FlagError("--obs must be state or pixels, got '" + s + "'");
}

}  // namespace

int cmd_batch_sink(int argc, char** argv) {
  Flags f("batch-sink",
          "Receive batches as a learner rank would (binds net.batch_endpoint port + rank, grants credit, validates "
          "every batch) and print counts per second, distinct loaders and dropped messages.");
  f.add_config_flags();
  f.add("for", "10", "seconds to run (0: until Ctrl-C)");
  f.add("rank", "0", "learner rank to stand in for");
  f.add("every", "1", "seconds between report lines");
  f.add("hold-ms", "0", "pretend each batch takes this long to consume (a slow learner)");
  f.add("min-batches", "0", "exit with status 1 if fewer batches arrived");
  f.add_bool("verify", "compare each batch with what `mcil batch-source` generates for its seed and index");
  if (!f.parse(argc, argv)) return 0;
  const proto::Config cfg = load_config(f.str("config"), f.overrides());
  const int rank = static_cast<int>(f.i64("rank"));
  set_log_tag("batch-sink-" + std::to_string(rank));
  catch_signals();
  net::BatchReceiver rx(cfg, rank);
  MCIL_LOG(info) << "receiving on " << rx.endpoint() << " (config hash " << std::hex << config_hash(cfg) << std::dec
                 << ")";
  const double seconds = f.f64("for"), every = std::max(0.1, f.f64("every"));
  const int hold_ms = static_cast<int>(f.i64("hold-ms"));
  // one generator per (dataset, loader seed) would be needed to verify; batches carry the seed.
  std::map<std::string, std::unique_ptr<net::SyntheticBatch>> gens;
  std::map<std::string, proto::GoalKind> goals;
  for (const auto& d : cfg.train().datasets()) goals[d.name()] = net::goal_kind_from_name(d.goal());
  std::set<uint32_t> loaders;
  uint64_t mismatches = 0, last_batches = 0, last_bytes = 0;
  const auto start = std::chrono::steady_clock::now();
  auto next_report = start + std::chrono::duration<double>(every);
  while (!g_stop) {
    const auto now = std::chrono::steady_clock::now();
    const double t = std::chrono::duration<double>(now - start).count();
    if (seconds > 0 && t >= seconds) break;
    if (now >= next_report) {
      next_report += std::chrono::duration<double>(every);
      std::printf("t=%.0fs batches=%llu (%.1f/s, %.2f MB/s) loaders seen=%zu alive=%d stashed=%zu dropped: %s\n", t,
                  static_cast<unsigned long long>(rx.batches()), (rx.batches() - last_batches) / every,
                  (rx.bytes() - last_bytes) / every / 1e6, loaders.size(), rx.alive_loaders(), rx.stashed(),
                  drop_summary(rx.drops()).c_str());
      std::fflush(stdout);
      last_batches = rx.batches();
      last_bytes = rx.bytes();
    }
    const net::BatchView* b = rx.next("", 100);
    if (!b) continue;
    loaders.insert(b->loader_id);
    if (f.on("verify")) {
      const std::string key(b->dataset);
      auto& g = gens[key];
      if (!g) g = std::make_unique<net::SyntheticBatch>(cfg, key, goals[key], b->obs, b->B);
      g->fill(b->loader_seed, b->batch_index);
      if (!same(*b, g->view())) {
        ++mismatches;
        MCIL_LOG(error) << "batch " << b->batch_index << " of " << b->sender << " differs from what was generated";
      }
    }
    if (hold_ms > 0) std::this_thread::sleep_for(std::chrono::milliseconds(hold_ms));
  }
  const double t = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  std::string ids;
  for (auto id : loaders) ids += (ids.empty() ? "" : ",") + std::to_string(id);
  std::printf("batch-sink: %llu batches in %.1f s (%.1f/s, %.2f MB/s) from %zu distinct loaders [%s]; dropped: %s%s\n",
              static_cast<unsigned long long>(rx.batches()), t, rx.batches() / t, rx.bytes() / t / 1e6, loaders.size(),
              ids.c_str(), drop_summary(rx.drops()).c_str(),
              f.on("verify") ? (" verify mismatches=" + std::to_string(mismatches)).c_str() : "");
  std::fflush(stdout);
  if (mismatches) return 1;
  return rx.batches() < static_cast<uint64_t>(f.i64("min-batches")) ? 1 : 0;
}

int cmd_net_keygen(int argc, char** argv) {
  Flags f("net-keygen",
          "Write a fresh CURVE key pair for every role (learner, dashboard, loader, evaluator: <role>.pub and "
          "<role>.secret) into --dir, made private (mode 0700, files 0600); point net.curve_key_dir at it on every "
          "process to authenticate and encrypt all mcil sockets. Each socket admits one role's keys only "
          "(net/README.md \"CURVE\"); a process needs its own <role>.secret and the other roles' .pub files.");
  f.add("dir", "", "directory to write the keys into (created if missing; existing keys there are replaced)");
  if (!f.parse(argc, argv)) return 0;
  if (f.str("dir").empty()) throw FlagError("--dir is required");
  net::curve_keygen(f.str("dir"));
  std::string roles;
  for (const char* r : net::kKeyRoles) roles += std::string(roles.empty() ? "" : ", ") + r;
  std::printf("wrote CURVE key pairs for %s to %s\n", roles.c_str(), f.str("dir").c_str());
  return 0;
}

int cmd_batch_source(int argc, char** argv) {
  Flags f("batch-source",
          "Send synthetic, well-formed batches of every train.datasets entry to the learner ranks, as `mcil loader` "
          "will (credit flow control: blocks while the learner is slow or absent).");
  f.add_config_flags();
  f.add("id", "1", "loader id");
  f.add("seed", "1", "content seed (batch-sink --verify regenerates from it)");
  f.add("batches", "0", "batches to send, then exit (0: until Ctrl-C)");
  f.add("rate", "0", "at most this many batches per second (0: as fast as credit allows)");
  f.add("obs", "", "state or pixels (default: model.obs)");
  f.add("every", "1", "seconds between report lines (0: none)");
  if (!f.parse(argc, argv)) return 0;
  const proto::Config cfg = load_config(f.str("config"), f.overrides());
  const uint32_t id = static_cast<uint32_t>(f.i64("id"));
  set_log_tag("batch-source-" + std::to_string(id));
  catch_signals();
  const proto::ObsKind obs = obs_kind(f.given("obs") ? f.str("obs") : cfg.model().obs());
  std::vector<std::unique_ptr<net::SyntheticBatch>> gens;
  net::SenderOptions opt;
  for (const auto& d : cfg.train().datasets()) {
    gens.push_back(std::make_unique<net::SyntheticBatch>(cfg, d.name(), net::goal_kind_from_name(d.goal()), obs,
                                                         cfg.train().batch_sequences()));
    opt.datasets.push_back(d.name());
  }
  if (gens.empty()) throw FlagError("the config has no train.datasets to make batches for");
  net::BatchSender tx(cfg, id, opt);
  const uint64_t seed = static_cast<uint64_t>(f.i64("seed"));
  const int64_t total = f.i64("batches");
  const double rate = f.f64("rate"), every = f.f64("every");
  std::vector<uint64_t> index(gens.size(), 0);
  const auto start = std::chrono::steady_clock::now();
  auto next_report = start + std::chrono::duration<double>(every);
  uint64_t n = 0;
  while (!g_stop && (total <= 0 || static_cast<int64_t>(n) < total)) {
    const size_t k = n % gens.size();
    gens[k]->fill(seed, index[k]);
    // short timeouts so Ctrl-C and reports still happen while blocked on credit.
    if (tx.send(gens[k]->view(), 200) < 0) {
      tx.poll(0);
    } else {
      ++index[k];
      ++n;
      if (rate > 0) {
        const auto due = start + std::chrono::duration<double>(n / rate);
        std::this_thread::sleep_until(due);
      }
    }
    const auto now = std::chrono::steady_clock::now();
    if (every > 0 && now >= next_report) {
      next_report += std::chrono::duration<double>(every);
      std::printf("t=%.0fs sent=%llu blocked=%.1fs\n", std::chrono::duration<double>(now - start).count(),
                  static_cast<unsigned long long>(tx.sent()), tx.blocked_seconds());
      std::fflush(stdout);
    }
  }
  std::printf("batch-source %u: sent %llu batches, blocked on credit %.1f s\n", id,
              static_cast<unsigned long long>(tx.sent()), tx.blocked_seconds());
  return 0;
}

}  // namespace mcil
