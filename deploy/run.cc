// `mcil run`: the main job on one machine, for any method config (configs/*.pbtxt). It collects
// what the config's train.datasets train on (replay::data_needs): play into replay.play_dir,
// demonstrations into replay.demo_dir (`mcil collect --mode play` / `--mode demos`; each finishes
// and checks what its directory already holds), annotates the play when a dataset has language
// windows, trains (`mcil learn`, MPI ranks when --ranks > 1), then evaluates the final checkpoint
// on the standard benchmark (evaluator/benchmark.h; Multi-18 alone with --episodes-per-task) with
// the method the model was trained for (`mcil eval --method auto`: lang when it has a scratch
// language encoder, pretrained, else goal_state) and prints its table.
// Each stage is a child `mcil` process, so a stage's failure is
// reported with its exit status and the stages already done are kept (a rerun resumes).
// Ctrl-C reaches the learner (same process group), which writes a final checkpoint; the run then
// goes on to evaluate it. A SIGINT sent to the run process alone (kill -INT) is passed on to the
// stage running (collect, annotate, learn, eval) with the same effect; SIGTERM (a scheduler's
// stop) is passed on too, and the run then stops every child and exits 143 without evaluating.
// While it trains, --live-evaluators `mcil eval --live` processes (niced)
// evaluate each published parameter version into <dir>/live-results.jsonl, and --dashboard starts
// `mcil dashboard` (the terminal UI when stdout is a terminal; then the others log to <dir>/logs/);
// all of them are stopped (SIGTERM) when training ends. If the run itself dies, even by SIGKILL,
// every child gets SIGTERM from the kernel (PR_SET_PDEATHSIG) and stops as on a scheduler's stop:
// the learner with a final checkpoint; nothing of the run is left running.
// Authenticated by default: unless the config names net.curve_key_dir, the run writes a key pair
// per role into <dir>/keys (mode 0700, files 0600; `mcil net-keygen`; a rerun of the same --dir
// keeps them) and gives every child
// `--set net.curve_key_dir=<dir>/keys`, so every socket of the run is CURVE with its role's
// allow-list (net/README.md "CURVE"): no other user of the machine can feed the learner batches,
// read or fake its parameters, or write into the dashboard, even on the loopback tcp ports.
#include <sys/prctl.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <csignal>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <map>
#include <string>
#include <vector>

#include "common/flags.h"
#include "common/log.h"
#include "lang/annotator.h"
#include "learner/checkpoints.h"
#include "net/curve.h"
#include "proto/config.h"
#include "replay/annotations.h"
#include "replay/batch_builder.h"
#include "replay/shard.h"

