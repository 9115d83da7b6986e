#include "evaluator/episode.h"

#include <algorithm>
#include <sstream>
#include <stdexcept>

#include "actors/skills.h"
#include "common/atomic_file.h"
#include "lang/people.h"
#include "lang/phrases.h"
#include "model/policy.h"

namespace mcil::eval {

using sim::Task;

const char* method_name(Method m) {
  switch (m) {
    case Method::kLang:
      return "lang";
    case Method::kPretrained:
      return "pretrained";
    case Method::kGoalState:
      return "goal_state";
    case Method::kPosterior:
      return "posterior";
    case Method::kTaskId:
      return "task_id";
    case Method::kScripted:
      return "scripted";
  }
  return "?";
}

Method method_from_name(const std::string& s) {
  for (Method m :
       {Method::kLang, Method::kPretrained, Method::kGoalState, Method::kPosterior, Method::kTaskId, Method::kScripted})
    if (s == method_name(m)) return m;
  throw std::invalid_argument("unknown method '" + s +
                              "' (lang, pretrained, goal_state, posterior, task_id, scripted)");
}

Method default_method(const model::ModelDims& d) {
  if (d.has_goal[static_cast<int>(model::GoalKind::kLangScratch)]) return Method::kLang;
  if (d.has_goal[static_cast<int>(model::GoalKind::kLangPretrained)]) return Method::kPretrained;
  return Method::kGoalState;
}

Instructions load_instructions(const std::string& src) {
  Instructions ins;
  ins.source = src;
  if (auto set = lang::phrase_set_from_name(src)) {
    const auto& pb = lang::Phrasebook::get();
    for (int t = 0; t < sim::kNumTasks; ++t) ins.per_task[t] = pb.set(*set, static_cast<Task>(t));
    return ins;
  }
  if (src == "people") {
    for (int t = 0; t < sim::kNumTasks; ++t) ins.per_task[t] = lang::people_instructions(static_cast<Task>(t));
    return ins;
  }
  std::string text;
  try {
    text = read_file(src);
  } catch (const std::exception& e) {
    throw std::runtime_error("instructions '" + src +
                             "': neither a phrase set (train, test, ood_syn, people) nor a readable file: " + e.what());
  }
  std::istringstream in(text);
  std::string line;
  for (int no = 1; std::getline(in, line); ++no) {
    if (!line.empty() && line.back() == '\r') line.pop_back();
    if (line.empty() || line[0] == '#') continue;
    const size_t tab = line.find('\t');
    if (tab == std::string::npos || tab + 1 >= line.size())
      throw std::runtime_error(src + ":" + std::to_string(no) + ": expected 'task<TAB>instruction'");
    auto t = sim::task_from_name(line.substr(0, tab));
    if (!t) throw std::runtime_error(src + ":" + std::to_string(no) + ": unknown task '" + line.substr(0, tab) + "'");
    ins.per_task[static_cast<int>(*t)].push_back(line.substr(tab + 1));
  }
  return ins;
}

namespace {
const std::string& pick_instruction(const Instructions& ins, Task t, sim::Rng& rng) {
  const auto& v = ins.per_task[static_cast<int>(t)];
  if (v.empty())
    throw std::runtime_error("instructions '" + ins.source + "' have none for task " + std::string(sim::task_name(t)));
  return v[rng() % v.size()];
}
}  // namespace

const char* start_scheme_name(StartScheme s) { return s == StartScheme::kNeutral ? "neutral" : "after_task"; }

StartScheme start_scheme_from_name(const std::string& s) {
  for (StartScheme x : {StartScheme::kNeutral, StartScheme::kAfterTask})
    if (s == start_scheme_name(x)) return x;
  throw std::invalid_argument("unknown start scheme '" + s + "' (neutral, after_task)");
}

const char* chain_protocol_name(ChainProtocol p) { return p == ChainProtocol::kPaper ? "paper" : "continue"; }

ChainProtocol chain_protocol_from_name(const std::string& s) {
  for (ChainProtocol p : {ChainProtocol::kPaper, ChainProtocol::kContinue})
    if (s == chain_protocol_name(p)) return p;
  throw std::invalid_argument("unknown chain protocol '" + s + "' (paper, continue)");
}

std::vector<EpisodeSpec> make_work_list(const BenchmarkOptions& opt, const Instructions& ins) {
  std::vector<EpisodeSpec> out;
  sim::Rng rng(opt.seed);
  auto instruction = [&](Task t) -> const std::string& { return pick_instruction(ins, t, rng); };
  std::vector<Task> tasks = opt.tasks;
  if (tasks.empty())
    for (int t = 0; t < sim::kNumTasks; ++t) tasks.push_back(static_cast<Task>(t));
  for (Task t : tasks)
    for (int k = 0; k < opt.episodes_per_task; ++k) {
      EpisodeSpec e;
      e.index = static_cast<int>(out.size());
      e.kind = EpisodeKind::kMulti;
      e.tasks = {t};
      e.instructions = {instruction(t)};
      e.seed = rng();
      e.instruction_set = ins.source;
      e.eval_seed = opt.seed;
      out.push_back(std::move(e));
    }
  for (int n : opt.chains) {
    if (n < 2 || n > 4) throw std::invalid_argument("chain length must be 2, 3 or 4, got " + std::to_string(n));
    std::vector<std::vector<Task>> all = sim::enumerate_chains(n);
    if (opt.chain_samples > 0 && opt.chain_samples < static_cast<int>(all.size())) {
      std::shuffle(all.begin(), all.end(), rng);  // seeded: the same sample every run
      all.resize(opt.chain_samples);
    }
    for (auto& chain : all) {
      EpisodeSpec e;
      e.index = static_cast<int>(out.size());
      e.kind = EpisodeKind::kChain;
      for (Task t : chain) e.instructions.push_back(instruction(t));
      e.tasks = std::move(chain);
      e.seed = rng();
      e.instruction_set = ins.source;
      e.eval_seed = opt.seed;
      out.push_back(std::move(e));
    }
  }
  return out;
}

std::vector<std::vector<Task>> stratified_chains(int n, int at_least, uint64_t seed) {
  if (n < 2 || n > 4) throw std::invalid_argument("chain length must be 2, 3 or 4, got " + std::to_string(n));
  std::vector<std::vector<Task>> all = sim::enumerate_chains(n);
  if (static_cast<int>(all.size()) <= at_least) return all;
  std::vector<std::vector<Task>> by_first[sim::kNumTasks];
  for (auto& c : all) by_first[static_cast<int>(c[0])].push_back(std::move(c));
  sim::Rng rng(seed);
  for (auto& v : by_first) std::shuffle(v.begin(), v.end(), rng);  // seeded: the same sample every run
  const size_t quota = static_cast<size_t>((at_least + sim::kNumTasks - 1) / sim::kNumTasks);
  size_t take[sim::kNumTasks], total = 0;
  for (int t = 0; t < sim::kNumTasks; ++t) total += take[t] = std::min(quota, by_first[t].size());
  for (bool more = true; more && total < static_cast<size_t>(at_least);) {  // top up from the tasks that have spare
    more = false;
    for (int t = 0; t < sim::kNumTasks && total < static_cast<size_t>(at_least); ++t)
      if (take[t] < by_first[t].size()) ++take[t], ++total, more = true;
  }
  std::vector<std::vector<Task>> out;
  for (int t = 0; t < sim::kNumTasks; ++t) out.insert(out.end(), by_first[t].begin(), by_first[t].begin() + take[t]);
  return out;
}

std::vector<EpisodeSpec> make_chain_work(const std::vector<std::vector<Task>>& sequences, const Instructions& ins,
                                         uint64_t seed) {
  std::vector<EpisodeSpec> out;
  sim::Rng rng(seed);
  for (const auto& chain : sequences) {
    EpisodeSpec e;
    e.index = static_cast<int>(out.size());
    e.kind = EpisodeKind::kChain;
    e.tasks = chain;
    for (Task t : chain) e.instructions.push_back(pick_instruction(ins, t, rng));
    e.seed = rng();
    e.instruction_set = ins.source;
    e.eval_seed = seed;
    out.push_back(std::move(e));
  }
  return out;
}

model::PolicyOptions policy_options(const proto::Config& cfg, uint64_t seed) {
  const proto::EvalConfig& e = cfg.eval();
  return {.replan_every = std::max(1, e.replan_every()),
          .sample_plan = e.sample_plan(),
          .plan_temperature = e.plan_temperature(),
          .sample_action = e.sample_actions(),
          .reset_on_replan = e.reset_on_replan(),
          .control_stride = std::max(1, cfg.model().control_stride()),
          .seed = seed};
}

void instruction_tokens(const lang::Tokenizer& tok, int vocab, const std::string& text, std::vector<int32_t>* ids) {
  tok.encode_into(text, ids);
  for (auto& id : *ids)
    if (id >= vocab) id = id % vocab;
  if (ids->empty()) ids->push_back(lang::Tokenizer::kFirstByteId + ' ');
}

namespace {

class ScriptedAgent : public Agent {
 public:
  explicit ScriptedAgent(float speed) : speed_(speed) {}
  void begin_episode(uint64_t seed) override { rng_.seed(seed); }
  void begin_stage(Task task, const std::string&, const float*) override {
    skill_ = actors::make_skill(task, rng_(), speed_);
  }
  void act(sim::Env&, const float* s, float* a) override {
    if (skill_ && skill_->act(s, a)) return;
    skill_.reset();  // finished: hold the gripper where it is, fingers as they are
    std::copy(s, s + sim::kActionDim, a);
  }

