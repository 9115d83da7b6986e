// the evaluator library: trained-model files, the episode runner (scripted oracle, chains, an
// untrained policy), results and table arithmetic, and the forked evaluators.
#include <gtest/gtest.h>
#include <signal.h>
#include <unistd.h>

#include <algorithm>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <map>
#include <set>

#include "actors/skills.h"
#include "common/atomic_file.h"
#include "evaluator/benchmark.h"
#include "evaluator/episode.h"
#include "evaluator/parallel.h"
#include "evaluator/results.h"
#include "evaluator/trained_model.h"
#include "lang/people.h"
#include "nn/checkpoint.h"
#include "proto/config.h"

namespace mcil::eval {
namespace {

using sim::Task;

std::string tmp_path(const std::string& name) {
  auto dir = std::filesystem::temp_directory_path() / ("mcil_eval_test_" + std::to_string(::getpid()));
  std::filesystem::create_directories(dir);
  return (dir / name).string();
}

// a small config so that the untrained model is quick to build and run.
proto::Config small_config() {
  return load_config("cpu", {"model.mlp_hidden=16", "model.rnn_hidden=16", "model.plan_dim=4", "model.goal_dim=4"});
}

std::string write_untrained(const std::string& name) {
  const proto::Config cfg = small_config();
  model::Model m(model::dims_from_config(cfg), 3);
  const lang::Tokenizer tok = lang::Tokenizer::from_phrasebook(cfg.lang().vocab_size());
  const std::string p = tmp_path(name);
  nn::CheckpointState st;
  st.step = 42;
  save_trained_model(p, m, cfg, &tok, nullptr, st);
  return p;
}

TEST(TrainedModel, RoundTripRebuildsModelAndTokenizer) {
  const proto::Config cfg = small_config();
  model::Model m(model::dims_from_config(cfg), 3);
  const lang::Tokenizer tok = lang::Tokenizer::from_phrasebook(cfg.lang().vocab_size());
  const std::string p = tmp_path("rt.ckpt");
  nn::CheckpointState st;
  st.step = 42;
  save_trained_model(p, m, cfg, &tok, nullptr, st);
  const TrainedModel tm = load_trained_model(p);
  EXPECT_EQ(tm.step, 42);
  ASSERT_EQ(tm.model->params().size(), m.params().size());
  for (size_t i = 0; i < m.params().size(); ++i) ASSERT_EQ(tm.model->params().value()[i], m.params().value()[i]) << i;
  EXPECT_EQ(tm.model->dims().Hm, 16);
  ASSERT_TRUE(tm.tokenizer.has_value());
  EXPECT_EQ(tm.tokenizer->encode("open the drawer"), tok.encode("open the drawer"));
  EXPECT_EQ(default_method(tm.model->dims()), Method::kLang);
}

void expect_error(const std::string& path, const std::string& what) {
  try {
    load_trained_model(path);
    FAIL() << "no error for " << path;
  } catch (const ModelFileError& e) {
    EXPECT_NE(std::string(e.what()).find(path), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find(what), std::string::npos) << e.what();
  }
}

TEST(TrainedModel, DamagedFilesGiveClearErrors) {
  const std::string good = write_untrained("good.ckpt");
  std::string bytes = read_file(good);

  std::string flipped = bytes;
  flipped[flipped.size() - 5] ^= 0x5a;  // in the parameter payload
  const std::string p1 = tmp_path("flipped.ckpt");
  write_file_atomic(p1, flipped);
  expect_error(p1, "checksum");

  const std::string p2 = tmp_path("truncated.ckpt");
  write_file_atomic(p2, bytes.substr(0, 40));
  expect_error(p2, "truncated");

  const std::string p3 = tmp_path("garbage.ckpt");
  write_file_atomic(p3, "this is not a checkpoint at all");
  expect_error(p3, "bad magic");

  expect_error(tmp_path("missing.ckpt"), "cannot read");

  // a bare parameter checkpoint (no config) says what is missing.
  const proto::Config cfg = small_config();
  model::Model m(model::dims_from_config(cfg), 3);
  const std::string p4 = tmp_path("bare.ckpt");
  nn::save_checkpoint(p4, m.params(), nullptr);
  expect_error(p4, "no stored config");
}

TEST(Instructions, SetsAndFiles) {
  const Instructions test = load_instructions("test");
  for (const auto& v : test.per_task) EXPECT_FALSE(v.empty());
  const std::string p = tmp_path("ins.tsv");
  write_file_atomic(p, "# comment\nopen_drawer\tpull the drawer\n\npush_red\tpress red\n");
  const Instructions f = load_instructions(p);
  EXPECT_EQ(f.per_task[int(Task::kOpenDrawer)], std::vector<std::string>{"pull the drawer"});
  BenchmarkOptions bo;
  bo.episodes_per_task = 1;
  EXPECT_THROW(make_work_list(bo, f), std::runtime_error);  // 16 tasks have no instruction
  bo.tasks = {Task::kOpenDrawer, Task::kPushRed};
  EXPECT_EQ(make_work_list(bo, f).size(), 2u);
  write_file_atomic(p, "open_drawer\tok\nfly_away\tup\n");
  try {
    load_instructions(p);
    FAIL();
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find(":2: unknown task 'fly_away'"), std::string::npos) << e.what();
  }
}

TEST(WorkList, DeterministicAndChainsSampled) {
  const Instructions ins = load_instructions("test");
  BenchmarkOptions bo;
  bo.episodes_per_task = 2;
  bo.chains = {2, 3};
  bo.chain_samples = 5;
  const auto a = make_work_list(bo, ins), b = make_work_list(bo, ins);
  ASSERT_EQ(a.size(), 36u + 10u);
  for (size_t i = 0; i < a.size(); ++i) {
    EXPECT_EQ(a[i].seed, b[i].seed);
    EXPECT_EQ(a[i].tasks, b[i].tasks);
    EXPECT_EQ(a[i].instructions, b[i].instructions);
    EXPECT_EQ(a[i].index, int(i));
    EXPECT_EQ(a[i].instructions.size(), a[i].tasks.size());
  }
  EXPECT_EQ(a[40].tasks.size(), 2u);
  EXPECT_EQ(a[45].tasks.size(), 3u);
}

TEST(WorkList, StratifiedChainSampleIsFixedAndCoversEveryFirstTask) {
  // Chain-2 has fewer valid sequences than the benchmark asks for: every one of them.
  EXPECT_EQ(stratified_chains(2, 300, 1), sim::enumerate_chains(2));
  for (int n : {3, 4}) {
    SCOPED_TRACE(n);
    const auto all = sim::enumerate_chains(n);
    const std::set<std::vector<Task>> valid(all.begin(), all.end());
    const auto a = stratified_chains(n, 300, 2026), b = stratified_chains(n, 300, 2026);
    EXPECT_EQ(a, b);
    EXPECT_GE(a.size(), 300u);
    EXPECT_LE(a.size(), 300u + sim::kNumTasks);
    EXPECT_EQ(std::set<std::vector<Task>>(a.begin(), a.end()).size(), a.size()) << "a sequence twice";
    std::map<Task, int> first, available;
    for (const auto& c : a) {
      EXPECT_TRUE(valid.count(c));
      ++first[c[0]];
    }
    for (const auto& c : all) ++available[c[0]];
    for (const auto& [t, k] : available) EXPECT_GE(first[t], std::min(k, 17)) << sim::task_name(t);
    EXPECT_NE(stratified_chains(n, 300, 7), a);  // the seed picks the sample
  }
  EXPECT_THROW(stratified_chains(5, 300, 1), std::invalid_argument);
}

TEST(WorkList, StandardBenchmarkHasEveryRowForEverySeed) {
  const auto work = standard_work_list(true);
  const auto c2 = stratified_chains(2, 300, StandardBenchmark::kChainSampleSeed);
  const auto c3 = stratified_chains(3, 300, StandardBenchmark::kChainSampleSeed);
  const auto c4 = stratified_chains(4, 300, StandardBenchmark::kChainSampleSeed);
  const size_t per_seed = 180 + 180 + c2.size() + c3.size() + c4.size();
  ASSERT_EQ(work.size(), 5 * per_seed);
  const Instructions test = load_instructions("test");
  for (size_t k = 0; k < 5; ++k) {
    const uint64_t seed = StandardBenchmark::kEvalSeeds[k];
    const EpisodeSpec* w = &work[k * per_seed];
    // the test row is exactly `mcil eval --episodes-per-task 10 --set eval.seed=S`
    BenchmarkOptions bo;
    bo.seed = seed;
    const auto plain = make_work_list(bo, test);
    ASSERT_EQ(plain.size(), 180u);
    for (size_t i = 0; i < 180; ++i) {
      EXPECT_EQ(w[i].seed, plain[i].seed);
      EXPECT_EQ(w[i].instructions, plain[i].instructions);
      EXPECT_EQ(w[i].instruction_set, "test");
      EXPECT_EQ(w[i].eval_seed, seed);
    }
    for (size_t i = 180; i < 360; ++i) {
      EXPECT_EQ(w[i].instruction_set, "people");
      const auto& pv = lang::people_instructions(w[i].tasks[0]);
      EXPECT_NE(std::find(pv.begin(), pv.end(), w[i].instructions[0]), pv.end());
    }
    for (size_t i = 0; i < c2.size(); ++i) EXPECT_EQ(w[360 + i].tasks, c2[i]);
    for (size_t i = 0; i < c4.size(); ++i) EXPECT_EQ(w[360 + c2.size() + c3.size() + i].tasks, c4[i]);
    EXPECT_EQ(w[per_seed - 1].kind, EpisodeKind::kChain);
    EXPECT_EQ(w[per_seed - 1].eval_seed, seed);
  }
  for (size_t i = 0; i < work.size(); ++i) ASSERT_EQ(work[i].index, int(i));
  // seeds give different starts; without people's instructions that row is gone.
  EXPECT_NE(work[0].seed, work[per_seed].seed);
  EXPECT_EQ(standard_work_list(false).size(), 5 * (per_seed - 180));
}

TEST(Results, StandardRowsPerSeedAndPooled) {
  std::vector<EpisodeRecord> recs;
  auto rec = [&](const char* set, std::vector<std::string> tasks, std::vector<bool> ok, uint64_t seed) {
    EpisodeRecord r;
    r.method = "lang";
    r.kind = tasks.size() == 1 ? EpisodeKind::kMulti : EpisodeKind::kChain;
    r.tasks = std::move(tasks);
    r.success = std::move(ok);
    r.instruction_set = set;
    r.eval_seed = seed;
    recs.push_back(r);
  };
  for (int i = 0; i < 4; ++i) rec("test", {"open_drawer"}, {i < 3}, 100);  // 3/4
  for (int i = 0; i < 4; ++i) rec("test", {"push_red"}, {i < 1}, 303);     // 1/4
  rec("people", {"push_red"}, {true}, 100);
  rec("test", {"open_drawer", "push_red"}, {true, false}, 100);
  rec("test", {"open_drawer", "push_red"}, {true, true}, 303);
  rec("test", {"open_drawer", "push_red", "close_drawer"}, {false, false, false}, 100);
  EpisodeRecord lost = recs.back();
  lost.lost = true;
  recs.push_back(lost);
  int n_lost = 0;
  const auto rows = standard_rows(recs, &n_lost);
  EXPECT_EQ(n_lost, 1);
  ASSERT_EQ(rows.size(), 4u);
  EXPECT_EQ(rows[0].name, "Multi-18 (test)");
  EXPECT_EQ(rows[0].ok, 4);
  EXPECT_EQ(rows[0].n, 8);
  EXPECT_EQ(rows[0].per_seed.at(100), std::make_pair(3, 4));
  EXPECT_EQ(rows[0].per_seed.at(303), std::make_pair(1, 4));
  EXPECT_EQ(rows[1].name, "Multi-18 (people)");
  EXPECT_EQ(rows[2].name, "Chain-2");
  EXPECT_EQ(rows[2].ok, 3);
  EXPECT_EQ(rows[2].n, 4);
  EXPECT_EQ(rows[2].sequences, 1);
  EXPECT_EQ(rows[3].name, "Chain-3");
  EXPECT_EQ(rows[3].ok, 0);
  const std::string t = format_standard(rows);
  EXPECT_NE(t.find("| Multi-18 (test) | 75.0% | 25.0% | **50.0%** (4/8) | [21.5, 78.5] |"), std::string::npos) << t;
  EXPECT_NE(t.find("| Chain-2, 1 sequences | 50.0% | 100.0% | **75.0%** (3/4 stages) | [50.0, 100.0] |"),
            std::string::npos)
      << t;  // the interval is a bootstrap over the two sequences (scores 0.5 and 1)
  EXPECT_NE(t.find("| Multi-18 (people) | 100.0% | - |"), std::string::npos) << t;
  const std::string j = standard_json(rows, {{"checkpoint", "c.ckpt"}});
  EXPECT_NE(j.find("\"checkpoint\": \"c.ckpt\""), std::string::npos) << j;
  EXPECT_NE(j.find("\"Chain-3\""), std::string::npos) << j;
  // one table is of one checkpoint
  EpisodeRecord other = recs[0];
  other.param_step = 9;
  recs.push_back(other);
  EXPECT_THROW(standard_rows(recs), std::runtime_error);
}

TEST(Runner, ScriptedOracleSucceedsOnMostOfMulti18) {
  auto scene = sim::Scene::load_default();
  proto::SimConfig sc;
  sim::Env env(scene, sc);
  BenchmarkOptions bo;
  bo.episodes_per_task = 2;
  const auto work = make_work_list(bo, load_instructions("test"));
  auto agent = make_scripted_agent(1.0f);
  std::vector<StageResult> st;
  int ok = 0;
  for (const auto& e : work) {
    run_episode(env, *agent, e, {}, st);
    ASSERT_EQ(st.size(), 1u);
    EXPECT_TRUE(st[0].valid);
    ok += st[0].success;
    if (st[0].success) {
      EXPECT_LE(st[0].steps, 240);
    }
  }
  EXPECT_GE(ok, int(0.85 * work.size())) << ok << "/" << work.size();
}

// scripted for the stages in `solve`, holding still in the others.
class PartialAgent : public Agent {
 public:
  explicit PartialAgent(std::set<int> solve) : solve_(std::move(solve)), inner_(make_scripted_agent(1.0f)) {}
  void begin_episode(uint64_t seed) override {
    stage_ = -1;
    inner_->begin_episode(seed);
  }
  void begin_stage(Task t, const std::string& s, const float* start) override {
    ++stage_;
    inner_->begin_stage(t, s, start);
  }
  void act(sim::Env& env, const float* s, float* a) override {
    ++acts;
    if (solve_.count(stage_)) return inner_->act(env, s, a);
    std::copy(s, s + sim::kActionDim, a);
  }
  int stages_begun() const { return stage_ + 1; }
  int acts = 0;  // since construction

