// Playroom speed (BENCHMARKS.md "Playroom"): one control step = sim.substeps physics steps.
//   BM_RawMjStep    substeps x mj_step on the playroom model, nothing else (the floor)
//   BM_EnvStep      Env::step (clip, substeps, lights) + Env::state (19 floats)
//   BM_EnvPixels/N  Env::step + Env::state + Env::pixels at NxN (OSMesa, shadows off)
//   BM_RenderOnly/N Env::pixels alone on a still scene
//   BM_EnvOverhead  raw and Env stepping alternated in chunks of 50 steps on identical scenes,
//                   thread CPU time of each summed: overhead_pct = env/raw - 1 (paired, so
//                   load from other processes on this shared machine hits both alike)
// the arm moves on a slow circle so contacts and the solver do real work. rates are per CPU
// second of the benchmark thread (the machine is shared; llvmpipe renders in-thread, see env.cc).
#include <benchmark/benchmark.h>
#include <time.h>

#include <cmath>

#include "sim/env.h"
#include "sim/tasks.h"

namespace {

using namespace mcil::sim;

void moving_action(int64_t t, float* a) {
  const auto& n = neutral_pose();
  std::copy(n.begin(), n.end(), a);
  a[0] = 0.15f * std::sin(0.05f * t);
  a[1] = -0.05f + 0.1f * std::cos(0.05f * t);
  a[2] = 0.05f + 0.05f * std::sin(0.03f * t);
}

void BM_RawMjStep(benchmark::State& st) {
  mcil::proto::SimConfig cfg;
  auto scene = Scene::load(cfg);
  const mjModel* m = scene->model();
  mjData* d = mj_makeData(m);
  Env env(scene, cfg);  // only to get the same start state into d
  std::copy(env.data()->qpos, env.data()->qpos + m->nq, d->qpos);
  mj_forward(m, d);
  float a[kActionDim];
  int64_t t = 0;
  for (auto _ : st) {
    moving_action(t++, a);
    for (int i = 0; i < kActionDim; ++i) d->ctrl[i] = a[i];
    for (int k = 0; k < cfg.substeps(); ++k) mj_step(m, d);
    benchmark::DoNotOptimize(d->qpos[0]);
  }
  st.counters["steps/s"] = benchmark::Counter(static_cast<double>(st.iterations()), benchmark::Counter::kIsRate);
  mj_deleteData(d);
}

void BM_EnvStep(benchmark::State& st) {
  mcil::proto::SimConfig cfg;
  Env env(Scene::load(cfg), cfg);
  float a[kActionDim], s[kStateDim];
  int64_t t = 0;
  for (auto _ : st) {
    moving_action(t++, a);
    env.step(a);
    env.state(s);
    benchmark::DoNotOptimize(s[0]);
  }
  st.counters["steps/s"] = benchmark::Counter(static_cast<double>(st.iterations()), benchmark::Counter::kIsRate);
}

void BM_EnvPixels(benchmark::State& st) {
  mcil::proto::SimConfig cfg;
  cfg.set_pixels(true);
  cfg.set_image_size(static_cast<int>(st.range(0)));
  Env env(Scene::load(cfg), cfg);
  float a[kActionDim], s[kStateDim];
  int64_t t = 0;
  for (auto _ : st) {
    moving_action(t++, a);
    env.step(a);
    env.state(s);
    benchmark::DoNotOptimize(env.pixels()[0]);
  }
  st.counters["frames/s"] = benchmark::Counter(static_cast<double>(st.iterations()), benchmark::Counter::kIsRate);
}

void BM_RenderOnly(benchmark::State& st) {
  mcil::proto::SimConfig cfg;
  cfg.set_pixels(true);
  cfg.set_image_size(static_cast<int>(st.range(0)));
  Env env(Scene::load(cfg), cfg);
  for (auto _ : st) benchmark::DoNotOptimize(env.pixels()[0]);
  st.counters["frames/s"] = benchmark::Counter(static_cast<double>(st.iterations()), benchmark::Counter::kIsRate);
}

double thread_cpu_s() {
  timespec ts;
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ts);
  return ts.tv_sec + 1e-9 * ts.tv_nsec;
}

void BM_EnvOverhead(benchmark::State& st) {
  mcil::proto::SimConfig cfg;
  auto scene = Scene::load(cfg);
  const mjModel* m = scene->model();
  Env env(scene, cfg);
  mjData* d = mj_makeData(m);
  std::copy(env.data()->qpos, env.data()->qpos + m->nq, d->qpos);
  std::copy(env.data()->ctrl, env.data()->ctrl + m->nu, d->ctrl);
  mj_forward(m, d);
  float a[kActionDim], s[kStateDim];
  double raw = 0, wrapped = 0;
  int64_t t_raw = 0, t_env = 0;
  for (auto _ : st) {
    double t0 = thread_cpu_s();
    for (int k = 0; k < 50; ++k) {
      moving_action(t_raw++, a);
      for (int i = 0; i < kActionDim; ++i) d->ctrl[i] = a[i];
      for (int j = 0; j < cfg.substeps(); ++j) mj_step(m, d);
    }
    double t1 = thread_cpu_s();
    for (int k = 0; k < 50; ++k) {
      moving_action(t_env++, a);
      env.step(a);
      env.state(s);
    }
    double t2 = thread_cpu_s();
    raw += t1 - t0;
    wrapped += t2 - t1;
    benchmark::DoNotOptimize(s[0]);
  }
  st.counters["raw_steps/s"] = static_cast<double>(t_raw) / raw;
  st.counters["env_steps/s"] = static_cast<double>(t_env) / wrapped;
  st.counters["overhead_pct"] = 100.0 * (wrapped / raw - 1.0);
  mj_deleteData(d);
}

BENCHMARK(BM_RawMjStep)->MinTime(2.0);
BENCHMARK(BM_EnvStep)->MinTime(2.0);
BENCHMARK(BM_EnvPixels)->Arg(64)->Arg(200)->MinTime(2.0);
BENCHMARK(BM_RenderOnly)->Arg(64)->Arg(200)->MinTime(2.0);
BENCHMARK(BM_EnvOverhead)->MinTime(4.0);

}  // namespace

BENCHMARK_MAIN();
