#include "proto/config.h"

#include <google/protobuf/descriptor.h>
#include <google/protobuf/util/message_differencer.h>
#include <gtest/gtest.h>
#include <unistd.h>

#include <algorithm>
#include <filesystem>
#include <fstream>
#include <functional>
#include <string>
#include <utility>
#include <vector>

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
  proto::Config c =
      load_config("cpu", {"model.rnn_hidden=128", "eval.chains=2,4", "sim.pixels=true", "model.obs=pixels"});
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
    EXPECT_NE(std::string(e.what()).find("rnn_hidden"), std::string::npos)
        << "should list the real fields: " << e.what();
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
  expect_error({"train.ema_decay=1"}, "train.ema_decay");
  expect_error({"train.ema_decay=-0.1"}, "train.ema_decay");
  expect_error({"train.ema_decay=nan"}, "train.ema_decay");
  expect_error({"eval.weights=mean"}, "eval.weights");
  expect_error({"model.obs=lidar"}, "model.obs");
  expect_error({"net.batch_endpoint=localhost"}, "net.batch_endpoint");
  expect_error({"net.max_connections=0"}, "net.max_connections");
  expect_error({"net.max_connections=70000"}, "net.max_connections");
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
  refused("train { datasets { name: \"a\" goal: \"state\" label_balance: inf } }", "train.datasets[0].label_balance");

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
  try {
    load_config("cpu", {"train.max_annotations=-1"});
    ADD_FAILURE() << "train.max_annotations -1 accepted";
  } catch (const ConfigError& e) {
    EXPECT_NE(std::string(e.what()).find("train.max_annotations"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find(">= 0"), std::string::npos) << e.what();
  }
  EXPECT_EQ(load_config("cpu", {"train.max_annotations=250"}).train().max_annotations(), 250);
}

// ---- base configs (Config.base): every method's config is cpu's plus what makes the method.

namespace pb = google::protobuf;

// the field at a dotted path from Config ("train.datasets"); null if there is none.
const pb::FieldDescriptor* field_at(const std::string& path) {
  const pb::Descriptor* d = proto::Config::descriptor();
  size_t start = 0;
  while (d) {
    const size_t dot = path.find('.', start);
    const pb::FieldDescriptor* f =
        d->FindFieldByName(path.substr(start, dot == std::string::npos ? std::string::npos : dot - start));
    if (!f || dot == std::string::npos) return f;
    d = f->message_type();
    start = dot + 1;
  }
  return nullptr;
}

// the differences between `a` and `b` outside `except` ("" when none); a field left unset
// equals one set to its default.
std::string differences_except(const proto::Config& a, const proto::Config& b, const std::vector<std::string>& except) {
  pb::util::MessageDifferencer d;
  std::string diff;
  d.ReportDifferencesToString(&diff);
  d.set_message_field_comparison(pb::util::MessageDifferencer::EQUIVALENT);
  d.set_report_ignores(false);
  for (const auto& path : except) {
    const pb::FieldDescriptor* f = field_at(path);
    if (!f) return "no config field " + path;
    d.IgnoreField(f);
  }
  d.Compare(a, b);
  return diff;
}

std::vector<std::pair<std::string, std::string>> datasets_of(const proto::Config& c) {
  std::vector<std::pair<std::string, std::string>> v;
  for (const auto& d : c.train().datasets()) v.emplace_back(d.name(), d.goal());
  return v;
}

struct MethodConfig {
  std::string name;
  std::vector<std::string> fields;                            // all that may differ from cpu's effective config
  std::vector<std::pair<std::string, std::string>> datasets;  // (name, goal)
  std::function<void(const proto::Config&)> check;            // the method's other fields
};

const std::vector<MethodConfig>& method_configs() {
  static const std::vector<MethodConfig> table = {
      {"transfer",
       {"name", "lang.encoder", "train.checkpoint_dir", "train.datasets"},
       {{"play_goal", "state"}, {"play_lang", "lang_pretrained"}},
       [](const proto::Config& c) { EXPECT_EQ(c.lang().encoder(), "pretrained"); }},
      {"langbc",
       {"name", "collect.mode", "collect.out_dir", "train.checkpoint_dir", "train.datasets"},
       {{"demo_lang", "lang_scratch"}},
       [](const proto::Config& c) {
         EXPECT_EQ(c.collect().mode(), "demos");
         EXPECT_EQ(c.collect().out_dir(), c.replay().demo_dir())
             << "collect --config langbc writes the demos it trains on";
         EXPECT_EQ(c.train().datasets(0).windows(), "demos");
       }},
      {"restricted",
       {"name", "train.checkpoint_dir", "train.datasets"},
       {{"restricted_play", "state"}, {"play_lang", "lang_scratch"}},
       [](const proto::Config& c) { EXPECT_TRUE(c.train().datasets(0).match_demo_frames()); }},
      {"lfp",
       {"name", "train.checkpoint_dir", "train.datasets"},
       {{"play_goal", "state"}},
       [](const proto::Config&) {}},
      {"mcil",
       {"name", "train.checkpoint_dir", "train.datasets"},
       {{"play_goal", "state"},
        {"play_lang", "lang_scratch"},
        {"play_lang_pretrained", "lang_pretrained"},
        {"demo_task", "task_id"}},
       [](const proto::Config& c) { EXPECT_EQ(c.train().datasets(3).windows(), "demos"); }},
  };
  return table;
}