 private:
  float speed_;
  sim::Rng rng_;
  std::unique_ptr<actors::Skill> skill_;
};

class PolicyAgent : public Agent {
 public:
  PolicyAgent(const TrainedModel& tm, Method method, std::shared_ptr<const sim::Scene> scene, const EmbeddingTable* emb)
      : tm_(tm),
        method_(method),
        emb_(emb),
        quantizer_(model::action_quantizer(tm.cfg.model(), sim::action_bounds().lo, sim::action_bounds().hi)),
        policy_(*tm.model, quantizer_, policy_options(tm.cfg)) {
    const auto& d = tm.model->dims();
    auto need = [&](model::GoalKind k, const char* what) {
      if (!d.has_goal[static_cast<int>(k)])
        throw std::invalid_argument(std::string("method ") + method_name(method) + " needs a model with a " + what +
                                    " goal encoder; " + tm.path + " has none");
    };
    if (method == Method::kLang) {
      need(model::GoalKind::kLangScratch, "scratch language");
      if (!tm.tokenizer) throw std::invalid_argument("method lang: " + tm.path + " carries no tokenizer");
    } else if (method == Method::kPretrained) {
      need(model::GoalKind::kLangPretrained, "pretrained language");
      if (!emb_) throw std::invalid_argument("method pretrained: no sentence embeddings given");
    } else if (method == Method::kTaskId) {
      need(model::GoalKind::kTaskId, "task id");
    } else if (method == Method::kGoalState || method == Method::kPosterior) {
      if (d.pixels)
        throw std::invalid_argument(std::string("method ") + method_name(method) +
                                    ": pixel models take goal images (not done yet)");
      proto::SimConfig sc = tm.cfg.sim();
      sc.set_pixels(false);
      demo_env_ = std::make_unique<sim::Env>(scene, sc);
    } else {
      throw std::invalid_argument("make_policy_agent: method scripted has no policy");
    }
    tokens_.reserve(64);
  }

