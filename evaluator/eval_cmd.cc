// `mcil eval` (offline benchmarks from a checkpoint, or the scripted oracle) and `mcil results`
// (the paper-style table of a results file, and its chart drawn by evaluator/plots.py).
#include <spawn.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <chrono>
#include <csignal>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <memory>
#include <set>
#include <sstream>
#include <string>
#include <vector>

#include "common/atomic_file.h"
#include "common/flags.h"
#include "common/log.h"
#include "evaluator/benchmark.h"
#include "evaluator/episode.h"
#include "evaluator/live.h"
#include "evaluator/parallel.h"
#include "evaluator/results.h"
#include "evaluator/trained_model.h"
#include "lang/use/sentence_encoder.h"
#include "nn/threads.h"
#include "proto/config.h"

extern char** environ;

namespace mcil {

namespace {

std::vector<int> parse_int_list(const std::string& flag, const std::string& s) {
  std::vector<int> v;
  std::stringstream in(s);
  std::string item;
  while (std::getline(in, item, ',')) {
    if (item.empty()) continue;
    try {
      size_t used = 0;
      v.push_back(std::stoi(item, &used));
      if (used != item.size()) throw std::invalid_argument(item);
    } catch (const std::exception&) {
      throw FlagError("--" + flag + ": '" + item + "' is not an integer (expected e.g. 2,3,4)");
    }
  }
  return v;
}

// set by evaluator/CMakeLists.txt: the Python charts are drawn with, and evaluator/plots.py of the
// source tree this binary was built from.
#ifndef MCIL_DEFAULT_PYTHON
#define MCIL_DEFAULT_PYTHON "/usr/bin/python3"
#endif
#ifndef MCIL_DEFAULT_PLOTS
#define MCIL_DEFAULT_PLOTS "evaluator/plots.py"
#endif

// the Python that runs evaluator/plots.py: $MCIL_PYTHON, else the one the build was configured
// with (CMake's MCIL_PYTHON, Debian's /usr/bin/python3). A name without a slash
// (MCIL_PYTHON=python3) is looked up on $PATH, as posix_spawnp runs it.
std::string plots_python() {
  const char* e = std::getenv("MCIL_PYTHON");
  const std::string py = e && *e ? e : MCIL_DEFAULT_PYTHON;
  std::string why;
  if (py.find('/') == std::string::npos) {
    const char* path = std::getenv("PATH");
    std::stringstream dirs(path && *path ? path : "/bin:/usr/bin");  // posix_spawnp's default without $PATH
    std::string dir;
    while (std::getline(dirs, dir, ':'))
      if (::access(((dir.empty() ? std::string(".") : dir) + "/" + py).c_str(), X_OK) == 0) return py;
    why = "not found on $PATH";
  } else if (::access(py.c_str(), X_OK) == 0) {
    return py;
  } else {
    why = std::strerror(errno);
  }
  throw std::runtime_error("mcil results --png draws its chart with Python 3 and matplotlib, and " + py +
                           " cannot be run (" + why +
                           "); on Debian: apt-get install python3 python3-matplotlib (deploy/install-deps.sh), "
                           "or set MCIL_PYTHON to another python3");
}

// evaluator/plots.py: $MCIL_PLOTS, else the copy in the source tree mcil was built from, else
// evaluator/plots.py in the folder above the binary's (build/mcil of a checkout).
std::string plots_script() {
  if (const char* e = std::getenv("MCIL_PLOTS"); e && *e) {
    if (::access(e, R_OK) != 0) {
      const int err = errno;
      throw std::runtime_error(std::string("MCIL_PLOTS=") + e + ": " + std::strerror(err));
    }
    return e;
  }
  std::vector<std::string> candidates = {MCIL_DEFAULT_PLOTS};
  std::error_code ec;
  const std::filesystem::path exe = std::filesystem::read_symlink("/proc/self/exe", ec);
  if (!ec) candidates.push_back((exe.parent_path().parent_path() / "evaluator" / "plots.py").string());
  std::string looked;
  for (const auto& c : candidates) {
    if (::access(c.c_str(), R_OK) == 0) return c;
    looked += (looked.empty() ? "" : ", ") + c;
  }
  throw std::runtime_error("mcil results --png: cannot find evaluator/plots.py (looked at " + looked +
                           "); set MCIL_PLOTS to its path");
}

// `plots.py tasks --out=PNG [--version=I --step=S --method=M] -- INPUT`: the per-task chart (and
// Chain-N) of one checkpoint's episodes; with `pick`, of the checkpoint that is summary `index` of
// the file (plots.py counts them in file order as eval::summarize does; its step and method must
// agree, so a file read otherwise is an error, not another checkpoint's chart). The script prints
// "wrote PNG" or its own error; a failure throws.
void draw_tasks_chart(const std::string& input, const std::string& png, const eval::Summary* pick, size_t index) {
  const std::string script = plots_script(), py = plots_python();
  // --out=PATH, so that a PNG path starting with '-' is not read as an option
  std::vector<std::string> args = {py, script, "tasks", "--out=" + png};
  if (pick)
    args.insert(args.end(), {"--version=" + std::to_string(index), "--step=" + std::to_string(pick->param_step),
                             "--method=" + pick->method});
  args.insert(args.end(), {"--", input});
  std::vector<char*> argv;
  for (auto& a : args) argv.push_back(a.data());
  argv.push_back(nullptr);
  std::fflush(nullptr);  // the tables printed so far come before the script's lines
  pid_t pid = 0;
  const int err = ::posix_spawnp(&pid, py.c_str(), nullptr, nullptr, argv.data(), environ);
  if (err != 0) throw std::runtime_error("mcil results --png: cannot run " + py + ": " + std::strerror(err));
  int status = 0;
  while (::waitpid(pid, &status, 0) < 0) {
    if (errno != EINTR) throw std::runtime_error(std::string("mcil results --png: waitpid: ") + std::strerror(errno));
  }
  if (!WIFEXITED(status) || WEXITSTATUS(status) != 0) {
    const std::string how = WIFEXITED(status) ? "exit status " + std::to_string(WEXITSTATUS(status))
                                              : "signal " + std::to_string(WTERMSIG(status));
    throw std::runtime_error("mcil results --png: " + py + " " + script + " failed (" + how +
                             "; its message is above), no chart written to " + png);
  }
}

// can evaluator/plots.py read `path` again after mcil has? Not a pipe (/dev/stdin, a fifo,
// <(...)) or another descriptor (/dev/, /proc/): those are read once.
bool readable_again(const std::string& path) {
  if (path.rfind("/dev/", 0) == 0 || path.rfind("/proc/", 0) == 0) return false;
  std::error_code ec;
  return std::filesystem::is_regular_file(path, ec);
}

// a private temporary file holding `text` (the results read from a pipe, for plots.py), removed
// when this goes out of scope.
class TempCopy {
 public:
  explicit TempCopy(const std::string& text) {
    std::string name = (std::filesystem::temp_directory_path() / "mcil-results-XXXXXX").string();
    const int fd = ::mkstemp(name.data());
    if (fd < 0) {
      const int e = errno;
      throw std::runtime_error("mcil results --png: cannot create a temporary copy of the results read (" + name +
                               "): " + std::strerror(e));
    }
    path_ = name;
    size_t off = 0;
    while (off < text.size()) {
      const ssize_t w = ::write(fd, text.data() + off, text.size() - off);
      if (w < 0 && errno == EINTR) continue;
      if (w <= 0) {
        const int e = errno;
        ::close(fd);
        ::unlink(path_.c_str());
        throw std::runtime_error("mcil results --png: cannot write the temporary copy " + path_ + ": " +
                                 (w < 0 ? std::strerror(e) : "short write"));
      }
      off += static_cast<size_t>(w);
    }
    if (::close(fd) != 0) {
      const int e = errno;
      ::unlink(path_.c_str());
      throw std::runtime_error("mcil results --png: cannot write the temporary copy " + path_ + ": " +
                               std::strerror(e));
    }
  }
  ~TempCopy() { ::unlink(path_.c_str()); }
  TempCopy(const TempCopy&) = delete;
  TempCopy& operator=(const TempCopy&) = delete;
  const std::string& path() const { return path_; }

