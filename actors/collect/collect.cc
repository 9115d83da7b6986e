#include "actors/collect/collect.h"

#include <fcntl.h>
#include <google/protobuf/util/message_differencer.h>
#include <signal.h>
#include <sys/file.h>
#include <sys/prctl.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <map>
#include <random>
#include <set>

#include "actors/collect/events.h"
#include "actors/play_agent.h"
#include "common/atomic_file.h"
#include "common/flags.h"
#include "common/log.h"
#include "proto/config.h"
#include "replay/shard.h"
#include "replay/windows.h"
#include "sim/env.h"
#include "sim/tasks.h"

namespace mcil::collect {

static_assert(sim::kStateDim == replay::kShardStateDim && sim::kActionDim == replay::kShardActionDim,
              "shard layout must match the environment");

namespace {

std::string pad(int64_t v, int width) {
  std::string s = std::to_string(v);
  return std::string(s.size() < size_t(width) ? width - s.size() : 0, '0') + s;
}

// seed stream tags, so play and demo seeds never coincide.
constexpr uint64_t kPlayTag = 0x706c6179, kDemoTag = 0x64656d6f;
// how to go on when the directory holds another collection's shards.
constexpr const char* kOtherOut =
    "use another --out (mcil run: replay.play_dir, with replay.annotations beside it, for play; replay.demo_dir "
    "for demonstrations) or the same settings";

}  // namespace

std::vector<ShardJob> plan_collection(const proto::CollectConfig& c, const proto::SimConfig& sim) {
  std::vector<ShardJob> jobs;
  const int actors = c.actors();
  if (c.mode() == "play") {
    const int64_t total = std::llround(c.hours() * 3600.0 * sim.control_hz());
    for (int a = 0; a < actors; ++a) {
      // the first (total % actors) actors record one frame more.
      int64_t left = total / actors + (a < total % actors ? 1 : 0);
      for (int32_t k = 0; left > 0; ++k) {
        ShardJob j;
        j.actor = a;
        j.index = k;
        j.frames = std::min<int64_t>(left, c.shard_steps());
        j.name = "play-a" + pad(a, 3) + "-" + pad(k, 5) + replay::kShardSuffix;
        left -= j.frames;
        jobs.push_back(j);
      }
    }
  } else {
    int dealt = 0;
    for (int t = 0; t < sim::kNumTasks; ++t) {
      for (int32_t k = 0; k * kDemosPerShard < c.demos_per_task(); ++k) {
        ShardJob j;
        j.demos = true;
        j.task = t;
        j.index = k;
        j.demo_begin = k * kDemosPerShard;
        j.demo_count = std::min(kDemosPerShard, c.demos_per_task() - j.demo_begin);
        j.actor = dealt++ % actors;
        j.name =
            "demo-" + std::string(sim::task_name(static_cast<sim::Task>(t))) + "-" + pad(k, 3) + replay::kShardSuffix;
        jobs.push_back(j);
      }
    }
  }
  std::sort(jobs.begin(), jobs.end(), [](const ShardJob& x, const ShardJob& y) { return x.name < y.name; });
  return jobs;
}

proto::CollectConfig plan_identity(const proto::CollectConfig& c) {
  proto::CollectConfig id = c;
  id.clear_out_dir();
  // fields that do not change this mode's plan do not tie a restart either.
  if (id.mode() == "demos") {
    id.clear_hours();
    id.clear_shard_steps();
  } else {
    id.clear_demos_per_task();
  }
  return id;
}

std::string plan_mismatch(const proto::ShardHeader& h, const proto::CollectConfig& c, const proto::SimConfig& sim) {
  namespace pbu = google::protobuf::util;
  std::string diff;
  pbu::MessageDifferencer d;
  d.ReportDifferencesToString(&diff);
  // EQUIVALENT: a field left unset equals one set to its default.
  d.set_message_field_comparison(pbu::MessageDifferencer::EQUIVALENT);
  const proto::CollectConfig have = plan_identity(h.collect()), want = plan_identity(c);
  d.Compare(have, want);
  std::string out = diff.empty() ? "" : "collect: " + diff;
  diff.clear();
  pbu::MessageDifferencer ds;
  ds.ReportDifferencesToString(&diff);
  ds.set_message_field_comparison(pbu::MessageDifferencer::EQUIVALENT);  // defaults == unset
  ds.Compare(h.sim(), sim);
  if (!diff.empty()) out += "sim: " + diff;
  // one line: the differencer writes "modified: a: x -> y\n" per field.
  for (auto& ch : out)
    if (ch == '\n') ch = ';';
  return out;
}

namespace {
// collect.noise_*: AR(1) noise on the executed pose command (position, rotation; not the fingers).
class CommandNoise {
 public:
  CommandNoise(const proto::CollectConfig& c, uint64_t seed)
      : rng_(seed), rho_(c.noise_corr()), on_(c.noise_pos() > 0 || c.noise_rot() > 0) {
    for (int k = 0; k < 6; ++k) sd_[k] = k < 3 ? c.noise_pos() : c.noise_rot();
    std::normal_distribution<float> g(0.f, 1.f);
    for (int k = 0; k < 6; ++k) n_[k] = sd_[k] * g(rng_);  // start in the stationary distribution
  }
  void apply(float* a) {
    if (!on_) return;
    std::normal_distribution<float> g(0.f, 1.f);
    const float w = std::sqrt(1 - rho_ * rho_);
    for (int k = 0; k < 6; ++k) {
      n_[k] = rho_ * n_[k] + w * sd_[k] * g(rng_);
      a[k] += n_[k];
    }
  }