 private:
  std::set<int> solve_;
  std::unique_ptr<Agent> inner_;
  int stage_ = -1;
};

TEST(Runner, ChainStagesScoredAgainstTheirOwnStart) {
  auto scene = sim::Scene::load_default();
  proto::SimConfig sc;
  sim::Env env(scene, sc);
  EpisodeSpec ep;
  ep.kind = EpisodeKind::kChain;
  ep.tasks = {Task::kOpenDrawer, Task::kPushRed, Task::kCloseDrawer};
  ep.instructions = {"open the drawer", "push the red button", "close the drawer"};
  ep.seed = 5;
  std::vector<StageResult> st;
  PartialAgent all({0, 1, 2});
  run_episode(env, all, ep, {}, st);
  ASSERT_EQ(st.size(), 3u);
  for (int k = 0; k < 3; ++k) {
    EXPECT_TRUE(st[k].valid) << k;
    EXPECT_TRUE(st[k].success) << k;
  }
  // doing nothing in stage 1 fails it. the paper's protocol (the default) ends the sequence
  // there: stage 2 is never begun, and the agent acted for stage 0, one pause and stage 1 only.
  PartialAgent skip({0, 2});
  run_episode(env, skip, ep, {}, st);
  ASSERT_EQ(st.size(), 3u);
  EXPECT_TRUE(st[0].attempted && st[0].success);
  EXPECT_TRUE(st[1].attempted);
  EXPECT_FALSE(st[1].success);
  EXPECT_EQ(st[1].steps, 240);
  EXPECT_FALSE(st[2].attempted);
  EXPECT_FALSE(st[2].success);
  EXPECT_EQ(st[2].steps, 0);
  EXPECT_EQ(skip.stages_begun(), 2);
  EXPECT_EQ(skip.acts, st[0].steps + 15 + 240);
  // the continue protocol attempts stage 2 (close the drawer opened in stage 0), and it counts.
  PartialAgent skip_on({0, 2});
  run_episode(env, skip_on, ep, {240, 15, ChainProtocol::kContinue}, st);
  EXPECT_TRUE(st[0].success);
  EXPECT_FALSE(st[1].success);
  EXPECT_EQ(st[1].steps, 240);
  EXPECT_TRUE(st[2].attempted && st[2].success);
  EXPECT_EQ(skip_on.stages_begun(), 3);
  {
    const auto paper = summarize({make_record(ep, {{true, true, true, 50, {}}, {true, true, false, 240, {}}, {}},
                                              Method::kScripted, 0, "x", 0, ChainProtocol::kPaper)});
    EXPECT_NEAR(paper[0].chains.at(3).mean(), 1.0 / 3.0, 1e-12);
    const auto cont = summarize({make_record(ep, st, Method::kScripted, 0, "x", 0, ChainProtocol::kContinue)});
    EXPECT_TRUE(cont[0].chains.empty());  // never mixed into the paper's Chain-N
    EXPECT_NEAR(cont[0].chains_continue.at(3).mean(), 2.0 / 3.0, 1e-12);
    EXPECT_NE(format_table(cont[0]).find("NOT the paper's"), std::string::npos);
  }
  // with stage 0 skipped the drawer stays closed; by the continue protocol close_drawer is then
  // invalid at its start and fails.
  PartialAgent late({1, 2});
  run_episode(env, late, ep, {240, 15, ChainProtocol::kContinue}, st);
  EXPECT_FALSE(st[0].success);
  EXPECT_TRUE(st[1].success);
  EXPECT_FALSE(st[2].valid);
  EXPECT_FALSE(st[2].success);
  // the record and summary: stage share per sequence.
  std::vector<EpisodeRecord> recs = {make_record(ep, st, Method::kScripted, 0, "x", 0, ChainProtocol::kContinue)};
  const auto sum = summarize(recs);
  ASSERT_EQ(sum.size(), 1u);
  EXPECT_NEAR(sum[0].chains_continue.at(3).mean(), 1.0 / 3.0, 1e-12);
}

// runs the scripted skill of `instead`, whatever the stage asks for.
class WrongTaskAgent : public Agent {
 public:
  explicit WrongTaskAgent(Task instead) : instead_(instead), inner_(make_scripted_agent(1.0f)) {}
  void begin_episode(uint64_t seed) override { inner_->begin_episode(seed); }
  void begin_stage(Task, const std::string& s, const float* start) override { inner_->begin_stage(instead_, s, start); }
  void act(sim::Env& env, const float* s, float* a) override { inner_->act(env, s, a); }