 private:
  std::string path_;
};

// test-only fault injection: MCIL_EVAL_TEST_DIE_AT_EPISODE=K makes the evaluator process about to
// run episode K of `mcil eval` (not --live) SIGKILL itself, so that tests/evaluator can check the
// lost record, the summary line and exit 3 of a dead evaluator. It fires once: run_parallel
// reports the in-flight episode lost and does not hand it to the replacement. -1 when unset.
int die_at_episode_for_test() {
  const char* s = std::getenv("MCIL_EVAL_TEST_DIE_AT_EPISODE");
  return s && *s ? std::atoi(s) : -1;
}

}  // namespace

int cmd_eval(int argc, char** argv) {
  Flags f("eval", "Run Multi-18 and Chain-N from a model checkpoint (or the scripted oracle) in parallel evaluators.");
  f.add_config_flags();
  f.add("checkpoint", "", "model checkpoint (eval::save_trained_model layout); not needed with --method scripted");
  f.add("benchmark", "",
        "standard: the benchmark every reported figure uses (evaluator/benchmark.h: eval seeds 100/303/404/505/606, "
        "Multi-18 with the test and people's instructions, Chain-2/3/4 by the paper's protocol); it fixes the "
        "episodes, so --episodes-per-task, --chains, --chain-samples, --tasks, --instructions and --seed are refused");
  f.add("method", "auto",
        "lang, pretrained, goal_state, task_id, scripted; posterior (diagnostic: goal_state with the plan the "
        "posterior gives the demonstration, not the prior's); auto: what the model was trained for");
  f.add("evaluators", "", "evaluator processes (default eval.evaluators)");
  f.add("episodes-per-task", "", "Multi-18 episodes per task (default eval.episodes_per_task; 0: no Multi-18)");
  f.add("chains", "", "chain lengths, e.g. 2,3,4 (default eval.chains)");
  f.add("chain-samples", "0", "sequences per chain length, a seeded sample (0: every valid sequence)");
  f.add("tasks", "", "Multi-18 only these tasks (comma-separated names); default all 18");
  f.add("instructions", "",
        "test, train, ood_syn, people or a file of task<TAB>instruction lines (default eval.instructions)");
  f.add("results", "", "results file, JSON lines (default eval.results_file)");
  f.add("seed", "", "benchmark seed (default eval.seed)");
  f.add("starts", "neutral",
        "where Multi-18 episodes start: neutral (a scene where the task is valid, the gripper at the neutral pose: "
        "every reported figure) or after_task (that scene after the scripted skill of another task valid there, "
        "the arm where that skill left it; our version of the paper's Fig. 12, since our demonstrations start at "
        "the neutral pose; Multi-18 only, not with --chains, --benchmark standard or --live); "
        "evaluator/README.md \"Start states\"");
  f.add_bool("append", "append to the results file instead of replacing it");
  f.add("untrained", "",
        "write a freshly initialised model (from --config) to this checkpoint and evaluate it (a floor)");
  f.add_bool("live",
             "evaluate the learner's parameters as it publishes them (net.params_endpoint), a round per new version, "
             "until SIGTERM/SIGINT; --config/--set must be the learner's");
  f.add("id", "0", "--live: this evaluator's id (telemetry 'evaluator-<id>'; results carry id + worker)");
  f.add("rounds", "0", "--live: stop after this many rounds (0: until SIGTERM/SIGINT)");
  f.add("every-steps", "0",
        "--live: skip a version less than this many steps past the last one evaluated here (0: every version)");
  if (!f.parse(argc, argv)) return 0;
  const proto::Config cli_cfg = load_config(f.str("config"), f.overrides());
  const proto::EvalConfig& ec = cli_cfg.eval();
  nn::set_threads(1);  // one thread per evaluator process: M processes share the cores

  const std::string mname = f.str("method");
  eval::TrainedModel tm;
  eval::Method method = eval::Method::kScripted;
  const bool live = f.on("live");
  if (live) {
    if (!f.str("checkpoint").empty() || !f.str("untrained").empty())
      throw FlagError(
          "--live takes its parameters from the learner (net.params_endpoint), not --checkpoint/--untrained");
    if (mname == "scripted")
      throw FlagError("--live evaluates the learner's policy; --method scripted has no parameters");
    if (f.i64("id") < 0 || f.i64("rounds") < 0 || f.i64("every-steps") < 0)
      throw FlagError("--id, --rounds and --every-steps must be >= 0");
    tm = eval::live_model(cli_cfg);
    if (ec.weights() != "average")
      MCIL_LOG(warn) << "--live acts with what the learner publishes (its running average with train.ema_decay > 0, "
                        "else its parameters): eval.weights="
                     << ec.weights() << " applies to --checkpoint only";
    method = mname == "auto" ? eval::default_method(tm.model->dims()) : eval::method_from_name(mname);
    MCIL_LOG(info) << "live: a " << tm.model->params().size() << "-parameter model of config " << cli_cfg.name()
                   << ", method " << eval::method_name(method);
  } else if (mname != "scripted") {
    std::string ckpt = f.str("checkpoint");
    if (!f.str("untrained").empty()) {
      if (!ckpt.empty()) throw FlagError("--untrained and --checkpoint exclude each other");
      ckpt = f.str("untrained");
      model::Model fresh(model::dims_from_config(cli_cfg), cli_cfg.model().seed());
      const lang::Tokenizer tok = lang::Tokenizer::from_phrasebook(cli_cfg.lang().vocab_size());
      eval::save_trained_model(ckpt, fresh, cli_cfg, &tok);
    }
    if (ckpt.empty()) throw FlagError("--checkpoint is required unless --method scripted");
    tm = eval::load_trained_model(ckpt, eval::weights_from_name(ec.weights()));
    method = mname == "auto" ? eval::default_method(tm.model->dims()) : eval::method_from_name(mname);
    MCIL_LOG(info) << "loaded " << tm.path << " (step " << tm.step << ", " << tm.model->params().size()
                   << (tm.averaged ? " averaged" : " trained") << " parameters), method " << eval::method_name(method);
  } else {
    tm.cfg = cli_cfg;
  }
  proto::SimConfig sc = tm.cfg.sim();  // the model's sim settings (control rate, pixels)
  if (method == eval::Method::kScripted) sc.set_pixels(false);
  // the eval settings (replan period) come from the command line, not the training run.
  *tm.cfg.mutable_eval() = ec;

  const std::string benchmark = f.str("benchmark");
  if (!benchmark.empty() && benchmark != "standard")
    throw FlagError("--benchmark: the only benchmark is 'standard', got '" + benchmark + "'");
  const bool standard = benchmark == "standard";
  if (standard) {
    if (live) throw FlagError("--benchmark standard runs from a checkpoint, not --live");
    for (const char* fixed : {"episodes-per-task", "chains", "chain-samples", "tasks", "instructions", "seed"})
      if (f.given(fixed)) throw FlagError(std::string("--benchmark standard fixes the episodes; drop --") + fixed);
    if (ec.chain_protocol() != "paper") throw FlagError("--benchmark standard scores chains by the paper's protocol");
    if (ec.stage_timeout_steps() != 240 || ec.pause_steps() != 15)
      throw FlagError("--benchmark standard times stages as the paper: eval.stage_timeout_steps 240, pause_steps 15");
    for (const auto& o : f.overrides())
      for (const char* fixed : {"eval.seed=", "eval.episodes_per_task=", "eval.chains=", "eval.instructions="})
        if (o.rfind(fixed, 0) == 0) throw FlagError("--benchmark standard fixes the episodes; drop --set " + o);
  }
  const eval::StartScheme starts = [&] {
    try {
      return eval::start_scheme_from_name(f.str("starts"));
    } catch (const std::invalid_argument& e) {
      throw FlagError(std::string("--starts: ") + e.what());
    }
  }();
  const bool after_task = starts == eval::StartScheme::kAfterTask;
  if (after_task && standard)
    throw FlagError(
        "--starts after_task: the standard benchmark starts every episode neutral; run its Multi-18 "
        "episodes with --episodes-per-task 10 --seed S (S = 100, 303, 404, 505, 606) instead");
  if (after_task && live) throw FlagError("--starts after_task: live rounds start neutral, as the run's curve");
  const bool language = method == eval::Method::kLang || method == eval::Method::kPretrained;
  std::vector<eval::EpisodeSpec> work = standard ? eval::standard_work_list(language) : [&] {
    eval::BenchmarkOptions bo;
    bo.episodes_per_task =
        static_cast<int>(f.given("episodes-per-task") ? f.i64("episodes-per-task") : ec.episodes_per_task());
    if (bo.episodes_per_task < 0) throw FlagError("--episodes-per-task must be >= 0");
    bo.chains = f.given("chains") ? parse_int_list("chains", f.str("chains"))
                                  : std::vector<int>(ec.chains().begin(), ec.chains().end());
    for (int n : bo.chains)
      if (n < 2 || n > 4) throw FlagError("--chains: lengths must be 2, 3 or 4, got " + std::to_string(n));
    bo.chain_samples = static_cast<int>(f.i64("chain-samples"));
    if (bo.chain_samples < 0) throw FlagError("--chain-samples must be >= 0");
    bo.seed = f.given("seed") ? static_cast<uint64_t>(f.i64("seed")) : ec.seed();
    if (!f.str("tasks").empty()) {
      std::stringstream in(f.str("tasks"));
      std::string name;
      while (std::getline(in, name, ',')) {
        auto t = sim::task_from_name(name);
        if (!t) throw FlagError("--tasks: unknown task '" + name + "'");
        bo.tasks.push_back(*t);
      }
    }
    if (after_task && !bo.chains.empty())
      throw FlagError(
          "--starts after_task is for Multi-18 episodes only (a chain starts neutral); drop --chains / eval.chains");
    const eval::Instructions ins =
        eval::load_instructions(f.given("instructions") ? f.str("instructions") : ec.instructions());
    return eval::make_work_list(bo, ins);
  }();
  for (auto& e : work) {  // the same episodes (instructions, agent seeds) from another start
    e.starts = starts;
    e.skill_speed = tm.cfg.collect().play_speed();  // the tempo of the skills in the model's data
  }
  if (after_task)
    MCIL_LOG(info) << "Multi-18 episodes start where the scripted skill of another task, run from the neutral scene, "
                   << "left the scene and the arm (--starts after_task, skill tempo " << tm.cfg.collect().play_speed()
                   << ")";
  const int M = static_cast<int>(f.given("evaluators") ? f.i64("evaluators") : ec.evaluators());
  if (M < 1) throw FlagError("--evaluators must be >= 1");
  if (work.empty()) throw FlagError("nothing to run: --episodes-per-task 0 and no --chains");
  const eval::StageTiming timing{ec.stage_timeout_steps(), ec.pause_steps(),
                                 eval::chain_protocol_from_name(ec.chain_protocol())};
  if (timing.timeout_steps < 1 || timing.pause_steps < 0)
    throw FlagError("eval.stage_timeout_steps must be >= 1 and eval.pause_steps >= 0");

  // sentence embeddings before forking: each evaluator then only looks them up.
  eval::EmbeddingTable emb;
  if (method == eval::Method::kPretrained) {
    // the learner's embedding cache (lang.embedding_cache): only instructions new to it are embedded.
    CachedSentenceEncoder enc(open_sentence_encoder(tm.cfg.lang().pretrained_dir()), tm.cfg.lang().embedding_cache());
    if (enc.dim() != tm.model->dims().Dpre)
      throw std::runtime_error("sentence encoder dim " + std::to_string(enc.dim()) + " != model pretrained_dim " +
                               std::to_string(tm.model->dims().Dpre));
    for (const auto& e : work)
      for (const auto& text : e.instructions)
        if (!emb.count(text)) {
          std::vector<float>& v = emb[text];
          v.assign(static_cast<size_t>(enc.dim()), 0.f);
          enc.encode(text, v.data());
        }
  }

  const std::string results = f.given("results") ? f.str("results") : ec.results_file();
  if (live) {
    eval::LiveOptions lo;
    lo.evaluators = M;
    lo.id = static_cast<uint32_t>(f.i64("id"));
    lo.rounds = static_cast<int>(f.i64("rounds"));
    lo.every_steps = f.i64("every-steps");
    lo.results = results;
    return eval::run_live(tm, method, work, timing, emb, lo);
  }
  // a checkpoint with a running average is two models: its results say which one acted
  const std::string version = method == eval::Method::kScripted ? "scripted"
                              : tm.has_average                  ? tm.path + (tm.averaged ? " (average)" : " (trained)")
                                                                : tm.path;
  std::vector<eval::EpisodeRecord> recs;
  // the results go through a temporary file in the results file's directory, renamed over it at
  // the end (eval::ResultsWriter): an existing file is not emptied before this run has its
  // results, and a run that fails (a full disk, an error, a kill) leaves it as it was. this run is
  // its file's only writer, so one rename at the end is possible; live evaluators share theirs
  // and append instead (evaluator/live.h). --append copies the old lines in first.
  eval::ResultsWriter out(results, f.on("append"));
  const std::string through = out.temp_path().empty() ? "" : " (through " + out.temp_path() + ", renamed at the end)";
  MCIL_LOG(info) << work.size() << " episodes over " << M << " evaluators, results to " << results << through;
  const auto t0 = std::chrono::steady_clock::now();

  const int die_at = die_at_episode_for_test();  // read once, in the parent, before the fork
  eval::MakeWorker make = [&](int e) -> std::function<std::string(int)> {
    set_log_tag("evaluator-" + std::to_string(e));
    auto scene = sim::Scene::load(sc);
    auto env = std::make_shared<sim::Env>(scene, sc);
    std::shared_ptr<eval::Agent> agent =
        method == eval::Method::kScripted
            ? std::shared_ptr<eval::Agent>(eval::make_scripted_agent(tm.cfg.collect().play_speed()))
            : std::shared_ptr<eval::Agent>(eval::make_policy_agent(tm, method, scene, &emb));
    auto stages = std::make_shared<std::vector<eval::StageResult>>();
    return [&, env, agent, stages, e](int i) {
      if (i == die_at) std::raise(SIGKILL);  // test only: after "S i", so i is in flight
      eval::run_episode(*env, *agent, work[i], timing, *stages);
      return eval::record_to_json(
          eval::make_record(work[i], *stages, method, tm.step, version, e, timing.chain_protocol));
    };
  };
  int done = 0;
  const int progress_every = std::max(20, static_cast<int>(work.size()) / 20);  // ~20 progress lines
  // a write error (a full disk) stops the evaluators (the pool's cancel) and ends the run with it
  std::string write_error;
  const eval::ParallelReport rep = eval::run_parallel(
      static_cast<int>(work.size()), M, make,
      [&](int item, int e, const std::string& line) {
        if (!write_error.empty()) return;
        eval::EpisodeRecord r = eval::record_from_json(line, "evaluator " + std::to_string(e));
        try {
          out.write_line(line);
        } catch (const std::exception& ex) {
          write_error = ex.what();
          return;
        }
        recs.push_back(std::move(r));
        if (++done % progress_every == 0) MCIL_LOG(info) << done << "/" << work.size() << " episodes";
      },
      [&] { return !write_error.empty(); });
  if (!write_error.empty()) throw std::runtime_error(write_error + " (evaluation stopped)");
  for (int i : rep.lost) {
    eval::EpisodeRecord r = eval::make_record(work[i], {}, method, tm.step, version, -1, timing.chain_protocol);
    r.lost = true;
    out.write_line(eval::record_to_json(r));
    recs.push_back(std::move(r));
  }
  out.commit();
  const double secs = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  if (standard) {
    // per task over the five seeds with the test instructions, then the standard table.
    std::vector<eval::EpisodeRecord> test_rows;
    for (const auto& r : recs)
      if (r.kind == eval::EpisodeKind::kMulti && r.instruction_set == "test") test_rows.push_back(r);
    for (const auto& s : eval::summarize(test_rows)) std::printf("%s\n", eval::format_table(s).c_str());
    const auto rows = eval::standard_rows(recs);
    std::printf("standard benchmark: %s (step %lld), method %s\n%s", version.c_str(), static_cast<long long>(tm.step),
                eval::method_name(method), eval::format_standard(rows).c_str());
    char buf[32];
    std::snprintf(buf, sizeof buf, "%.1f", secs);
    const std::string summary = results.substr(0, results.rfind(".jsonl")) + ".summary.json";
    write_file_atomic(summary, eval::standard_json(rows, {{"benchmark", "standard"},
                                                          {"checkpoint", tm.path},
                                                          {"weights", tm.averaged ? "average" : "trained"},
                                                          {"step", std::to_string(tm.step)},
                                                          {"method", eval::method_name(method)},
                                                          {"results", results},
                                                          {"seconds", buf},
                                                          {"evaluators", std::to_string(M)}}));
    std::printf("summary: %s\n", summary.c_str());
  } else {
    if (after_task)
      std::printf("starts: after_task (where the scripted skill of another task left the scene and the arm)\n");
    for (const auto& s : eval::summarize(recs)) std::printf("%s", eval::format_table(s).c_str());
  }
  std::printf("%d episodes in %.1f s (%.2f episodes/s) over %d evaluators; %zu lost, %d evaluator deaths\n", rep.done,
              secs, rep.done / secs, M, rep.lost.size(), rep.deaths);
  return rep.lost.empty() ? 0 : 3;
}

int cmd_results(int argc, char** argv) {
  Flags f("results",
          "Print the paper-style table of a results file (mcil eval --results); optionally a PNG chart "
          "(evaluator/plots.py, matplotlib).");
  f.add("png", "",
        "draw per-task success (a bar per instruction set) and Chain-N with 95% intervals into this PNG, with "
        "evaluator/plots.py (Python 3 + matplotlib; $MCIL_PYTHON, $MCIL_PLOTS); a file of several checkpoints "
        "gives one PNG each, named <png without .png>-step<S>.png, or <png without .png>-<I>.png (I: the "
        "checkpoint's index in the file, from 0) when two share a step; FILE may be a pipe (/dev/stdin)");
  f.add_bool("standard", "print the standard benchmark's table (per eval seed and pooled, Wilson intervals)");
  f.add_bool("stages",
             "after each table, the paper's chains by stage: per task, success as the first stage and at a later "
             "stage and the sequences it ended; per length, the sequences by stages done");
  if (!f.parse(argc, argv)) return 0;
  if (f.positional().size() != 1) throw FlagError("usage: mcil results FILE [--png out.png] [--standard] [--stages]");
  if (f.on("standard") && f.on("stages"))
    throw FlagError("--stages goes with the per-checkpoint table, not --standard");
  if (f.on("standard")) {
    int lost = 0;
    const auto rows = eval::standard_rows(eval::read_results(f.positional()[0]), &lost);
    if (rows.empty()) throw std::runtime_error(f.positional()[0] + ": no episodes");
    std::printf("%s", eval::format_standard(rows).c_str());
    if (lost) std::printf("lost episodes: %d\n", lost);
    return 0;
  }
  const std::string input = f.positional()[0], png = f.str("png");
  const std::string text = read_file(input);  // once: a pipe cannot be read again
  const auto summaries = eval::summarize(eval::parse_results(text, input));
  if (summaries.empty()) throw std::runtime_error(input + ": no episodes");
  // plots.py reads the file itself: what was read from a pipe goes to a temporary copy, labelled
  // with the name given (the label after the last ':' of PATH:LABEL)
  std::unique_ptr<TempCopy> copy;
  std::string chart_input = input;
  if (!png.empty() && !readable_again(input)) {
    copy = std::make_unique<TempCopy>(text);
    std::string label = std::filesystem::path(input).filename().string();
    std::replace(label.begin(), label.end(), ':', '_');
    chart_input = copy->path() + ":" + (label.empty() ? std::string("results") : label);
  }
  // several checkpoints: a chart each, <png without .png>-step<S>.png, or -<index in the file>.png
  // when two share a step (an --append of --method scripted and an untrained checkpoint: both 0)
  std::set<int64_t> steps;
  for (const auto& s : summaries) steps.insert(s.param_step);
  const bool by_index = steps.size() < summaries.size();
  for (size_t i = 0; i < summaries.size(); ++i) {
    if (i) std::printf("\n");
    std::printf("%s", eval::format_table(summaries[i]).c_str());
    if (f.on("stages")) std::printf("%s", eval::format_chain_stages(summaries[i]).c_str());
    if (png.empty()) continue;
    if (summaries.size() == 1) {
      draw_tasks_chart(chart_input, png, nullptr, 0);
      continue;
    }
    if (summaries[i].tasks.empty() && summaries[i].chains.empty()) {
      std::printf("no chart: nothing to draw (no Multi-18 episodes, no Chain-N by the paper's protocol)\n");
      continue;
    }
    const size_t dot = png.rfind(".png");
    const std::string p = (dot == std::string::npos ? png : png.substr(0, dot)) +
                          (by_index ? "-" + std::to_string(i) : "-step" + std::to_string(summaries[i].param_step)) +
                          ".png";
    draw_tasks_chart(chart_input, p, &summaries[i], i);
  }
  return 0;
}

}  // namespace mcil