 private:
  std::mt19937_64 rng_;
  float rho_, sd_[6] = {}, n_[6] = {};
  bool on_;
};
}  // namespace

int64_t run_job(const ShardJob& job, const proto::CollectConfig& c, const proto::SimConfig& simc, int event_lookback,
                sim::Env& env, const std::string& out_dir) {
  const int px = simc.pixels() ? simc.image_size() : 0;
  if (px && env.image_size() != px)
    throw std::runtime_error("env renders " + std::to_string(env.image_size()) + " px, config asks " +
                             std::to_string(px));
  replay::ShardWriter w(out_dir + "/" + job.name, px);
  float s[sim::kStateDim], a[sim::kActionDim];
  std::vector<float> ep_states;  // [T_e][19] of the open episode, for the oracle events
  std::vector<uint32_t> lights;

  if (!job.demos) {
    ep_states.reserve(size_t(job.frames) * sim::kStateDim);
    int32_t episode = 0;
    while (w.frames() < job.frames) {
      // a new episode: fresh scene (lights off, gripper neutral) and a fresh play agent.
      const uint64_t env_seed =
          replay::derive_seed({c.seed(), kPlayTag, uint64_t(job.actor), uint64_t(job.index), uint64_t(episode), 0});
      const uint64_t agent_seed =
          replay::derive_seed({c.seed(), kPlayTag, uint64_t(job.actor), uint64_t(job.index), uint64_t(episode), 1});
      env.reset(env_seed);
      actors::PlayAgent agent(agent_seed, c.play_speed());
      CommandNoise noise(
          c, replay::derive_seed({c.seed(), kPlayTag, uint64_t(job.actor), uint64_t(job.index), uint64_t(episode), 2}));
      proto::Episode meta;
      meta.set_seed(env_seed);
      meta.set_actor(job.actor);
      meta.set_mode("play");
      meta.set_lights(env.lights());
      ep_states.clear();
      std::string behaviour;
      while (w.frames() < job.frames) {
        env.state(s);
        // the scene cannot be played on (block off the desk): close the episode, reset.
        if (w.episode_frames() > 0 && sim::scene_lost(s)) break;
        agent.act(s, a);
        if (agent.current_behaviour() != behaviour) {
          behaviour = agent.current_behaviour();
          auto* b = meta.add_behaviours();
          b->set_frame(static_cast<int32_t>(w.episode_frames()));
          b->set_name(behaviour);
        }
        w.add_frame(s, a, px ? env.pixels() : nullptr);
        ep_states.insert(ep_states.end(), s, s + sim::kStateDim);
        noise.apply(a);  // recorded clean above, executed perturbed
        env.step(a);
      }
      env.state(s);
      for (float v : s) meta.add_final_state(v);
      for (auto& e : find_events(ep_states.data(), int64_t(ep_states.size() / sim::kStateDim), event_lookback))
        *meta.add_events() = std::move(e);
      w.end_episode(std::move(meta));
      ++episode;
    }
  } else {
    const auto task = static_cast<sim::Task>(job.task);
    std::vector<float> states, actions;
    constexpr int kAttempts = 8;
    for (int32_t d = job.demo_begin; d < job.demo_begin + job.demo_count; ++d) {
      bool ok = false;
      int attempt = 0;
      uint64_t seed = 0;
      for (; attempt < kAttempts && !ok; ++attempt) {
        seed = replay::derive_seed({c.seed(), kDemoTag, uint64_t(job.task), uint64_t(d), uint64_t(attempt)});
        states.clear();
        actions.clear();
        // the play's command noise (collect.noise_*): recorded clean, executed perturbed, so the
        // demonstrations show recoveries as the play does
        CommandNoise noise(c, replay::derive_seed({seed, kDemoTag}));
        ok = actors::run_demo(env, task, seed, states, actions, c.play_speed(), [&](float* a) { noise.apply(a); });
      }
      const int64_t T = int64_t(actions.size() / sim::kActionDim);
      if (!ok || T == 0) {
        // failed demonstrations would teach LangBC the wrong thing: leave this one out.
        MCIL_LOG(warn) << job.name << ": demo " << d << " of " << sim::task_name(task) << " failed " << kAttempts
                       << " times; left out";
        continue;
      }
      proto::Episode meta;
      meta.set_seed(seed);
      meta.set_actor(job.actor);
      meta.set_mode("demo");
      meta.set_task(std::string(sim::task_name(task)));
      meta.set_demo_index(d);
      meta.set_success(true);
      meta.set_attempts(attempt);
      meta.set_lights(0);  // run_demo starts from Env::reset_to, which turns the lights off
      env.state(s);
      for (float v : s) meta.add_final_state(v);
      lights.resize(size_t(T));
      if (px) track_lights(states.data(), T, 0, lights.data());
      for (int64_t t = 0; t < T; ++t) {
        const float* st = states.data() + t * sim::kStateDim;
        const uint8_t* p = nullptr;
        if (px) {
          // run_demo hands back states only: render each by posing the scene.
          env.pose(st);
          env.set_lights(lights[size_t(t)]);
          p = env.pixels();
        }
        w.add_frame(st, actions.data() + t * sim::kActionDim, p);
      }
      for (auto& e : find_events(states.data(), T, event_lookback)) *meta.add_events() = std::move(e);
      w.end_episode(std::move(meta));
    }
    if (w.frames() == 0) throw std::runtime_error(job.name + ": every demonstration failed");
  }
  proto::ShardHeader h;
  h.set_producer("mcil collect");
  *h.mutable_sim() = simc;
  *h.mutable_collect() = plan_identity(c);
  h.set_shard_index(job.index);
  h.set_event_lookback(event_lookback);
  const int64_t frames = w.frames();
  w.finish(std::move(h));
  return frames;
}

}  // namespace mcil::collect