 private:
  Task instead_;
  std::unique_ptr<Agent> inner_;
};

TEST(Runner, FailedStageRecordsWhatWasDoneInstead) {
  auto scene = sim::Scene::load_default();
  proto::SimConfig sc;
  sim::Env env(scene, sc);
  EpisodeSpec ep;
  ep.tasks = {Task::kOpenDrawer};
  ep.instructions = {"open the drawer"};
  std::vector<StageResult> st;
  std::vector<EpisodeRecord> recs;
  for (uint64_t seed = 1; seed <= 3; ++seed) {
    ep.seed = seed;
    WrongTaskAgent pusher(Task::kPushRed);
    run_episode(env, pusher, ep, {}, st);
    ASSERT_EQ(st.size(), 1u);
    EXPECT_FALSE(st[0].success);
    EXPECT_EQ(st[0].other_done, std::vector<Task>{Task::kPushRed}) << "seed " << seed;
    recs.push_back(record_from_json(record_to_json(make_record(ep, st, Method::kScripted, 0, "x", 0)), "t"));
    EXPECT_EQ(recs.back().other_done, std::vector<std::vector<std::string>>{{"push_red"}});
  }
  // the task itself is never among the others, also when it succeeds
  PartialAgent opener({0});
  run_episode(env, opener, ep, {}, st);
  EXPECT_TRUE(st[0].success);
  EXPECT_EQ(std::count(st[0].other_done.begin(), st[0].other_done.end(), Task::kOpenDrawer), 0);
  recs.push_back(make_record(ep, st, Method::kScripted, 0, "x", 0));
  const auto sum = summarize(recs);
  EXPECT_EQ(sum[0].tasks.at("open_drawer").failed_did.at("push_red"), 3);
  const std::string t = format_table(sum[0]);
  EXPECT_NE(t.find("1/4    [  4.6,  69.9]  failed: push_red 3"), std::string::npos) << t;
  // a line whose other_done has the wrong number of stages, or an unknown task, is refused
  const std::string head = R"({"format":1,"episode":0,"method":"x","kind":"multi","tasks":["open_drawer"],)"
                           R"("success":[false],)";
  EXPECT_NO_THROW(record_from_json(head + R"("other_done":[["push_red"]]})", "f:1"));
  for (const char* bad : {R"("other_done":[["push_red"],[]]})", R"("other_done":[["fly"]]})", R"("other_done":[5]})"})
    EXPECT_THROW(record_from_json(head + bad, "f:1"), std::runtime_error) << bad;
}

// `mcil results --stages`: a chain by the paper's protocol counts each stage up to its first
// failure (the episode ended there); the continue protocol's chains and Multi-18 do not count.
TEST(Results, ChainStagesCountEachTaskUpToTheFirstFailure) {
  auto chain = [](const std::string& tasks, const std::string& success, const char* protocol) {
    return record_from_json(R"({"format":1,"episode":0,"method":"lang","kind":"chain","chain_protocol":")" +
                                std::string(protocol) + R"(","tasks":[)" + tasks + R"(],"success":[)" + success + "]}",
                            "t:1");
  };
  std::vector<EpisodeRecord> recs = {
      chain(R"("open_drawer","push_red","close_drawer")", "true,false,false", "paper"),
      chain(R"("push_red","open_drawer")", "false,false", "paper"),
      chain(R"("push_red","open_drawer")", "true,true", "paper"),
      chain(R"("open_drawer","push_red")", "false,true", "continue"),
      record_from_json(R"({"format":1,"episode":1,"method":"lang","kind":"multi","tasks":["push_red"],)"
                       R"("success":[false]})",
                       "t:2")};
  const auto sum = summarize(recs);
  ASSERT_EQ(sum.size(), 1u);
  const auto& st = sum[0].chain_stages;
  ASSERT_EQ(st.size(), 2u) << "close_drawer was never reached";
  const StageCell drawer = st.at("open_drawer"), red = st.at("push_red");
  EXPECT_EQ(std::vector<int>({drawer.first_ok, drawer.first_n, drawer.later_ok, drawer.later_n, drawer.ended}),
            std::vector<int>({1, 1, 1, 1, 0}));
  EXPECT_EQ(std::vector<int>({red.first_ok, red.first_n, red.later_ok, red.later_n, red.ended}),
            std::vector<int>({1, 2, 0, 1, 2}));
  EXPECT_EQ(sum[0].stages_done.at(2), std::vector<int>({1, 0, 1}));
  EXPECT_EQ(sum[0].stages_done.at(3), std::vector<int>({0, 1, 0, 0}));
  const std::string t = format_chain_stages(sum[0]);
  EXPECT_NE(t.find("Chain-2/3 pooled"), std::string::npos) << t;
  EXPECT_NE(t.find("push_red             50.0%     1/2          0.0%     0/1          2"), std::string::npos) << t;
  EXPECT_NE(t.find("Chain-2 sequences by stages done: 0: 1, 1: 0, 2: 1"), std::string::npos) << t;
  EXPECT_NE(t.find("Chain-3 sequences by stages done: 0: 0, 1: 1, 2: 0, 3: 0"), std::string::npos) << t;
  EXPECT_EQ(format_chain_stages(summarize({recs.back()})[0]), "") << "no chains: nothing to print";
}