// each method's effective config is cpu's (play, sizes, schedule, step budget, acting) except the
// fields of its row; a new embedded config needs a row (cpu and paper are the two size configs).
TEST(ConfigBase, EachMethodConfigIsCpuPlusTheFieldsOfItsMethod) {
  const proto::Config cpu = load_config("cpu");
  for (const std::string& name : embedded_config_names()) {
    if (name == "cpu" || name == "paper") continue;
    const auto& t = method_configs();
    EXPECT_TRUE(std::any_of(t.begin(), t.end(), [&](const MethodConfig& m) { return m.name == name; }))
        << "configs/" << name << ".pbtxt: add it to method_configs() with the fields it changes";
  }
  for (const MethodConfig& m : method_configs()) {
    SCOPED_TRACE(m.name);
    const auto names = embedded_config_names();
    ASSERT_NE(std::find(names.begin(), names.end(), m.name), names.end())
        << "configs/" << m.name << ".pbtxt is not embedded";
    proto::Config c;
    ASSERT_NO_THROW(c = load_config(m.name));
    EXPECT_EQ(c.name(), m.name);
    EXPECT_FALSE(c.has_base()) << "the loaded config is the whole effective config";
    EXPECT_EQ(differences_except(cpu, c, m.fields), "")
        << "configs/" << m.name << ".pbtxt differs from cpu beyond its method";
    ASSERT_EQ(datasets_of(c), m.datasets) << "replaced, not appended to cpu's";
    EXPECT_EQ(c.train().checkpoint_dir(), "runs/" + m.name + "/ckpt");
    EXPECT_EQ(c.train().steps(), cpu.train().steps()) << "the same step budget as the default";
    m.check(c);
    // the text `mcil config` prints is self-contained: parsed back it is the same config
    const std::string text = config_to_text(c);
    EXPECT_EQ(text.find("base:"), std::string::npos) << text;
    EXPECT_TRUE(pb::util::MessageDifferencer::Equals(parse_config_text(text, "printed"), c));
  }
  // the comparison sees a difference where there is one
  EXPECT_NE(differences_except(cpu, load_config("cpu", {"train.steps=5"}), {"name"}), "");
}

struct BaseFiles : ::testing::Test {
  std::filesystem::path dir =
      std::filesystem::temp_directory_path() / ("mcil_config_base_" + std::to_string(::getpid()));
  void SetUp() override { std::filesystem::create_directories(dir); }
  void TearDown() override { std::filesystem::remove_all(dir); }
  std::string write(const std::string& name, const std::string& text) {
    const std::string path = (dir / name).string();
    std::ofstream f(path);
    f << text;
    return path;
  }
  static std::string error_of(const std::string& name_or_path) {
    try {
      load_config(name_or_path);
    } catch (const ConfigError& e) {
      return e.what();
    }
    return "";
  }
};

TEST_F(BaseFiles, ACycleIsRefusedNamingItsConfigs) {
  const std::string a = write("a.pbtxt", "base: \"b.pbtxt\"\nname: \"a\"\n");
  const std::string b = write("b.pbtxt", "base: \"a.pbtxt\"\nname: \"b\"\n");
  const std::string e = error_of(a);
  EXPECT_NE(e.find("cycle"), std::string::npos) << e;
  EXPECT_NE(e.find("a.pbtxt -> "), std::string::npos) << e;
  EXPECT_NE(e.find("b.pbtxt -> "), std::string::npos) << e;
  const std::string self = write("self.pbtxt", "base: \"self.pbtxt\"\n");
  const std::string es = error_of(self);
  EXPECT_NE(es.find("cycle"), std::string::npos) << es;
  // a cycle further down the chain (through an absolute path) too
  const std::string c = write("c.pbtxt", "base: \"" + a + "\"\n");
  const std::string ec = error_of(c);
  EXPECT_NE(ec.find("cycle"), std::string::npos) << ec;
  (void)b;
}

