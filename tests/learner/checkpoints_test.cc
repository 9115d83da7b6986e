// the learner's checkpoint files without the binary: non-finite parameters are never written nor
// resumed from, and resuming from fuzzed files (crafted prefix and header fields, truncations,
// bit flips) either loads exactly what was saved or leaves the model untouched, the reader's
// error naming the file.
#include "learner/checkpoints.h"

#include <gtest/gtest.h>

#include <algorithm>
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

// a tiny model (thousands of its files are written and read in seconds) and its optimizer.
struct Trained {
  proto::Config cfg = load_config("cpu", {"model.mlp_hidden=8", "model.rnn_hidden=8", "model.plan_dim=2",
                                          "model.goal_dim=2", "model.token_embed_dim=2", "lang.vocab_size=289",
                                          "model.mixtures=1"});
  model::Model m;
  nn::Adam adam;
  explicit Trained(uint64_t seed) : m(model::dims_from_config(cfg), seed), adam(m.params().size()) {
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

}  // namespace
}  // namespace mcil::learner