// an untrained checkpoint, its scene and env, and one test-instruction episode per task
struct Untrained {
  TrainedModel tm = load_trained_model(write_untrained("untrained.ckpt"));
  std::shared_ptr<const sim::Scene> scene = sim::Scene::load(tm.cfg.sim());
  sim::Env env{scene, tm.cfg.sim()};
  static std::vector<EpisodeSpec> one_episode_each(const std::vector<Task>& tasks) {
    BenchmarkOptions bo;
    bo.episodes_per_task = 1;
    bo.tasks = tasks;
    return make_work_list(bo, load_instructions("test"));
  }
};

TEST(Runner, UntrainedPolicyRunsAndScoresLow) {
  Untrained u;
  const TrainedModel& tm = u.tm;
  const auto& scene = u.scene;
  sim::Env& env = u.env;
  const auto work =
      Untrained::one_episode_each({Task::kOpenDrawer, Task::kGraspLift, Task::kRotateLeft, Task::kPushBlue});
  std::vector<StageResult> st;
  int ok = 0;
  for (Method m : {Method::kLang, Method::kGoalState, Method::kPosterior}) {
    auto agent = make_policy_agent(tm, m, scene, nullptr);
    for (const auto& e : work) {
      run_episode(env, *agent, e, {60, 5}, st);
      ok += st[0].success;
    }
  }
  EXPECT_LE(ok, 3);
  EXPECT_THROW(make_policy_agent(tm, Method::kPretrained, scene, nullptr), std::invalid_argument);
  EXPECT_EQ(method_from_name("posterior"), Method::kPosterior);
}