namespace mcil {

namespace {

using collect::ShardJob;

struct Pending {
  std::vector<ShardJob> jobs;  // of one actor
};

// an actor: its own Env (and OSMesa context), its jobs in order. returns a process exit code.
int run_actor(int actor, const std::vector<ShardJob>& jobs, const proto::Config& cfg, const std::string& out) {
  set_log_tag("actor-" + std::to_string(actor));
  try {
    auto scene = sim::Scene::load(cfg.sim());
    sim::Env env(scene, cfg.sim());
    if (cfg.sim().pixels()) env.enable_pixels();
    // events as the annotator can see them: done within the longest relabeled window.
    const int event_lookback = cfg.train().window_max() * cfg.model().control_stride();
    for (const auto& j : jobs) {
      const auto t0 = std::chrono::steady_clock::now();
      const int64_t n = collect::run_job(j, cfg.collect(), cfg.sim(), event_lookback, env, out);
      const double dt = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
      MCIL_LOG(info) << "wrote " << j.name << ": " << n << " frames in " << dt << " s (" << (dt > 0 ? n / dt : 0)
                     << " frames/s)";
    }
  } catch (const std::exception& e) {
    MCIL_LOG(error) << e.what();
    return 1;
  }
  return 0;
}

}  // namespace

int cmd_collect(int argc, char** argv) {
  Flags f("collect", "Run scripted play (or demo) actors in parallel MuJoCo instances and write episode shards.");
  f.add_config_flags();
  f.add("out", "", "output directory (default: collect.out_dir)");
  f.add("hours", "", "simulated play time over all actors (default: collect.hours)");
  f.add("actors", "", "actor processes (default: collect.actors)");
  f.add("seed", "", "collection seed (default: collect.seed)");
  f.add("mode", "", "play or demos (default: collect.mode)");
  f.add("demos-per-task", "", "demos mode: episodes per task (default: collect.demos_per_task)");
  f.add("shard-steps", "", "play frames per shard (default: collect.shard_steps)");
  f.add_bool("pixels", "also record RGB frames (sim.pixels=true)");
  f.add("image-size", "", "square image side in pixels (default: sim.image_size)");
  if (!f.parse(argc, argv)) return 0;
  if (!f.positional().empty()) throw FlagError("collect: unexpected argument '" + f.positional()[0] + "'");
  std::vector<std::string> sets = f.overrides();
  // flags are shorthands for config overrides, applied after --set so that they win.
  auto flag_to = [&](const char* flag, const char* field) {
    if (f.given(flag)) sets.push_back(std::string(field) + "=" + f.str(flag));
  };
  flag_to("out", "collect.out_dir");
  flag_to("hours", "collect.hours");
  flag_to("actors", "collect.actors");
  flag_to("seed", "collect.seed");
  flag_to("mode", "collect.mode");
  flag_to("demos-per-task", "collect.demos_per_task");
  flag_to("shard-steps", "collect.shard_steps");
  flag_to("image-size", "sim.image_size");
  if (f.on("pixels")) sets.push_back("sim.pixels=true");
  const proto::Config cfg = load_config(f.str("config"), sets);
  const std::string out = cfg.collect().out_dir();
  namespace fs = std::filesystem;
  std::error_code ec;
  fs::create_directories(out, ec);
  if (!fs::is_directory(out)) throw IoError("cannot create output directory " + out + (ec ? ": " + ec.message() : ""));

  // one collector per directory: the lock makes removing leftovers below safe.
  const std::string lock_path = out + "/.collect.lock";
  const int lock_fd = ::open(lock_path.c_str(), O_RDWR | O_CREAT | O_CLOEXEC, 0644);
  if (lock_fd < 0 || ::flock(lock_fd, LOCK_EX | LOCK_NB) != 0)
    throw IoError("another mcil collect is writing " + out + " (cannot lock " + lock_path + ")");

  // temporaries of a killed collector: never whole, so remove them.
  for (const auto& ent : fs::directory_iterator(out)) {
    const std::string name = ent.path().filename().string();
    if (is_temp_file(name)) {
      MCIL_LOG(info) << "removing " << name << " left by an interrupted collector";
      fs::remove(ent.path(), ec);
    }
  }

  const auto plan = collect::plan_collection(cfg.collect(), cfg.sim());
  // a shard this plan would not write is another collection's (other hours, mode, actors):
  // mixing the two would train on data nobody asked for.
  std::set<std::string> planned;
  for (const auto& j : plan) planned.insert(j.name);
  for (const auto& ent : fs::directory_iterator(out)) {
    const std::string name = ent.path().filename().string();
    if (ent.path().extension() == replay::kShardSuffix && !planned.count(name))
      throw ConfigError(out + "/" + name + " is not part of this collection (" + cfg.collect().mode() + ", " +
                        std::to_string(plan.size()) + " shards): it was collected with other settings; " +
                        collect::kOtherOut);
  }
  std::map<int, std::vector<ShardJob>> jobs_by_actor;
  int64_t done = 0, done_frames = 0;
  for (const auto& j : plan) {
    const std::string path = out + "/" + j.name;
    if (fs::exists(path)) {
      try {
        auto s = replay::Shard::open(path, replay::Verify::kStateAction);
        const std::string why = collect::plan_mismatch(s->header(), cfg.collect(), cfg.sim());
        if (!why.empty()) {
          // clean demonstrations (as all were before they got the command noise, session 14)
          const proto::CollectConfig& had = s->header().collect();
          const bool old_clean_demos = cfg.collect().mode() == "demos" && had.noise_pos() == 0 &&
                                       had.noise_rot() == 0 &&
                                       (cfg.collect().noise_pos() > 0 || cfg.collect().noise_rot() > 0);
          throw ConfigError(path + " was collected with other settings (" + why + "); " + collect::kOtherOut +
                            (old_clean_demos
                                 ? ". Demonstrations are executed with collect.noise_* as play since "
                                   "session 14: collect them again into another replay.demo_dir, or add "
                                   "--set collect.noise_pos=0 --set collect.noise_rot=0 for these clean ones"
                                 : ""));
        }
        ++done;
        done_frames += s->frames();
        continue;
      } catch (const replay::ShardError& e) {
        MCIL_LOG(warn) << e.what() << "; collecting it again";
      }
    }
    jobs_by_actor[j.actor].push_back(j);
  }
  size_t pending = 0;
  for (auto& [a, v] : jobs_by_actor) pending += v.size();
  MCIL_LOG(info) << "plan: " << plan.size() << " shards (" << cfg.collect().mode() << ", " << cfg.collect().actors()
                 << " actors" << (cfg.sim().pixels() ? ", pixels " + std::to_string(cfg.sim().image_size()) : "")
                 << "); " << done << " already whole (" << done_frames << " frames), " << pending << " to collect in "
                 << out;
  // while any shard of the plan is missing, the directory says so: readers (annotate, learn, the
  // loaders: ShardSet::open_dir) refuse it, so a collection stopped part-way is never taken as
  // complete; only the run that finds every shard whole removes the mark.
  const std::string partial = out + "/" + replay::kPartialCollectionFile;
  if (pending == 0) {
    if (fs::exists(partial, ec)) {
      MCIL_LOG(info) << "every shard of the plan is whole: the collection in " << out << " is complete";
      fs::remove(partial, ec);
    }
    return 0;
  }
  write_file_atomic(partial, "mcil collect: " + std::to_string(done) + " of " + std::to_string(plan.size()) +
                                 " shards whole when it last started, " + std::to_string(pending) + " to collect\n");

  const auto t0 = std::chrono::steady_clock::now();
  int failed = 0;
  if (jobs_by_actor.size() == 1 && cfg.collect().actors() == 1) {
    failed = run_actor(jobs_by_actor.begin()->first, jobs_by_actor.begin()->second, cfg, out) != 0;
  } else {
    std::map<pid_t, int> children;
    const pid_t parent = ::getpid();
    for (auto& [a, jobs] : jobs_by_actor) {
      std::fflush(nullptr);
      const pid_t pid = ::fork();
      if (pid < 0) throw std::runtime_error("fork failed");
      if (pid == 0) {
        // an actor dies with its collector, so a killed collect stops writing at once.
        ::prctl(PR_SET_PDEATHSIG, SIGKILL);
        if (::getppid() != parent) ::_exit(1);
        ::close(lock_fd);
        const int rc = run_actor(a, jobs, cfg, out);
        std::fflush(nullptr);
        ::_exit(rc);
      }
      children[pid] = a;
    }
    while (!children.empty()) {
      int status = 0;
      const pid_t pid = ::wait(&status);
      if (pid < 0) break;
      auto it = children.find(pid);
      if (it == children.end()) continue;
      if (!WIFEXITED(status) || WEXITSTATUS(status) != 0) {
        ++failed;
        MCIL_LOG(error) << "actor " << it->second << " failed ("
                        << (WIFSIGNALED(status) ? "signal " + std::to_string(WTERMSIG(status))
                                                : "exit " + std::to_string(WEXITSTATUS(status)))
                        << "); rerun mcil collect with the same settings to finish";
      }
      children.erase(it);
    }
  }
  const double dt = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  int64_t frames = 0, whole = 0;
  for (const auto& j : plan) {
    try {
      frames += replay::Shard::open(out + "/" + j.name, replay::Verify::kHeader)->frames();
      ++whole;
    } catch (const replay::ShardError&) {
    }
  }
  MCIL_LOG(info) << whole << "/" << plan.size() << " shards whole, " << frames << " frames ("
                 << frames / double(cfg.sim().control_hz()) / 3600.0 << " h simulated); this run " << dt << " s wall, "
                 << (dt > 0 ? (frames - done_frames) / dt : 0) << " frames/s";
  const bool complete = failed == 0 && whole == static_cast<int64_t>(plan.size());
  if (complete) {
    fs::remove(partial, ec);
  } else {
    MCIL_LOG(error) << "the collection in " << out << " is incomplete (" << whole << " of " << plan.size()
                    << " shards whole): readers refuse it (" << partial
                    << "); rerun mcil collect with the same settings to finish it";
  }
  ::close(lock_fd);
  return complete ? 0 : 1;
}

}  // namespace mcil
