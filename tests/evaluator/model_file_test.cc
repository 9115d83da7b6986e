// trained-model files (evaluator/trained_model.h) on bad input: NaN or infinite parameters are
// refused when saved and when loaded, naming the file and the tensor, and load_trained_model on
// fuzzed files (crafted prefix and header fields, truncations, bit flips) either rebuilds exactly
// the saved model or throws ModelFileError naming the file.
#include <gtest/gtest.h>

#include <algorithm>
#include <filesystem>
#include <limits>
#include <random>
#include <string>
#include <vector>

#include "common/atomic_file.h"
#include "evaluator/trained_model.h"
#include "proto/config.h"
#include "tests/common/checkpoint_fuzz.h"
#include "tests/common/fuzz.h"
#include "tests/common/temp_dir.h"

namespace mcil::eval {
namespace {

using mcil::testing::checkpoint_header_length;
using mcil::testing::crafted_checkpoints;
using mcil::testing::damaged;
using mcil::testing::kCheckpointPrefix;
using mcil::testing::write_raw;

struct TempDir : mcil::testing::TempDir {
  TempDir() : mcil::testing::TempDir("mcil_model_file_test") {}
};

// a tiny model: thousands of its files are written and read in seconds.
proto::Config tiny_config() {
  return load_config("cpu", {"model.mlp_hidden=8", "model.rnn_hidden=8", "model.plan_dim=2", "model.goal_dim=2",
                             "model.token_embed_dim=2", "lang.vocab_size=289", "model.mixtures=1"});
}

TEST(ModelFile, NonFiniteParametersAreRefusedOnSaveAndLoad) {
  TempDir d;
  const proto::Config cfg = tiny_config();
  model::Model m(model::dims_from_config(cfg), 3);
  const std::string name = m.params().info(1).name;
  m.params().value(1)[0] = std::numeric_limits<float>::quiet_NaN();
  const std::string p = d / "nan.ckpt";
  try {
    save_trained_model(p, m, cfg, nullptr);
    FAIL() << "a model with a NaN parameter was saved";
  } catch (const nn::CheckpointError& e) {
    EXPECT_NE(std::string(e.what()).find(p), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("\"" + name + "\""), std::string::npos) << e.what();
  }
  EXPECT_FALSE(std::filesystem::exists(p));
  // the same written anyway (nn::save_checkpoint writes what it is given) is refused on load
  nn::CheckpointState st;
  st.extra[kModelFormatKey] = kModelFormat;
  st.extra[kConfigKey] = config_to_text(cfg);
  nn::save_checkpoint(p, m.params(), nullptr, st);
  try {
    load_trained_model(p);
    FAIL() << "a model file with a NaN parameter was loaded";
  } catch (const ModelFileError& e) {
    EXPECT_NE(std::string(e.what()).find(p), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("\"" + name + "\""), std::string::npos) << e.what();
  }
}

TEST(ModelFile, FuzzedFilesLoadTheSavedModelOrAreRefused) {
  TempDir d;
  const proto::Config cfg = tiny_config();
  const model::Model m(model::dims_from_config(cfg), 3);
  const lang::Tokenizer tok = lang::Tokenizer::from_phrasebook(cfg.lang().vocab_size());
  const std::string p = d / "model.ckpt";
  save_trained_model(p, m, cfg, &tok);
  const std::string good = read_file(p);
  const std::vector<float> saved(m.params().value(), m.params().value() + m.params().size());
  int loaded = 0, cases = 0;
  auto check = [&](const std::string& bytes) {
    write_raw(p, bytes);
    ++cases;
    try {
      const TrainedModel tm = load_trained_model(p);
      ++loaded;
      ASSERT_EQ(tm.model->params().size(), saved.size());
      ASSERT_TRUE(std::equal(saved.begin(), saved.end(), tm.model->params().value())) << "case " << cases;
    } catch (const ModelFileError& e) {
      EXPECT_NE(std::string(e.what()).find(p), std::string::npos) << e.what();
    }
  };
  check(good);
  ASSERT_EQ(loaded, 1);
  for (const std::string& b : crafted_checkpoints(good)) check(b);
  // half anywhere (mostly the payload), half in the prefix and header
  const size_t header_end = kCheckpointPrefix + checkpoint_header_length(good);
  std::mt19937_64 rng(17);
  for (int k = 0; k < 2000; ++k) check(k % 2 ? damaged(good, rng) : damaged(good, rng, 0, header_end));
  EXPECT_GT(loaded, 1);  // the step field is not checked against anything
  EXPECT_LT(loaded, cases);
}

}  // namespace
}  // namespace mcil::eval