// The posterior method's demonstration window is a training window: with control stride 3,
// policy step t holds recorded frame 3t and the action commanded on frame 3t + 2, coded against
// frame 3t's pose (a relative quantizer shows the pose used); at most window_max steps, whole steps
// only; the end state is the skill's last. Without a quantizer nothing is recorded.
// catches: actions coded against their own frame's pose, off-by-one frames, a window past window_max.
TEST(Demonstration, RecordsAWindowAsTheBatchBuilderDoes) {
  auto scene = sim::Scene::load_default();
  sim::Env env(scene, proto::Config().sim());
  sim::Rng rng(5);
  float start[sim::kStateDim];
  sim::sample_valid_start(Task::kOpenDrawer, rng, start);
  // every frame of the same skill run by hand
  std::vector<float> frames, actions;
  {
    env.pose(start);
    auto skill = actors::make_skill(Task::kOpenDrawer, 11, 2.0f);
    float s[sim::kStateDim], a[sim::kActionDim];
    for (int t = 0; t < 300; ++t) {
      env.state(s);
      if (!skill->act(s, a)) break;
      frames.insert(frames.end(), s, s + sim::kStateDim);
      actions.insert(actions.end(), a, a + sim::kActionDim);
      env.step(a);
    }
  }
  const int F = static_cast<int>(actions.size() / sim::kActionDim);
  ASSERT_GE(F, 30) << "the drawer skill should take a few dozen frames";
  const auto& ab = sim::action_bounds();
  const model::ActionQuantizer q =
      model::ActionQuantizer::make_relative(model::kDefaultRelativeRange, ab.lo, ab.hi, 256);
  for (int window_max : {4, 1000}) {
    Demonstration d;
    run_demonstration(env, Task::kOpenDrawer, 11, 2.0f, start, &q, 3, window_max, &d);
    const int T = std::min(window_max, F / 3);
    ASSERT_EQ(d.steps(), T) << "window_max " << window_max;
    ASSERT_EQ(d.states.size(), size_t(T) * sim::kStateDim);
    for (int t = 0; t < T; ++t) {
      int32_t want[sim::kActionDim];
      q.quantize(&actions[size_t(3 * t + 2) * sim::kActionDim], &frames[size_t(3 * t) * sim::kStateDim], want);
      for (int k = 0; k < sim::kStateDim; ++k)
        ASSERT_EQ(d.states[size_t(t) * sim::kStateDim + k], frames[size_t(3 * t) * sim::kStateDim + k]) << t;
      for (int k = 0; k < sim::kActionDim; ++k) ASSERT_EQ(d.bins[size_t(t) * sim::kActionDim + k], want[k]) << t;
    }
    float end[sim::kStateDim];
    env.state(end);
    EXPECT_EQ(std::vector<float>(d.end19, d.end19 + sim::kStateDim), std::vector<float>(end, end + sim::kStateDim));
  }
  Demonstration none;
  run_demonstration(env, Task::kOpenDrawer, 11, 2.0f, start, nullptr, 3, 32, &none);
  EXPECT_EQ(none.steps(), 0);
  EXPECT_TRUE(none.states.empty());
}