  void begin_episode(uint64_t seed) override {
    rng_.seed(seed);
    policy_.reset(rng_());
  }

  void begin_stage(Task task, const std::string& text, const float* start) override {
    switch (method_) {
      case Method::kLang: {
        instruction_tokens(*tm_.tokenizer, tm_.model->dims().vocab, text, &tokens_);
        policy_.set_goal_tokens(tokens_.data(), static_cast<int>(tokens_.size()));
        break;
      }
      case Method::kPretrained: {
        auto it = emb_->find(text);
        if (it == emb_->end()) throw std::logic_error("no embedding for instruction '" + text + "'");
        policy_.set_goal_embedding(it->second.data());
        break;
      }
      case Method::kTaskId:
        policy_.set_goal_task(static_cast<int>(task));
        break;
      case Method::kGoalState:
      case Method::kPosterior: {
        run_demonstration(*demo_env_, task, rng_(), tm_.cfg.collect().play_speed(), start,
                          method_ == Method::kPosterior ? &quantizer_ : nullptr,
                          std::max(1, tm_.cfg.model().control_stride()), tm_.cfg.train().window_max(), &demo_);
        if (demo_.steps() == 0)  // goal_state, or a demonstration shorter than one policy step
          policy_.set_goal_state(demo_.end19);
        else
          policy_.set_goal_demo(demo_.end19, demo_.states.data(), demo_.bins.data(), demo_.steps());
        break;
      }
      case Method::kScripted:
        break;
    }
  }

