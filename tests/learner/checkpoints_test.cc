// the learner's checkpoint files without the binary: non-finite parameters are never written nor
// resumed from, and resuming from fuzzed files (crafted prefix and header fields, truncations,
// bit flips) either loads exactly what was saved or leaves the model untouched, the reader's
// error naming the file. --keep counts good files only; a resume with a config that differs in a
// field that matters (a shape change included) is refused naming the field.
#include "learner/checkpoints.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <filesystem>
#include <functional>
#include <limits>
#include <random>
#include <string>
#include <vector>

#include "common/atomic_file.h"
#include "proto/config.h"
#include "tests/common/checkpoint_fuzz.h"
#include "tests/common/fuzz.h"
#include "tests/common/temp_dir.h"

namespace mcil::learner {
namespace {

using mcil::testing::checkpoint_header_length;
using mcil::testing::crafted_checkpoints;
using mcil::testing::damaged;
using mcil::testing::kCheckpointPrefix;
using mcil::testing::write_raw;

constexpr float kNan = std::numeric_limits<float>::quiet_NaN();
constexpr float kInf = std::numeric_limits<float>::infinity();

struct TempDir : mcil::testing::TempDir {
  TempDir() : mcil::testing::TempDir("mcil_ckpt_test") {}
};

// the tiny model's config, with `more` overrides after its own.
proto::Config tiny_config(const std::vector<std::string>& more = {}) {
  std::vector<std::string> sets = {"model.mlp_hidden=8", "model.rnn_hidden=8",      "model.plan_dim=2",
                                   "model.goal_dim=2",   "model.token_embed_dim=2", "lang.vocab_size=289",
                                   "model.mixtures=1"};
  sets.insert(sets.end(), more.begin(), more.end());
  return load_config("cpu", sets);
}

// a tiny model (thousands of its files are written and read in seconds) and its optimizer.
struct Trained {
  proto::Config cfg;
  model::Model m;
  nn::Adam adam;
  explicit Trained(uint64_t seed, const std::vector<std::string>& more = {})
      : cfg(tiny_config(more)), m(model::dims_from_config(cfg), seed), adam(m.params().size()) {
    for (size_t i = 0; i < adam.size(); ++i) {
      adam.m()[i] = 1e-3f * float(i % 7 + seed);
      adam.v()[i] = 1e-6f * float(i % 5 + seed);
    }
    adam.set_t(int64_t(seed));
  }
  // values, then the moments
  std::vector<float> state() const {
    const size_t n = m.params().size();
    std::vector<float> s(m.params().value(), m.params().value() + n);
    s.insert(s.end(), adam.m(), adam.m() + n);
    s.insert(s.end(), adam.v(), adam.v() + n);
    return s;
  }
  void set_state(const std::vector<float>& s) {
    const size_t n = m.params().size();
    std::copy_n(s.data(), n, m.params().value());
    std::copy_n(s.data() + n, n, adam.m());
    std::copy_n(s.data() + 2 * n, n, adam.v());
  }
};

std::string error_of(const std::function<void()>& f) {
  try {
    f();
  } catch (const std::exception& e) {
    return e.what();
  }
  return "";
}

TEST(Checkpoints, NonFiniteValuesAreNeverWritten) {
  TempDir d;
  const std::string dir = d.p.string();
  Trained t(5);
  const std::string ok = write_checkpoint(dir, 10, t.m, t.adam, t.cfg, nullptr, 1, 3);
  const std::string name = t.m.params().info(1).name;
  t.m.params().value(1)[0] = kNan;
  // keep 1 would also delete the older, good file
  std::string e = error_of([&] { write_checkpoint(dir, 20, t.m, t.adam, t.cfg, nullptr, 1, 1); });
  EXPECT_NE(e.find(checkpoint_path(dir, 20)), std::string::npos) << e;
  EXPECT_NE(e.find("\"" + name + "\" element 0"), std::string::npos) << e;
  EXPECT_EQ(list_checkpoints(dir), std::vector<std::string>{ok});

  t.m.params().value(1)[0] = 0;
  t.adam.v()[t.m.params().info(0).offset] = kInf;
  e = error_of([&] { write_checkpoint(dir, 30, t.m, t.adam, t.cfg, nullptr, 1, 1); });
  EXPECT_NE(e.find("optimizer state (v) of tensor \"" + t.m.params().info(0).name + "\""), std::string::npos) << e;
  EXPECT_EQ(list_checkpoints(dir), std::vector<std::string>{ok});
}

// a newer file with a NaN parameter (as nn::save_checkpoint writes whatever it is given) is
// skipped, named with its tensor, and the older good one resumed.
TEST(Checkpoints, NonFiniteFilesAreSkippedOnResume) {
  TempDir d;
  const std::string dir = d.p.string();
  Trained t(5);
  const std::string good = write_checkpoint(dir, 10, t.m, t.adam, t.cfg, nullptr, 1, 3);
  const std::vector<float> saved = t.state();
  t.m.params().value(2)[0] = kInf;
  const std::string bad = checkpoint_path(dir, 20);
  nn::save_checkpoint(bad, t.m.params(), &t.adam);
  Trained into(9);
  const auto r = load_latest_checkpoint(dir, into.m, into.adam);
  ASSERT_TRUE(r.has_value());
  EXPECT_EQ(r->path, good);
  EXPECT_EQ(r->step, 10);
  ASSERT_EQ(r->skipped.size(), 1u);
  EXPECT_NE(r->skipped[0].find(bad), std::string::npos) << r->skipped[0];
  EXPECT_NE(r->skipped[0].find("\"" + t.m.params().info(2).name + "\""), std::string::npos) << r->skipped[0];
  EXPECT_TRUE(into.state() == saved);
  EXPECT_EQ(into.adam.t(), 5);
}

TEST(Checkpoints, ResumeFromFuzzedFilesLoadsWhatWasSavedOrNothing) {
  TempDir d;
  const std::string dir = d.p.string();
  Trained t(5);
  const std::string path = write_checkpoint(dir, 10, t.m, t.adam, t.cfg, nullptr, 1, 3);
  const std::string good = read_file(path);
  const std::vector<float> saved = t.state();
  Trained into(9);
  const std::vector<float> before = into.state();
  int resumed = 0, cases = 0;
  auto check = [&](const std::string& bytes) {
    write_raw(path, bytes);
    ++cases;
    // the reader itself: its error names the file
    nn::Params params = into.m.params();
    nn::Adam opt = into.adam;
    try {
      nn::load_checkpoint(path, params, &opt);
    } catch (const nn::CheckpointError& e) {
      EXPECT_NE(std::string(e.what()).find(path), std::string::npos) << e.what();
    }
    // resuming: all that was saved, or nothing
    if (load_latest_checkpoint(dir, into.m, into.adam)) {
      ++resumed;
      ASSERT_TRUE(into.state() == saved) << "case " << cases;
      into.set_state(before);
    } else {
      ASSERT_TRUE(into.state() == before) << "case " << cases << ": a refused file changed the model";
    }
  };
  check(good);
  ASSERT_EQ(resumed, 1);
  for (const std::string& b : crafted_checkpoints(good)) check(b);
  // half anywhere (mostly the payload), half in the prefix and header
  const size_t header_end = kCheckpointPrefix + checkpoint_header_length(good);
  std::mt19937_64 rng(17);
  for (int k = 0; k < 3000; ++k) check(k % 2 ? damaged(good, rng) : damaged(good, rng, 0, header_end));
  EXPECT_GT(resumed, 1);  // the step and adam_t fields are not checked against anything
  EXPECT_LT(resumed, cases);
}

// --keep counts good files only: newer damaged ones (a torn file, one holding a NaN, as may be
// left from before a resume) never push out the newest good file, and the file just written is
// always kept (this used to delete the file it had just written); they are set aside as
// <name>.damaged, so the newest checkpoint listed is a good one.
TEST(Checkpoints, KeepNeverDeletesTheNewestGoodCheckpoint) {
  TempDir d;
  const std::string dir = d.p.string();
  Trained t(5);
  write_checkpoint(dir, 10, t.m, t.adam, t.cfg, nullptr, 1, 3);
  const std::string p20 = write_checkpoint(dir, 20, t.m, t.adam, t.cfg, nullptr, 1, 3);
  const std::string torn = checkpoint_path(dir, 40), with_nan = checkpoint_path(dir, 30);
  write_raw(torn, read_file(p20).substr(0, 100));
  {
    Trained bad(6);
    bad.m.params().value(0)[0] = kNan;
    nn::save_checkpoint(with_nan, bad.m.params(), &bad.adam);  // writes whatever it is given
  }
  const std::string p25 = write_checkpoint(dir, 25, t.m, t.adam, t.cfg, nullptr, 1, 2);
  EXPECT_EQ(list_checkpoints(dir), (std::vector<std::string>{p25, p20}));
  EXPECT_TRUE(std::filesystem::exists(torn + ".damaged"));
  EXPECT_TRUE(std::filesystem::exists(with_nan + ".damaged"));
  const std::string p26 = write_checkpoint(dir, 26, t.m, t.adam, t.cfg, nullptr, 1, 1);
  EXPECT_EQ(list_checkpoints(dir), (std::vector<std::string>{p26}));
  Trained into(9);
  const auto r = load_latest_checkpoint(dir, into.m, into.adam, &into.cfg);
  ASSERT_TRUE(r.has_value());
  EXPECT_EQ(r->path, p26);
  EXPECT_TRUE(r->skipped.empty());
}

// the example: --set model.action_coding=relative on resume used to resume silently.
TEST(Checkpoints, ResumeWithAChangedConfigIsRefusedNamingTheField) {
  TempDir d;
  const std::string dir = d.p.string();
  Trained t(5);
  const std::string path = write_checkpoint(dir, 10, t.m, t.adam, t.cfg, nullptr, 1, 3);
  Trained into(9, {"model.action_coding=relative"});
  const std::vector<float> before = into.state();
  EXPECT_THROW(load_latest_checkpoint(dir, into.m, into.adam, &into.cfg), ConfigDiffers);
  std::string e = error_of([&] { load_latest_checkpoint(dir, into.m, into.adam, &into.cfg); });
  EXPECT_NE(e.find("config differs from the checkpoint's: model.action_coding \"absolute\" -> \"relative\""),
            std::string::npos)
      << e;
  EXPECT_NE(e.find(path), std::string::npos) << e;
  EXPECT_EQ(e.find("damaged"), std::string::npos) << e;
  EXPECT_TRUE(into.state() == before) << "a refused resume changed the model";

  // every field that differs is named, in the order of proto/config.proto
  Trained same_shape(9);
  same_shape.cfg.mutable_train()->set_lr(0.5f);
  same_shape.cfg.mutable_train()->set_seed(t.cfg.train().seed() + 3);
  e = error_of([&] { load_latest_checkpoint(dir, same_shape.m, same_shape.adam, &same_shape.cfg); });
  const size_t lr = e.find("train.lr "), seed = e.find("train.seed ");
  EXPECT_NE(lr, std::string::npos) << e;
  EXPECT_NE(seed, std::string::npos) << e;
  EXPECT_LT(lr, seed) << e;
  EXPECT_NE(e.find("-> 0.5;"), std::string::npos) << e;
}

// a shape change says "config differs" and names the field, not "damaged"; a model of other
// tensors under the same config text (a build whose model changed) says so naming the tensors.
TEST(Checkpoints, ResumeWithAShapeChangeSaysConfigDiffers) {
  TempDir d;
  const std::string dir = d.p.string();
  Trained t(5);
  write_checkpoint(dir, 10, t.m, t.adam, t.cfg, nullptr, 1, 3);
  Trained wider(9, {"model.rnn_hidden=16"});
  std::string e = error_of([&] { load_latest_checkpoint(dir, wider.m, wider.adam, &wider.cfg); });
  EXPECT_NE(e.find("config differs from the checkpoint's: model.rnn_hidden 8 -> 16"), std::string::npos) << e;
  EXPECT_EQ(e.find("damaged"), std::string::npos) << e;
  e = error_of([&] { load_latest_checkpoint(dir, wider.m, wider.adam, &t.cfg); });
  EXPECT_NE(e.find("config differs from the checkpoint's"), std::string::npos) << e;
  EXPECT_NE(e.find("tensor"), std::string::npos) << e;
  EXPECT_EQ(e.find("damaged"), std::string::npos) << e;
  // without a config to compare with, a file of other tensors is skipped (the fuzz test's case)
  EXPECT_FALSE(load_latest_checkpoint(dir, wider.m, wider.adam).has_value());
}

// what a resumed run may change: how long, where files live, how often it writes, transport,
// evaluation (the list in learner/checkpoints.cc).
TEST(Checkpoints, ResumeAllowsTheFieldsThatMayChange) {
  TempDir d;
  const std::string dir = d.p.string();
  Trained t(5);
  const std::string path = write_checkpoint(dir, 10, t.m, t.adam, t.cfg, nullptr, 1, 3);
  const std::vector<float> saved = t.state();
  Trained into(9);
  proto::Config& c = into.cfg;
  c.set_name("my-copy");
  c.mutable_collect()->set_hours(9);
  c.mutable_lang()->set_pretrained_dir("/elsewhere/use");
  c.mutable_lang()->set_embedding_cache("/elsewhere/cache");
  c.mutable_train()->set_steps(t.cfg.train().steps() * 2);
  c.mutable_train()->set_minutes(3);
  c.mutable_train()->set_checkpoint_dir("/elsewhere/ckpt");
  c.mutable_train()->set_checkpoint_every(7);
  c.mutable_train()->set_publish_every(0);
  ASSERT_GE(c.train().datasets_size(), 1);
  c.mutable_train()->mutable_datasets(0)->set_source("/elsewhere/play");
  c.mutable_replay()->set_play_dir("/elsewhere/play");
  c.mutable_replay()->set_annotations("/elsewhere/ann.bin");
  c.mutable_net()->set_batch_endpoint("tcp://127.0.0.1:6000");
  c.mutable_net()->set_learner_ranks(4);
  c.mutable_eval()->set_replan_every(2);
  EXPECT_EQ(resume_config_differences(t.cfg, c), std::vector<std::string>{});
  const auto r = load_latest_checkpoint(dir, into.m, into.adam, &c);
  ASSERT_TRUE(r.has_value());
  EXPECT_EQ(r->path, path);
  EXPECT_TRUE(into.state() == saved);
}

TEST(Checkpoints, ConfigDifferencesNameRepeatedAndDatasetFields) {
  const proto::Config a = tiny_config();
  ASSERT_EQ(a.train().datasets_size(), 2);
  ASSERT_EQ(a.model().relative_range_size(), 0);
  proto::Config b = a;
  b.mutable_model()->set_beta(a.model().beta());  // set to the value it had: no difference
  b.mutable_sim()->set_control_hz(a.sim().control_hz() + 1);
  b.mutable_model()->add_relative_range(0.5f);
  b.mutable_train()->mutable_datasets(1)->set_goal("task_id");
  b.mutable_train()->mutable_datasets(1)->set_source("/elsewhere");  // may change
  b.mutable_train()->add_datasets()->set_name("extra");
  const std::vector<std::string> want = {
      "sim.control_hz " + std::to_string(a.sim().control_hz()) + " -> " + std::to_string(a.sim().control_hz() + 1),
      "model.relative_range [] -> [0.5]",
      "train.datasets 2 entries -> 3 entries",
      "train.datasets[1].goal \"" + a.train().datasets(1).goal() + "\" -> \"task_id\"",
  };
  EXPECT_EQ(resume_config_differences(a, b), want);
  EXPECT_EQ(resume_config_differences(a, a), std::vector<std::string>{});
}

}  // namespace
}  // namespace mcil::learner
