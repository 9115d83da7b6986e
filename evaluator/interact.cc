// `mcil interact`: a person types instructions one after another while a trained policy acts in
// the playroom; oracle events are printed as they happen, frames saved every N steps, and every
// step recorded into an MP4 with the instruction and the events as SubRip subtitles beside it.
#include "evaluator/interact.h"

#include <poll.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <chrono>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <memory>
#include <sstream>
#include <string_view>

#include "actors/collect/png.h"
#include "actors/collect/subtitles.h"
#include "actors/collect/video.h"
#include "common/flags.h"
#include "common/log.h"
#include "evaluator/episode.h"
#include "evaluator/trained_model.h"
#include "lang/use/sentence_encoder.h"
#include "proto/config.h"

namespace mcil {

namespace eval {

// ---- EventTracker ----

EventTracker::EventTracker(int lookback) : lookback_(std::max(1, lookback)) { reset(); }

void EventTracker::reset() {
  t_ = 0;
  window_.clear();
  for (auto& l : last_) l = -(int64_t(1) << 40);
  fired_.clear();
}

const std::vector<sim::Task>& EventTracker::push(const float* s) {
  fired_.clear();
  if (static_cast<int>(window_.size()) == lookback_ + 1) {
    std::vector<float> reuse = std::move(window_.front());
    window_.pop_front();
    reuse.assign(s, s + sim::kStateDim);
    window_.push_back(std::move(reuse));
  } else {
    window_.emplace_back(s, s + sim::kStateDim);
  }
  const int64_t t = t_++;
  if (t == 0) return fired_;
  const float* s0 = window_.front().data();  // frame max(0, t - lookback)
  for (int k = 0; k < sim::kNumTasks; ++k) {
    if (t - last_[k] < lookback_) continue;
    const auto task = static_cast<sim::Task>(k);
    if (!sim::task_valid(task, s0) || !sim::task_success(task, s0, s)) continue;
    last_[k] = t;
    fired_.push_back(task);
  }
  return fired_;
}

// ---- LineReader ----

LineReader::LineReader(int fd, size_t max_bytes) : fd_(fd), max_(std::max<size_t>(1, max_bytes)) {}

bool LineReader::fill(int timeout_ms) {
  pollfd p{fd_, POLLIN, 0};
  int r;
  do r = ::poll(&p, 1, timeout_ms);
  while (r < 0 && errno == EINTR);
  if (r == 0) return false;
  char b[4096];
  ssize_t n;
  do n = ::read(fd_, b, sizeof b);
  while (n < 0 && errno == EINTR);
  if (n <= 0) {  // end of input (or an unreadable descriptor, treated the same)
    eof_ = true;
    return true;
  }
  for (ssize_t i = 0; i < n; ++i) {
    const char c = b[i];
    if (c == '\n') {
      done_.emplace_back(std::move(cur_), cut_);
      cur_.clear();
      cut_ = false;
    } else if (cur_.size() >= max_) {
      cut_ = true;  // the rest of this line is dropped
    } else {
      cur_ += c;
    }
  }
  return true;
}

LineReader::Got LineReader::next(std::string* line, int timeout_ms, bool* truncated) {
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::milliseconds(std::max(0, timeout_ms));
  while (true) {
    bool cut = false;
    if (!done_.empty()) {
      *line = std::move(done_.front().first);
      cut = done_.front().second;
      done_.pop_front();
    } else if (eof_ && (!cur_.empty() || cut_)) {
      *line = std::move(cur_);
      cut = cut_;
      cur_.clear();
      cut_ = false;
    } else if (eof_) {
      return Got::kEof;
    } else {
      int wait = -1;
      if (timeout_ms >= 0) {
        const auto left =
            std::chrono::duration_cast<std::chrono::milliseconds>(deadline - std::chrono::steady_clock::now());
        if (left.count() < 0) return Got::kTimeout;
        wait = static_cast<int>(left.count());
      }
      if (!fill(wait)) return Got::kTimeout;
      continue;
    }
    if (!line->empty() && line->back() == '\r') line->pop_back();
    if (truncated) *truncated = cut;
    return Got::kLine;
  }
}

std::string trim(const std::string& s) {
  const char* ws = " \t\r\n\v\f";
  const size_t a = s.find_first_not_of(ws);
  if (a == std::string::npos) return "";
  const size_t b = s.find_last_not_of(ws);
  return s.substr(a, b - a + 1);
}

}  // namespace eval

namespace {

std::string task_list() {
  std::string s;
  for (int t = 0; t < sim::kNumTasks; ++t)
    s += (t ? ", " : "") + std::string(sim::task_name(static_cast<sim::Task>(t)));
  return s;
}

// the instruction as shown back: printable ASCII kept, other bytes as they are (the terminal
// shows UTF-8), control bytes as '?'; long ones shortened.
std::string shown(const std::string& s) {
  std::string out;
  for (unsigned char c : s) out += (c < 32 || c == 127) ? '?' : static_cast<char>(c);
  if (out.size() > 70) out = out.substr(0, 67) + "...";
  return out;
}

// --video: every control step's frame, and (unless captions are off) the instruction while it
// is acted on, with its oracle events from the frame each fires, as subtitles (F.srt).
class Recording {
 public:
  Recording(const std::string& path, int size, int fps, bool captions)
      : video_(path, size, size, collect::VideoOptions{fps}), subs_(fps), captions_(captions) {}
  void instruction(const std::string& text) { caption_ = {"> " + text, ""}; }
  void event(std::string_view task) { caption_[1] += (caption_[1].empty() ? "done: " : ", ") + std::string(task); }
  void reset() { caption_ = {"", ""}; }  // a new scene: the old instruction is over
  void frame(const uint8_t* rgb) {
    video_.add(rgb);
    subs_.frame(caption_[0] + "\n" + caption_[1]);
  }
  void finish() { video_.finish(captions_ ? &subs_ : nullptr); }
  int64_t frames() const { return video_.frames(); }

