// `import mcil`: the playroom, trained policies, play shards, annotations and results files from
// Python (python/README.md). A thin layer over the C++ parts: every function here calls the same
// code the `mcil` binary runs, and C++ exceptions arrive as Python exceptions carrying their
// message (the project's file errors as the mcil.*Error classes below, all RuntimeErrors;
// std::invalid_argument as ValueError). The GIL is released while the simulator steps, the
// policy acts, a frame renders and a shard is verified; one Env or Policy may be shared between
// Python threads (a mutex inside serializes its calls).
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include <algorithm>
#include <cstdint>
#include <cstring>
#include <limits>
#include <memory>
#include <mutex>
#include <optional>
#include <stdexcept>
#include <string>
#include <vector>

#include "actors/skills.h"
#include "evaluator/episode.h"
#include "evaluator/interact.h"
#include "evaluator/results.h"
#include "evaluator/trained_model.h"
#include "lang/use/sentence_encoder.h"
#include "model/model.h"
#include "model/policy.h"
#include "nn/threads.h"
#include "proto/config.h"
#include "replay/annotations.h"
#include "replay/shard.h"
#include "sim/env.h"
#include "sim/scene_facts.h"
#include "sim/tasks.h"

namespace py = pybind11;

namespace mcil::python {
namespace {

// numpy inputs: any array-like converts (lists, float64 arrays), C order.
using Floats = py::array_t<float, py::array::c_style | py::array::forcecast>;
using Bytes = py::array_t<uint8_t, py::array::c_style | py::array::forcecast>;

std::string shape_text(const py::array& a) {
  std::string s = "(";
  for (py::ssize_t i = 0; i < a.ndim(); ++i) s += (i ? ", " : "") + std::to_string(a.shape(i));
  if (a.ndim() == 1) s += ",";
  return s + ")";
}

// copies a 1-d array of exactly n floats; std::invalid_argument (ValueError) otherwise.
void copy_floats(const Floats& a, float* out, int n, const std::string& what) {
  if (a.ndim() != 1 || a.shape(0) != n)
    throw std::invalid_argument(what + " must have shape (" + std::to_string(n) + ",), got " + shape_text(a));
  std::memcpy(out, a.data(), sizeof(float) * static_cast<size_t>(n));
}

py::array_t<float> float_array(const float* p, py::ssize_t n) {
  py::array_t<float> a(n);
  if (n > 0) std::memcpy(a.mutable_data(), p, sizeof(float) * static_cast<size_t>(n));
  return a;
}

std::string all_task_names() {
  std::string s;
  for (int k = 0; k < sim::kNumTasks; ++k)
    s += (k ? ", " : "") + std::string(sim::task_name(static_cast<sim::Task>(k)));
  return s;
}

sim::Task task_named(const std::string& name) {
  if (auto t = sim::task_from_name(name)) return *t;
  throw std::invalid_argument("unknown task '" + name + "' (" + all_task_names() + ")");
}

py::list task_list(const std::vector<sim::Task>& tasks) {
  py::list out;
  for (sim::Task t : tasks) out.append(py::str(std::string(sim::task_name(t))));
  return out;
}

py::list str_list(const std::vector<std::string>& v) {
  py::list out;
  for (const auto& s : v) out.append(py::str(s));
  return out;
}

py::list bool_list(const std::vector<bool>& v) {
  py::list out;
  for (bool b : v) out.append(py::bool_(b));
  return out;
}

py::list int_list(const std::vector<int>& v) {
  py::list out;
  for (int i : v) out.append(py::int_(i));
  return out;
}

// {"shape": (n,), "low": float32[n], "high": float32[n], "dtype": "float32"}
py::dict space(const float* lo, const float* hi, int n) {
  py::dict d;
  d["shape"] = py::make_tuple(n);
  d["low"] = float_array(lo, n);
  d["high"] = float_array(hi, n);
  d["dtype"] = "float32";
  return d;
}

// the 19-float state's range (sim/env.h): gripper joints as the actuators' range (MuJoCo's
// limits are soft: a state may pass them by a little), door, drawer and buttons as their joint
// ranges, the block unbounded.
py::dict observation_space() {
  const float inf = std::numeric_limits<float>::infinity();
  float lo[sim::kStateDim], hi[sim::kStateDim];
  for (int i = 0; i < sim::kStateDim; ++i) lo[i] = -inf, hi[i] = inf;
  for (int i = 0; i < sim::kProprioDim; ++i) lo[i] = sim::kActionLo[i], hi[i] = sim::kActionHi[i];
  lo[sim::kDoor] = 0.f, hi[sim::kDoor] = sim::kDoorTravel;
  lo[sim::kDrawer] = 0.f, hi[sim::kDrawer] = sim::kDrawerTravel;
  for (int i = sim::kRed; i <= sim::kGreen; ++i) lo[i] = 0.f, hi[i] = sim::kButtonTravel;
  return space(lo, hi, sim::kStateDim);
}

py::dict action_space() { return space(sim::action_bounds().lo, sim::action_bounds().hi, sim::kActionDim); }

// ---- Env: the playroom with a Gymnasium-style signature ----

class PyEnv {
 public:
  PyEnv(const std::string& config, uint64_t seed, std::optional<std::string> task, std::optional<int64_t> max_steps,
        const std::vector<std::string>& overrides, int event_lookback)
      : cfg_(load_config(config, overrides)), next_seed_(seed) {
    if (event_lookback < 1) throw std::invalid_argument("Env: event_lookback must be >= 1");
    events_ = eval::EventTracker(event_lookback);
    sc_ = cfg_.sim();
    sc_.set_pixels(false);  // frames come from render(), at the size asked for
    scene_ = sim::Scene::load(sc_);
    env_ = std::make_unique<sim::Env>(scene_, sc_);
    if (task) task_ = task_named(*task);
    max_steps_ = max_steps ? *max_steps : (task_ ? cfg_.eval().stage_timeout_steps() : 0);
    if (max_steps_ < 0) throw std::invalid_argument("Env: max_steps must be >= 0 (0: no limit)");
    start_scene(next_seed_);  // ready to step; reset() without a seed draws this same scene
  }