namespace mcil {

namespace {

namespace fs = std::filesystem;

volatile std::sig_atomic_t g_interrupted = 0;  // SIGINT or SIGTERM seen
volatile std::sig_atomic_t g_terminated = 0;   // SIGTERM seen
volatile pid_t g_stage = 0;                    // the stage child running now (0: none)

// a signal from the terminal (Ctrl-C) already reached every process of the group; one sent to
// this process alone (kill(2): SI_USER / SI_QUEUE) is passed on to the running stage, so that
// `kill PID` stops the job as Ctrl-C does. (mpirun takes a second SIGINT as "abort now".)
void on_signal(int sig, siginfo_t* info, void*) {
  g_interrupted = 1;
  if (sig == SIGTERM) g_terminated = 1;
  const bool sent_to_us = info && (info->si_code == SI_USER || info->si_code == SI_QUEUE);
  if ((sent_to_us || sig == SIGTERM) && g_stage > 0) ::kill(g_stage, sig);
}

std::string self_exe() {
  std::error_code ec;
  fs::path p = fs::read_symlink("/proc/self/exe", ec);
  if (ec) throw std::runtime_error("cannot find the mcil binary (/proc/self/exe): " + ec.message());
  return p.string();
}

// starts argv (argv[0] = program) without waiting; stdout and stderr go to `log` when given
// (while the terminal dashboard owns the screen).
pid_t spawn_logged(const std::vector<std::string>& argv, const std::string& log) {
  std::string line;
  for (const auto& a : argv) line += (line.empty() ? "" : " ") + a;
  MCIL_LOG(info) << "run: " << line << (log.empty() ? "" : " > " + log);
  std::fflush(nullptr);
  const pid_t parent = ::getpid();
  const pid_t pid = ::fork();
  if (pid < 0) throw std::runtime_error("fork failed");
  if (pid == 0) {
    std::signal(SIGINT, SIG_DFL);
    std::signal(SIGTERM, SIG_DFL);
    // the child is told (SIGTERM) when the run dies, however it dies. The setting survives exec,
    // through `nice` too; mpirun passes the SIGTERM on to its ranks. A run that died before this
    // line would never tell us, hence the check against its pid taken before fork.
    if (::prctl(PR_SET_PDEATHSIG, SIGTERM) != 0 || ::getppid() != parent) _exit(127);
    if (!log.empty()) {
      FILE* f = std::fopen(log.c_str(), "a");
      if (!f) {
        std::perror(log.c_str());
        _exit(127);
      }
      ::dup2(::fileno(f), 1);
      ::dup2(::fileno(f), 2);
    }
    std::vector<char*> args;
    for (const auto& a : argv) args.push_back(const_cast<char*>(a.c_str()));
    args.push_back(nullptr);
    ::execvp(args[0], args.data());
    std::perror(args[0]);
    _exit(127);
  }
  return pid;
}

// waits for a child; its exit status (128+signal if killed).
int wait_child(pid_t pid) {
  int status = 0;
  while (::waitpid(pid, &status, 0) < 0) {
    if (errno != EINTR) throw std::runtime_error("waitpid failed");
  }
  if (WIFEXITED(status)) return WEXITSTATUS(status);
  return 128 + WTERMSIG(status);
}

// runs argv as the stage child (the one signals are passed on to) and waits; returns the exit
// status (128+signal if killed).
int run_child(const std::vector<std::string>& argv, const std::string& log = "") {
  const pid_t pid = spawn_logged(argv, log);
  g_stage = pid;
  if (g_interrupted) ::kill(pid, g_terminated ? SIGTERM : SIGINT);  // a signal that came just before
  const int rc = wait_child(pid);
  g_stage = 0;
  return rc;
}

// SIGTERM to each child, then SIGKILL to any still running after 5 s; reaps them all.
void stop_children(const std::vector<pid_t>& pids) {
  for (pid_t p : pids) ::kill(p, SIGTERM);
  for (pid_t p : pids) {
    int status = 0;
    for (int i = 0; i < 50 && ::waitpid(p, &status, WNOHANG) == 0; ++i) ::usleep(100 * 1000);
    if (::waitpid(p, &status, WNOHANG) == 0) {
      MCIL_LOG(warn) << "run: child " << p << " ignored SIGTERM; killing it";
      ::kill(p, SIGKILL);
      ::waitpid(p, &status, 0);
    }
  }
}

// the same directory, however spelled (no symlinks resolved: neither need exist yet).
bool same_dir(const std::string& a, const std::string& b) {
  return fs::absolute(a).lexically_normal() == fs::absolute(b).lexically_normal();
}

bool has_shards(const std::string& dir) {
  std::error_code ec;
  if (!fs::is_directory(dir, ec)) return false;
  for (const auto& e : fs::directory_iterator(dir, ec))
    if (e.path().extension() == ".shard") return true;
  return false;
}

// an annotation file that this run cannot train on is moved aside (the caller then annotates
// anew): one written for another window range, over other or fewer shards than `play` holds now,
// or by another annotator version. An unreadable one is an error.
void set_aside_stale_annotations(const proto::Config& cfg, const std::string& play, const std::string& ann) {
  if (!fs::exists(ann)) return;
  // an annotation file written for another window range (train.window_min/max or
  // model.control_stride changed) would be refused by the learner: set it aside, write anew.
  const int stride = std::max(1, cfg.model().control_stride());
  const int want_min = cfg.train().window_min() * stride, want_max = cfg.train().window_max() * stride;
  int have_min = -1, have_max = -1;
  std::string have_annotator;
  std::map<std::string, uint32_t> annotated;  // shard name -> states crc32 when annotated
  try {
    const proto::AnnotationSet a = replay::read_annotations(ann);
    have_min = a.window_min(), have_max = a.window_max();
    have_annotator = a.annotator();
    for (const auto& s : a.shards()) annotated[s.name()] = s.states_crc32();
  } catch (const std::exception& e) {
    throw std::runtime_error("run: " + std::string(e.what()) + " (move it away to annotate the play anew)");
  }
  // ... and one written while the collection was incomplete (or over other shards) would leave
  // the play it lacks without language, silently: it must cover exactly the shards collect
  // has just found whole.
  std::string coverage;
  {
    const replay::ShardSet shards = replay::ShardSet::open_dir(play, {replay::Verify::kHeader, false});
    size_t covered = 0;
    std::string differ;
    for (size_t i = 0; i < shards.num_shards(); ++i) {
      auto it = annotated.find(shards.shard_name(i));
      if (it == annotated.end()) continue;
      if (it->second == shards.shard(i).header().states().crc32())
        ++covered;
      else if (differ.empty())
        differ = shards.shard_name(i);
    }
    if (!differ.empty() || covered != annotated.size())
      coverage = "points into shards that are not in " + play + " as they are now" +
                 (differ.empty() ? "" : " (" + differ + " has changed since)");
    else if (covered != shards.num_shards())
      coverage = "covers " + std::to_string(covered) + " of the " + std::to_string(shards.num_shards()) +
                 " shards in " + play + " (annotated while the collection was incomplete?)";
  }
  // ... and one typed by another annotator version would train on other text than this one writes.
  const std::string want_annotator = std::string(lang::annotator_version()) + " ";
  if (have_annotator.compare(0, want_annotator.size(), want_annotator) != 0) {
    const std::string aside = ann + ".old-annotator";
    MCIL_LOG(warn) << "run: " << ann << " was written by '" << have_annotator << "', this build's annotator is "
                   << lang::annotator_version() << "; moved it to " << aside << " and annotating anew";
    fs::rename(ann, aside);
  } else if (!coverage.empty()) {
    const std::string aside = ann + ".partial-play";
    MCIL_LOG(warn) << "run: " << ann << " " << coverage << "; moved it to " << aside << " and annotating anew";
    fs::rename(ann, aside);
  } else if (have_min != want_min || have_max != want_max) {
    const std::string aside = ann + ".frames" + std::to_string(have_min) + "-" + std::to_string(have_max);
    MCIL_LOG(warn) << "run: " << ann << " holds windows of " << have_min << ".." << have_max
                   << " frames, this config needs " << want_min << ".." << want_max
                   << " (train.window_min/max x model.control_stride); moved it to " << aside << " and annotating anew";
    fs::rename(ann, aside);
  }
}

}  // namespace

int cmd_run(int argc, char** argv) {
  Flags f("run",
          "The main job on one machine, for any method config: collect what its train.datasets need (play into\n"
          "replay.play_dir, demonstrations into replay.demo_dir; or finish and check what is already there),\n"
          "annotate the play if a dataset trains on language windows, train the policy, evaluate it on the\n"
          "standard benchmark with the method it was trained for and print its table. Reruns reuse data of the\n"
          "same collect/sim settings (other settings are refused) and resume training.\n"
          "Ctrl-C (or SIGINT to this process) ends training with a final checkpoint, then evaluates it;\n"
          "SIGTERM ends training with a final checkpoint and stops everything without evaluating (exit 143).\n"
          "Every socket of the run is authenticated and encrypted (CURVE): keys, one pair per role, in\n"
          "<dir>/keys (mode 0700), given to every process; a config naming net.curve_key_dir uses those instead.");
  f.add_config_flags();
  f.add("dir", "runs/default", "run directory (checkpoints, metrics, results, CURVE keys)");
  f.add("minutes", "45", "training wall time in minutes");
  f.add("ranks", "1", "learner ranks (mpirun -np N when N > 1)");
  f.add("episodes-per-task", "",
        "evaluate the final checkpoint on Multi-18 alone with this many episodes per task (default: the standard "
        "benchmark, `mcil eval --benchmark standard`, ~10 min on 2 cores)");
  f.add_bool("in-process",
             "build batches inside the learner (default: replay.loaders `mcil loader` processes started beside "
             "it feed it over ZeroMQ)");
  f.add("live-evaluators", "1",
        "`mcil eval --live` processes beside the learner: each new parameter version gets a benchmark round, "
        "results in <dir>/live-results.jsonl (0: none)");
  f.add("live-episodes-per-task", "2", "Multi-18 episodes per task in each live round");
  f.add("live-every-steps", "2000",
        "a live round for a parameter version at least this many steps past the last one evaluated (0: every "
        "version; back-to-back rounds take ~13% of the learner's steps on 2 cores)");
  f.add("dashboard", "auto",
        "`mcil dashboard` beside the learner: tui (the terminal UI; the others' output goes to <dir>/logs/), "
        "plain (periodic lines), off; auto: tui when stdout is a terminal, else off");
  if (!f.parse(argc, argv)) return 0;
  const proto::Config cfg = load_config(f.str("config"), f.overrides());
  const std::string exe = self_exe(), dir = f.str("dir");
  const std::string play = cfg.replay().play_dir(), ann = cfg.replay().annotations(), demos = cfg.replay().demo_dir();
  const std::string ckpt = dir + "/ckpt";
  const int ranks = static_cast<int>(f.i64("ranks"));
  if (ranks < 1 || ranks > 64) throw FlagError("run: --ranks must be in 1..64");
  if (f.f64("minutes") <= 0) throw FlagError("run: --minutes must be positive");
  if (cfg.train().datasets_size() == 0) throw ConfigError("run: train.datasets is empty: nothing to train on");
  // what the datasets train on decides what is collected and annotated below (not collect.mode:
  // LangBC's config says "demos" for a plain `mcil collect`, Restricted LangLfP needs both kinds).
  const replay::DataNeeds needs = replay::data_needs(cfg);
  if (needs.play && needs.demos && same_dir(play, demos))
    throw ConfigError("run: config " + cfg.name() +
                      " trains on play and on demonstrations, but replay.play_dir and "
                      "replay.demo_dir are the same directory (" +
                      play + "); give each its own");
  {
    std::string what;
    auto add = [&](const std::string& s) { what += (what.empty() ? "" : ", ") + s; };
    if (needs.play) add("play (replay.play_dir " + play + ")");
    if (needs.annotations) add("its annotations (replay.annotations " + ann + ")");
    if (needs.demos) add("demonstrations (replay.demo_dir " + demos + ")");
    MCIL_LOG(info) << "run: config " << cfg.name() << " trains on "
                   << (what.empty() ? "its datasets' own sources only" : what);
  }
  std::vector<std::string> common = {"--config", f.str("config")};
  for (const auto& s : f.overrides()) common.insert(common.end(), {"--set", s});
  // every socket of the run authenticated (CURVE, a key per role): the run's own keys in a
  // directory only this user can enter, unless the config already names a key directory.
  if (cfg.net().curve_key_dir().empty()) {
    const std::string keys = fs::absolute(fs::path(dir) / "keys").string();
    // a rerun keeps the run's keys, so that a dashboard started by hand with them still hears it
    bool whole = fs::is_directory(keys);
    for (const char* role : net::kKeyRoles)
      whole = whole && fs::is_regular_file(fs::path(keys) / (std::string(role) + ".secret")) &&
              fs::is_regular_file(fs::path(keys) / (std::string(role) + ".pub"));
    if (whole) {
      MCIL_LOG(info) << "run: the run's CURVE keys in " << keys << " (every process of the run gets net.curve_key_dir)";
    } else {
      net::curve_keygen(keys);
      MCIL_LOG(info) << "run: fresh CURVE keys for the learner, loaders, evaluators and dashboard in " << keys
                     << " (every process of the run gets net.curve_key_dir)";
    }
    common.insert(common.end(), {"--set", "net.curve_key_dir=" + keys});
  } else {
    MCIL_LOG(info) << "run: CURVE keys from net.curve_key_dir=" << cfg.net().curve_key_dir();
  }
  auto with_common = [&](std::vector<std::string> v) {
    v.insert(v.begin() + 2, common.begin(), common.end());
    return v;
  };
  struct sigaction sa {};
  sa.sa_sigaction = on_signal;
  sa.sa_flags = SA_SIGINFO;
  sigemptyset(&sa.sa_mask);
  ::sigaction(SIGINT, &sa, nullptr);   // the children handle Ctrl-C; we carry on to the next stage
  ::sigaction(SIGTERM, &sa, nullptr);  // passed on to the stage; then everything stops

  // collect always runs for the data the datasets need: it finishes an interrupted collection,
  // collects damaged shards again, skips whole ones, and refuses shards collected with other
  // settings (collect.*, sim.*). The mode is given (--mode wins over the config's collect.mode),
  // so each directory gets its own kind whatever collect.mode says.
  auto collect_into = [&](const std::string& mode, const std::string& out, const char* field) {
    if (has_shards(out))
      MCIL_LOG(info) << "run: using the " << (mode == "play" ? "play shards" : "demonstrations") << " in " << out
                     << " (collect checks them)";
    const int rc = run_child(with_common({exe, "collect", "--out", out, "--mode", mode}));
    if (g_interrupted) return g_terminated ? 143 : 130;
    if (rc != 0)
      throw std::runtime_error("collect --mode " + mode + " failed (exit " + std::to_string(rc) +
                               ", its reason above); shards so far are kept in " + out + " (" + field + ")");
    return 0;
  };
  if (needs.play) {
    if (const int rc = collect_into("play", play, "replay.play_dir"); rc != 0) return rc;
  }
  if (needs.demos) {
    if (const int rc = collect_into("demos", demos, "replay.demo_dir"); rc != 0) return rc;
  }
  if (needs.annotations) {
    set_aside_stale_annotations(cfg, play, ann);
    if (!fs::exists(ann)) {
      const int rc = run_child(with_common({exe, "annotate", "--play", play, "--out", ann}));
      if (rc != 0) throw std::runtime_error("annotate failed (exit " + std::to_string(rc) + ")");
    } else {
      MCIL_LOG(info) << "run: using the annotations in " << ann;
    }
  }
  if (g_interrupted) return g_terminated ? 143 : 130;
  // TransferLangLfP: embed the instructions here, once, rather than in the learner and in every
  // loader side by side (the same work three times over on two cores); they then read the cache.
  if (replay::warm_embedding_cache(cfg) > 0)
    MCIL_LOG(info) << "run: the instructions' embeddings are in " << cfg.lang().embedding_cache();
  if (g_interrupted) return g_terminated ? 143 : 130;

  // the data paths for the learner and the loaders, only those the datasets read (they are the
  // config's replay.* anyway: the flags make each child's command line say what it trains on).
  std::vector<std::string> data_flags;
  if (needs.play) data_flags.insert(data_flags.end(), {"--play", play});
  if (needs.annotations) data_flags.insert(data_flags.end(), {"--annotations", ann});
  std::vector<std::string> learn = with_common({exe, "learn", "--checkpoint-dir", ckpt, "--minutes", f.str("minutes")});
  learn.insert(learn.end(), data_flags.begin(), data_flags.end());
  if (!learner::list_checkpoints(ckpt).empty()) learn.push_back("--resume");
  if (ranks > 1) {
    learn.insert(learn.begin(), {"mpirun", "--oversubscribe", "-np", std::to_string(ranks)});
    if (::geteuid() == 0) {  // Open MPI refuses root unless told
      ::setenv("OMPI_ALLOW_RUN_AS_ROOT", "1", 0);
      ::setenv("OMPI_ALLOW_RUN_AS_ROOT_CONFIRM", "1", 0);
    }
  }
  // live evaluators and the dashboard: they connect to the learner's addresses and may start first
  const int live_evaluators = static_cast<int>(f.i64("live-evaluators"));
  if (live_evaluators < 0 || live_evaluators > 64) throw FlagError("run: --live-evaluators must be in 0..64");
  std::string dash = f.str("dashboard");
  if (dash == "auto") dash = ::isatty(1) ? "tui" : "off";
  if (dash != "tui" && dash != "plain" && dash != "off")
    throw FlagError("run: --dashboard must be auto, tui, plain or off, got '" + dash + "'");
  const std::string logs = dash == "tui" ? dir + "/logs/" : "";
  if (!logs.empty()) fs::create_directories(logs);
  std::vector<pid_t> loader_pids;
  if (!f.on("in-process")) {
    const int n = cfg.replay().loaders();
    if (n < 1) throw FlagError("run: replay.loaders must be >= 1 (or pass --in-process)");
    const std::string ranks_set = "net.learner_ranks=" + std::to_string(ranks);
    learn.insert(learn.end(), {"--loaders", std::to_string(n), "--set", ranks_set});
    for (int k = 0; k < n; ++k) {
      std::vector<std::string> loader =
          with_common({exe, "loader", "--loader-id", std::to_string(k), "--set", ranks_set});
      loader.insert(loader.end(), data_flags.begin(), data_flags.end());
      loader_pids.push_back(spawn_logged(loader, logs.empty() ? "" : logs + "loader-" + std::to_string(k) + ".log"));
    }
  }
  std::vector<pid_t> side_pids;  // live evaluators, then the dashboard
  for (int e = 0; e < live_evaluators; ++e) {
    std::vector<std::string> ev = with_common({exe, "eval", "--live", "--id", std::to_string(e), "--evaluators", "1",
                                               "--episodes-per-task", f.str("live-episodes-per-task"), "--every-steps",
                                               f.str("live-every-steps"), "--results", dir + "/live-results.jsonl"});
    ev.insert(ev.begin(), {"nice", "-n", "10"});  // training keeps the cores it needs; evaluation takes the rest
    side_pids.push_back(spawn_logged(ev, logs.empty() ? "" : logs + "eval-live-" + std::to_string(e) + ".log"));
  }
  if (dash != "off") {
    std::vector<std::string> d = with_common({exe, "dashboard"});
    if (dash == "plain") d.push_back("--plain");
    side_pids.push_back(spawn_logged(d, ""));
  }
  const int lrc = run_child(learn, logs.empty() ? "" : logs + "learn.log");
  stop_children(loader_pids);
  stop_children(side_pids);  // a live round in progress is cut off (its in-flight episodes are marked lost)
  if (live_evaluators > 0) std::printf("run: live results %s/live-results.jsonl (mcil results FILE)\n", dir.c_str());
  if (lrc != 0 && !g_interrupted) throw std::runtime_error("learn failed (exit " + std::to_string(lrc) + ")");
  if (g_terminated) {
    MCIL_LOG(warn) << "run: stopped by SIGTERM after training (exit " << lrc << "); checkpoints in " << ckpt
                   << ", not evaluated (rerun to resume)";
    return 143;
  }

  const auto ckpts = learner::list_checkpoints(ckpt);
  if (ckpts.empty()) throw std::runtime_error("no checkpoint in " + ckpt + " to evaluate");
  g_interrupted = 0;
  // --method auto (eval's default): the method the checkpoint's model was trained for
  // (eval::default_method): lang for cpu, langbc, restricted and mcil (a scratch language encoder),
  // pretrained for transfer, goal_state for lfp (no language encoder at all).
  std::vector<std::string> eval =
      with_common({exe, "eval", "--checkpoint", ckpts.front(), "--results", dir + "/results.jsonl"});
  if (!f.str("episodes-per-task").empty())
    eval.insert(eval.end(), {"--episodes-per-task", f.str("episodes-per-task")});
  else
    eval.insert(eval.end(), {"--benchmark", "standard"});
  const int erc = run_child(eval);
  if (erc != 0) MCIL_LOG(warn) << "run: eval exited " << erc;
  std::printf("run: checkpoint %s, results %s/results.jsonl\n", ckpts.front().c_str(), dir.c_str());
  return erc;
}

}  // namespace mcil
