// `mcil inspect SHARD|DIR...`: what a shard holds, whether it is whole, and what the task
// oracles see in it.
#include <cstdio>
#include <filesystem>
#include <map>
#include <set>

#include "actors/collect/events.h"
#include "common/flags.h"
#include "replay/shard.h"
#include "sim/tasks.h"

namespace mcil {

namespace {

// returns false if the file is bad (reported on stdout).
bool inspect_one(const std::string& path, int lookback, bool verbose, bool check_pixels) {
  std::unique_ptr<replay::Shard> s;
  try {
    s = replay::Shard::open(path, replay::Verify::kHeader);
  } catch (const replay::ShardError& e) {
    std::printf("%s\n  BAD: %s\n", path.c_str(), e.what());
    return false;
  }
  std::string sums = "header ok";
  bool ok = true;
  try {
    s->verify_state_action();
    sums += ", states+actions ok";
  } catch (const replay::ShardError& e) {
    sums += std::string(", states/actions BAD (") + e.what() + ")";
    ok = false;
  }
  if (s->has_pixels()) {
    if (check_pixels) {
      try {
        s->verify_pixels();
        sums += ", pixels ok";
      } catch (const replay::ShardError& e) {
        sums += std::string(", pixels BAD (") + e.what() + ")";
        ok = false;
      }
    } else {
      sums += ", pixels not checked (--no-pixel-check)";
    }
  }
  const auto& h = s->header();
  const int hz = h.sim().control_hz() > 0 ? h.sim().control_hz() : 30;
  std::map<std::string, int> modes;
  std::set<std::string> tasks;
  for (const auto& e : h.episodes()) {
    ++modes[e.mode()];
    if (!e.task().empty()) tasks.insert(e.task());
  }
  std::string mode_text;
  for (auto& [m, n] : modes)
    mode_text += (mode_text.empty() ? "" : ", ") + (m.empty() ? "?" : m) + " x" + std::to_string(n);
  std::printf("%s\n", path.c_str());
  std::printf("  format v%u by '%s', shard #%d; %lld frames = %.1f s at %d Hz; %d episode(s): %s\n", h.version(),
              h.producer().c_str(), h.shard_index(), static_cast<long long>(h.frames()), double(h.frames()) / hz, hz,
              h.episodes_size(), mode_text.c_str());
  if (!tasks.empty()) {
    std::string t;
    for (auto& x : tasks) t += (t.empty() ? "" : " ") + x;
    std::printf("  demonstrated tasks: %s\n", t.c_str());
  }
  std::printf("  pixels: %s; collect seed %llu\n",
              s->has_pixels()
                  ? (std::to_string(s->image_size()) + "x" + std::to_string(s->image_size()) + " RGB").c_str()
                  : "none",
              static_cast<unsigned long long>(h.collect().seed()));
  std::printf("  checksums: %s\n", sums.c_str());
  if (!ok) return false;

  // oracle events, recomputed from the states (independent of what the collector stored), within
  // the collector's own lookback unless one was asked for (older shards stored none: 32 frames).
  if (lookback <= 0) lookback = h.event_lookback() > 0 ? h.event_lookback() : collect::kEventLookback;
  std::map<std::string, int> counts;
  int64_t total = 0, stored = 0, agree = 0;
  for (int i = 0; i < s->num_episodes(); ++i) {
    const auto& e = s->episode(i);
    const auto ev = collect::find_events(s->states(e.frame_begin()), e.frames(), lookback);
    total += int64_t(ev.size());
    stored += e.events_size();
    std::set<std::pair<int, std::string>> mine;
    for (const auto& x : ev) {
      ++counts[x.task()];
      mine.insert({x.frame(), x.task()});
    }
    for (const auto& x : e.events()) agree += mine.count({x.frame(), x.task()});
    if (verbose) {
      std::printf("  episode %d: frames [%lld, %lld), %d frames, seed %llu, actor %d, %s%s%s, %zu events\n", i,
                  static_cast<long long>(e.frame_begin()), static_cast<long long>(e.frame_begin() + e.frames()),
                  e.frames(), static_cast<unsigned long long>(e.seed()), e.actor(), e.mode().c_str(),
                  e.task().empty() ? "" : " ", e.task().c_str(), ev.size());
      for (const auto& x : ev)
        std::printf("    frame %d: %s (since frame %d)\n", x.frame(), x.task().c_str(), x.start_frame());
    }
  }
  std::printf("  oracle events (task done within %d frames): %lld", lookback, static_cast<long long>(total));
  if (h.event_lookback() == lookback && stored > 0)
    std::printf("; %lld of %lld stored by the collector agree", static_cast<long long>(agree),
                static_cast<long long>(stored));
  std::printf("\n");
  if (!counts.empty()) {
    std::string line;
    for (int k = 0; k < sim::kNumTasks; ++k) {
      const std::string n(sim::task_name(static_cast<sim::Task>(k)));
      if (counts.count(n)) line += "    " + n + " " + std::to_string(counts[n]) + "\n";
    }
    std::printf("%s", line.c_str());
  }
  std::printf("  tasks seen: %zu of %d\n", counts.size(), sim::kNumTasks);
  return true;
}

}  // namespace

int cmd_inspect(int argc, char** argv) {
  Flags f("inspect",
          "Print what episode shards hold (frames, duration, mode, oracle task events, checksums). "
          "Arguments: shard files or directories of shards. Exit status 1 if any file is bad.");
  f.add("lookback", "",
        "oracle events: a task done within this many frames (default: the lookback the collector stored)");
  f.add_bool("episodes", "list every episode and its events");
  f.add_bool("no-pixel-check", "skip the pixel checksum (it reads the whole file)");
  if (!f.parse(argc, argv)) return 0;
  if (f.positional().empty()) throw FlagError("inspect: give one or more shard files or directories");
  const int64_t lookback = f.given("lookback") ? f.i64("lookback") : 0;  // 0: each shard's own
  if (f.given("lookback") && (lookback < 1 || lookback > 100000))
    throw FlagError("inspect: --lookback must be in 1..100000");
  std::vector<std::string> paths;
  namespace fs = std::filesystem;
  for (const auto& p : f.positional()) {
    std::error_code ec;
    if (fs::is_directory(p, ec)) {
      std::vector<std::string> in;
      for (const auto& ent : fs::directory_iterator(p, ec))
        if (replay::is_shard_name(ent.path().filename().string())) in.push_back(ent.path().string());
      std::sort(in.begin(), in.end());
      if (in.empty()) std::printf("%s: no *.shard files\n", p.c_str());
      paths.insert(paths.end(), in.begin(), in.end());
    } else {
      paths.push_back(p);
    }
  }
  int bad = 0;
  for (const auto& p : paths)
    bad += !inspect_one(p, static_cast<int>(lookback), f.on("episodes"), !f.on("no-pixel-check"));
  std::printf("%zu file(s), %d bad\n", paths.size(), bad);
  // nothing to inspect is a failure too: a script checking a data directory should notice.
  return bad || paths.empty() ? 1 : 0;
}

}  // namespace mcil