  py::tuple reset(std::optional<uint64_t> seed) {
    std::lock_guard<std::mutex> lock(mu_);
    if (seed) next_seed_ = *seed;
    const uint64_t used = next_seed_++;
    start_scene(used);
    py::dict info = make_info({}, env_->lights(), env_->steps(), sim::scene_lost(start_));
    info["seed"] = used;
    info["task"] = task();
    return py::make_tuple(float_array(start_, sim::kStateDim), info);
  }

  py::tuple step(const Floats& action) {
    float a[sim::kActionDim], s[sim::kStateDim];
    copy_floats(action, a, sim::kActionDim, "step: action");
    std::vector<sim::Task> fired;
    bool lost = false, success = false, success_now = false;
    uint32_t lights = 0;
    int64_t steps = 0;
    {
      py::gil_scoped_release release;
      std::lock_guard<std::mutex> lock(mu_);
      env_->step(a);
      env_->state(s);
      fired = events_.push(s);
      lost = sim::scene_lost(s);
      if (task_ && !success_ && sim::task_success(*task_, start_, s)) success_ = success_now = true;
      success = success_;
      lights = env_->lights();
      steps = env_->steps();
    }
    const bool terminated = lost || success;
    const bool truncated = !terminated && max_steps_ > 0 && steps >= max_steps_;
    py::dict info = make_info(fired, lights, steps, lost);
    if (task_) info["success"] = success;
    return py::make_tuple(float_array(s, sim::kStateDim), success_now ? 1.0 : 0.0, terminated, truncated, info);
  }

  py::array_t<uint8_t> render(int size) {
    const int max = scene_->model()->vis.global.offwidth;
    if (size < 1 || size > max)
      throw std::invalid_argument("render: size must be in 1.." + std::to_string(max) + ", got " +
                                  std::to_string(size));
    py::array_t<uint8_t> out(std::vector<py::ssize_t>{size, size, 3});
    uint8_t* dst = out.mutable_data();
    {
      py::gil_scoped_release release;
      std::lock_guard<std::mutex> lock(mu_);
      // a second Env of the same scene renders the current state (as `mcil render` does).
      if (!render_env_ || render_env_->image_size() != size) {
        proto::SimConfig rc = sc_;
        rc.set_image_size(size);
        rc.set_pixels(true);
        render_env_ = std::make_unique<sim::Env>(scene_, rc);
      }
      float s[sim::kStateDim];
      env_->state(s);
      render_env_->pose(s);
      render_env_->set_lights(env_->lights());
      std::memcpy(dst, render_env_->pixels(), static_cast<size_t>(size) * size * 3);
    }
    return out;
  }

