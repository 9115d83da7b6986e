#include <gtest/gtest.h>

#include "proto/config.h"

namespace mcil {
namespace {

TEST(Config, EmbeddedDefaultsLoadAndValidate) {
  auto names = embedded_config_names();
  ASSERT_NE(std::find(names.begin(), names.end(), "cpu"), names.end());
  ASSERT_NE(std::find(names.begin(), names.end(), "paper"), names.end());
  proto::Config cpu = load_config("cpu");
  proto::Config paper = load_config("paper");
  EXPECT_EQ(cpu.name(), "cpu");
  EXPECT_EQ(paper.model().rnn_hidden(), 2048);
  EXPECT_EQ(paper.model().plan_dim(), 256);
  EXPECT_EQ(paper.train().batch_sequences(), 64);
  EXPECT_NE(config_hash(cpu), config_hash(paper));
}

TEST(Config, OverrideSetsNestedAndRepeatedFields) {
  proto::Config c = load_config("cpu", {"model.rnn_hidden=128", "eval.chains=2,4", "sim.pixels=true", "model.obs=pixels"});
  EXPECT_EQ(c.model().rnn_hidden(), 128);
  ASSERT_EQ(c.eval().chains_size(), 2);
  EXPECT_EQ(c.eval().chains(1), 4);
  EXPECT_TRUE(c.sim().pixels());
  EXPECT_EQ(c.model().obs(), "pixels");
}

TEST(Config, UnknownFieldIsNamed) {
  try {
    load_config("cpu", {"model.rnn_hiden=3"});
    FAIL() << "expected ConfigError";
  } catch (const ConfigError& e) {
    EXPECT_NE(std::string(e.what()).find("model.rnn_hiden"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("rnn_hidden"), std::string::npos) << "should list the real fields: " << e.what();
  }
}

TEST(Config, BadValuesAreNamed) {
  auto expect_error = [](std::vector<std::string> o, const std::string& field) {
    try {
      load_config("cpu", o);
      ADD_FAILURE() << "expected ConfigError for " << o[0];
    } catch (const ConfigError& e) {
      EXPECT_NE(std::string(e.what()).find(field), std::string::npos) << e.what();
    }
  };
  expect_error({"model.rnn_hidden=abc"}, "model.rnn_hidden");
  expect_error({"model.rnn_hidden=-5"}, "model.rnn_hidden");
  expect_error({"train.window_max=8"}, "train.window_max");
  expect_error({"train.lr_decay_share=-0.1"}, "train.lr_decay_share");
  expect_error({"train.lr_decay_share=1.5"}, "train.lr_decay_share");
  expect_error({"train.lr_final=1.5"}, "train.lr_final");
  expect_error({"eval.plan_temperature=-0.5"}, "eval.plan_temperature");
  expect_error({"eval.chain_protocol=lenient"}, "eval.chain_protocol");
  expect_error({"model.obs=lidar"}, "model.obs");
  expect_error({"net.batch_endpoint=localhost"}, "net.batch_endpoint");
  expect_error({"sim.pixels=maybe"}, "sim.pixels");
  expect_error({"model=3"}, "model");
  expect_error({"nonsense"}, "nonsense");
}

TEST(Config, TextErrorsNameLineAndField) {
  try {
    parse_config_text("model { rnn_hidden: 3 }\nbogus: 1\n", "x.pbtxt");
    FAIL();
  } catch (const ConfigError& e) {
    std::string w = e.what();
    EXPECT_NE(w.find("x.pbtxt:2"), std::string::npos) << w;
    EXPECT_NE(w.find("bogus"), std::string::npos) << w;
  }
  EXPECT_THROW(load_config("/nonexistent/file.pbtxt"), ConfigError);
}

}  // namespace
}  // namespace mcil
