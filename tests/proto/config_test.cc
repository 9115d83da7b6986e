#include <gtest/gtest.h>
#include <unistd.h>

#include <filesystem>
#include <fstream>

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

// text format reads "nan", "inf" and "-inf" into float fields: validation refuses them in every
// float field, nested and repeated ones too, naming the field, whether they come from a config's
// text, a config file or an override.
TEST(Config, NonFiniteNumbersAreRefusedWithTheField) {
  auto refused = [](const std::string& text, const std::string& field) {
    try {
      validate_config(parse_config_text(text, "t.pbtxt"));
      ADD_FAILURE() << "accepted " << text;
    } catch (const ConfigError& e) {
      EXPECT_NE(std::string(e.what()).find(field), std::string::npos) << e.what();
    }
  };
  EXPECT_NO_THROW(validate_config(parse_config_text("collect { hours: 2 } train { lr: 0.001 }", "t.pbtxt")));
  refused("collect { hours: nan }", "collect.hours");
  refused("collect { hours: inf }", "collect.hours");
  refused("train { lr: inf }", "train.lr");
  refused("train { minutes: nan }", "train.minutes");
  refused("train { grad_clip: inf }", "train.grad_clip");
  refused("model { beta: inf }", "model.beta");
  refused("model { log_scale_min: -inf }", "model.log_scale_min");
  refused("collect { play_speed: nan }", "collect.play_speed");
  refused("model { relative_range: [1, 1, 1, 1, 1, 1, 1, inf] }", "model.relative_range[7]");
  refused("train { datasets { name: \"a\" goal: \"state\" label_balance: inf } }",
          "train.datasets[0].label_balance");

  const std::string path =
      (std::filesystem::temp_directory_path() / ("mcil_config_nan_" + std::to_string(::getpid()) + ".pbtxt")).string();
  {
    std::ofstream f(path);
    f << "collect { hours: nan }\n";
  }
  try {
    load_config(path);
    ADD_FAILURE() << "a config file with hours: nan loaded";
  } catch (const ConfigError& e) {
    EXPECT_NE(std::string(e.what()).find("collect.hours"), std::string::npos) << e.what();
  }
  std::filesystem::remove(path);

  for (const std::string o : {"train.lr=nan", "train.lr=inf", "collect.hours=1e999", "train.minutes=-inf"}) {
    try {
      load_config("cpu", {o});
      ADD_FAILURE() << "--set " << o << " accepted";
    } catch (const ConfigError& e) {
      EXPECT_NE(std::string(e.what()).find(o.substr(0, o.find('='))), std::string::npos) << e.what();
    }
  }
}

// counts with an obvious range are refused outside it.
TEST(Config, NegativeCountsAreRefused) {
  try {
    validate_config(parse_config_text("train { datasets { name: \"a\" goal: \"state\" max_frames: -1 } }", "t"));
    ADD_FAILURE() << "max_frames -1 accepted";
  } catch (const ConfigError& e) {
    EXPECT_NE(std::string(e.what()).find("train.datasets[0].max_frames"), std::string::npos) << e.what();
  }
}

}  // namespace
}  // namespace mcil