  py::array_t<float> state() {
    std::lock_guard<std::mutex> lock(mu_);
    float s[sim::kStateDim];
    env_->state(s);
    return float_array(s, sim::kStateDim);
  }

  py::object task() const {
    if (!task_) return py::none();
    return py::str(std::string(sim::task_name(*task_)));
  }
  int64_t max_steps() const { return max_steps_; }
  int64_t steps() const {
    std::lock_guard<std::mutex> lock(mu_);
    return env_->steps();
  }
  uint32_t lights() const {
    std::lock_guard<std::mutex> lock(mu_);
    return env_->lights();
  }
  std::string config_text() const { return config_to_text(cfg_); }

 private:
  // a new scene from `seed`: any playable scene, or (with a task) a start where the task is valid,
  // drawn as the evaluator's Multi-18 episodes draw theirs (evaluator/episode.cc run_episode).
  void start_scene(uint64_t seed) {
    if (task_) {
      sim::Rng rng(seed);
      sim::sample_valid_start(*task_, rng, start_);
      env_->reset_to(start_);
    } else {
      env_->reset(seed);
    }
    env_->state(start_);
    events_.reset();
    events_.push(start_);
    success_ = false;
  }

  static py::dict make_info(const std::vector<sim::Task>& fired, uint32_t lights, int64_t steps, bool lost) {
    py::dict info;
    info["events"] = task_list(fired);
    info["lights"] = lights;
    info["steps"] = steps;
    info["scene_lost"] = lost;
    return info;
  }

  proto::Config cfg_;
  proto::SimConfig sc_;
  std::shared_ptr<const sim::Scene> scene_;
  std::unique_ptr<sim::Env> env_, render_env_;
  eval::EventTracker events_;
  std::optional<sim::Task> task_;
  int64_t max_steps_ = 0;
  uint64_t next_seed_ = 0;
  float start_[sim::kStateDim] = {};
  bool success_ = false;
  mutable std::mutex mu_;  // one call at a time (step and render run without the GIL)
};

// ---- ScriptedSkill: the oracle's scripted skill of one task (actors/skills.h) ----

class PySkill {
 public:
  PySkill(const std::string& task, uint64_t seed, float speed)
      : skill_(actors::make_skill(task_named(task), seed, speed)) {}

  py::array_t<float> act(const Floats& obs) {
    float s[sim::kStateDim], a[sim::kActionDim];
    copy_floats(obs, s, sim::kStateDim, "ScriptedSkill.act: obs");
    if (!skill_->act(s, a)) finished_ = true;  // a finished skill writes a hold
    return float_array(a, sim::kActionDim);
  }
  bool finished() const { return finished_; }

 private:
  std::unique_ptr<actors::Skill> skill_;
  bool finished_ = false;
};

// ---- Policy: a trained model acting (model/policy.h), built as the evaluator builds it ----

class PyPolicy {
 public:
  PyPolicy(eval::TrainedModel tm, uint64_t seed) : tm_(std::move(tm)) {
    // the eval options stored with the model, as the evaluator acts
    policy_ = std::make_unique<model::Policy>(
        *tm_.model, model::action_quantizer(tm_.cfg.model(), sim::action_bounds().lo, sim::action_bounds().hi),
        eval::policy_options(tm_.cfg, seed));
  }

  static std::unique_ptr<PyPolicy> load(const std::string& checkpoint, uint64_t seed) {
    return std::make_unique<PyPolicy>(eval::load_trained_model(checkpoint), seed);
  }