// An episode's plan and action noise come from its own seed: running another episode on the same
// agent first changes nothing (the benchmark's split of episodes over evaluators must not matter).
TEST(Runner, PolicyEpisodeDoesNotDependOnTheEpisodesBefore) {
  Untrained u;
  const TrainedModel& tm = u.tm;
  const auto& scene = u.scene;
  sim::Env& env = u.env;
  const auto work = Untrained::one_episode_each({Task::kOpenDrawer, Task::kGraspLift});
  ASSERT_EQ(work.size(), 2u);
  std::vector<StageResult> st;
  const auto final_state = [&](const std::vector<const EpisodeSpec*>& episodes) {
    auto agent = make_policy_agent(tm, Method::kLang, scene, nullptr);
    for (const EpisodeSpec* e : episodes) run_episode(env, *agent, *e, {60, 5}, st);
    std::vector<float> s(sim::kStateDim);
    env.state(s.data());
    return s;
  };
  const std::vector<float> alone = final_state({&work[1]});
  EXPECT_EQ(final_state({&work[0], &work[1]}), alone);
  EXPECT_EQ(final_state({&work[1], &work[1]}), alone);
}

TEST(Results, JsonRoundTripAndBadLines) {
  EpisodeRecord r;
  r.method = "lang";
  r.param_step = 7;
  r.param_version = "ck";
  r.kind = EpisodeKind::kChain;
  r.tasks = {"open_drawer", "push_red"};
  r.instructions = {"a", "b \"quoted\""};
  r.success = {true, false};
  r.valid = {true, true};
  r.steps = {100, 240};
  r.seed = 123456789012345ull;
  r.episode = 9;
  r.evaluator = 1;
  const EpisodeRecord q = record_from_json(record_to_json(r), "t");
  EXPECT_EQ(q.method, r.method);
  EXPECT_EQ(q.param_step, 7);
  EXPECT_EQ(q.tasks, r.tasks);
  EXPECT_EQ(q.instructions, r.instructions);
  EXPECT_EQ(q.success, r.success);
  EXPECT_EQ(q.steps, r.steps);
  EXPECT_EQ(q.seed, r.seed);
  EXPECT_EQ(q.kind, EpisodeKind::kChain);
  EXPECT_EQ(q.chain_protocol, "paper");
  r.chain_protocol = "continue";
  r.instruction_set = "people";
  r.eval_seed = 505;
  const EpisodeRecord q2 = record_from_json(record_to_json(r), "t");
  EXPECT_EQ(q2.chain_protocol, "continue");
  EXPECT_EQ(q2.instruction_set, "people");
  EXPECT_EQ(q2.eval_seed, 505u);
  // a chain line from before the field was written by the continue protocol
  const char* old_chain =
      R"({"format":1,"episode":0,"method":"x","kind":"chain","tasks":["push_red","push_blue"],"success":[false,true]})";
  EXPECT_EQ(record_from_json(old_chain, "f:0").chain_protocol, "continue");
  EXPECT_THROW(
      record_from_json(R"({"format":1,"episode":0,"method":"x","kind":"chain","tasks":["push_red","push_blue"],)"
                       R"("success":[false,true],"chain_protocol":"lenient"})",
                       "f:5"),
      std::runtime_error);
  EXPECT_THROW(record_from_json("{", "f:1"), std::runtime_error);
  EXPECT_THROW(record_from_json(
                   R"({"format":1,"episode":0,"method":"x","kind":"multi","tasks":["nope"],"success":[true]})", "f:2"),
               std::runtime_error);
  EXPECT_THROW(record_from_json(R"({"format":2})", "f:3"), std::runtime_error);
  try {
    record_from_json(R"({"format":1,"episode":0,"method":"x","kind":"multi","tasks":["push_red"]})", "f:4");
    FAIL();
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("f:4"), std::string::npos);
  }
}

