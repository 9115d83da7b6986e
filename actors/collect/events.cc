#include "actors/collect/events.h"

#include <string>

#include "sim/env.h"
#include "sim/tasks.h"

namespace mcil::collect {

std::vector<proto::OracleEvent> find_events(const float* states, int64_t T, int lookback) {
  std::vector<proto::OracleEvent> out;
  if (lookback < 1) lookback = 1;
  int64_t last[sim::kNumTasks];
  for (auto& l : last) l = -(int64_t(1) << 40);
  for (int64_t t = 1; t < T; ++t) {
    const int64_t t0 = t > lookback ? t - lookback : 0;
    const float* s0 = states + t0 * sim::kStateDim;
    const float* st = states + t * sim::kStateDim;
    for (int k = 0; k < sim::kNumTasks; ++k) {
      if (t - last[k] < lookback) continue;
      const auto task = static_cast<sim::Task>(k);
      if (!sim::task_valid(task, s0) || !sim::task_success(task, s0, st)) continue;
      last[k] = t;
      proto::OracleEvent e;
      e.set_frame(static_cast<int32_t>(t));
      e.set_start_frame(static_cast<int32_t>(t0));
      e.set_task(std::string(sim::task_name(task)));
      out.push_back(std::move(e));
    }
  }
  return out;
}

void track_lights(const float* states, int64_t T, uint32_t lights0, uint32_t* out) {
  if (T <= 0) return;
  bool pressed[3];
  uint32_t lights = lights0 & 7u;
  // as Env::set_scene: a button already past the threshold at the start counts as held.
  for (int i = 0; i < 3; ++i) pressed[i] = states[sim::kRed + i] > sim::kButtonLightOn;
  out[0] = lights;
  for (int64_t t = 1; t < T; ++t) {
    const float* s = states + t * sim::kStateDim;
    for (int i = 0; i < 3; ++i) {
      const float p = s[sim::kRed + i];
      if (!pressed[i] && p > sim::kButtonLightOn) {
        pressed[i] = true;
        lights ^= 1u << i;
      } else if (pressed[i] && p < sim::kButtonLightOff) {
        pressed[i] = false;
      }
    }
    out[t] = lights;
  }
}

}  // namespace mcil::collect