  py::array_t<float> act(const Floats& obs, std::optional<std::string> instruction, std::optional<Floats> goal_state,
                         std::optional<std::string> task, std::optional<Bytes> image) {
    const int given = int(instruction.has_value()) + int(goal_state.has_value()) + int(task.has_value());
    if (given > 1) throw std::invalid_argument("act: give one goal: instruction, goal_state or task");
    const model::ModelDims& d = tm_.model->dims();
    float s[sim::kStateDim], g[sim::kStateDim], a[sim::kActionDim];
    copy_floats(obs, s, sim::kStateDim, "act: obs");
    if (goal_state) copy_floats(*goal_state, g, sim::kStateDim, "act: goal_state");
    std::vector<uint8_t> rgb;
    if (d.pixels) {
      if (!image)
        throw std::invalid_argument("act: " + tm_.path + " is a pixel model: pass image= (env.render(size=" +
                                    std::to_string(d.image_size) + "))");
      const py::ssize_t S = d.image_size;
      if (image->ndim() != 3 || image->shape(0) != S || image->shape(1) != S || image->shape(2) != 3)
        throw std::invalid_argument("act: image must have shape (" + std::to_string(S) + ", " + std::to_string(S) +
                                    ", 3), got " + shape_text(*image));
      rgb.assign(image->data(), image->data() + S * S * 3);
    }
    std::optional<sim::Task> task_id;
    if (task) task_id = task_named(*task);

    {
      py::gil_scoped_release release;
      std::lock_guard<std::mutex> lock(mu_);
      if (instruction) set_instruction(*instruction);
      if (goal_state) set_goal_state(g);
      if (task_id) set_task(*task_id);
      if (!policy_->has_goal())
        throw std::invalid_argument("act: no goal yet: give instruction=, goal_state= or task=");
      if (d.pixels)
        policy_->act(nullptr, rgb.data(), s, a);  // proprio = state[0, 8)
      else
        policy_->act(s, nullptr, nullptr, a);
    }
    return float_array(a, sim::kActionDim);
  }

  void reset(std::optional<uint64_t> seed) {
    std::lock_guard<std::mutex> lock(mu_);
    if (seed)
      policy_->reset(*seed);
    else
      policy_->reset();
  }

  const std::string& path() const { return tm_.path; }
  int64_t step() const { return tm_.step; }
  std::string method() const { return eval::method_name(eval::default_method(tm_.model->dims())); }
  bool pixels() const { return tm_.model->dims().pixels; }
  int image_size() const { return tm_.model->dims().image_size; }
  std::vector<std::string> goal_kinds() const {
    std::vector<std::string> out;
    for (int k = 0; k < model::kNumGoalKinds; ++k)
      if (tm_.model->dims().has_goal[k]) out.emplace_back(model::goal_kind_name(static_cast<model::GoalKind>(k)));
    return out;
  }
  std::string config_text() const { return config_to_text(tm_.cfg); }

 private:
  enum class Goal { kNone, kInstruction, kState, kTask };

  // a new goal only when it differs from the current one: each set_goal_* forces a replan.
  void set_instruction(const std::string& text) {
    if (goal_ == Goal::kInstruction && goal_text_ == text) return;
    const model::ModelDims& d = tm_.model->dims();
    if (d.has_goal[static_cast<int>(model::GoalKind::kLangScratch)]) {
      if (!tm_.tokenizer) throw std::invalid_argument("act: " + tm_.path + " carries no tokenizer");
      eval::instruction_tokens(*tm_.tokenizer, d.vocab, text, &tokens_);
      policy_->set_goal_tokens(tokens_.data(), static_cast<int>(tokens_.size()));
    } else if (d.has_goal[static_cast<int>(model::GoalKind::kLangPretrained)]) {
      if (!encoder_) {  // as `mcil interact` opens it (lang.pretrained_dir, relative to the working directory)
        auto enc = std::make_unique<CachedSentenceEncoder>(open_sentence_encoder(tm_.cfg.lang().pretrained_dir()));
        if (enc->dim() != d.Dpre)
          throw std::runtime_error("sentence encoder dim " + std::to_string(enc->dim()) + " != model pretrained_dim " +
                                   std::to_string(d.Dpre));
        encoder_ = std::move(enc);
      }
      std::vector<float> v(static_cast<size_t>(encoder_->dim()));
      encoder_->encode(text, v.data());
      policy_->set_goal_embedding(v.data());
    } else {
      throw std::invalid_argument("act: " + tm_.path + " has no language goal encoder (give goal_state= or task=)");
    }
    goal_ = Goal::kInstruction;
    goal_text_ = text;
  }

  void set_goal_state(const float* g) {
    if (goal_ == Goal::kState && std::equal(g, g + sim::kStateDim, goal_state_)) return;
    if (tm_.model->dims().pixels)
      throw std::invalid_argument("act: " + tm_.path + " is a pixel model: it takes goal images (not done yet)");
    policy_->set_goal_state(g);
    std::copy(g, g + sim::kStateDim, goal_state_);
    goal_ = Goal::kState;
  }

