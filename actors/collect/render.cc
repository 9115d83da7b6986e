// `mcil render SHARD`: an episode (or a span of it) from the fixed camera, by posing the scene at
// each recorded state: PNG frames (--out DIR) and/or an MP4 video (--video FILE, through ffmpeg)
// with the frame number, the play agent's behaviour and the oracle events as SubRip subtitles
// beside it (FILE.srt).
#include <cstdio>
#include <filesystem>
#include <memory>
#include <string>
#include <vector>

#include "actors/collect/events.h"
#include "actors/collect/png.h"
#include "actors/collect/subtitles.h"
#include "actors/collect/video.h"
#include "common/flags.h"
#include "replay/shard.h"
#include "sim/env.h"

namespace mcil {

namespace {

// the caption at episode frame t: the frame and what the play agent was doing (a demo: its
// task), then the oracle events of the last `window` frames (a line of its own).
std::string caption_at(const proto::Episode& e, int64_t t, int64_t window) {
  std::string doing = e.mode() == "demo" ? "demo " + e.task() : "";
  for (const auto& b : e.behaviours())
    if (b.frame() <= t) doing = b.name();
  std::string done;
  for (const auto& ev : e.events())
    if (ev.frame() <= t && ev.frame() > t - window) done += (done.empty() ? "done: " : ", ") + ev.task();
  return "frame " + std::to_string(t) + (doing.empty() ? "" : "  " + doing) + (done.empty() ? "" : "\n" + done);
}

}  // namespace

int cmd_render(int argc, char** argv) {
  Flags f("render",
          "Render an episode of a shard (or frames [--from, --to) of it) to PNG frames and/or an MP4 video "
          "(ffmpeg, deploy/install-deps.sh).");
  f.add("episode", "0", "episode index inside the shard");
  f.add("from", "0", "first frame (episode-relative)");
  f.add("to", "-1", "one past the last frame (-1: the episode's end)");
  f.add("every", "1", "render every n-th frame");
  f.add("out", "", "write PNG frames into this directory");
  f.add("video", "",
        "write an MP4 of the frames (sim.control_hz / --every frames/s) to this file, with its captions (frame, "
        "behaviour, oracle events) as SubRip subtitles beside it: FILE with .srt for its extension");
  f.add_bool("no-captions", "--video without the .srt subtitles");
  f.add("image-size", "0", "image side in pixels (0: the shard's, or 200 for state-only shards)");
  f.add_bool("stored", "write the shard's stored pixels instead of re-rendering");
  if (!f.parse(argc, argv)) return 0;
  if (f.positional().size() != 1) throw FlagError("render: give exactly one shard file");
  const std::string out = f.str("out"), video = f.str("video");
  if (out.empty() && video.empty()) throw FlagError("render: give --out DIR (PNG frames) and/or --video FILE.mp4");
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

  const bool stored = f.on("stored");
  if (stored && !shard->has_pixels()) throw FlagError("render: --stored, but the shard has no pixels");
  int size = static_cast<int>(f.i64("image-size"));
  if (size == 0) size = shard->has_pixels() ? shard->image_size() : 200;
  if (stored) size = shard->image_size();
  if (size < 16 || size > 1024) throw FlagError("render: --image-size must be in 16..1024");

  const int hz = shard->header().sim().control_hz() > 0 ? shard->header().sim().control_hz() : 30;
  if (every > 1000000) throw FlagError("render: --every must be at most 1000000");
  // every n-th frame of a hz recording: hz / n frames a second, exactly (30 / 4 = 7.5: ffmpeg's -r 15/2)
  const int rate_den = static_cast<int>(every);
  const bool captions = !video.empty() && !f.on("no-captions");
  if (captions && collect::subtitles_path(video) == video)
    throw FlagError("render: --video " + video + " ends in .srt, the name of its subtitles: give it .mp4");
  std::unique_ptr<collect::VideoWriter> vid;  // first, so that a missing ffmpeg stops before any work
  std::unique_ptr<collect::Subtitles> subs;
  if (!video.empty()) {
    collect::VideoOptions opt;
    opt.fps = hz;
    opt.fps_den = rate_den;
    vid = std::make_unique<collect::VideoWriter>(video, size, size, opt);
    if (captions) subs = std::make_unique<collect::Subtitles>(hz, rate_den);
  }
  if (!out.empty()) std::filesystem::create_directories(out);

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
    if (!out.empty()) {
      std::snprintf(name, sizeof name, "/frame_%05d.png", written);
      collect::write_png(out + name, px, size, size);
    }
    if (vid) vid->add(px);
    if (subs) subs->frame(caption_at(e, t, hz));
    ++written;
  }
  std::printf("rendered %d frame(s) of %dx%d (episode %lld, frames %lld..%lld every %lld)\n", written, size, size,
              static_cast<long long>(ep), static_cast<long long>(from), static_cast<long long>(to - 1),
              static_cast<long long>(every));
  if (!out.empty()) std::printf("wrote %d PNG frame(s) to %s\n", written, out.c_str());
  if (vid) {
    vid->finish(subs.get());
    std::printf("wrote %s: %lld frame(s) of %dx%d at %g frames/s\n", video.c_str(),
                static_cast<long long>(vid->frames()), size, size, vid->fps());
    if (subs)
      std::printf("wrote %s: %lld caption(s)\n", collect::subtitles_path(video).c_str(),
                  static_cast<long long>(subs->cues()));
  }
  return 0;
}

}  // namespace mcil