  void act(sim::Env& env, const float* s, float* a) override {
    if (tm_.model->dims().pixels) {
      float p[sim::kProprioDim];
      env.proprio(p);
      // between decisions (model.control_stride) the policy holds its action: no frame to render
      policy_.act(nullptr, policy_.holding() ? nullptr : env.pixels(), p, a);
    } else {
      policy_.act(s, nullptr, nullptr, a);
    }
  }

 private:
  const TrainedModel& tm_;
  Method method_;
  const EmbeddingTable* emb_;
  model::ActionQuantizer quantizer_;
  model::Policy policy_;
  std::unique_ptr<sim::Env> demo_env_;
  Demonstration demo_;
  std::vector<int32_t> tokens_;
  sim::Rng rng_;
};

}  // namespace

void run_demonstration(sim::Env& env, Task task, uint64_t skill_seed, float speed, const float* start19,
                       const model::ActionQuantizer* record, int stride, int window_max, Demonstration* out) {
  env.pose(start19);
  auto skill = actors::make_skill(task, skill_seed, speed);
  out->states.clear();
  out->bins.clear();
  const size_t max_bins = static_cast<size_t>(std::max(0, window_max)) * sim::kActionDim;
  float s[sim::kStateDim], a[sim::kActionDim];
  int32_t bins[sim::kActionDim];
  for (int t = 0; t < 300; ++t) {
    env.state(s);
    if (!skill->act(s, a)) break;
    if (record && out->bins.size() < max_bins) {
      if (t % stride == 0) out->states.insert(out->states.end(), s, s + sim::kStateDim);
      if (t % stride == stride - 1) {
        record->quantize(a, out->states.data() + out->states.size() - sim::kStateDim, bins);
        out->bins.insert(out->bins.end(), bins, bins + sim::kActionDim);
      }
    }
    env.step(a);
  }
  env.state(out->end19);
  out->states.resize(size_t(out->steps()) * sim::kStateDim);  // whole steps only
}

std::unique_ptr<Agent> make_scripted_agent(float speed) { return std::make_unique<ScriptedAgent>(speed); }

std::unique_ptr<Agent> make_policy_agent(const TrainedModel& tm, Method method, std::shared_ptr<const sim::Scene> scene,
                                         const EmbeddingTable* embeddings) {
  return std::make_unique<PolicyAgent>(tm, method, std::move(scene), embeddings);
}

namespace {

constexpr uint64_t kAfterTaskTag = 0x6166746572746b73ull;  // "aftertks": the after-task draws

// the tasks U != `task` valid in `scene` whose effect leaves `task` valid (by the symbolic rules,
// as Chain-N sequences are made), in task order.
std::vector<Task> tasks_before(Task task, const float* scene) {
  const sim::Symbolic y = sim::symbolic(scene);
  std::vector<Task> out;
  for (int u = 0; u < sim::kNumTasks; ++u) {
    const Task t = static_cast<Task>(u);
    if (t != task && sim::task_valid(t, scene) && sim::symbolic_valid(task, sim::symbolic_effect(t, y)))
      out.push_back(t);
  }
  return out;
}

// one attempt of the after-task start: `env` at `scene` (neutral pose), the skill of `before` until
// it finishes, then a few steps holding still. true when `before` was done and `task` is valid
// where the scene ended.
bool run_before(sim::Env& env, const float* scene, Task before, Task task, uint64_t skill_seed, float speed) {
  env.reset_to(scene);
  float s0[sim::kStateDim], s[sim::kStateDim], a[sim::kActionDim] = {};
  env.state(s0);
  auto skill = actors::make_skill(before, skill_seed, speed);
  bool done = false;
  for (int t = 0; t < kAfterTaskMaxSteps; ++t) {
    env.state(s);
    if (!skill->act(s, a)) break;
    env.step(a);
    env.state(s);
    done = done || sim::task_success(before, s0, s);
  }
  // a finished skill writes its hold into `a`; a skill cut at kAfterTaskMaxSteps holds its last command
  for (int t = 0; t < kAfterTaskSettleSteps; ++t) env.step(a);
  env.state(s);
  return done && sim::task_valid(task, s);
}

}  // namespace

uint64_t start_episode(sim::Env& env, const EpisodeSpec& ep, Task* before) {
  if (ep.tasks.empty()) throw std::invalid_argument("start_episode: an episode without a task");
  if (ep.starts == StartScheme::kAfterTask && ep.kind != EpisodeKind::kMulti)
    throw std::invalid_argument("start scheme after_task is for Multi-18 episodes only (a chain starts neutral)");
  // the neutral start is drawn under both schemes, so the agent's seed (the next draw) is the same
  sim::Rng rng(ep.seed);
  float start[sim::kStateDim];
  if (ep.kind == EpisodeKind::kMulti)
    sim::sample_valid_start(ep.tasks[0], rng, start);
  else
    sim::sample_chain_start(ep.tasks, rng, start);
  const uint64_t agent_seed = rng();
  env.reset_to(start);
  if (ep.starts == StartScheme::kNeutral) return agent_seed;
  const Task task = ep.tasks[0];
  const std::vector<Task> candidates = tasks_before(task, start);
  if (candidates.empty())
    throw std::runtime_error("--starts after_task: no other task is valid in the scene of episode seed " +
                             std::to_string(ep.seed) + " and leaves " + std::string(sim::task_name(task)) + " valid");
  sim::Rng draws(ep.seed ^ kAfterTaskTag);  // the evaluator's own stream: the neutral draws above stay as they were
  for (int attempt = 0; attempt < kAfterTaskAttempts; ++attempt) {
    const Task u = candidates[draws() % candidates.size()];
    const uint64_t skill_seed = draws();
    if (run_before(env, start, u, task, skill_seed, ep.skill_speed)) {
      if (before) *before = u;
      return agent_seed;
    }
  }
  throw std::runtime_error("--starts after_task: in " + std::to_string(kAfterTaskAttempts) +
                           " tries no scripted skill of another task left " + std::string(sim::task_name(task)) +
                           " valid (episode seed " + std::to_string(ep.seed) + ")");
}

void run_episode(sim::Env& env, Agent& agent, const EpisodeSpec& ep, const StageTiming& timing,
                 std::vector<StageResult>& out) {
  float start[sim::kStateDim], s[sim::kStateDim], a[sim::kActionDim];
  agent.begin_episode(start_episode(env, ep));
  out.assign(ep.tasks.size(), StageResult{});
  for (size_t k = 0; k < ep.tasks.size(); ++k) {
    const Task task = ep.tasks[k];
    env.state(start);  // this stage's start: where the previous stage (and pause) left the scene
    StageResult& r = out[k];
    r.attempted = true;
    r.valid = sim::task_valid(task, start);
    r.steps = timing.timeout_steps;
    agent.begin_stage(task, ep.instructions[k], start);
    bool other_valid[sim::kNumTasks], other_seen[sim::kNumTasks] = {};
    for (int o = 0; o < sim::kNumTasks; ++o)
      other_valid[o] = static_cast<Task>(o) != task && sim::task_valid(static_cast<Task>(o), start);
    for (int t = 0; t < timing.timeout_steps; ++t) {
      env.state(s);
      agent.act(env, s, a);
      env.step(a);
      env.state(s);
      for (int o = 0; o < sim::kNumTasks; ++o)
        if (other_valid[o] && !other_seen[o] && sim::task_success(static_cast<Task>(o), start, s)) {
          other_seen[o] = true;
          r.other_done.push_back(static_cast<Task>(o));
        }
      // a stage that was impossible at its start (e.g. after a failed stage) never counts,
      // even if the oracle's end condition already holds (close_drawer on a closed drawer).
      if (r.valid && sim::task_success(task, start, s)) {
        r.success = true;
        r.steps = t + 1;
        break;
      }
    }
    // the paper's protocol: a stage not done in time ends the sequence (the rest stay unattempted)
    if (!r.success && timing.chain_protocol == ChainProtocol::kPaper) break;
    if (k + 1 < ep.tasks.size())
      for (int t = 0; t < timing.pause_steps; ++t) {
        env.state(s);
        agent.act(env, s, a);
        env.step(a);
      }
  }
}

}  // namespace mcil::eval