  void set_task(sim::Task t) {
    if (goal_ == Goal::kTask && goal_task_ == t) return;
    if (!tm_.model->dims().has_goal[static_cast<int>(model::GoalKind::kTaskId)])
      throw std::invalid_argument("act: " + tm_.path + " has no task id goal encoder");
    policy_->set_goal_task(static_cast<int>(t));
    goal_ = Goal::kTask;
    goal_task_ = t;
  }

  eval::TrainedModel tm_;  // owns the model the policy reads (declared first: destroyed last)
  std::unique_ptr<model::Policy> policy_;
  std::unique_ptr<CachedSentenceEncoder> encoder_;  // pretrained-language models, opened at first use
  std::vector<int32_t> tokens_;
  Goal goal_ = Goal::kNone;
  std::string goal_text_;
  float goal_state_[sim::kStateDim] = {};
  sim::Task goal_task_ = sim::Task::kOpenSliding;
  std::mutex mu_;  // one call at a time (act runs without the GIL)
};

// ---- files ----

replay::Verify verify_named(const std::string& v) {
  if (v == "header") return replay::Verify::kHeader;
  if (v == "state_action") return replay::Verify::kStateAction;
  if (v == "full") return replay::Verify::kFull;
  throw std::invalid_argument("read_shard: verify must be header, state_action or full, got '" + v + "'");
}

py::array readonly(py::array a) {
  a.attr("setflags")(py::arg("write") = false);
  return a;
}

py::dict episode_dict(const proto::Episode& e) {
  py::dict d;
  d["frame_begin"] = e.frame_begin();
  d["frames"] = e.frames();
  d["seed"] = e.seed();
  d["actor"] = e.actor();
  d["mode"] = e.mode();
  d["task"] = e.task();
  d["demo_index"] = e.demo_index();
  d["success"] = e.success();
  d["attempts"] = e.attempts();
  d["lights"] = e.lights();
  d["final_state"] = float_array(e.final_state().data(), e.final_state_size());
  py::list events, behaviours;
  for (const auto& ev : e.events()) {
    py::dict x;
    x["frame"] = ev.frame();
    x["start_frame"] = ev.start_frame();
    x["task"] = ev.task();
    events.append(x);
  }
  for (const auto& b : e.behaviours()) {
    py::dict x;
    x["frame"] = b.frame();
    x["name"] = b.name();
    behaviours.append(x);
  }
  d["events"] = events;
  d["behaviours"] = behaviours;
  return d;
}

// states, actions (and pixels) are read-only views of the memory-mapped file: no copy, the file
// stays mapped while any of them is alive.
py::dict read_shard(const std::string& path, const std::string& verify) {
  const replay::Verify v = verify_named(verify);
  std::unique_ptr<replay::Shard> opened;
  {
    py::gil_scoped_release release;  // verification reads the arrays
    opened = replay::Shard::open(path, v);
  }
  const replay::Shard* shard = opened.get();
  py::capsule owner(opened.release(), [](void* p) { delete static_cast<replay::Shard*>(p); });
  const py::ssize_t T = shard->frames();
  py::dict out;
  out["path"] = shard->path();
  out["states"] =
      readonly(py::array_t<float>(std::vector<py::ssize_t>{T, replay::kShardStateDim}, shard->states(0), owner));
  out["actions"] =
      readonly(py::array_t<float>(std::vector<py::ssize_t>{T, replay::kShardActionDim}, shard->actions(0), owner));
  if (shard->has_pixels()) {
    const py::ssize_t S = shard->image_size();
    out["pixels"] = readonly(py::array_t<uint8_t>(std::vector<py::ssize_t>{T, S, S, 3}, shard->pixels(0), owner));
  }
  py::list episodes;
  for (int i = 0; i < shard->num_episodes(); ++i) episodes.append(episode_dict(shard->episode(i)));
  out["episodes"] = episodes;
  const proto::ShardHeader& h = shard->header();
  py::dict header;
  header["version"] = h.version();
  header["producer"] = h.producer();
  header["frames"] = h.frames();
  header["state_dim"] = h.state_dim();
  header["action_dim"] = h.action_dim();
  header["image_size"] = h.image_size();
  header["shard_index"] = h.shard_index();
  header["event_lookback"] = h.event_lookback();
  header["sim"] = h.sim().ShortDebugString();
  header["collect"] = h.collect().ShortDebugString();
  out["header"] = header;
  return out;
}

// the file's fields, and its annotations as columns (pandas.DataFrame(a["annotations"])).
py::dict read_annotations(const std::string& path) {
  const proto::AnnotationSet set = replay::read_annotations(path);
  py::dict out;
  out["version"] = set.version();
  out["play_dir"] = set.play_dir();
  out["annotator"] = set.annotator();
  out["seed"] = set.seed();
  out["window_min"] = set.window_min();
  out["window_max"] = set.window_max();
  out["total_windows"] = set.total_windows();
  py::list shards;
  for (const auto& s : set.shards()) {
    py::dict x;
    x["name"] = s.name();
    x["states_crc32"] = s.states_crc32();
    x["frames"] = s.frames();
    shards.append(x);
  }
  out["shards"] = shards;
  const py::ssize_t N = set.annotations_size();
  py::array_t<int32_t> shard(N), episode(N), start(N), length(N);
  int32_t *ps = shard.mutable_data(), *pe = episode.mutable_data(), *pb = start.mutable_data(),
          *pl = length.mutable_data();
  py::list instruction, label;
  for (py::ssize_t i = 0; i < N; ++i) {
    const proto::Annotation& a = set.annotations(static_cast<int>(i));
    ps[i] = a.shard();
    pe[i] = a.episode();
    pb[i] = a.start();
    pl[i] = a.length();
    instruction.append(py::str(a.instruction()));
    label.append(py::str(a.label()));
  }
  py::dict cols;
  cols["shard"] = shard;
  cols["episode"] = episode;
  cols["start"] = start;
  cols["length"] = length;
  cols["instruction"] = instruction;
  cols["label"] = label;
  out["annotations"] = cols;
  return out;
}

// one dict per line of a results file (evaluator/results.h), ready for pandas.DataFrame.
py::list eval_results(const std::string& path) {
  const std::vector<eval::EpisodeRecord> recs = eval::read_results(path);
  py::list out;
  for (const auto& r : recs) {
    py::dict d;
    d["episode"] = r.episode;
    d["evaluator"] = r.evaluator;
    d["method"] = r.method;
    d["param_step"] = r.param_step;
    d["param_version"] = r.param_version;
    d["kind"] = r.kind == eval::EpisodeKind::kMulti ? "multi" : "chain";
    d["tasks"] = str_list(r.tasks);
    d["instructions"] = str_list(r.instructions);
    d["success"] = bool_list(r.success);
    d["valid"] = bool_list(r.valid);
    d["steps"] = int_list(r.steps);
    py::list other;
    for (const auto& stage : r.other_done) other.append(str_list(stage));
    d["other_done"] = other;
    d["seed"] = r.seed;
    d["lost"] = r.lost;
    d["chain_protocol"] =
        r.kind == eval::EpisodeKind::kChain ? py::object(py::str(r.chain_protocol)) : py::object(py::none());
    d["instruction_set"] = r.instruction_set;
    d["eval_seed"] = r.eval_seed;
    d["starts"] = r.starts;  // "neutral" or "after_task" (evaluator/README.md "Start states")
    out.append(d);
  }
  return out;
}

void define_module(py::module_& m) {
  m.doc() = "mcil: the playroom, trained policies, play shards, annotations and results files (python/README.md)";

  // the project's file and config errors; all are RuntimeErrors carrying the C++ message.
  py::register_exception<ConfigError>(m, "ConfigError", PyExc_RuntimeError);
  py::register_exception<eval::ModelFileError>(m, "ModelFileError", PyExc_RuntimeError);
  py::register_exception<replay::ShardError>(m, "ShardError", PyExc_RuntimeError);
  py::register_exception<replay::AnnotationError>(m, "AnnotationError", PyExc_RuntimeError);

  m.attr("STATE_DIM") = sim::kStateDim;
  m.attr("ACTION_DIM") = sim::kActionDim;
  py::list tasks;
  for (int k = 0; k < sim::kNumTasks; ++k)
    tasks.append(py::str(std::string(sim::task_name(static_cast<sim::Task>(k)))));
  m.attr("TASKS") = tasks;

  py::class_<PyEnv>(m, "Env",
                    "The playroom (sim::Env) with a Gymnasium-style signature; obs is the 19-float state. With task=, "
                    "reset() draws a start where the task is valid and reward is 1.0 at the step it is done.")
      .def(py::init<const std::string&, uint64_t, std::optional<std::string>, std::optional<int64_t>,
                    const std::vector<std::string>&, int>(),
           py::arg("config") = "cpu", py::arg("seed") = 0, py::arg("task") = py::none(),
           py::arg("max_steps") = py::none(), py::arg("overrides") = std::vector<std::string>{},
           py::arg("event_lookback") = 32)
      .def("reset", &PyEnv::reset, py::arg("seed") = py::none(),
           "A new scene: -> (obs, info). seed=None takes the next seed (the constructor's seed first).")
      .def("step", &PyEnv::step, py::arg("action"),
           "One control step with an 8-float action (clipped to action_space): "
           "-> (obs, reward, terminated, truncated, info); info['events']: the tasks whose oracle event fired.")
      .def("render", &PyEnv::render, py::arg("size") = 200, "The fixed camera's view: uint8 [size, size, 3].")
      .def("state", &PyEnv::state, "The current 19-float state.")
      .def_property_readonly("action_space", [](const PyEnv&) { return action_space(); })
      .def_property_readonly("observation_space", [](const PyEnv&) { return observation_space(); })
      .def_property_readonly("task", &PyEnv::task)
      .def_property_readonly("max_steps", &PyEnv::max_steps)
      .def_property_readonly("steps", &PyEnv::steps)
      .def_property_readonly("lights", &PyEnv::lights)
      .def_property_readonly("config", &PyEnv::config_text);

  py::class_<PySkill>(m, "ScriptedSkill",
                      "The scripted skill of a task (actors/skills.h), as collect and the oracle use it.")
      .def(py::init<const std::string&, uint64_t, float>(), py::arg("task"), py::arg("seed") = 0,
           py::arg("speed") = 1.0f)
      .def("act", &PySkill::act, py::arg("obs"), "The next 8-float action for this state.")
      .def_property_readonly("finished", &PySkill::finished);

  py::class_<PyPolicy>(m, "Policy",
                       "A trained model acting (model::Policy) with the eval settings stored in its checkpoint.")
      .def_static("load", &PyPolicy::load, py::arg("checkpoint"), py::arg("seed") = 1,
                  "Reads a checkpoint (eval::load_trained_model; `mcil eval --untrained PATH` writes one).")
      .def("act", &PyPolicy::act, py::arg("obs"), py::kw_only(), py::arg("instruction") = py::none(),
           py::arg("goal_state") = py::none(), py::arg("task") = py::none(), py::arg("image") = py::none(),
           "One control step -> 8-float action. The goal (one of instruction, goal_state, task) is kept until "
           "another is given; pixel models also need image=.")
      .def("reset", &PyPolicy::reset, py::arg("seed") = py::none(),
           "A new episode: zero the policy state (the goal is kept); with seed=, the plan and action noise "
           "restart from it, so the episode does not depend on the ones before.")
      .def_property_readonly("path", &PyPolicy::path)
      .def_property_readonly("step", &PyPolicy::step)
      .def_property_readonly("method", &PyPolicy::method)
      .def_property_readonly("pixels", &PyPolicy::pixels)
      .def_property_readonly("image_size", &PyPolicy::image_size)
      .def_property_readonly("goal_kinds", &PyPolicy::goal_kinds)
      .def_property_readonly("config", &PyPolicy::config_text);

  m.def("read_shard", &read_shard, py::arg("path"), py::arg("verify") = "state_action",
        "A shard as a dict: states [T,19], actions [T,8] (and pixels [T,S,S,3]) as read-only zero-copy views of the "
        "memory-mapped file, episodes, header.");
  m.def("read_annotations", &read_annotations, py::arg("path"),
        "An annotation file as a dict; 'annotations' holds the columns shard, episode, start, length, instruction, "
        "label.");
  m.def("eval_results", &eval_results, py::arg("path"),
        "A results file (JSON lines) as a list of dicts, one per episode.");
  m.def("set_threads", &nn::set_threads, py::arg("n"), "Threads for the model's kernels (n <= 0: the default).");
}

}  // namespace
}  // namespace mcil::python

PYBIND11_MODULE(mcil, m) { mcil::python::define_module(m); }
