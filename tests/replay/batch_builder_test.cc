// the batch builder's context datasets beyond relabeled play and scratch language
// (replay/batch_builder.h): lang_pretrained over annotations, demos + language (LangBC),
// task ids, restricted play; and the configs that use them (configs/transfer, langbc,
// restricted, lfp, mcil). tiny synthetic shards; a fake encoder stands in for the pretrained one except in
// the test that checks the real one (skipped when data/encoders/use-lite is not fetched).
#include "replay/batch_builder.h"

#include <gtest/gtest.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <cmath>
#include <filesystem>
#include <map>
#include <set>

#include "lang/phrases.h"
#include "model/model.h"
#include "proto/config.h"
#include "replay/annotations.h"
#include "sim/env.h"
#include "tests/common/temp_dir.h"

namespace mcil::replay {
namespace {

namespace fs = std::filesystem;

struct TempDir : mcil::testing::TempDir {
  TempDir() : mcil::testing::TempDir("mcil_bb_test") {}
};

// state[10] holds a frame id unique over every shard of a test: a batch row names its frames.
constexpr int kIdDim = 10;

void write_shard(const std::string& path, const std::vector<int>& lengths, float id0,
                 const std::vector<proto::Episode>& metas) {
  ShardWriter w(path, 0);
  float s[kShardStateDim], a[kShardActionDim];
  float id = id0;
  for (size_t e = 0; e < lengths.size(); ++e) {
    for (int t = 0; t < lengths[e]; ++t, id += 1) {
      for (int i = 0; i < kShardStateDim; ++i) s[i] = 0.01f * float(i) + 0.001f * float(t % 7);
      s[kIdDim] = id;
      for (int i = 0; i < kShardActionDim; ++i) a[i] = s[i] + 0.02f * float((t + i) % 5);
      w.add_frame(s, a, nullptr);
    }
    w.end_episode(metas[e]);
  }
  w.finish({});
}

proto::Episode play_meta() {
  proto::Episode m;
  m.set_mode("play");
  return m;
}
proto::Episode demo_meta(const char* task, int index) {
  proto::Episode m;
  m.set_mode("demo");
  m.set_task(task);
  m.set_demo_index(index);
  m.set_success(true);
  return m;
}

// a deterministic stand-in for the pretrained encoder: a hash of the text spread over dim floats.
class FakeEncoder : public SentenceEncoder {
 public:
  int dim() const override { return 512; }
  std::string name() const override { return "fake"; }
  std::string id() const override { return "fake:1"; }
  void encode(std::string_view text, float* out) override {
    ++calls;
    uint64_t h = 1469598103934665603ull;
    for (char c : text) h = (h ^ uint8_t(c)) * 1099511628211ull;
    Rng r(h);
    for (int i = 0; i < 512; ++i) out[i] = float(r.uniform() - 0.5);
  }
  std::vector<float> of(std::string_view text) {
    std::vector<float> v(512);
    encode(text, v.data());
    --calls;
    return v;
  }
  std::atomic<int> calls{0};
};

// play: 2 shards of 2 episodes (600 frames in all); demos: 6 demos of 3 tasks (40..70 frames);
// 30 annotations of the play windows, 5 distinct instructions.
struct Data {
  TempDir tmp;
  std::string play = tmp / "play", demos = tmp / "demos", ann = tmp / "ann.bin";
  int demo_frames = 0;
  std::vector<std::string> texts = {"open the drawer", "push the red button", "lift the block",
                                    "close the sliding door", "turn the light on"};
  Data() {
    fs::create_directories(play);
    fs::create_directories(demos);
    write_shard(play + "/play-a000-00000.shard", {200, 100}, 0, {play_meta(), play_meta()});
    write_shard(play + "/play-a000-00001.shard", {150, 150}, 300, {play_meta(), play_meta()});
    const std::vector<int> dl = {40, 55, 70, 48, 63, 41};
    write_shard(demos + "/demo-open_drawer-000.shard", {dl[0], dl[1]}, 10000,
                {demo_meta("open_drawer", 0), demo_meta("open_drawer", 1)});
    write_shard(demos + "/demo-push_red-000.shard", {dl[2], dl[3]}, 20000,
                {demo_meta("push_red", 0), demo_meta("push_red", 1)});
    write_shard(demos + "/demo-grasp_lift-000.shard", {dl[4], dl[5]}, 30000,
                {demo_meta("grasp_lift", 0), demo_meta("grasp_lift", 1)});
    for (int n : dl) demo_frames += n;
    const ShardSet set = ShardSet::open_dir(play);
    proto::AnnotationSet a;
    for (size_t s = 0; s < set.num_shards(); ++s) {
      auto* sh = a.add_shards();
      sh->set_name(set.shard_name(s));
      sh->set_states_crc32(set.shard(s).header().states().crc32());
      sh->set_frames(set.shard(s).frames());
    }
    for (int i = 0; i < 30; ++i) {
      auto* x = a.add_annotations();
      x->set_shard(i % 2);
      x->set_episode((i / 2) % 2);
      x->set_start(2 * i);
      x->set_length(16 + i % 17);
      x->set_instruction(texts[i % texts.size()]);
      x->set_label("open_drawer");
    }
    write_annotations(ann, a);
  }
  proto::Config config(const std::vector<std::pair<std::string, std::string>>& datasets) const {
    proto::Config c = load_config("cpu");
    c.mutable_model()->set_control_stride(1);  // consecutive frames; ControlStride* sets its own
    c.mutable_replay()->set_play_dir(play);
    c.mutable_replay()->set_demo_dir(demos);
    c.mutable_replay()->set_annotations(ann);
    c.mutable_lang()->set_embedding_cache("");
    c.mutable_train()->clear_datasets();
    for (const auto& [goal, windows] : datasets) {
      auto* d = c.mutable_train()->add_datasets();
      d->set_name(goal + "_" + windows);
      d->set_goal(goal);
      d->set_windows(windows);
    }
    return c;
  }
};

bool same_batch(const model::Batch& x, const model::Batch& y) {
  return x.lengths == y.lengths && x.states == y.states && x.actions == y.actions && x.lang_embed == y.lang_embed &&
         x.task_ids == y.task_ids && x.tokens == y.tokens && x.goal_states == y.goal_states;
}

TEST(BatchBuilder, LangPretrainedGoalIsTheEmbeddingOfEachWindowsInstruction) {
  Data data;
  FakeEncoder enc;
  const proto::Config cfg = data.config({{"state", "play"}, {"lang_pretrained", "annotations"}});
  BatchBuilder bb(cfg, nullptr, 5, 0, &enc);
  EXPECT_EQ(enc.calls.load(), int(data.texts.size())) << "each distinct instruction is embedded once";
  ASSERT_EQ(bb.num_windows(1), 30u);
  EXPECT_EQ(bb.goal(1), model::GoalKind::kLangPretrained);
  // (first frame id, length) -> instruction
  const ShardSet set = ShardSet::open_dir(data.play);
  const proto::AnnotationSet ann = read_annotations(data.ann);
  std::map<std::pair<float, int>, std::string> text_of;
  for (int i = 0; i < ann.annotations_size(); ++i) {
    const Window w = resolve_annotation(ann, i, set);
    text_of[{set.frames(size_t(w.episode), w.start, 1).states[kIdDim], w.length}] = ann.annotations(i).instruction();
  }
  const int B = 12, T = cfg.train().window_max();
  model::Batch b, again;
  bb.set_step(3);
  bb.build(1, B, b);
  ASSERT_EQ(b.B, B);
  ASSERT_EQ(b.T, T);
  ASSERT_EQ(b.goal, model::GoalKind::kLangPretrained);
  ASSERT_EQ(b.lang_embed.size(), size_t(B) * 512);
  ASSERT_EQ(b.actions.size(), size_t(B) * T * model::kActionDim);
  std::set<std::string> seen;
  for (int r = 0; r < B; ++r) {
    const auto it = text_of.find({b.states[size_t(r) * T * model::kStateDim + kIdDim], b.lengths[r]});
    ASSERT_NE(it, text_of.end()) << "row " << r << " is no annotated window";
    const std::vector<float> want = enc.of(it->second);
    EXPECT_TRUE(std::equal(want.begin(), want.end(), b.lang_embed.begin() + size_t(r) * 512)) << "row " << r;
    seen.insert(it->second);
  }
  EXPECT_GT(seen.size(), 1u);
  // a pure function of (seed, stream, step, dataset)
  BatchBuilder bb2(cfg, nullptr, 5, 0, &enc);
  bb2.set_step(3);
  bb2.build(1, B, again);
  EXPECT_TRUE(same_batch(b, again));
  bb2.set_step(4);
  bb2.build(1, B, again);
  EXPECT_FALSE(same_batch(b, again));
  model::BatchShape shape;
  shape.max_B = B;
  shape.vocab = 512;
  EXPECT_NO_THROW(model::check_batch(b, shape));
}

TEST(BatchBuilder, DemoLangPairsEachDemoWithATrainingPhrasingOfItsTask) {
  Data data;
  FakeEncoder enc;
  const proto::Config cfg =
      data.config({{"lang_pretrained", "demos"}, {"task_id", "demos"}, {"lang_scratch", "demos"}});
  const lang::Tokenizer tok = training_tokenizer(cfg);
  BatchBuilder bb(cfg, &tok, 9, 1, &enc);
  EXPECT_EQ(bb.num_frames(0), data.demo_frames);
  const ShardSet set = ShardSet::open_dir(data.demos);
  const lang::Phrasebook& pb = lang::Phrasebook::get();
  // episode of a frame id
  auto episode_of = [&](float id) -> int64_t {
    for (size_t e = 0; e < set.num_episodes(); ++e) {
      const FrameSpan f = set.frames(e, 0, set.episode(e).frames);
      if (id >= f.states[kIdDim] && id <= f.states[size_t(f.count - 1) * kShardStateDim + kIdDim]) return int64_t(e);
    }
    return -1;
  };
  for (size_t e = 0; e < set.num_episodes(); ++e) {
    const std::string& text = bb.demo_instruction(0, int64_t(e));
    const auto task = sim::task_from_name(set.episode_meta(e).task());
    ASSERT_TRUE(task);
    const auto& train = pb.train(*task);
    EXPECT_TRUE(std::binary_search(train.begin(), train.end(), text))
        << "'" << text << "' is no training phrasing of " << set.episode_meta(e).task();
  }
  const int B = 16, T = cfg.train().window_max();
  model::Batch b, t, s;
  bb.set_step(0);
  bb.build(0, B, b);
  bb.build(1, B, t);
  bb.build(2, B, s);
  ASSERT_EQ(b.goal, model::GoalKind::kLangPretrained);
  ASSERT_EQ(t.goal, model::GoalKind::kTaskId);
  ASSERT_EQ(s.goal, model::GoalKind::kLangScratch);
  ASSERT_EQ(t.task_ids.size(), size_t(B));
  for (int r = 0; r < B; ++r) {
    const float* st = &b.states[size_t(r) * T * model::kStateDim];
    const int64_t e = episode_of(st[kIdDim]);
    ASSERT_GE(e, 0);
    // the whole window inside that demo, frames consecutive
    EXPECT_EQ(episode_of(st[size_t(b.lengths[r] - 1) * model::kStateDim + kIdDim]), e);
    EXPECT_GE(b.lengths[r], cfg.train().window_min());
    const std::vector<float> want = enc.of(bb.demo_instruction(0, e));
    EXPECT_TRUE(std::equal(want.begin(), want.end(), b.lang_embed.begin() + size_t(r) * 512)) << "row " << r;
    // the task-id and scratch datasets draw their own windows: check their goals against their rows
    const int64_t et = episode_of(t.states[size_t(r) * T * model::kStateDim + kIdDim]);
    ASSERT_GE(et, 0);
    EXPECT_EQ(t.task_ids[r], int(*sim::task_from_name(set.episode_meta(size_t(et)).task())));
    const int64_t es = episode_of(s.states[size_t(r) * T * model::kStateDim + kIdDim]);
    ASSERT_GE(es, 0);
    std::vector<int32_t> ids(size_t(s.L), 0);
    const int n = tok.encode_padded(bb.demo_instruction(0, es), ids.data(), s.L);
    EXPECT_EQ(s.token_lengths[r], n);
    EXPECT_TRUE(std::equal(ids.begin(), ids.end(), s.tokens.begin() + size_t(r) * s.L)) << "row " << r;
  }
  BatchBuilder bb2(cfg, &tok, 9, 1, &enc);
  model::Batch b2;
  bb2.set_step(0);
  bb2.build(0, B, b2);
  EXPECT_TRUE(same_batch(b, b2));
}

TEST(BatchBuilder, RestrictedPlayDrawsFromAFixedSubsampleOfTheDemoSetsSize) {
  Data data;
  proto::Config cfg = data.config({{"state", "play"}, {"state", "play"}});
  cfg.mutable_train()->mutable_datasets(1)->set_match_demo_frames(true);
  BatchBuilder a(cfg, nullptr, 1, 0), b(cfg, nullptr, 2, 0);
  EXPECT_EQ(a.num_frames(0), 600);
  EXPECT_EQ(a.num_frames(1), data.demo_frames);
  EXPECT_EQ(a.num_windows(1), b.num_windows(1)) << "the subsample does not depend on the run's seed";
  EXPECT_LT(a.num_windows(1), a.num_windows(0));
  // every frame the restricted windows touch, over many batches of two differently seeded builders
  std::set<float> frames;
  model::Batch x;
  const int T = cfg.train().window_max();
  for (BatchBuilder* bb : {&a, &b})
    for (int step = 0; step < 40; ++step) {
      bb->set_step(step);
      bb->build(1, 32, x);
      for (int r = 0; r < 32; ++r) {
        const float* st = &x.states[size_t(r) * T * model::kStateDim];
        for (int t = 0; t < x.lengths[r]; ++t) {
          frames.insert(st[size_t(t) * model::kStateDim + kIdDim]);
          if (t) {
            ASSERT_EQ(st[size_t(t) * model::kStateDim + kIdDim], st[size_t(t - 1) * model::kStateDim + kIdDim] + 1);
          }
        }
      }
    }
  EXPECT_LE(int(frames.size()), data.demo_frames);
  EXPECT_GT(int(frames.size()), data.demo_frames / 2);
  // an explicit budget
  cfg.mutable_train()->mutable_datasets(1)->set_match_demo_frames(false);
  cfg.mutable_train()->mutable_datasets(1)->set_max_frames(100);
  EXPECT_EQ(BatchBuilder(cfg, nullptr, 1, 0).num_frames(1), 100);
}

// model.control_stride N: a window of L policy steps holds every N-th recorded frame, each step's
// action is the target commanded on the last frame before the next observation (frame t*N + N-1),
// and the goal is the last observed frame.
TEST(BatchBuilder, ControlStrideTakesEveryNthFrameAndTheLastActionBeforeTheNext) {
  Data data;
  proto::Config cfg = data.config({{"state", "play"}, {"lang_scratch", "annotations"}});
  const int N = 3;
  cfg.mutable_model()->set_control_stride(N);
  const lang::Tokenizer tok = training_tokenizer(cfg);
  BatchBuilder bb(cfg, &tok, 7, 0);
  const ShardSet set = ShardSet::open_dir(data.play);
  // frame id -> (episode, frame) of the set
  std::map<int, std::pair<size_t, int32_t>> where;
  for (size_t e = 0; e < set.num_episodes(); ++e) {
    const int32_t n = set.episode(e).frames;
    const FrameSpan f = set.frames(e, 0, n);
    for (int32_t t = 0; t < n; ++t) where[int(f.states[size_t(t) * kShardStateDim + kIdDim])] = {e, t};
  }
  const sim::ActionBounds& ab = sim::action_bounds();
  const model::ActionQuantizer q = model::action_quantizer(cfg.model(), ab.lo, ab.hi);
  const int T = cfg.train().window_max(), wmin = cfg.train().window_min();
  model::Batch x;
  std::set<int> lengths;
  int telling = 0;
  for (int k = 0; k < 2; ++k)
    for (int step = 0; step < 10; ++step) {
      bb.set_step(step);
      bb.build(k, 16, x);
      ASSERT_EQ(x.T, T);
      for (int r = 0; r < 16; ++r) {
        const int L = x.lengths[r];
        lengths.insert(L);
        if (k == 0) {
          ASSERT_GE(L, wmin);
        } else {
          ASSERT_GE(L, 16 / N);  // the fixture's annotations are 16..32 recorded frames
        }
        ASSERT_LE(L, T);
        const float* st = &x.states[size_t(r) * T * model::kStateDim];
        const int id0 = int(st[kIdDim]);
        ASSERT_TRUE(where.count(id0));
        const auto [e, f0] = where.at(id0);
        for (int t = 0; t < L; ++t) {
          ASSERT_EQ(int(st[size_t(t) * model::kStateDim + kIdDim]), id0 + N * t) << "row " << r << " step " << t;
          const FrameSpan f = set.frames(e, f0 + N * t, N);
          int32_t want[model::kActionDim], first[model::kActionDim];
          q.quantize(f.actions + size_t(N - 1) * kShardActionDim, f.states, want);
          q.quantize(f.actions, f.states, first);
          for (int j = 0; j < model::kActionDim; ++j) {
            ASSERT_EQ(x.actions[(size_t(r) * T + t) * model::kActionDim + j], want[j]) << "row " << r << " step " << t;
            telling += first[j] != want[j];
          }
        }
        if (k == 0) {
          for (int i = 0; i < model::kStateDim; ++i) {
            ASSERT_EQ(x.goal_states[size_t(r) * model::kStateDim + i], st[size_t(L - 1) * model::kStateDim + i]);
          }
        }
      }
    }
  EXPECT_GT(lengths.size(), 5u) << "window lengths vary";
  EXPECT_GT(telling, 100) << "the actions of frames t*N and t*N+N-1 differ often enough to tell them apart";
  // a play window needs window_min * N recorded frames: an episode set shorter than that holds none
  cfg.mutable_model()->set_control_stride(30);
  EXPECT_THROW(BatchBuilder(cfg, &tok, 7, 0), std::exception);
}

// model.obs "pixels": every step's image is its frame's image from the (memory-mapped) shard, its
// proprio the frame's state[0,8), the goal the last step's image + proprio; with a stride too.
// a state-only shard, a wrong image size and a "state" goal are refused with a message.
TEST(BatchBuilder, PixelObservationsComeFromTheShardsImages) {
  TempDir tmp;
  const int S = 8;
  const size_t F = size_t(S) * S * 3;
  const std::string play = tmp / "play";
  fs::create_directories(play);
  {
    ShardWriter w(play + "/play-a000-00000.shard", S);
    float st[kShardStateDim], a[kShardActionDim];
    std::vector<uint8_t> px(F);
    for (int t = 0; t < 300; ++t) {
      for (int i = 0; i < kShardStateDim; ++i) st[i] = 0.01f * float(i) + 0.001f * float(t % 7);
      st[kIdDim] = float(t);
      for (int i = 0; i < kShardActionDim; ++i) a[i] = st[i];
      for (size_t i = 0; i < F; ++i) px[i] = uint8_t((t * 7 + int(i)) % 251);  // frame t's image,
      px[0] = uint8_t(t % 256), px[1] = uint8_t(t / 256);                      // named by its first 2 bytes
      w.add_frame(st, a, px.data());
    }
    w.end_episode(play_meta());
    w.finish({});
  }
  proto::Config cfg = load_config("cpu");
  cfg.mutable_model()->set_obs("pixels");
  cfg.mutable_sim()->set_pixels(true);
  cfg.mutable_sim()->set_image_size(S);
  cfg.mutable_replay()->set_play_dir(play);
  cfg.mutable_train()->clear_datasets();
  auto* d = cfg.mutable_train()->add_datasets();
  d->set_name("play_image");
  d->set_goal("image");
  for (int N : {1, 3}) {
    cfg.mutable_model()->set_control_stride(N);
    BatchBuilder bb(cfg, nullptr, 3, 0);
    model::Batch x, y;
    bb.set_step(4);
    bb.build(0, 6, x);
    bb.set_step(4);
    bb.build(0, 6, y);
    EXPECT_TRUE(x.pixels == y.pixels && x.proprio == y.proprio && x.goal_pixels == y.goal_pixels)
        << "a batch is a function of its step";
    const int T = x.T;
    ASSERT_EQ(x.image_size, S);
    ASSERT_EQ(x.pixels.size(), size_t(6) * T * F);
    ASSERT_EQ(x.goal, model::GoalKind::kObs);
    for (int r = 0; r < 6; ++r) {
      const int L = x.lengths[r];
      // proprio holds no frame id (state[10] is not proprio): the first image names the frame
      const uint8_t* img0 = &x.pixels[size_t(r) * T * F];
      const int t0 = img0[0] + 256 * img0[1];
      ASSERT_LT(t0 + N * (L - 1), 300);
      for (int t = 0; t < L; ++t) {
        const int fr = t0 + N * t;
        const uint8_t* img = &x.pixels[(size_t(r) * T + t) * F];
        ASSERT_EQ(img[0] + 256 * img[1], fr) << "row " << r << " step " << t;
        for (size_t i = 2; i < F; i += 37)
          ASSERT_EQ(img[i], uint8_t((fr * 7 + int(i)) % 251)) << "row " << r << " step " << t;
        for (int i = 0; i < model::kProprioDim; ++i)
          ASSERT_FLOAT_EQ(x.proprio[(size_t(r) * T + t) * model::kProprioDim + i],
                          0.01f * float(i) + 0.001f * float(fr % 7));
      }
      ASSERT_TRUE(std::equal(&x.goal_pixels[r * F], &x.goal_pixels[r * F] + F, &x.pixels[(size_t(r) * T + L - 1) * F]));
      ASSERT_TRUE(std::equal(&x.goal_proprio[size_t(r) * 8], &x.goal_proprio[size_t(r) * 8] + 8,
                             &x.proprio[(size_t(r) * T + L - 1) * model::kProprioDim]));
    }
  }
  cfg.mutable_model()->set_control_stride(1);
  auto message = [](const proto::Config& c) {
    try {
      BatchBuilder bb(c, nullptr, 1, 0);
    } catch (const std::exception& e) {
      return std::string(e.what());
    }
    return std::string("no error");
  };
  proto::Config wrong_size = cfg;
  wrong_size.mutable_sim()->set_image_size(16);
  EXPECT_NE(message(wrong_size).find("sim.image_size is 16"), std::string::npos) << message(wrong_size);
  proto::Config state_goal = cfg;
  state_goal.mutable_train()->mutable_datasets(0)->set_goal("state");
  EXPECT_NE(message(state_goal).find("goal is \"image\""), std::string::npos) << message(state_goal);
  Data data;  // state-only shards
  proto::Config no_pixels = cfg;
  no_pixels.mutable_replay()->set_play_dir(data.play);
  EXPECT_NE(message(no_pixels).find("holds no pixels"), std::string::npos) << message(no_pixels);
  proto::Config image_goal_state_model = data.config({{"image", "play"}});
  EXPECT_NE(message(image_goal_state_model).find("needs model.obs"), std::string::npos)
      << message(image_goal_state_model);
}

// label_balance: 27 annotations of one label, 3 of another. As annotated (0) the rare label is
// a tenth of the draws; balanced over labels (1) it is half; the weights n^-balance between.
TEST(BatchBuilder, LabelBalanceDrawsRareLabelsAsOftenAsAsked) {
  Data data;
  FakeEncoder enc;
  proto::AnnotationSet ann = read_annotations(data.ann);
  for (int i = 0; i < ann.annotations_size(); ++i) {
    const bool rare = i % 10 == 0;
    ann.mutable_annotations(i)->set_label(rare ? "grasp_lift" : "open_drawer");
    ann.mutable_annotations(i)->set_instruction(rare ? "lift the block" : "open the drawer");
  }
  write_annotations(data.ann, ann);
  const std::vector<float> rare_row = enc.of("lift the block");
  auto rare_share = [&](float balance) {
    proto::Config cfg = data.config({{"lang_pretrained", "annotations"}});
    cfg.mutable_train()->mutable_datasets(0)->set_label_balance(balance);
    BatchBuilder bb(cfg, nullptr, 7, 0, &enc);
    const int B = 32, steps = 100;
    int rare = 0;
    model::Batch b;
    for (int step = 0; step < steps; ++step) {
      bb.set_step(step);
      bb.build(0, B, b);
      for (int r = 0; r < B; ++r)
        rare += std::equal(rare_row.begin(), rare_row.end(), b.lang_embed.begin() + size_t(r) * 512);
    }
    return double(rare) / (B * steps);
  };
  // 3,200 draws each: a binomial sd of at most 0.009.
  EXPECT_NEAR(rare_share(0.0f), 0.1, 0.03);
  EXPECT_NEAR(rare_share(1.0f), 0.5, 0.04);
  // 0.5: weights 27^0.5 against 3^0.5, a rare share of 1/(1+3) = 0.25.
  EXPECT_NEAR(rare_share(0.5f), 0.25, 0.04);
  proto::Config bad = data.config({{"lang_pretrained", "annotations"}});
  bad.mutable_train()->mutable_datasets(0)->set_label_balance(std::nanf(""));
  EXPECT_THROW(BatchBuilder(bad, nullptr, 7, 0, &enc), std::invalid_argument);
  bad.mutable_train()->mutable_datasets(0)->set_label_balance(1.5f);
  EXPECT_THROW(BatchBuilder(bad, nullptr, 7, 0, &enc), std::invalid_argument);
  bad = data.config({{"state", "play"}});
  bad.mutable_train()->mutable_datasets(0)->set_label_balance(0.5f);
  EXPECT_THROW(BatchBuilder(bad, nullptr, 7, 0, &enc), std::invalid_argument);
}

// train.max_annotations (paper Fig. 15): both language datasets draw from exactly the N kept
// annotated windows, each row with its own window's instruction; the subsets of 5 < 10 < 20 are
// nested and the ones kept_annotations names; 0 or a cap past the file's 30 keeps all.
TEST(BatchBuilder, MaxAnnotationsKeepsAFixedNestedSubsetOfTheLanguageWindows) {
  Data data;
  FakeEncoder enc;
  proto::AnnotationSet ann = read_annotations(data.ann);
  for (int i = 0; i < ann.annotations_size(); ++i)  // one instruction per annotation: a row names its annotation
    ann.mutable_annotations(i)->set_instruction(data.texts[size_t(i) % data.texts.size()] + " " + std::to_string(i));
  write_annotations(data.ann, ann);
  const int n = ann.annotations_size();
  const ShardSet set = ShardSet::open_dir(data.play);
  std::map<std::pair<float, int>, int> index_of;  // (first frame id, length) -> annotation
  for (int i = 0; i < n; ++i) {
    const Window w = resolve_annotation(ann, i, set);
    index_of[{set.frames(size_t(w.episode), w.start, 1).states[kIdDim], w.length}] = i;
  }
  ASSERT_EQ(index_of.size(), size_t(n)) << "the test's annotated windows are distinct";
  const proto::Config base = data.config({{"lang_scratch", "annotations"}, {"lang_pretrained", "annotations"}});
  const lang::Tokenizer tok = training_tokenizer(base);
  const int B = 16, T = base.train().window_max();
  // the annotations the rows of 40 batches of each dataset came from, checking every row's goal
  auto drawn = [&](int64_t cap) {
    proto::Config cfg = base;
    cfg.mutable_train()->set_max_annotations(cap);
    BatchBuilder bb(cfg, &tok, 9, 0, &enc);
    const uint64_t kept = cap == 0 || cap > n ? uint64_t(n) : uint64_t(cap);
    EXPECT_EQ(bb.num_windows(0), kept);
    EXPECT_EQ(bb.num_windows(1), kept);
    std::set<int> seen[2];
    model::Batch b;
    for (int step = 0; step < 40; ++step) {
      bb.set_step(step);
      for (int k = 0; k < 2; ++k) {
        bb.build(k, B, b);
        for (int r = 0; r < B; ++r) {
          const auto it = index_of.find({b.states[size_t(r) * T * model::kStateDim + kIdDim], b.lengths[r]});
          if (it == index_of.end()) {
            ADD_FAILURE() << "cap " << cap << ", dataset " << k << ", row " << r << " is no annotated window";
            continue;
          }
          const std::string& text = ann.annotations(it->second).instruction();
          if (k == 0) {
            std::vector<int32_t> ids(size_t(b.L));
            EXPECT_EQ(b.token_lengths[r], tok.encode_padded(text, ids.data(), b.L));
            EXPECT_TRUE(std::equal(ids.begin(), ids.end(), b.tokens.begin() + size_t(r) * b.L)) << text;
          } else {
            const std::vector<float> want = enc.of(text);
            EXPECT_TRUE(std::equal(want.begin(), want.end(), b.lang_embed.begin() + size_t(r) * 512)) << text;
          }
          seen[k].insert(it->second);
        }
      }
    }
    // 640 draws per dataset from at most 30 windows: every kept one is seen (misses ~1e-8)
    EXPECT_EQ(seen[0].size(), size_t(kept)) << "cap " << cap;
    EXPECT_EQ(seen[0], seen[1]) << "every language dataset keeps the same subset";
    return seen[0];
  };
  const std::set<int> s5 = drawn(5), s10 = drawn(10), s20 = drawn(20), all = drawn(0);
  EXPECT_TRUE(std::includes(s10.begin(), s10.end(), s5.begin(), s5.end()));
  EXPECT_TRUE(std::includes(s20.begin(), s20.end(), s10.begin(), s10.end()));
  const std::vector<int> k10 = kept_annotations(n, 10, 0);
  EXPECT_EQ(s10, std::set<int>(k10.begin(), k10.end()));
  EXPECT_EQ(all.size(), size_t(n));
  EXPECT_EQ(drawn(1000), all) << "a cap past the file keeps every annotation";
  // the subset seed picks another subset of the same size
  proto::Config other = base;
  other.mutable_train()->set_max_annotations(10);
  other.mutable_train()->set_annotation_subset_seed(1);
  EXPECT_EQ(BatchBuilder(other, &tok, 9, 0, &enc).num_windows(0), 10u);
  EXPECT_NE(kept_annotations(n, 10, 1), k10);
  proto::Config bad = base;
  bad.mutable_train()->set_max_annotations(-1);
  EXPECT_THROW(BatchBuilder(bad, &tok, 9, 0, &enc), std::invalid_argument);
}

TEST(BatchBuilder, BadDatasetsAreRefusedWithAMessage) {
  Data data;
  FakeEncoder enc;
  auto message = [&](const proto::Config& cfg) -> std::string {
    try {
      BatchBuilder bb(cfg, nullptr, 1, 0, &enc);
    } catch (const std::exception& e) {
      return e.what();
    }
    return "(no error)";
  };
  EXPECT_NE(message(data.config({{"task_id", "play"}})).find("task_id needs windows demos"), std::string::npos);
  EXPECT_NE(message(data.config({{"lang_pretrained", "play"}})).find("language goal needs"), std::string::npos);
  EXPECT_NE(message(data.config({{"state", "bogus"}})).find("windows \"bogus\""), std::string::npos);
  proto::Config c = data.config({{"lang_pretrained", "demos"}});
  c.mutable_replay()->set_demo_dir(data.play);  // play shards only
  EXPECT_NE(message(c).find("holds no demonstration"), std::string::npos);
  c = data.config({{"lang_pretrained", "annotations"}});
  c.mutable_model()->set_pretrained_dim(256);
  EXPECT_NE(message(c).find("model.pretrained_dim is 256"), std::string::npos);
}

TEST(BatchBuilder, MissingEncoderDirectoryNamesItAndTheFetchScript) {
  Data data;
  proto::Config cfg = data.config({{"state", "play"}, {"lang_pretrained", "annotations"}});
  const std::string dir = data.tmp / "no-encoder-here";
  cfg.mutable_lang()->set_pretrained_dir(dir);
  try {
    BatchBuilder bb(cfg, nullptr, 1, 0);
    FAIL() << "no error for a missing encoder directory";
  } catch (const std::runtime_error& e) {
    const std::string m = e.what();
    EXPECT_NE(m.find(dir), std::string::npos) << m;
    EXPECT_NE(m.find("deploy/fetch-encoder.sh"), std::string::npos) << m;
    EXPECT_NE(m.find("lang_pretrained_annotations"), std::string::npos) << m;  // the dataset
  }
}

TEST(BatchBuilder, RealEncoderEmbeddingsReachTheBatchAndTheCacheFile) {
  const std::string dir = MCIL_SOURCE_DIR "/data/encoders/use-lite";
  if (!fs::exists(dir + "/model.json")) GTEST_SKIP() << dir << " not fetched (deploy/fetch-encoder.sh)";
  Data data;
  proto::Config cfg = data.config({{"state", "play"}, {"lang_pretrained", "annotations"}});
  cfg.mutable_lang()->set_pretrained_dir(dir);
  cfg.mutable_lang()->set_embedding_cache(data.tmp / "emb.cache");
  model::Batch b;
  {
    BatchBuilder bb(cfg, nullptr, 1, 0);
    bb.build(1, 8, b);
  }
  ASSERT_TRUE(fs::exists(data.tmp / "emb.cache")) << "the embeddings are kept for the next run";
  // an independently opened encoder behind the same cache file: every instruction is a hit
  CachedSentenceEncoder enc(open_sentence_encoder(dir), data.tmp / "emb.cache");
  std::vector<std::vector<float>> want;
  for (const auto& t : data.texts) {
    want.emplace_back(512);
    enc.encode(t, want.back().data());
  }
  EXPECT_EQ(enc.hits(), int64_t(data.texts.size()));
  // and the cached vectors are the encoder's own
  std::vector<float> fresh(512);
  enc.inner().encode(data.texts[0], fresh.data());
  EXPECT_GT(cosine(fresh.data(), want[0].data(), 512), 0.9999f);
  for (int r = 0; r < 8; ++r) {
    float best = -1;
    for (const auto& w : want) best = std::max(best, cosine(w.data(), &b.lang_embed[size_t(r) * 512], 512));
    EXPECT_GT(best, 0.9999f) << "row " << r << " is the embedding of one of the instructions";
  }
}

TEST(BatchBuilder, AWarmedCacheHoldsEveryInstructionOfThePretrainedDatasets) {
  const std::string dir = MCIL_SOURCE_DIR "/data/encoders/use-lite";
  if (!fs::exists(dir + "/model.json")) GTEST_SKIP() << dir << " not fetched (deploy/fetch-encoder.sh)";
  Data data;
  proto::Config cfg = data.config({{"state", "play"}, {"lang_pretrained", "annotations"}});
  cfg.mutable_lang()->set_pretrained_dir(dir);
  proto::Config memory_only = cfg;
  memory_only.mutable_lang()->set_embedding_cache("");
  EXPECT_EQ(warm_embedding_cache(memory_only), 0) << "nothing to keep without a cache file";
  EXPECT_EQ(warm_embedding_cache(data.config({{"state", "play"}})), 0) << "no pretrained dataset";
  cfg.mutable_lang()->set_embedding_cache(data.tmp / "warm.cache");
  EXPECT_EQ(warm_embedding_cache(cfg), 1);
  ASSERT_TRUE(fs::exists(data.tmp / "warm.cache"));
  CachedSentenceEncoder enc(open_sentence_encoder(dir), data.tmp / "warm.cache");
  std::vector<float> v(512);
  for (const auto& t : data.texts) enc.encode(t, v.data());
  EXPECT_EQ(enc.hits(), int64_t(data.texts.size()));
  EXPECT_EQ(enc.misses(), 0);
}

TEST(BatchBuilder, TheTransferLangBcAndRestrictedConfigsParseAndValidate) {
  for (const char* name : {"transfer", "langbc", "restricted", "lfp", "mcil"}) {
    SCOPED_TRACE(name);
    proto::Config c;
    ASSERT_NO_THROW(c = load_config(name));
    EXPECT_EQ(c.name(), name);
    EXPECT_GT(c.train().datasets_size(), 0);
  }
  const proto::Config t = load_config("transfer");
  bool pre = false;
  for (const auto& d : t.train().datasets()) pre |= d.goal() == "lang_pretrained";
  EXPECT_TRUE(pre) << "TransferLangLfP conditions on the pretrained embedding";
  EXPECT_EQ(t.lang().encoder(), "pretrained");
  const proto::Config bc = load_config("langbc");
  for (const auto& d : bc.train().datasets()) EXPECT_EQ(d.windows(), "demos") << d.name();
  const proto::Config r = load_config("restricted");
  bool restricted = false;
  for (const auto& d : r.train().datasets()) restricted |= d.match_demo_frames();
  EXPECT_TRUE(restricted);
  const proto::Config lfp = load_config("lfp");
  ASSERT_EQ(lfp.train().datasets_size(), 1);
  EXPECT_EQ(lfp.train().datasets(0).goal(), "state") << "LfP: goal states only";
}

// what `mcil run` collects and annotates for each method config (deploy/run.cc): the datasets'
// windows decide, "" resolved by goal as the builder resolves it.
TEST(BatchBuilder, DataNeedsOfEveryMethodConfigFollowItsDatasetsWindows) {
  struct Want {
    const char* config;
    bool play, annotations, demos;
  };
  for (const Want& w :
       {Want{"cpu", true, true, false}, Want{"transfer", true, true, false}, Want{"lfp", true, false, false},
        Want{"langbc", false, false, true}, Want{"restricted", true, true, true}, Want{"mcil", true, true, true},
        Want{"paper", true, true, false}}) {
    SCOPED_TRACE(w.config);
    const DataNeeds n = data_needs(load_config(w.config));
    EXPECT_EQ(n.play, w.play);
    EXPECT_EQ(n.annotations, w.annotations);
    EXPECT_EQ(n.demos, w.demos);
  }
  proto::DatasetConfig dc;
  dc.set_goal("state");
  EXPECT_EQ(dataset_windows(dc), "play");
  dc.set_goal("image");
  EXPECT_EQ(dataset_windows(dc), "play");
  dc.set_goal("lang_scratch");
  EXPECT_EQ(dataset_windows(dc), "annotations");
  dc.set_goal("lang_pretrained");
  EXPECT_EQ(dataset_windows(dc), "annotations");
  dc.set_goal("task_id");
  EXPECT_EQ(dataset_windows(dc), "demos");
  dc.set_windows("demos");
  dc.set_goal("state");
  EXPECT_EQ(dataset_windows(dc), "demos");
  // a dataset with its own source reads no replay.* path, except that annotation windows lie in
  // replay.play_dir's shards whatever file holds them
  auto needs_of = [](const char* goal, const char* windows, const char* source) {
    proto::Config c;
    proto::DatasetConfig* d = c.mutable_train()->add_datasets();
    d->set_name("d");
    d->set_goal(goal);
    d->set_windows(windows);
    d->set_source(source);
    return data_needs(c);
  };
  DataNeeds n = needs_of("state", "play", "elsewhere/play");
  EXPECT_FALSE(n.play || n.annotations || n.demos);
  n = needs_of("task_id", "demos", "elsewhere/demos");
  EXPECT_FALSE(n.play || n.annotations || n.demos);
  n = needs_of("lang_scratch", "", "elsewhere/ann.bin");
  EXPECT_TRUE(n.play);
  EXPECT_FALSE(n.annotations || n.demos);
  n = needs_of("lang_scratch", "demos", "");
  EXPECT_FALSE(n.play || n.annotations);
  EXPECT_TRUE(n.demos);
}

// configs/mcil: every goal kind at once. the builder makes a batch of each of its four datasets
// from the shards, the annotations and the demos, and the model from the same config has an
// encoder for each and takes one MCIL step over all four.
TEST(BatchBuilder, TheMcilConfigsFourContextsBuildAndTrainTogether) {
  Data data;
  FakeEncoder enc;
  proto::Config cfg = load_config("mcil");
  cfg.mutable_model()->set_control_stride(1);  // the synthetic annotations are of consecutive frames
  cfg.mutable_replay()->set_play_dir(data.play);
  cfg.mutable_replay()->set_demo_dir(data.demos);
  cfg.mutable_replay()->set_annotations(data.ann);
  cfg.mutable_lang()->set_embedding_cache("");
  const lang::Tokenizer tok = training_tokenizer(cfg);
  BatchBuilder bb(cfg, &tok, 3, 0, &enc);
  ASSERT_EQ(bb.num_datasets(), 4);
  const model::GoalKind want[4] = {model::GoalKind::kObs, model::GoalKind::kLangScratch,
                                   model::GoalKind::kLangPretrained, model::GoalKind::kTaskId};
  model::Model m(model::dims_from_config(cfg), 1);
  const int B = 4;
  model::Batch b[4];
  const model::Batch* bs[4];
  bb.set_step(0);
  for (int k = 0; k < 4; ++k) {
    SCOPED_TRACE(bb.name(k));
    EXPECT_EQ(bb.goal(k), want[k]);
    EXPECT_TRUE(m.dims().has_goal[int(want[k])]);
    bb.build(k, B, b[k]);
    EXPECT_NO_THROW(model::check_batch(b[k], m.batch_shape()));
    bs[k] = &b[k];
  }
  nn::Rng rng(1);
  model::LossTerms terms[4];
  const double loss = m.loss_and_grad(bs, 4, rng, terms);
  EXPECT_TRUE(std::isfinite(loss));
  for (int k = 0; k < 4; ++k) EXPECT_GT(terms[k].frames, 0) << bb.name(k);
}

}  // namespace
}  // namespace mcil::replay
