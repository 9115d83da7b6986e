#include "lang/annotator.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <set>

#include "lang/synth.h"

namespace mcil::lang {
namespace {

using sim::Task;

struct Window {
  std::vector<float> s;
  int T = 0;
};

Window make(const std::string& label, uint64_t seed, int T = 24) {
  Window w;
  w.T = T;
  synth_window(label, seed, T, &w.s);
  return w;
}

// does the canonical text contain one of the label's training phrasings?
bool mentions(const std::string& text, const std::string& label) {
  const std::string c = " " + canonicalize(text) + " ";
  auto task = sim::task_from_name(label);
  const auto& pool = task ? Phrasebook::get().train(*task) : Phrasebook::get().non_task(label);
  for (const auto& p : pool)
    if (c.find(" " + p + " ") != std::string::npos) return true;
  return false;
}

// decoration that keeps every word of the phrasing (mentions() looks for them): no typos, no
// dropped articles. fillers, casing, punctuation and spacing stay.
AnnotatorOptions words_kept() {
  AnnotatorOptions o;
  o.typo_prob = 0;
  o.drop_article_prob = 0;
  return o;
}

TEST(Annotator, EveryTaskWindowGetsItsTask) {
  const AnnotatorOptions no_typos = words_kept();
  for (int t = 0; t < sim::kNumTasks; ++t) {
    const std::string name(sim::task_name(static_cast<Task>(t)));
    for (uint64_t seed = 0; seed < 30; ++seed) {
      const Window w = make(name, seed, 16 + static_cast<int>(seed % 17));
      const Annotation a = annotate(w.s.data(), w.T, seed, PhraseSet::kTrain, no_typos);
      ASSERT_EQ(a.label, name) << a.text;
      EXPECT_TRUE(std::any_of(a.events.begin(), a.events.end(),
                              [&](const Event& e) { return e.task == static_cast<Task>(t); }));
      EXPECT_TRUE(label_agrees(a, w.s.data(), w.T)) << a.text;
      EXPECT_TRUE(mentions(a.text, name)) << name << ": " << a.text;
    }
  }
}

TEST(Annotator, NonTaskWindowsGetTheirMotion) {
  const AnnotatorOptions no_typos = words_kept();
  for (auto l : kNonTaskLabels) {
    const std::string label(l);
    for (uint64_t seed = 0; seed < 30; ++seed) {
      const Window w = make(label, seed, 16 + static_cast<int>(seed % 17));
      const Annotation a = annotate(w.s.data(), w.T, seed, PhraseSet::kTrain, no_typos);
      ASSERT_EQ(a.label, label) << a.text;
      EXPECT_TRUE(a.events.empty()) << label;
      EXPECT_TRUE(label_agrees(a, w.s.data(), w.T)) << a.text;
      EXPECT_TRUE(mentions(a.text, label)) << label << ": " << a.text;
    }
  }
}

TEST(Annotator, StillWindowIsDoNothing) {
  std::vector<float> s(2 * sim::kStateDim);
  sim::Rng rng(5);
  sim::sample_any_start(rng, s.data());
  std::copy(s.begin(), s.begin() + sim::kStateDim, s.begin() + sim::kStateDim);
  EXPECT_EQ(annotate(s.data(), 2, 1).label, "do_nothing");
  EXPECT_EQ(motion_label(s.data(), s.data() + sim::kStateDim), "do_nothing");
}

TEST(Annotator, DeterministicGivenTheSeedAndVariedAcrossSeeds) {
  const Window w = make("open_drawer", 3);
  std::set<std::string> texts;
  for (uint64_t seed = 0; seed < 40; ++seed) {
    const Annotation a = annotate(w.s.data(), w.T, seed);
    const Annotation b = annotate(w.s.data(), w.T, seed);
    EXPECT_EQ(a.text, b.text);
    EXPECT_EQ(a.described, b.described);
    texts.insert(a.text);
  }
  EXPECT_GE(texts.size(), 25u);  // people rarely type the same thing twice
}

TEST(Annotator, TwoThingsCanBeJoined) {
  AnnotatorOptions always;
  always.join_prob = 1.0;
  always.typo_prob = 0;
  int joined = 0;
  for (uint64_t seed = 0; seed < 30; ++seed) {
    // put_in_shelf lifts the block first: grasp_flat fires on the way, then put_in_shelf.
    const Window w = make("put_in_shelf", seed);
    const Annotation a = annotate(w.s.data(), w.T, seed, PhraseSet::kTrain, always);
    EXPECT_EQ(a.label, "put_in_shelf");
    EXPECT_TRUE(label_agrees(a, w.s.data(), w.T)) << a.text;
    if (a.described.size() == 2) {
      ++joined;
      EXPECT_EQ(a.described[0], "grasp_flat");
      EXPECT_EQ(a.described[1], "put_in_shelf");
    }
  }
  EXPECT_EQ(joined, 30);
  // a reach that also opens the hand: "move your hand left and open your hand".
  Window w = make("reach_left", 2);
  for (int t = 0; t < w.T; ++t) {
    float* s = w.s.data() + t * sim::kStateDim;
    s[sim::kFingers] = s[sim::kFingers + 1] = 0.01f + 0.035f * static_cast<float>(t) / static_cast<float>(w.T - 1);
  }
  const Annotation a = annotate(w.s.data(), w.T, 1, PhraseSet::kTrain, always);
  EXPECT_EQ(a.described, (std::vector<std::string>{"reach_left", "open_gripper"}));
  EXPECT_TRUE(label_agrees(a, w.s.data(), w.T));
}

TEST(Annotator, LabelAgreementCanFail) {
  const Window w = make("open_drawer", 1);
  Annotation a = annotate(w.s.data(), w.T, 1);
  ASSERT_TRUE(label_agrees(a, w.s.data(), w.T));
  a.label = "close_drawer";
  a.described = {"close_drawer"};
  EXPECT_FALSE(label_agrees(a, w.s.data(), w.T));
  a.label = a.described[0] = "do_nothing";
  EXPECT_FALSE(label_agrees(a, w.s.data(), w.T));  // a task was done
  const Window r = make("reach_up", 1);
  Annotation b = annotate(r.s.data(), r.T, 1);
  ASSERT_TRUE(label_agrees(b, r.s.data(), r.T));
  b.label = b.described[0] = "reach_down";
  EXPECT_FALSE(label_agrees(b, r.s.data(), r.T));
}

TEST(Annotator, TestAndOodSetsGiveEvaluationInstructions) {
  for (int t = 0; t < sim::kNumTasks; ++t) {
    const auto task = static_cast<Task>(t);
    const Window w = make(std::string(sim::task_name(task)), 7);
    const auto& test = test_instructions(task);
    const auto& ood = ood_syn_instructions(task);
    const Annotation a = annotate(w.s.data(), w.T, 4, PhraseSet::kTest);
    EXPECT_NE(std::find(test.begin(), test.end(), a.text), test.end()) << a.text;
    const Annotation b = annotate(w.s.data(), w.T, 4, PhraseSet::kOodSyn);
    EXPECT_TRUE(std::binary_search(ood.begin(), ood.end(), b.text)) << b.text;
  }
}

TEST(Annotator, BadWindowsAreErrors) {
  std::vector<float> s(sim::kStateDim, 0.0f);
  EXPECT_THROW(annotate(s.data(), 1, 0), std::invalid_argument);
  EXPECT_THROW(annotate(nullptr, 10, 0), std::invalid_argument);
  EXPECT_THROW(synth_window("juggle", 1, 20, &s), std::invalid_argument);
  EXPECT_THROW(synth_window("open_drawer", 1, 2, &s), std::invalid_argument);
}

TEST(Annotator, QualityOnSyntheticWindows) {
  const QualityReport r = synth_quality(40, 99);
  ASSERT_EQ(r.windows, 40 * static_cast<int>(synth_labels().size()));
  for (const auto& f : r.failures) ADD_FAILURE() << f;
  EXPECT_GE(static_cast<double>(r.oracle_agree) / r.windows, 0.99);
  EXPECT_GE(static_cast<double>(r.truth_agree) / r.windows, 0.99);
}

TEST(Annotator, TextLooksTyped) {
  // over many windows: some capitalized, some with a final period, some with politeness.
  int caps = 0, period = 0, polite = 0;
  for (uint64_t seed = 0; seed < 400; ++seed) {
    const Window w = make("push_red", seed);
    const std::string t = annotate(w.s.data(), w.T, seed).text;
    caps += std::isupper(static_cast<unsigned char>(t[0])) != 0;
    period += t.back() == '.';
    polite +=
        canonicalize(t).find("please") != std::string::npos || canonicalize(t).find("can you") != std::string::npos;
  }
  EXPECT_GT(caps, 40);
  EXPECT_GT(period, 80);
  EXPECT_GT(polite, 5);
  EXPECT_LT(caps, 300);
}

}  // namespace
}  // namespace mcil::lang
