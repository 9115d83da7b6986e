// `mcil render SHARD`: an episode (or a span of it) as PNG frames from the fixed camera, by
// posing the scene at each recorded state; a video too when ffmpeg is on PATH.
#include <unistd.h>

#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <vector>

#include "actors/collect/events.h"
#include "actors/collect/png.h"
#include "common/flags.h"
#include "common/log.h"
#include "replay/shard.h"
#include "sim/env.h"

namespace mcil {

namespace {
bool on_path(const char* exe) {
  const char* path = std::getenv("PATH");
  if (!path) return false;
  std::string p(path);
  size_t s = 0;
  while (s <= p.size()) {
    size_t c = p.find(':', s);
    if (c == std::string::npos) c = p.size();
    const std::filesystem::path cand = std::filesystem::path(p.substr(s, c - s)) / exe;
    if (::access(cand.c_str(), X_OK) == 0) return true;
    s = c + 1;
  }
  return false;
}
}  // namespace

int cmd_render(int argc, char** argv) {
  Flags f("render",
          "Render an episode of a shard (or frames [--from, --to) of it) to PNG frames, and to a video "
          "if ffmpeg is on PATH.");
  f.add("episode", "0", "episode index inside the shard");
  f.add("from", "0", "first frame (episode-relative)");
  f.add("to", "-1", "one past the last frame (-1: the episode's end)");
  f.add("every", "1", "render every n-th frame");
  f.add("out", "", "output directory (required)");
  f.add("image-size", "0", "image side in pixels (0: the shard's, or 200 for state-only shards)");
  f.add_bool("stored", "write the shard's stored pixels instead of re-rendering");
  if (!f.parse(argc, argv)) return 0;
  if (f.positional().size() != 1) throw FlagError("render: give exactly one shard file");
  if (f.str("out").empty()) throw FlagError("render: --out DIR is required");
  const std::string out = f.str("out");
  auto shard = replay::Shard::open(f.positional()[0], replay::Verify::kStateAction);
  const int64_t ep = f.i64("episode");
  if (ep < 0 || ep >= shard->num_episodes())
    throw FlagError("render: --episode " + std::to_string(ep) + " not in 0.." +
                    std::to_string(shard->num_episodes() - 1));
  const auto& e = shard->episode(static_cast<int>(ep));
  const int64_t from = f.i64("from"), to = f.i64("to") < 0 ? e.frames() : f.i64("to"), every = f.i64("every");
  if (from < 0 || to > e.frames() || from >= to)
    throw FlagError("render: frames [" + std::to_string(from) + ", " + std::to_string(to) +
                    ") not inside the episode's " + std::to_string(e.frames()) + " frames");
  if (every < 1) throw FlagError("render: --every must be >= 1");
  std::filesystem::create_directories(out);

  const bool stored = f.on("stored");
  if (stored && !shard->has_pixels()) throw FlagError("render: --stored, but the shard has no pixels");
  int size = static_cast<int>(f.i64("image-size"));
  if (size == 0) size = shard->has_pixels() ? shard->image_size() : 200;
  if (stored) size = shard->image_size();
  if (size < 16 || size > 1024) throw FlagError("render: --image-size must be in 16..1024");

  std::unique_ptr<sim::Env> env;
  std::vector<uint32_t> lights(static_cast<size_t>(e.frames()));
  if (!stored) {
    proto::SimConfig sc = shard->header().sim();
    sc.set_pixels(true);
    sc.set_image_size(size);
    env = std::make_unique<sim::Env>(sim::Scene::load(sc), sc);
    // the lights are not part of the state: replay their toggles from the episode's start.
    collect::track_lights(shard->states(e.frame_begin()), e.frames(), e.lights(), lights.data());
  }
  int written = 0;
  char name[64];
  for (int64_t t = from; t < to; t += every) {
    const int64_t fr = e.frame_begin() + t;
    const uint8_t* px;
    if (stored) {
      px = shard->pixels(fr);
    } else {
      env->pose(shard->states(fr));
      env->set_lights(lights[size_t(t)]);
      px = env->pixels();
    }
    std::snprintf(name, sizeof name, "/frame_%05d.png", written);
    collect::write_png(out + name, px, size, size);
    ++written;
  }
  std::printf("wrote %d frame(s) of %dx%d to %s (episode %lld, frames %lld..%lld every %lld)\n", written, size, size,
              out.c_str(), static_cast<long long>(ep), static_cast<long long>(from), static_cast<long long>(to - 1),
              static_cast<long long>(every));
  if (on_path("ffmpeg") && out.find('\'') != std::string::npos) {
    MCIL_LOG(warn) << "no video: the output path contains a quote";
  } else if (on_path("ffmpeg")) {
    const int hz = shard->header().sim().control_hz() > 0 ? shard->header().sim().control_hz() : 30;
    const std::string cmd = "ffmpeg -loglevel error -y -framerate " + std::to_string(std::max<int64_t>(1, hz / every)) +
                            " -i '" + out + "/frame_%05d.png' -pix_fmt yuv420p -vf 'pad=ceil(iw/2)*2:ceil(ih/2)*2' '" +
                            out + "/episode.mp4'";
    if (std::system(cmd.c_str()) == 0)
      std::printf("wrote %s/episode.mp4\n", out.c_str());
    else
      MCIL_LOG(warn) << "ffmpeg failed: " << cmd;
  } else {
    std::printf("ffmpeg not on PATH: no video\n");
  }
  return 0;
}

}  // namespace mcil