 private:
  collect::VideoWriter video_;
  collect::Subtitles subs_;
  bool captions_;
  std::vector<std::string> caption_ = {"", ""};
};

}  // namespace

int cmd_interact(int argc, char** argv) {
  Flags f("interact",
          "Type instructions one after another while a trained policy acts in the playroom; prints the oracle task "
          "events as they happen and saves frames or an MP4 video. Reads stdin line by line (a terminal or a pipe). "
          "Commands: :reset [seed] (new scene), :quit.");
  f.add("checkpoint", "",
        "model checkpoint (eval::save_trained_model layout; `mcil eval --untrained PATH` writes one)");
  f.add("method", "auto",
        "lang, pretrained (free text), task_id, goal_state, posterior (the line is a task name); auto: what the model "
        "was trained for");
  f.add("steps", "240", "control steps per instruction (30 Hz: 240 = 8 s); on a terminal a new line interrupts");
  f.add("frames", "", "save PNG frames into this directory");
  f.add("frame-every", "10", "save one frame every N control steps");
  f.add("frame-size", "0", "frame and video side in pixels for state models (0: 200); pixel models use their own size");
  f.add("video", "",
        "write an MP4 of every control step (sim.control_hz frames/s), with the instruction and its oracle events as "
        "SubRip subtitles beside it (FILE with .srt for its extension; mpv and VLC show them); needs ffmpeg "
        "(deploy/install-deps.sh)");
  f.add_bool("no-captions", "--video without the .srt subtitles");
  f.add("seed", "1", "scene and policy sampling seed");
  f.add("max-bytes", "1000", "longer instructions are cut to this many bytes");
  f.add_bool("quiet", "no prompt and no per-instruction summary (events are still printed)");
  f.add("trace", "0",
        "print the scene state every N control steps (gripper, fingers, block, door, drawer, buttons; 0: off)");
  if (!f.parse(argc, argv)) return 0;
  if (f.str("checkpoint").empty())
    throw FlagError("--checkpoint is required (`mcil eval --untrained PATH` writes one)");
  const int64_t steps = f.i64("steps"), every = f.i64("frame-every"), max_bytes = f.i64("max-bytes");
  const int64_t trace = f.i64("trace");
  if (trace < 0) throw FlagError("interact: --trace must be >= 0");
  if (steps < 1) throw FlagError("--steps must be >= 1");
  if (every < 1) throw FlagError("--frame-every must be >= 1");
  if (max_bytes < 1) throw FlagError("--max-bytes must be >= 1");
  const uint64_t seed = static_cast<uint64_t>(f.i64("seed"));
  const bool quiet = f.on("quiet");

  eval::TrainedModel tm = eval::load_trained_model(f.str("checkpoint"));
  const eval::Method method =
      f.str("method") == "auto" ? eval::default_method(tm.model->dims()) : eval::method_from_name(f.str("method"));
  if (method == eval::Method::kScripted) throw FlagError("--method scripted has no policy; interact needs a model");
  const bool free_text = method == eval::Method::kLang || method == eval::Method::kPretrained;

  proto::SimConfig sc = tm.cfg.sim();
  const std::string frames = f.str("frames"), video = f.str("video");
  const bool pixels = !frames.empty() || !video.empty();
  if (!frames.empty()) {
    std::error_code ec;
    std::filesystem::create_directories(frames, ec);
    if (ec || !std::filesystem::is_directory(frames))
      throw FlagError("--frames: cannot create directory " + frames + (ec ? ": " + ec.message() : ""));
  }
  if (pixels) {
    if (!tm.model->dims().pixels) {
      const int64_t size = f.i64("frame-size") > 0 ? f.i64("frame-size") : 200;
      if (size < 16 || size > 1024) throw FlagError("--frame-size must be in 16..1024");
      sc.set_image_size(static_cast<int>(size));
    }
    sc.set_pixels(true);
  }
  auto scene = sim::Scene::load(sc);
  sim::Env env(scene, sc);
  if (pixels) env.enable_pixels();
  std::unique_ptr<Recording> rec;  // started before any step: a missing ffmpeg stops the command here
  if (!video.empty() && !f.on("no-captions") && collect::subtitles_path(video) == video)
    throw FlagError("--video " + video + " ends in .srt, the name of its subtitles: give it .mp4");
  if (!video.empty()) rec = std::make_unique<Recording>(video, env.image_size(), sc.control_hz(), !f.on("no-captions"));

  eval::EmbeddingTable emb;
  std::unique_ptr<CachedSentenceEncoder> enc;
  if (method == eval::Method::kPretrained) {
    enc = std::make_unique<CachedSentenceEncoder>(open_sentence_encoder(tm.cfg.lang().pretrained_dir()));
    if (enc->dim() != tm.model->dims().Dpre)
      throw std::runtime_error("sentence encoder dim " + std::to_string(enc->dim()) + " != model pretrained_dim " +
                               std::to_string(tm.model->dims().Dpre));
  }
  std::unique_ptr<eval::Agent> agent = eval::make_policy_agent(tm, method, scene, &emb);

  uint64_t scene_seed = seed;
  env.reset(scene_seed);
  agent->begin_episode(seed);
  eval::EventTracker events;
  float s[sim::kStateDim], a[sim::kActionDim];
  env.state(s);
  events.push(s);

  int64_t total_steps = 0, n_events = 0, n_frames = 0, n_instructions = 0, n_skipped = 0;
  auto save_frame = [&] {
    if (frames.empty()) return;
    char name[64];
    std::snprintf(name, sizeof name, "/frame_%06lld.png", static_cast<long long>(total_steps));
    collect::write_png(frames + name, env.pixels(), env.image_size(), env.image_size());
    ++n_frames;
  };
  save_frame();
  if (rec) rec->frame(env.pixels());

  const bool tty = ::isatty(STDIN_FILENO);
  std::printf("interact: %s (step %lld, method %s), %lld steps per instruction%s%s%s\n", tm.path.c_str(),
              static_cast<long long>(tm.step), eval::method_name(method), static_cast<long long>(steps),
              frames.empty() ? "" : (", frames every " + std::to_string(every) + " steps in " + frames).c_str(),
              video.empty() ? "" : (", video of every step into " + video).c_str(),
              free_text ? "" : "; type task names");
  if (!quiet && tty) std::printf("type an instruction and Enter (a new line interrupts the current one); :quit ends\n");
  std::fflush(stdout);

  eval::LineReader reader(STDIN_FILENO, static_cast<size_t>(max_bytes));
  std::string line, pending;
  bool have_pending = false, truncated = false;
  while (true) {
    if (!have_pending) {
      if (!quiet) {
        std::printf("> ");
        std::fflush(stdout);
      }
      const auto got = reader.next(&line, -1, &truncated);
      if (got == eval::LineReader::Got::kEof) {
        if (!quiet) std::printf("\n");
        break;
      }
    } else {
      line = std::move(pending);
      have_pending = false;
    }
    if (!tty && !quiet) std::printf("%s\n", shown(eval::trim(line)).c_str());  // echo piped input next to its prompt
    if (truncated) std::printf("(instruction cut to %lld bytes)\n", static_cast<long long>(max_bytes));
    const std::string text = eval::trim(line);
    if (text.empty()) {
      std::printf("(empty line skipped: type an instruction, :reset or :quit)\n");
      ++n_skipped;
      continue;
    }
    if (text == ":quit" || text == ":q" || text == ":exit") break;
    if (text.rfind(":reset", 0) == 0) {
      std::istringstream in(text.substr(6));
      uint64_t v;
      if (in >> v)
        scene_seed = v;
      else
        ++scene_seed;
      env.reset(scene_seed);
      agent->begin_episode(scene_seed);
      events.reset();
      if (rec) rec->reset();
      env.state(s);
      events.push(s);
      std::printf("scene reset (seed %llu)\n", static_cast<unsigned long long>(scene_seed));
      continue;
    }
    if (text[0] == ':') {
      std::printf("(unknown command '%s': :reset [seed], :quit)\n", shown(text).c_str());
      ++n_skipped;
      continue;
    }

    sim::Task task = sim::Task::kOpenSliding;  // ignored by language methods
    if (!free_text) {
      auto t = sim::task_from_name(text);
      if (!t) {
        std::printf("(method %s takes a task name: %s)\n", eval::method_name(method), task_list().c_str());
        ++n_skipped;
        continue;
      }
      task = *t;
    }
    try {
      if (method == eval::Method::kPretrained && !emb.count(text)) {
        std::vector<float> v(static_cast<size_t>(enc->dim()));
        enc->encode(text, v.data());
        emb.emplace(text, std::move(v));
      }
      env.state(s);
      agent->begin_stage(task, text, s);
    } catch (const std::exception& e) {
      std::printf("(cannot use this instruction: %s)\n", e.what());
      ++n_skipped;
      continue;
    }
    ++n_instructions;
    if (rec) rec->instruction(shown(text));
    std::vector<std::string> happened;
    int64_t t = 0;
    for (; t < steps; ++t) {
      env.state(s);
      agent->act(env, s, a);
      env.step(a);
      env.state(s);
      ++total_steps;
      for (sim::Task k : events.push(s)) {
        ++n_events;
        happened.emplace_back(sim::task_name(k));
        if (rec) rec->event(sim::task_name(k));
        std::printf("  step %lld: %s\n", static_cast<long long>(t + 1), std::string(sim::task_name(k)).c_str());
        std::fflush(stdout);
      }
      if (total_steps % every == 0) save_frame();
      if (rec) rec->frame(env.pixels());
      if (trace > 0 && (t + 1) % trace == 0)
        std::printf(
            "  step %4lld  gripper %+.3f %+.3f %+.3f  rpy %+.2f %+.2f %+.2f  fingers %.3f %.3f  block %+.3f %+.3f "
            "%+.3f  "
            "door %.3f drawer %.3f buttons %.3f %.3f %.3f\n",
            static_cast<long long>(t + 1), s[0], s[1], s[2], s[3], s[4], s[5], s[6], s[7], s[8], s[9], s[10], s[14],
            s[15], s[16], s[17], s[18]);
      // on a terminal the next typed line takes over at once
      if (tty && reader.next(&pending, 0, &truncated) == eval::LineReader::Got::kLine) {
        have_pending = true;
        ++t;
        break;
      }
    }
    if (!quiet) {
      std::string list;
      for (const auto& h : happened) list += (list.empty() ? "" : ", ") + h;
      std::printf("  %s after %lld steps; events: %s\n", have_pending ? "interrupted" : "done",
                  static_cast<long long>(t), list.empty() ? "none" : list.c_str());
    }
    std::fflush(stdout);
  }
  std::printf("interact: %lld instruction(s), %lld skipped, %lld steps, %lld event(s)",
              static_cast<long long>(n_instructions), static_cast<long long>(n_skipped),
              static_cast<long long>(total_steps), static_cast<long long>(n_events));
  if (!frames.empty()) std::printf(", %lld frame(s) in %s", static_cast<long long>(n_frames), frames.c_str());
  std::printf("\n");
  if (rec) {
    rec->finish();
    std::printf("interact: video of %lld frame(s) at %d frames/s in %s", static_cast<long long>(rec->frames()),
                sc.control_hz(), video.c_str());
    if (!f.on("no-captions")) std::printf(", its captions in %s", collect::subtitles_path(video).c_str());
    std::printf("\n");
  }
  return 0;
}

}  // namespace mcil