// one results line of a Multi-18 episode.
std::string result_line(int episode) {
  EpisodeRecord r;
  r.method = "lang";
  r.kind = EpisodeKind::kMulti;
  r.tasks = {"open_drawer"};
  r.instructions = {"open the drawer"};
  r.success = {episode % 2 == 0};
  r.valid = {true};
  r.steps = {100};
  r.episode = episode;
  return record_to_json(r);
}

// a write cut short (a full disk, a crash) leaves a torn last line: skipped with a warning (the
// whole file used to be refused). a bad line elsewhere, or one that ends with its newline, is
// still an error naming the line.
TEST(Results, ATornLastLineIsSkippedAndABadMiddleLineIsAnError) {
  const std::string p = tmp_path("torn.jsonl");
  const std::string a = result_line(0), b = result_line(1);
  write_file_atomic(p, a + "\n" + b + "\n" + b.substr(0, b.size() / 2));
  std::vector<EpisodeRecord> recs;
  ASSERT_NO_THROW(recs = read_results(p));
  ASSERT_EQ(recs.size(), 2u);
  EXPECT_EQ(recs[1].episode, 1);
  write_file_atomic(p, a + "\n" + b);  // a whole record without its newline is read
  EXPECT_EQ(read_results(p).size(), 2u);
  for (const std::string& text : {a + "\n" + b.substr(0, 10) + "\n" + b + "\n", a + "\n" + b.substr(0, 10) + "\n"}) {
    write_file_atomic(p, text);
    try {
      read_results(p);
      ADD_FAILURE() << "read: " << text;
    } catch (const std::runtime_error& e) {
      EXPECT_NE(std::string(e.what()).find(p + ":2"), std::string::npos) << e.what();
    }
  }
}

// `mcil eval`'s results go through a temporary file in the same directory: the old file is kept
// until commit(); a writer given up (an error) removes its temporary file and leaves the old one.
TEST(ResultsWriter, AnExistingFileIsReplacedOnlyAtCommit) {
  namespace fs = std::filesystem;
  const std::string p = tmp_path("replace.jsonl");
  const std::string old = result_line(0) + "\n" + result_line(1) + "\n";
  write_file_atomic(p, old);
  std::string tmp;
  {
    ResultsWriter w(p, false);
    tmp = w.temp_path();
    ASSERT_FALSE(tmp.empty());
    EXPECT_EQ(fs::path(tmp).parent_path(), fs::path(p).parent_path());
    w.write_line(result_line(7));
    EXPECT_TRUE(fs::exists(tmp));
    EXPECT_EQ(read_file(p), old) << "the old results are kept while the run goes on";
  }
  EXPECT_FALSE(fs::exists(tmp));
  EXPECT_EQ(read_file(p), old);
  ResultsWriter w(p, false);
  w.write_line(result_line(7));
  w.commit();
  EXPECT_EQ(read_file(p), result_line(7) + "\n");
  EXPECT_FALSE(fs::exists(w.temp_path()));
}

TEST(ResultsWriter, AppendKeepsTheOldLinesAndDropsATornLastLine) {
  const std::string p = tmp_path("append.jsonl");
  const std::string a = result_line(0), b = result_line(1);
  write_file_atomic(p, a + "\n" + b.substr(0, 20));
  {
    ResultsWriter w(p, true);
    w.write_line(b);
    w.commit();
  }
  EXPECT_EQ(read_file(p), a + "\n" + b + "\n");
  write_file_atomic(p, a);  // a whole last record without its newline: kept, the new line on a line of its own
  {
    ResultsWriter w(p, true);
    w.write_line(b);
    w.commit();
  }
  EXPECT_EQ(read_file(p), a + "\n" + b + "\n");
  std::filesystem::remove(p);
  {
    ResultsWriter w(p, true);
    w.write_line(a);
    w.commit();
  }
  EXPECT_EQ(read_file(p), a + "\n");
}

// /dev/full fails every write with ENOSPC, as a full disk does; not a regular file, it is written
// directly (no temporary file beside it).
TEST(ResultsWriter, AWriteErrorNamesTheFile) {
  ResultsWriter w("/dev/full", false);
  EXPECT_TRUE(w.temp_path().empty());
  try {
    w.write_line(result_line(0));
    ADD_FAILURE() << "no error writing to /dev/full";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("cannot write the results file /dev/full"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("No space left on device"), std::string::npos) << e.what();
  }
}

