// `mcil skills`: the per-task success table of the scripted skills from sampled valid starts,
// and the Chain-N counts (sim/README.md records its output).
#include <cstdio>
#include <string>
#include <vector>

#include "actors/play_agent.h"
#include "common/flags.h"
#include "proto/config.h"
#include "sim/tasks.h"

namespace mcil {

int cmd_skills(int argc, char** argv) {
  Flags f("skills", "Run each scripted skill from N sampled valid starts and print the success table.");
  f.add_config_flags();
  f.add("starts", "50", "valid starts per task");
  f.add("seed", "1", "base seed (start i of task k uses seed*1000003 + k*10007 + i)");
  f.add("task", "", "only this task (e.g. open_drawer); default all 18");
  f.add_bool("chains", "also print the number of valid Chain-2/3/4 sequences");
  if (!f.parse(argc, argv)) return 0;
  const proto::Config cfg = load_config(f.str("config"), f.overrides());
  const int64_t starts = f.i64("starts");
  if (starts <= 0) throw FlagError("--starts must be positive, got " + f.str("starts"));
  std::vector<sim::Task> tasks;
  if (f.str("task").empty()) {
    for (int i = 0; i < sim::kNumTasks; ++i) tasks.push_back(static_cast<sim::Task>(i));
  } else {
    auto t = sim::task_from_name(f.str("task"));
    if (!t) throw FlagError("--task: unknown task '" + f.str("task") + "' (see sim/tasks.cc for the 18 names)");
    tasks.push_back(*t);
  }
  proto::SimConfig sc = cfg.sim();
  sc.set_pixels(false);
  sim::Env env(sim::Scene::load(sc), sc);
  std::vector<float> states, actions;
  const uint64_t base = static_cast<uint64_t>(f.i64("seed")) * 1000003ull;
  int total_ok = 0, total = 0;
  std::printf("%-16s %8s %8s %10s\n", "task", "success", "starts", "mean_steps");
  for (sim::Task t : tasks) {
    int ok = 0;
    double steps = 0;
    for (int64_t i = 0; i < starts; ++i) {
      ok += actors::run_demo(env, t, base + static_cast<uint64_t>(t) * 10007ull + i, states, actions,
                             cfg.collect().play_speed());
      steps += static_cast<double>(actions.size() / sim::kActionDim);
    }
    total_ok += ok;
    total += static_cast<int>(starts);
    std::printf("%-16s %7.1f%% %8lld %10.1f\n", std::string(sim::task_name(t)).c_str(), 100.0 * ok / starts,
                static_cast<long long>(starts), steps / starts);
    std::fflush(stdout);
  }
  std::printf("%-16s %7.1f%% %8d\n", "all", 100.0 * total_ok / total, total);
  if (f.on("chains"))
    for (int n = 2; n <= 4; ++n) std::printf("chain-%d: %zu valid sequences\n", n, sim::enumerate_chains(n).size());
  return 0;
}

}  // namespace mcil
