// the benchmarks of docs/design.md §5 as a list of episodes, the agents that act in them (learned
// policies for each method, and the scripted oracle), and the closed-loop episode runner.
//
// an episode is one Multi-18 attempt (one stage) or one Chain-N sequence (N stages). a stage:
// the goal is set once, the agent acts for up to timeout_steps control steps and succeeds as
// soon as task_success(task, stage start, now) holds; then pause_steps more steps with the same
// goal (the person "types" the next instruction), then the next stage starts from where the
// scene is.
#pragma once
#include <cstdint>
#include <memory>
#include <string>
#include <unordered_map>
#include <vector>

#include "evaluator/trained_model.h"
#include "model/policy.h"
#include "sim/env.h"
#include "sim/tasks.h"

namespace mcil::eval {

// how goals are given to the agent.
enum class Method {
  kLang,        // scratch subword tokens of the instruction (LangBC, LangLfP)
  kPretrained,  // a frozen sentence embedding of the instruction (TransferLangLfP)
  kGoalState,   // the final state of a scripted demonstration from the stage start (LfP)
  kPosterior,   // diagnostic: that goal state, and the plan the posterior gives the demonstration
                // itself instead of the prior's (model::Policy::set_goal_demo)
  kTaskId,      // the task id (a restricted baseline)
  kScripted,    // no model: the scripted skill of the task (evaluator sanity oracle)
};
const char* method_name(Method);
// "lang", "pretrained", "goal_state", "posterior", "task_id", "scripted"; throws std::invalid_argument.
Method method_from_name(const std::string&);
// the method a model was trained for: lang if it has a scratch language encoder, else
// pretrained, else goal_state.
Method default_method(const model::ModelDims&);

// instructions per task (index = task id), each non-empty.
struct Instructions {
  std::string source;  // "test", "train", "ood_syn", "people" (lang/people.h) or the file path
  std::vector<std::string> per_task[sim::kNumTasks];
};
// a phrase set name (train, test, ood_syn; "people": the hand-written set of lang/people.h), or
// a file of "task<TAB>instruction" lines (# comments and blank lines skipped). throws
// std::runtime_error naming the file and line for an unknown task or a bad line, and when the
// file gives no instruction for a task the benchmark needs (checked later by make_work_list).
Instructions load_instructions(const std::string& set_or_file);

enum class EpisodeKind { kMulti, kChain };

// where an episode starts (evaluator/README.md "Start states"; the paper's appendix "The
// importance of neutral starting conditions", and its Fig. 12, fig:chains_non_neutral).
enum class StartScheme {
  kNeutral,    // a scene where the task (chain) is valid, the gripper at the neutral pose: every reported figure
  kAfterTask,  // Multi-18 only: where the scripted skill of another task, run from that scene, left the
               // scene and the arm (as a Chain-N stage starts where the previous one ended); our version of
               // the paper's non-neutral starts, since our demonstrations all start at the neutral pose
};
const char* start_scheme_name(StartScheme);  // "neutral", "after_task"
// throws std::invalid_argument naming the valid values.
StartScheme start_scheme_from_name(const std::string&);

struct EpisodeSpec {
  int index = 0;  // position in the work list
  EpisodeKind kind = EpisodeKind::kMulti;
  std::vector<sim::Task> tasks;                // 1 for Multi-18, N for Chain-N
  std::vector<std::string> instructions;       // one per stage
  uint64_t seed = 0;                           // start state and agent sampling
  std::string instruction_set;                 // Instructions::source the instructions came from
  uint64_t eval_seed = 0;                      // the benchmark seed that made this episode
  StartScheme starts = StartScheme::kNeutral;  // see start_episode
  float skill_speed = 1.0f;  // kAfterTask: the scripted skills' tempo (collect.play_speed of the model's data)
};

struct BenchmarkOptions {
  int episodes_per_task = 10;
  std::vector<sim::Task> tasks;  // Multi-18 tasks (empty: all 18)
  std::vector<int> chains;       // chain lengths (2..4)
  int chain_samples = 0;         // sequences per chain length (0: every valid sequence)
  uint64_t seed = 100;
};

// the whole benchmark, deterministic in opt.seed: Multi-18 episodes first (task-major), then
// each chain length. chain sequences are a seeded sample of sim::enumerate_chains(n) when
// chain_samples > 0. throws std::runtime_error when a needed task has no instruction.
std::vector<EpisodeSpec> make_work_list(const BenchmarkOptions& opt, const Instructions& ins);

// a fixed sample of Chain-n sequences stratified over the first task: for each first task, up
// to ceil(at_least / 18) of the sequences that start with it (a shuffle seeded by `seed`), then
// more from the first tasks that have them, round robin, until `at_least`; every sequence when
// there are no more than `at_least`. ordered by first task.
std::vector<std::vector<sim::Task>> stratified_chains(int n, int at_least, uint64_t seed);
// one Chain-N episode per sequence: start states, instructions and agent seeds from `seed`.
// throws std::runtime_error when a needed task has no instruction.
std::vector<EpisodeSpec> make_chain_work(const std::vector<std::vector<sim::Task>>& sequences, const Instructions& ins,
                                         uint64_t seed);

class Agent {
 public:
  virtual ~Agent() = default;
  virtual void begin_episode(uint64_t seed) = 0;
  // the new goal; `start19` is the scene at the start of the stage.
  virtual void begin_stage(sim::Task task, const std::string& instruction, const float* start19) = 0;
  virtual void act(sim::Env& env, const float* state19, float* action8) = 0;
};

// the scripted skill of each stage's task at `speed` (collect.play_speed; a finished skill holds still).
std::unique_ptr<Agent> make_scripted_agent(float speed);

// sentence embeddings of every instruction, computed once before the evaluators fork.
using EmbeddingTable = std::unordered_map<std::string, std::vector<float>>;

// how a trained model acts: cfg.eval()'s replan period, plan and action sampling and LSTM reset,
// and the model's control stride; the one place the evaluator and the Python module read them.
model::PolicyOptions policy_options(const proto::Config& cfg, uint64_t seed = 1);
// an instruction's subword ids for a scratch-language model whose table has `vocab` rows: ids
// beyond the table wrap (a tokenizer larger than the table should not happen), and an
// instruction with no tokens becomes one space.
void instruction_tokens(const lang::Tokenizer& tok, int vocab, const std::string& text, std::vector<int32_t>* ids);

// the demonstration a test would show (goal_state, posterior): the scripted skill of `task` run in
// `env` from `start19`, at `speed` (the tempo of the model's play), for at most 300 control steps.
// end19 gets its final state; with record, states [T,19] and bins [T,8] get its first window_max
// policy steps as a training window holds them (replay/batch_builder.cc: policy step t observes
// recorded frame t*stride and acts with the action commanded on frame t*stride + stride - 1,
// coded against the observed frame's pose; whole steps only, so T may be 0).
struct Demonstration {
  float end19[sim::kStateDim] = {};
  std::vector<float> states;
  std::vector<int32_t> bins;
  int steps() const { return static_cast<int>(bins.size() / sim::kActionDim); }
};
void run_demonstration(sim::Env& env, sim::Task task, uint64_t skill_seed, float speed, const float* start19,
                       const model::ActionQuantizer* record, int stride, int window_max, Demonstration* out);

// a model::Policy over tm.model (which must outlive the agent) for `method`. kGoalState runs
// the scripted skill in a private Env (from `scene`) from the stage start and uses its final
// state; kPosterior also the posterior's plan of its window (model::Policy::set_goal_demo). kPretrained needs
// `embeddings` (not owned). throws std::invalid_argument when the model has no encoder for the method, or a kLang model
// has no tokenizer.
std::unique_ptr<Agent> make_policy_agent(const TrainedModel& tm, Method method, std::shared_ptr<const sim::Scene> scene,
                                         const EmbeddingTable* embeddings);

struct StageResult {
  bool attempted = false;  // false: a chain stage after a timed-out one under ChainProtocol::kPaper
  bool valid = false;      // task_valid at the stage start (later chain stages may not be after a failure)
  bool success = false;    // valid and task_success within the timeout
  int steps = 0;           // steps until success (timeout_steps if none; 0 if not attempted)
  // the other tasks valid at the stage start whose end condition held at some step of the stage,
  // in the order first seen: what the policy did instead of (or on the way to) the task.
  std::vector<sim::Task> other_done;
};

// what a Chain-N sequence does after a stage that was not done within the timeout.
enum class ChainProtocol {
  kPaper,     // the sequence ends there: the later stages are not attempted and count as not done
  kContinue,  // the later stages are still attempted from where the scene is (not the paper's
              // protocol and higher scores: never the default, never in a reported table)
};
const char* chain_protocol_name(ChainProtocol);  // "paper", "continue"
// throws std::invalid_argument naming the valid values.
ChainProtocol chain_protocol_from_name(const std::string&);

struct StageTiming {
  int timeout_steps = 240;
  int pause_steps = 15;
  ChainProtocol chain_protocol = ChainProtocol::kPaper;
};

// puts `env` in the scene episode `ep` starts from and returns the agent's seed for it; both are
// functions of ep alone, not of what `env` did before (run_episode starts every episode this way).
//   kNeutral: sim::sample_valid_start (Multi-18) or sim::sample_chain_start (Chain-N) drawn
//     from ep.seed, loaded with Env::reset_to (gripper at the neutral pose, lights off).
//   kAfterTask (Multi-18 only): the same neutral scene, then the scripted skill (actors::make_skill
//     at ep.skill_speed) of another task U, drawn from ep.seed among the tasks valid there whose
//     effect leaves the episode's task valid (sim::symbolic_effect), runs until it finishes (at
//     most kAfterTaskMaxSteps control steps, then kAfterTaskSettleSteps holding still); the
//     episode starts from there, gripper, block, lights and all. An attempt where U was not done
//     or the episode's task is not valid where it ended is replaced by another draw (another U
//     and skill seed, from the neutral scene again), up to kAfterTaskAttempts, as `mcil collect`
//     retries a demonstration.
// the agent's seed is the same under both, so the two schemes compare pairwise. `before`, when
// given, is set to U (kAfterTask only). throws std::invalid_argument for kAfterTask on a chain,
// std::runtime_error (naming the task and seed) when no attempt gives a start.
inline constexpr int kAfterTaskAttempts = 8, kAfterTaskMaxSteps = 300, kAfterTaskSettleSteps = 10;
uint64_t start_episode(sim::Env& env, const EpisodeSpec& ep, sim::Task* before = nullptr);

// runs one episode in closed loop; `out` is resized to the number of stages.
void run_episode(sim::Env& env, Agent& agent, const EpisodeSpec& ep, const StageTiming& timing,
                 std::vector<StageResult>& out);

}  // namespace mcil::eval