TEST_F(BaseFiles, AnUnknownOrEmptyBaseIsRefusedNamingIt) {
  const std::string u = write("u.pbtxt", "base: \"cpuu\"\nname: \"u\"\n");
  const std::string e = error_of(u);
  EXPECT_NE(e.find("base 'cpuu'"), std::string::npos) << e;
  EXPECT_NE(e.find("u.pbtxt"), std::string::npos) << "names the config that names the base: " << e;
  EXPECT_NE(e.find("cpu, "), std::string::npos) << "lists the embedded configs: " << e;
  const std::string empty = write("empty.pbtxt", "base: \"\"\n");
  const std::string ee = error_of(empty);
  EXPECT_NE(ee.find("base is empty"), std::string::npos) << ee;
  // parsed without load_config, a config with a base is refused rather than used unmerged
  try {
    validate_config(parse_config_text("base: \"cpu\"\n", "t.pbtxt"));
    ADD_FAILURE() << "an unmerged base validated";
  } catch (const ConfigError& x) {
    EXPECT_NE(std::string(x.what()).find("base"), std::string::npos) << x.what();
  }
  EXPECT_THROW(load_config("cpu", {"base=paper"}), ConfigError);
}

// repeated fields the child sets replace the base's list; unset ones keep it.
TEST_F(BaseFiles, RepeatedFieldsOfTheChildReplaceTheBasesList) {
  const std::string one = write("one.pbtxt",
                                "base: \"cpu\"\nname: \"one\"\n"
                                "train { datasets { name: \"only\" goal: \"state\" } }\n");
  const proto::Config c = load_config(one);
  EXPECT_EQ(datasets_of(c), (std::vector<std::pair<std::string, std::string>>{{"only", "state"}}));
  EXPECT_EQ(c.train().lr_decay_share(), load_config("cpu").train().lr_decay_share()) << "the rest of train is cpu's";
  const std::string none = write("none.pbtxt", "base: \"cpu\"\nname: \"none\"\ntrain { steps: 7 }\n");
  EXPECT_EQ(datasets_of(load_config(none)), datasets_of(load_config("cpu")));
  // paper's eval.chains (2, 3, 4): replaced by the child's, kept without one
  const std::string ch = write("ch.pbtxt", "base: \"paper\"\neval { chains: 4 }\n");
  const proto::Config pc = load_config(ch);
  ASSERT_EQ(pc.eval().chains_size(), 1);
  EXPECT_EQ(pc.eval().chains(0), 4);
  EXPECT_EQ(pc.eval().evaluators(), 16) << "paper's";
  EXPECT_EQ(pc.name(), "paper") << "an unset name is the base's";
  const std::string keep = write("keep.pbtxt", "base: \"paper\"\neval { seed: 5 }\n");
  EXPECT_EQ(load_config(keep).eval().chains_size(), 3);
  // --set empties a list
  EXPECT_EQ(load_config(keep, {"eval.chains="}).eval().chains_size(), 0);
  // a float list through merge_config directly
  proto::Config base = parse_config_text("model { relative_range: [1, 1, 1, 1, 1, 1, 1, 1] mlp_hidden: 64 }", "b");
  const proto::Config child = parse_config_text("base: \"x\" model { relative_range: [2, 2, 2, 2, 2, 2, 2, 2] }", "c");
  merge_config(base, child);
  ASSERT_EQ(base.model().relative_range_size(), 8);
  EXPECT_EQ(base.model().relative_range(0), 2.f);
  EXPECT_EQ(base.model().mlp_hidden(), 64);
  EXPECT_FALSE(base.has_base());
}

// bases chain, a relative base path starts at the directory of the file that names it, and
// --set applies after the merge.
TEST_F(BaseFiles, BasesChainAndOverridesApplyAfterTheMerge) {
  std::filesystem::create_directories(dir / "sub");
  write("mid.pbtxt", "base: \"transfer\"\nname: \"mid\"\nmodel { rnn_hidden: 128 }\ntrain { steps: 900 }\n");
  const std::string leaf = write("sub/leaf.pbtxt", "base: \"../mid.pbtxt\"\nname: \"leaf\"\nmodel { plan_dim: 8 }\n");
  const proto::Config c = load_config(leaf, {"train.steps=50"});
  EXPECT_EQ(c.name(), "leaf");
  EXPECT_EQ(c.model().plan_dim(), 8);           // leaf
  EXPECT_EQ(c.model().rnn_hidden(), 128);       // mid
  EXPECT_EQ(c.lang().encoder(), "pretrained");  // transfer
  EXPECT_EQ(c.model().control_stride(), 3);     // cpu
  EXPECT_EQ(c.train().steps(), 50);             // --set over all of them
  EXPECT_EQ(datasets_of(c), datasets_of(load_config("transfer")));
  EXPECT_EQ(load_config("transfer", {"lang.encoder=scratch"}).lang().encoder(), "scratch");
}

}  // namespace
}  // namespace mcil
