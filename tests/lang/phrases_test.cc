#include "lang/phrases.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <map>
#include <set>

#include "lang/grammar.h"

namespace mcil::lang {
namespace {

using sim::Task;

const Phrasebook& book() { return Phrasebook::get(); }
Task task(int t) { return static_cast<Task>(t); }

TEST(Phrases, EveryTaskHasTrainTestAndOodSets) {
  for (int t = 0; t < sim::kNumTasks; ++t) {
    SCOPED_TRACE(std::string(sim::task_name(task(t))));
    EXPECT_GE(book().train(task(t)).size(), 60u);
    EXPECT_EQ(book().test(task(t)).size(), static_cast<size_t>(Phrasebook::kTestPerTask));
    EXPECT_GE(book().ood_syn(task(t)).size(), 100u);
    EXPECT_EQ(&test_instructions(task(t)), &book().test(task(t)));
    EXPECT_EQ(&ood_syn_instructions(task(t)), &book().set(PhraseSet::kOodSyn, task(t)));
  }
}

TEST(Phrases, SetsAreCanonicalAndDistinct) {
  for (int t = 0; t < sim::kNumTasks; ++t)
    for (PhraseSet s : {PhraseSet::kTrain, PhraseSet::kTest, PhraseSet::kOodSyn}) {
      const auto& v = book().set(s, task(t));
      std::set<std::string> u(v.begin(), v.end());
      EXPECT_EQ(u.size(), v.size()) << sim::task_name(task(t)) << " " << phrase_set_name(s);
      for (const auto& x : v) ASSERT_EQ(canonicalize(x), x);
    }
}

TEST(Phrases, TestOverlapsTrainingAsInThePaper) {
  // the paper: 74.3% of test instructions appear in training; ours must be within 70..78%,
  // and most training phrasings never appear in test (the paper: 85%).
  size_t in_train = 0, total = 0, train_in_test = 0, train_total = 0;
  for (int t = 0; t < sim::kNumTasks; ++t) {
    const auto& tr = book().train(task(t));
    const auto& te = book().test(task(t));
    const std::set<std::string> tes(te.begin(), te.end());
    for (const auto& s : te) in_train += std::binary_search(tr.begin(), tr.end(), s);
    for (const auto& s : tr) train_in_test += tes.count(s);
    total += te.size();
    train_total += tr.size();
  }
  const double share = static_cast<double>(in_train) / static_cast<double>(total);
  EXPECT_GE(share, 0.70);
  EXPECT_LE(share, 0.78);
  EXPECT_GE(1.0 - static_cast<double>(train_in_test) / static_cast<double>(train_total), 0.80);
}

TEST(Phrases, HeldOutTestPhrasingsUseOnlyTrainingWords) {
  // test-only phrasings are new combinations, not new words (new words are OOD-syn's job).
  for (int t = 0; t < sim::kNumTasks; ++t)
    for (const auto& s : book().test(task(t)))
      for (const auto& w : split_words(s)) EXPECT_TRUE(book().train_words().count(w)) << w << " in " << s;
}

TEST(Phrases, OodSynWordsNeverOccurInTraining) {
  std::set<std::string> syn_words;
  for (auto& [key, syns] : book().synonyms())
    for (auto& s : syns)
      for (auto& w : split_words(s))
        if (!book().train_words().count(w)) syn_words.insert(w);
  size_t total = 0;
  for (int t = 0; t < sim::kNumTasks; ++t) {
    const auto& tr = book().train(task(t));
    for (const auto& s : book().ood_syn(task(t))) {
      ++total;
      EXPECT_FALSE(std::binary_search(tr.begin(), tr.end(), s)) << s;
      int fresh = 0;
      for (const auto& w : split_words(s)) {
        if (book().train_words().count(w)) continue;
        ++fresh;
        EXPECT_TRUE(syn_words.count(w)) << "'" << w << "' in '" << s << "' is neither training nor synonym text";
      }
      EXPECT_GE(fresh, 1) << s;
    }
  }
  // the paper enumerates 14,609; ours is of the same size.
  EXPECT_GE(total, 10000u);
  EXPECT_LE(total, 20000u);
}

// what a one-letter drop or swap of a word can give (the annotator's typos).
std::set<std::string> typos_of(const std::string& w) {
  std::set<std::string> out;
  for (size_t k = 1; k + 1 < w.size(); ++k) {
    std::string d = w;
    d.erase(k, 1);
    out.insert(d);
    std::string s = w;
    std::swap(s[k], s[k + 1]);
    out.insert(s);
  }
  return out;
}

TEST(Phrases, OodSynWordsAreNotTyposOfTrainingWords) {
  std::set<std::string> typos;
  for (const auto& w : book().train_words())
    if (w.size() >= 4)
      for (auto& t : typos_of(w)) typos.insert(t);
  for (auto& [key, syns] : book().synonyms())
    for (auto& s : syns)
      for (auto& w : split_words(s)) EXPECT_FALSE(typos.count(w) && !book().train_words().count(w)) << w;
}

TEST(Phrases, NoPhrasingServesTwoLabels) {
  std::map<std::string, std::string> owner;
  auto claim = [&](const std::string& s, const std::string& label) {
    auto [it, fresh] = owner.emplace(s, label);
    EXPECT_TRUE(fresh || it->second == label) << "'" << s << "' is both " << it->second << " and " << label;
  };
  for (int t = 0; t < sim::kNumTasks; ++t) {
    for (const auto& s : book().train(task(t))) claim(s, std::string(sim::task_name(task(t))));
    for (const auto& s : book().test(task(t))) claim(s, std::string(sim::task_name(task(t))));
  }
  for (auto l : kNonTaskLabels)
    for (const auto& s : book().non_task(l)) claim(s, std::string(l));
}

TEST(Phrases, SampledTrainingPhrasingsAreNeverHeldOut) {
  std::mt19937_64 rng(11);
  for (int t = 0; t < sim::kNumTasks; ++t) {
    const auto& tr = book().train(task(t));
    std::set<std::string> distinct;
    for (int i = 0; i < 400; ++i) {
      const std::string s = book().sample_train(sim::task_name(task(t)), rng);
      ASSERT_TRUE(std::binary_search(tr.begin(), tr.end(), s)) << s;
      distinct.insert(s);
    }
    EXPECT_GE(distinct.size(), 30u) << sim::task_name(task(t));  // a spread, not one favourite
  }
  for (auto l : kNonTaskLabels) {
    const auto& v = book().non_task(l);
    for (int i = 0; i < 50; ++i) {
      const std::string s = book().sample_train(l, rng);
      ASSERT_TRUE(std::find(v.begin(), v.end(), s) != v.end()) << s;
    }
  }
  EXPECT_THROW(book().sample_train("fly_away", rng), std::invalid_argument);
  EXPECT_THROW(book().non_task("open_drawer"), std::invalid_argument);
}

TEST(Phrases, LabelsMatchTheSimTaskNames) {
  // sample_train resolves task labels by the phrasebook's own table: it must be the sim's.
  std::mt19937_64 rng(1);
  for (int t = 0; t < sim::kNumTasks; ++t) {
    const auto name = sim::task_name(task(t));
    const std::string s = book().sample_train(name, rng);
    const auto& tr = book().train(task(t));
    EXPECT_TRUE(std::binary_search(tr.begin(), tr.end(), s)) << name << ": " << s;
    EXPECT_FALSE(is_non_task_label(name));
  }
}

TEST(Phrases, NonTaskEnumNamesEveryLabelOnce) {
  // the names are written into annotation files: these are the labels the data already holds.
  EXPECT_EQ(non_task_name(NonTask::kReachLeft), "reach_left");
  EXPECT_EQ(non_task_name(NonTask::kReachBlueButton), "reach_blue_button");
  EXPECT_EQ(non_task_name(NonTask::kDoNothing), "do_nothing");
  std::set<std::string_view> seen;
  for (int i = 0; i < kNumNonTask; ++i) {
    const auto l = static_cast<NonTask>(i);
    const std::string_view name = non_task_name(l);
    EXPECT_TRUE(seen.insert(name).second) << name;
    EXPECT_TRUE(non_task_from_name(name) == l) << name;
    EXPECT_TRUE(is_non_task_label(name));
    EXPECT_EQ(is_reach(l), name.substr(0, 6) == "reach_") << name;
  }
  EXPECT_FALSE(non_task_from_name("open_drawer").has_value());
  EXPECT_FALSE(non_task_from_name("").has_value());
}

TEST(Phrases, SynonymVariantsEnumerateEveryCombination) {
  const std::vector<std::pair<std::string, std::vector<std::string>>> syn = {
      {"push the", {"shove the"}}, {"red", {"scarlet", "crimson"}}, {"push", {"never"}}};
  const auto v = synonym_variants("push the red button", syn);
  // "push the" (2 words) wins over "push"; (1+1)*(1+2) - 1 = 5 variants.
  EXPECT_EQ(v,
            (std::vector<std::string>{"push the crimson button", "push the scarlet button", "shove the crimson button",
                                      "shove the red button", "shove the scarlet button"}));
  EXPECT_TRUE(synonym_variants("open the door", syn).empty());
}

TEST(Phrases, CanonicalizeUndoesCasingAndPunctuation) {
  EXPECT_EQ(canonicalize("  Open the Drawer ,now!! "), "open the drawer now");
  EXPECT_EQ(canonicalize("DON'T move."), "don't move");
  EXPECT_EQ(canonicalize(""), "");
  EXPECT_EQ(canonicalize(" ..! "), "");
}

TEST(Phrases, SetNames) {
  for (PhraseSet s : {PhraseSet::kTrain, PhraseSet::kTest, PhraseSet::kOodSyn})
    EXPECT_EQ(phrase_set_from_name(phrase_set_name(s)), s);
  EXPECT_FALSE(phrase_set_from_name("validation"));
}

}  // namespace
}  // namespace mcil::lang