TEST(Results, WilsonAndTableArithmetic) {
  // reference values of the 95% Wilson interval.
  Interval a = wilson95(8, 10);
  EXPECT_NEAR(a.lo, 0.4902, 5e-4);
  EXPECT_NEAR(a.hi, 0.9433, 5e-4);
  Interval b = wilson95(0, 20);
  EXPECT_NEAR(b.lo, 0.0, 1e-12);
  EXPECT_NEAR(b.hi, 0.1611, 5e-4);
  Interval c = wilson95(50, 50);
  EXPECT_NEAR(c.hi, 1.0, 1e-12);
  EXPECT_NEAR(c.lo, 0.9287, 5e-4);
  // bootstrap of a constant is that constant; of a spread it covers the mean.
  Interval d = bootstrap95({0.5, 0.5, 0.5});
  EXPECT_DOUBLE_EQ(d.lo, 0.5);
  EXPECT_DOUBLE_EQ(d.hi, 0.5);
  Interval e = bootstrap95({0, 1, 0, 1, 1, 0, 1, 1});
  EXPECT_LT(e.lo, 0.625);
  EXPECT_GT(e.hi, 0.625);

  std::vector<EpisodeRecord> recs;
  auto multi = [&](const char* task, bool ok) {
    EpisodeRecord r;
    r.method = "lang";
    r.tasks = {task};
    r.success = {ok};
    recs.push_back(r);
  };
  for (int i = 0; i < 10; ++i) multi("open_drawer", i < 8);
  for (int i = 0; i < 4; ++i) multi("push_red", i < 1);
  EpisodeRecord ch;
  ch.method = "lang";
  ch.kind = EpisodeKind::kChain;
  ch.tasks = {"open_drawer", "push_red"};
  ch.success = {true, false};
  recs.push_back(ch);
  ch.success = {true, true};
  recs.push_back(ch);
  EpisodeRecord lost = ch;
  lost.lost = true;
  recs.push_back(lost);
  EpisodeRecord other = ch;
  other.param_step = 5;  // another parameter version: its own table
  recs.push_back(other);
  const auto s = summarize(recs);
  ASSERT_EQ(s.size(), 2u);
  EXPECT_EQ(s[0].tasks.at("open_drawer").ok, 8);
  EXPECT_EQ(s[0].tasks.at("push_red").n, 4);
  EXPECT_NEAR(s[0].chains.at(2).mean(), 0.75, 1e-12);
  EXPECT_EQ(s[0].chains.at(2).stages_ok, 3);
  EXPECT_EQ(s[0].lost, 1);
  const std::string t = format_table(s[0]);
  EXPECT_NE(t.find("open_drawer         80.0%    8/10   [ 49.0,  94.3]"), std::string::npos) << t;
  EXPECT_NE(t.find("Multi-18            52.5%"), std::string::npos) << t;  // mean of 80% and 25%
  EXPECT_NE(t.find("Chain-2             75.0%"), std::string::npos) << t;
  EXPECT_NE(t.find("lost episodes: 1"), std::string::npos) << t;
}

TEST(Parallel, TwoEvaluatorsSplitWithoutOverlap) {
  std::map<int, int> seen;  // item -> evaluator
  std::map<int, std::string> lines;
  const ParallelReport rep = run_parallel(
      11, 2,
      [](int e) {
        return [e](int i) { return std::to_string(i) + ":" + std::to_string(e) + ":" + std::to_string(::getpid()); };
      },
      [&](int item, int e, const std::string& line) {
        EXPECT_EQ(seen.count(item), 0u) << "item " << item << " twice";
        seen[item] = e;
        lines[item] = line;
      });
  EXPECT_EQ(rep.done, 11);
  EXPECT_TRUE(rep.lost.empty());
  EXPECT_EQ(rep.deaths, 0);
  ASSERT_EQ(seen.size(), 11u);
  std::set<std::string> pids[2];
  for (auto& [i, e] : seen) {
    EXPECT_EQ(e, i % 2);
    EXPECT_EQ(lines[i].substr(0, lines[i].find(':')), std::to_string(i));
    pids[e].insert(lines[i].substr(lines[i].rfind(':') + 1));
  }
  // two separate processes, neither of them this one.
  ASSERT_EQ(pids[0].size(), 1u);
  ASSERT_EQ(pids[1].size(), 1u);
  EXPECT_NE(*pids[0].begin(), *pids[1].begin());
  EXPECT_NE(*pids[0].begin(), std::to_string(::getpid()));
}

TEST(Parallel, KilledEvaluatorLosesOnlyItsInFlightEpisode) {
  std::map<int, int> count;
  const ParallelReport rep = run_parallel(
      12, 2,
      [](int e) {
        return [](int i) {
          if (i == 5) ::raise(SIGKILL);  // evaluator 1 dies while running item 5
          return std::string("ok");
        };
      },
      [&](int item, int, const std::string& line) {
        EXPECT_EQ(line, "ok");
        ++count[item];
      });
  EXPECT_EQ(rep.deaths, 1);
  ASSERT_EQ(rep.lost.size(), 1u);
  EXPECT_EQ(rep.lost[0], 5);
  EXPECT_EQ(rep.done, 11);
  for (int i = 0; i < 12; ++i) EXPECT_EQ(count[i], i == 5 ? 0 : 1) << i;  // 7, 9, 11 went to its replacement
}

TEST(Parallel, EvaluatorThatCannotStartIsReported) {
  const ParallelReport rep = run_parallel(
      4, 2,
      [](int e) -> std::function<std::string(int)> {
        if (e == 1) throw std::runtime_error("no scene");
        return [](int) { return std::string("ok"); };
      },
      [](int, int, const std::string&) {});
  EXPECT_EQ(rep.done, 2);
  std::set<int> lost(rep.lost.begin(), rep.lost.end());
  EXPECT_EQ(lost, (std::set<int>{1, 3}));
}

}  // namespace
}  // namespace mcil::eval
