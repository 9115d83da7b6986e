#include "evaluator/live.h"

#include <fcntl.h>
#include <unistd.h>

#include <cerrno>
#include <chrono>
#include <csignal>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <stdexcept>

#include "common/checksum.h"
#include "common/log.h"
#include "evaluator/parallel.h"
#include "learner/publish.h"
#include "net/params.h"
#include "net/telemetry.h"
#include "replay/batch_builder.h"

namespace mcil::eval {

namespace {

namespace fs = std::filesystem;

volatile std::sig_atomic_t g_live_stop = 0;
void on_live_stop(int) { g_live_stop = 1; }

void install_live_stop() {
  struct sigaction sa = {};
  sa.sa_handler = on_live_stop;
  sigemptyset(&sa.sa_mask);
  sa.sa_flags = 0;  // no SA_RESTART: the pool's poll() returns at once and sees the flag
  sigaction(SIGTERM, &sa, nullptr);
  sigaction(SIGINT, &sa, nullptr);
}

// one write per line on an O_APPEND descriptor: lines of several evaluator processes never interleave.
// (append-only, not a temporary file renamed at the end as `mcil eval`'s: several processes share
// the file.) a failed write (a full disk) throws naming the file; a line cut short by it is the
// file's last, which `mcil results` skips with a warning.
void append_line(int fd, const std::string& path, std::string line) {
  line += '\n';
  size_t off = 0;
  while (off < line.size()) {
    const ssize_t w = ::write(fd, line.data() + off, line.size() - off);
    if (w < 0 && errno == EINTR) continue;
    if (w <= 0)
      throw std::runtime_error("cannot append to the results file " + path + ": " +
                               (w < 0 ? std::strerror(errno) : "nothing written"));
    off += size_t(w);
  }
}

// true when this process is the first to claim `path` (O_EXCL create).
bool claim(const std::string& path) {
  const int fd = ::open(path.c_str(), O_CREAT | O_EXCL | O_WRONLY, 0644);
  if (fd < 0) {
    if (errno == EEXIST) return false;
    throw std::runtime_error("cannot create the claim file " + path + ": " + std::strerror(errno));
  }
  ::close(fd);
  return true;
}

}  // namespace

TrainedModel live_model(const proto::Config& cfg) {
  TrainedModel tm;
  tm.cfg = cfg;
  const model::ModelDims dims = model::dims_from_config(cfg);
  tm.model = std::make_unique<model::Model>(dims, cfg.model().seed());
  bool lang = false;
  for (const auto& d : cfg.train().datasets()) lang |= d.goal() == "lang_scratch";
  if (lang) tm.tokenizer = replay::training_tokenizer(cfg);
  tm.path = "live";
  return tm;
}

proto::EvalResult make_eval_result(const EpisodeRecord& r) {
  proto::EvalResult e;
  e.set_param_step(r.param_step);
  const int n = int(r.tasks.size());
  e.set_suite(r.kind == EpisodeKind::kMulti ? "multi18" : "chain" + std::to_string(n));
  std::string task, ins;
  for (int i = 0; i < n; ++i) {
    task += (i ? ">" : "") + r.tasks[i];
    if (i < int(r.instructions.size())) ins += (i ? " | " : "") + r.instructions[i];
  }
  e.set_task(task);
  e.set_instruction(ins);
  e.set_episode(r.episode);
  int done = 0, steps = 0;
  for (size_t i = 0; i < r.success.size(); ++i) done += r.success[i] ? 1 : 0;
  for (int s : r.steps) steps += s;
  e.set_success(n > 0 && done == n);
  e.set_stages_done(done);
  e.set_stages_total(n);
  e.set_steps(steps);
  e.set_seed(r.seed);
  e.set_evaluator_id(uint32_t(r.evaluator));
  return e;
}

int run_live(TrainedModel& tm, Method method, const std::vector<EpisodeSpec>& work, const StageTiming& timing,
             const EmbeddingTable& emb, const LiveOptions& opt) {
  if (opt.evaluators < 1) throw std::invalid_argument("eval --live: --evaluators must be >= 1");
  if (opt.rounds < 0) throw std::invalid_argument("eval --live: --rounds must be >= 0");
  if (opt.every_steps < 0) throw std::invalid_argument("eval --live: --every-steps must be >= 0");
  const proto::Config& cfg = tm.cfg;
  nn::Params& params = tm.model->params();
  const uint64_t layout = learner::param_layout_hash(params);
  const std::string claims_root = opt.results + ".claims";
  {
    std::error_code ec;
    const fs::path dir = fs::path(opt.results).parent_path();
    if (!dir.empty()) fs::create_directories(dir, ec);
    fs::create_directories(claims_root, ec);
    if (ec) throw std::runtime_error("cannot create the claims directory " + claims_root + ": " + ec.message());
  }
  const int out = ::open(opt.results.c_str(), O_WRONLY | O_CREAT | O_APPEND, 0644);
  if (out < 0) throw std::runtime_error("cannot open the results file " + opt.results + ": " + std::strerror(errno));

  net::ParamsSubscriber sub(cfg, layout, opt.params_endpoint);
  net::TelemetryPublisher tel(cfg, net::Stream::kResults, "evaluator", opt.id, opt.results_endpoint);
  install_live_stop();
  proto::SimConfig sc = cfg.sim();
  MCIL_LOG(info) << "live evaluator " << opt.id << ": " << opt.evaluators << " worker(s), " << work.size()
                 << " episodes per round, waiting for parameters on "
                 << (opt.params_endpoint.empty() ? cfg.net().params_endpoint() : opt.params_endpoint) << "; results to "
                 << opt.results;
  tel.set_status("waiting for parameters");

  int rounds = 0, lost_total = 0;
  int64_t last_step = -1, last_evaluated = -1;
  while (!g_live_stop && (opt.rounds == 0 || rounds < opt.rounds)) {
    const net::ParamsView* v = nullptr;
    try {
      v = sub.next(500);
    } catch (const zmq::error_t& e) {
      if (e.num() != EINTR) throw;
    }
    if (!v) continue;
    if (v->data.size() != params.size()) {  // the layout hash matched, so this is a bug or corruption
      MCIL_LOG(warn) << "parameters of step " << v->step << " have " << v->data.size() << " floats, the model "
                     << params.size() << "; ignored";
      continue;
    }
    // too soon after the last version evaluated here (an earlier step: the learner restarted)
    if (last_evaluated >= 0 && v->step >= last_evaluated && v->step < last_evaluated + opt.every_steps) continue;
    last_evaluated = v->step;
    std::copy(v->data.begin(), v->data.end(), params.value());
    tm.step = v->step;
    const std::string version = v->sender;
    const uint32_t crc = crc32(params.value(), params.size() * sizeof(float));
    char key[64];
    std::snprintf(key, sizeof key, "step%09lld-%08x", static_cast<long long>(v->step), crc);
    const std::string claims = claims_root + "/" + key;
    std::error_code ec;
    fs::create_directories(claims, ec);
    if (ec) throw std::runtime_error("cannot create " + claims + ": " + ec.message());
    if (v->step == last_step) MCIL_LOG(info) << "parameters of step " << v->step << " again (learner restarted?)";
    last_step = v->step;
    tel.set_status("round " + std::to_string(rounds + 1) + ", params step " + std::to_string(v->step));
    MCIL_LOG(info) << "round " << rounds + 1 << ": parameters of step " << v->step << " from " << version;

    const auto t0 = std::chrono::steady_clock::now();
    MakeWorker make = [&](int e) -> std::function<std::string(int)> {
      set_log_tag("evaluator-" + std::to_string(opt.id + uint32_t(e)));
      auto scene = sim::Scene::load(sc);
      auto env = std::make_shared<sim::Env>(scene, sc);
      std::shared_ptr<Agent> agent(make_policy_agent(tm, method, scene, &emb));
      auto stages = std::make_shared<std::vector<StageResult>>();
      return [&, env, agent, stages, e](int i) -> std::string {
        if (!claim(claims + "/" + std::to_string(i))) return "";  // another evaluator has it
        run_episode(*env, *agent, work[i], timing, *stages);
        return record_to_json(
            make_record(work[i], *stages, method, tm.step, version, int(opt.id) + e, timing.chain_protocol));
      };
    };
    std::vector<EpisodeRecord> recs;
    int skipped = 0;
    std::string write_error;  // a failed append stops the round's workers (the pool's cancel), then the process
    const ParallelReport rep = run_parallel(
        int(work.size()), opt.evaluators, make,
        [&](int, int e, const std::string& line) {
          if (!write_error.empty()) return;
          if (line.empty()) {
            ++skipped;
            return;
          }
          EpisodeRecord r = record_from_json(line, "evaluator " + std::to_string(int(opt.id) + e));
          try {
            append_line(out, opt.results, line);
          } catch (const std::exception& ex) {
            write_error = ex.what();
            return;
          }
          tel.send(make_eval_result(r));
          recs.push_back(std::move(r));
        },
        [&] { return g_live_stop != 0 || !write_error.empty(); });
    if (!write_error.empty()) {
      ::close(out);
      throw std::runtime_error(write_error + " (live evaluator stopped)");
    }
    for (int i : rep.lost) {
      EpisodeRecord r = make_record(work[i], {}, method, tm.step, version, -1, timing.chain_protocol);
      r.lost = true;
      append_line(out, opt.results, record_to_json(r));
      recs.push_back(std::move(r));
    }
    if (!rep.cancelled) lost_total += int(rep.lost.size());  // killed by our own stop: not an evaluator failure
    if (!recs.empty()) ++rounds;  // a version whose episodes others had all claimed is no round of ours
    const double secs = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    std::string score;
    for (const auto& s : summarize(recs)) {
      int ok = 0, n = 0;
      for (const auto& [name, c] : s.tasks) ok += c.ok, n += c.n;
      if (n > 0) score += " multi18 " + std::to_string(ok) + "/" + std::to_string(n);
      for (const auto& [len, c] : s.chains)
        score += " chain" + std::to_string(len) + " " + std::to_string(c.stages_ok) + "/" + std::to_string(c.stages) +
                 " stages";
      for (const auto& [len, c] : s.chains_continue)
        score += " chain" + std::to_string(len) + "-continue " + std::to_string(c.stages_ok) + "/" +
                 std::to_string(c.stages) + " stages";
    }
    std::printf("live evaluator %u: params step %lld: %zu episodes here in %.1f s (%d run by others, %zu lost%s)%s\n",
                opt.id, static_cast<long long>(v->step), recs.size() - rep.lost.size(), secs, skipped, rep.lost.size(),
                rep.cancelled ? ", stopped" : "", score.c_str());
    std::fflush(stdout);
    if (rep.cancelled) break;
  }
  if (::close(out) != 0)
    throw std::runtime_error("cannot write the results file " + opt.results + ": " + std::strerror(errno));
  MCIL_LOG(info) << "live evaluator " << opt.id << ": stopped after " << rounds << " round(s)";
  return lost_total == 0 ? 0 : 3;
}

}  // namespace mcil::eval
