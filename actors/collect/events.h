// facts read back from a recorded state stream: oracle task events and the button lights.
#pragma once
#include <cstdint>
#include <vector>

#include "proto/shard.pb.h"

namespace mcil::collect {

// the default lookback of oracle events in recorded frames, for callers without a config. the
// collector uses the longest relabeled window, train.window_max x model.control_stride frames.
inline constexpr int kEventLookback = 32;

// oracle events of a stream of T states (states: [T][19]). An event of task k at frame t means
// sim::task_valid(k, s[t0]) and sim::task_success(k, s[t0], s[t]) with t0 = max(0, t - lookback):
// the task was done within the last `lookback` frames. A task fires again only once `lookback`
// frames have passed since its previous event, so one physical success is counted once.
// Sorted by frame, then task id.
std::vector<proto::OracleEvent> find_events(const float* states, int64_t T, int lookback = kEventLookback);

// the light bits (bit 0 red, 1 blue, 2 green) at every frame of a stream, replaying the
// environment's toggle rule (sim::kButtonLightOn/Off hysteresis) from `lights0` at frame 0.
// out: [T].
void track_lights(const float* states, int64_t T, uint32_t lights0, uint32_t* out);

}  // namespace mcil::collect
