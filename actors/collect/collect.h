// `mcil collect`: the collection plan (which shards exist, with which seeds) and the actor
// loop that fills one shard. The plan depends only on the config, so a restarted collector
// knows which shards are missing and makes exactly those, bit for bit as the first run would.
#pragma once
#include <cstdint>
#include <string>
#include <vector>

#include "proto/config.pb.h"
#include "proto/shard.pb.h"

namespace mcil::sim {
class Env;
}

namespace mcil::collect {

// one shard of the plan.
struct ShardJob {
  std::string name;   // file name: play-a<actor>-<index>.shard or demo-<task>-<index>.shard
  int32_t index = 0;  // play: index among the actor's shards; demos: among the task's shards
  int32_t actor = 0;  // the actor process that makes it
  bool demos = false;
  int32_t task = -1;                       // demos: sim::Task id
  int32_t demo_begin = 0, demo_count = 0;  // demos: demo indices [begin, begin + count)
  int64_t frames = 0;                      // play: frames to record
};

inline constexpr int kDemosPerShard = 25;

// play: hours * 3600 * control_hz frames split evenly over the actors, each actor's share cut
// into shards of collect.shard_steps frames. demos: demos_per_task demos of each task, in shards
// of kDemosPerShard, dealt to the actors round robin. Ordered by name.
std::vector<ShardJob> plan_collection(const proto::CollectConfig& c, const proto::SimConfig& sim);

// what ShardHeader.collect / .sim are compared against on restart (out_dir dropped).
proto::CollectConfig plan_identity(const proto::CollectConfig& c);
// "" if a shard written under (header.collect, header.sim) belongs to this plan; otherwise what differs.
std::string plan_mismatch(const proto::ShardHeader& h, const proto::CollectConfig& c, const proto::SimConfig& sim);

// records one shard with `env` (built from `sim`, pixels enabled iff sim.pixels) and writes it
// to out_dir/job.name atomically. event_lookback: see events.h. returns frames written.
int64_t run_job(const ShardJob& job, const proto::CollectConfig& c, const proto::SimConfig& sim, int event_lookback,
                sim::Env& env, const std::string& out_dir);

}  // namespace mcil::collect
