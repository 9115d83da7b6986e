// how the annotator types training text (issue 14): every decoration kind occurs at about its
// rate, most text keeps canonical words, test / OOD-syn text stays undecorated, typos stay unknown
// words, the tokenizer has seen everything the annotator types, and no typed text is a line of
// the held-out people set.
#include <gtest/gtest.h>

#include <algorithm>
#include <cctype>
#include <initializer_list>
#include <map>
#include <random>
#include <set>
#include <string>
#include <string_view>
#include <unordered_set>
#include <vector>

#include "lang/annotator.h"
#include "lang/grammar.h"
#include "lang/people.h"
#include "lang/phrases.h"
#include "lang/synth.h"
#include "lang/tokenizer.h"

namespace mcil::lang {
namespace {

using sim::Task;

const Phrasebook& book() { return Phrasebook::get(); }

struct Window {
  std::vector<float> s;
  int T = 0;
};

Window make(const std::string& label, uint64_t seed, int T) {
  Window w;
  w.T = T;
  synth_window(label, seed, T, &w.s);
  return w;
}

bool starts_with(std::string_view s, std::string_view p) { return s.substr(0, p.size()) == p; }
bool ends_with(std::string_view s, std::string_view p) {
  return s.size() >= p.size() && s.substr(s.size() - p.size()) == p;
}

// the fillers of some kinds, longest first (so "hey robot" is matched before "hey").
std::vector<std::string> longest_first(std::initializer_list<Filler> kinds) {
  std::vector<std::string> v;
  for (Filler k : kinds) v.insert(v.end(), book().fillers(k).begin(), book().fillers(k).end());
  std::stable_sort(v.begin(), v.end(), [](const std::string& a, const std::string& b) { return a.size() > b.size(); });
  return v;
}

bool begins_with_any(const std::string& c, const std::vector<std::string>& fs) {
  for (const auto& f : fs)
    if (starts_with(c, f + " ")) return true;
  return false;
}

// canonical text without a leading tag or opener (and the "-" a " - " separator leaves).
std::string strip_front(const std::string& c) {
  static const std::vector<std::string> front = longest_first({Filler::kTag, Filler::kOpener});
  for (const auto& f : front)
    if (starts_with(c, f + " ")) {
      std::string rest = c.substr(f.size() + 1);
      if (starts_with(rest, "- ")) rest = rest.substr(2);
      return rest;
    }
  return c;
}

// a comma or colon with no space after it ("hey,open the drawer").
bool squeezed(const std::string& t) {
  for (size_t i = 0; i + 1 < t.size(); ++i)
    if ((t[i] == ',' || t[i] == ':') && t[i + 1] != ' ') return true;
  return false;
}

// the OOD-syn synonym words that occur in no training text.
const std::set<std::string>& ood_words() {
  static const std::set<std::string> s = [] {
    std::set<std::string> out;
    for (const auto& [key, syns] : book().synonyms())
      for (const auto& syn : syns)
        for (const auto& w : split_words(syn))
          if (!book().train_words().count(w)) out.insert(w);
    return out;
  }();
  return s;
}

// the runs of letters of a word ("here's" -> "here", "s"): what the annotator misspells.
std::vector<std::string> letter_runs(const std::string& w) {
  std::vector<std::string> out;
  std::string cur;
  for (char ch : w) {
    if (std::isalpha(static_cast<unsigned char>(ch))) {
      cur += ch;
    } else if (!cur.empty()) {
      out.push_back(cur);
      cur.clear();
    }
  }
  if (!cur.empty()) out.push_back(cur);
  return out;
}

// every typo the annotator can make of a training word -> the kinds that make it.
const std::map<std::string, std::set<int>>& typo_kinds() {
  static const std::map<std::string, std::set<int>> m = [] {
    std::map<std::string, std::set<int>> out;
    for (const auto& w : book().train_words())
      for (const auto& run : letter_runs(w))
        for (int k = 0; k < kNumTypoKinds; ++k)
          for (const auto& t : typo_candidates(run, static_cast<TypoKind>(k))) out[t].insert(k);
    return out;
  }();
  return m;
}

constexpr int kN = 2000;

// kN training annotations of one open_drawer window (the window of
// Annotator.EveryTaskWindowGetsItsTask's seed 3), joins off: one clause each, so every
// difference between the texts is decoration. every open_drawer phrasing has a "the".
const std::vector<Annotation>& samples() {
  static const std::vector<Annotation> v = [] {
    AnnotatorOptions o;
    o.join_prob = 0;
    const Window w = make("open_drawer", 3, 19);
    std::vector<Annotation> out;
    for (uint64_t seed = 0; seed < static_cast<uint64_t>(kN); ++seed)
      out.push_back(annotate(w.s.data(), w.T, seed, PhraseSet::kTrain, o));
    return out;
  }();
  return v;
}

TEST(AnnotatorVariety, MostTrainingTextKeepsCanonicalWords) {
  const auto& tr = book().train(Task::kOpenDrawer);
  int canonical = 0;
  std::set<std::string> distinct;
  for (const Annotation& a : samples()) {
    ASSERT_EQ(a.label, "open_drawer") << a.text;
    ASSERT_EQ(a.described.size(), 1u) << a.text;
    canonical += std::binary_search(tr.begin(), tr.end(), canonicalize(a.text));
    distinct.insert(a.text);
  }
  // the defaults' word-changing kinds: (1 - .05 articles)(1 - .09 typo)(1 - .06 suffix)
  // (1 - .12 - .05 prefix or lead-in)(1 - .06 closer)(1 - .03 - .08 tag or opener) = 0.564.
  const double share = static_cast<double>(canonical) / kN;
  EXPECT_GE(share, 0.50) << canonical << " of " << kN;
  EXPECT_LE(share, 0.63) << canonical << " of " << kN;
  EXPECT_GE(distinct.size(), static_cast<size_t>(kN * 2 / 5));  // one window, many ways to type it
}

TEST(AnnotatorVariety, EveryDecorationKindOccurs) {
  const std::vector<std::string> tags = longest_first({Filler::kTag});
  const std::vector<std::string> openers = longest_first({Filler::kOpener});
  const std::vector<std::string> lead_ins = longest_first({Filler::kLeadIn});
  const std::vector<std::string> closers = longest_first({Filler::kCloser});
  std::map<std::string, int> n;
  int typos = 0;
  for (const Annotation& a : samples()) {
    const std::string& t = a.text;
    const std::string c = canonicalize(t);
    n["tag"] += begins_with_any(c, tags);
    n["opener"] += begins_with_any(c, openers);
    n["lead-in"] += begins_with_any(strip_front(c), lead_ins);
    bool closer = false;
    for (const auto& f : closers) closer = closer || ends_with(c, " " + f);
    n["closer"] += closer;
    n["question"] += t.find('?') != std::string::npos;
    n["no article"] += (" " + c + " ").find(" the ") == std::string::npos;
    n["spacing"] += t.find("  ") != std::string::npos || squeezed(t);
    n["... or !!"] += ends_with(t, "...") || ends_with(t, "!!");
    n["' - '"] += t.find(" - ") != std::string::npos;
    bool typo = false;
    for (const auto& w : split_words(c)) {
      if (w == "-" || book().train_words().count(w)) continue;
      typo = true;
      // an unknown word is one typo of a training word, and the kind is recognisable.
      std::set<int> kinds;
      for (const auto& run : letter_runs(w)) {
        if (book().train_words().count(run)) continue;
        const auto it = typo_kinds().find(run);
        if (it != typo_kinds().end()) kinds.insert(it->second.begin(), it->second.end());
      }
      EXPECT_FALSE(kinds.empty()) << "'" << w << "' in '" << t << "' is neither a training word nor a typo of one";
      if (kinds.size() == 1) ++n["typo " + std::to_string(*kinds.begin())];
    }
    typos += typo;
  }
  // expected counts in kN = 2000 (from the defaults): tag 60, opener 160, lead-in 100, closer
  // 120, question ~150, no article 100, spacing 80, "..."/"!!" ~165, " - " ~40, each typo kind
  // ~45 (fewer where a misspelling could be of two kinds). 10 is far below every one of them.
  for (const char* k : {"tag", "opener", "lead-in", "closer", "question", "no article", "spacing", "... or !!", "' - '",
                        "typo 0", "typo 1", "typo 2", "typo 3"})
    EXPECT_GE(n[k], 10) << k;
  // and none far above its rate: decoration stays the exception.
  EXPECT_LE(n["tag"], 120);
  EXPECT_LE(n["opener"], 320);
  EXPECT_LE(n["lead-in"], 200);
  EXPECT_LE(n["closer"], 240);
  EXPECT_LE(n["no article"], 200);
  // typos: 9% of annotations (a few have no allowed misspelling).
  EXPECT_GE(typos, 120);
  EXPECT_LE(typos, 240);
}

TEST(AnnotatorVariety, DecorationCanBeTurnedOff) {
  AnnotatorOptions off;
  off.join_prob = off.prefix_prob = off.lead_in_prob = off.tag_prob = off.opener_prob = off.suffix_prob =
      off.closer_prob = off.drop_article_prob = off.typo_prob = off.spacing_prob = off.question_prob =
          off.asked_question_prob = 0;
  const auto& tr = book().train(Task::kOpenDrawer);
  const Window w = make("open_drawer", 3, 19);
  for (uint64_t seed = 0; seed < 300; ++seed) {
    const Annotation a = annotate(w.s.data(), w.T, seed, PhraseSet::kTrain, off);
    EXPECT_TRUE(std::binary_search(tr.begin(), tr.end(), canonicalize(a.text))) << a.text;
    EXPECT_EQ(a.text.find('?'), std::string::npos) << a.text;
    EXPECT_EQ(a.text.find("  "), std::string::npos) << a.text;
  }
}

TEST(AnnotatorVariety, TestAndOodSetsStayUndecorated) {
  // even with every decoration certain, evaluation annotations are exact set instructions.
  AnnotatorOptions all;
  all.join_prob = all.lead_in_prob = all.opener_prob = all.suffix_prob = all.closer_prob = all.drop_article_prob =
      all.typo_prob = all.spacing_prob = all.question_prob = all.asked_question_prob = 1;
  for (int t = 0; t < sim::kNumTasks; ++t) {
    const auto task = static_cast<Task>(t);
    const std::string name(sim::task_name(task));
    const auto& test = test_instructions(task);
    const auto& ood = ood_syn_instructions(task);
    for (uint64_t seed = 0; seed < 12; ++seed) {
      const Window w = make(name, seed, 16 + static_cast<int>(seed % 17));
      for (const AnnotatorOptions& o : {AnnotatorOptions{}, all}) {
        const Annotation a = annotate(w.s.data(), w.T, seed, PhraseSet::kTest, o);
        ASSERT_EQ(a.label, name);
        EXPECT_NE(std::find(test.begin(), test.end(), a.text), test.end()) << a.text;
        const Annotation b = annotate(w.s.data(), w.T, seed, PhraseSet::kOodSyn, o);
        EXPECT_TRUE(std::binary_search(ood.begin(), ood.end(), b.text)) << b.text;
      }
    }
  }
}

TEST(AnnotatorVariety, DeterministicAndLabelsStillAgree) {
  AnnotatorOptions heavy;  // fillers and noise in every text
  heavy.join_prob = 1;
  heavy.lead_in_prob = heavy.opener_prob = heavy.closer_prob = heavy.typo_prob = heavy.spacing_prob = 0.5;
  heavy.drop_article_prob = heavy.question_prob = 0.5;
  for (const auto& label : synth_labels()) {
    for (uint64_t seed = 0; seed < 10; ++seed) {
      const Window w = make(label, seed, 16 + static_cast<int>(seed % 17));
      for (const AnnotatorOptions& o : {AnnotatorOptions{}, heavy}) {
        const Annotation a = annotate(w.s.data(), w.T, seed, PhraseSet::kTrain, o);
        const Annotation b = annotate(w.s.data(), w.T, seed, PhraseSet::kTrain, o);
        EXPECT_EQ(a.text, b.text);
        EXPECT_EQ(a.label, b.label);
        EXPECT_EQ(a.described, b.described);
        EXPECT_EQ(a.label, label) << a.text;
        EXPECT_TRUE(label_agrees(a, w.s.data(), w.T)) << label << ": " << a.text;
        EXPECT_FALSE(canonicalize(a.text).empty()) << label;
      }
    }
  }
}

TEST(AnnotatorVariety, TyposMakeUnknownWordsOnly) {
  auto has = [](const std::vector<std::string>& v, const std::string& s) {
    return std::find(v.begin(), v.end(), s) != v.end();
  };
  const auto drop = typo_candidates("drawer", TypoKind::kDrop);
  EXPECT_TRUE(has(drop, "drwer"));
  EXPECT_FALSE(has(drop, "rawer"));  // never the first letter
  EXPECT_FALSE(has(drop, "drawe"));  // nor, for a drop, the last
  const auto swap = typo_candidates("drawer", TypoKind::kSwap);
  EXPECT_TRUE(has(swap, "darwer"));
  EXPECT_FALSE(has(swap, "rdawer"));
  EXPECT_TRUE(typo_candidates("pull", TypoKind::kSwap) == std::vector<std::string>{"plul"});  // "ll" swapped is no typo
  const auto dbl = typo_candidates("drawer", TypoKind::kDouble);
  EXPECT_TRUE(has(dbl, "drawwer"));
  EXPECT_TRUE(has(dbl, "drawerr"));
  EXPECT_FALSE(has(dbl, "ddrawer"));
  const auto key = typo_candidates("drawer", TypoKind::kNeighbourKey);
  EXPECT_TRUE(has(key, "drawrr"));
  EXPECT_FALSE(has(key, "frawer"));
  EXPECT_FALSE(has(key, "drawxr"));  // x is not next to e
  // "closer" (reach_back) next to "closet" (an OOD-syn synonym of cabinet) and "closed" (a
  // training word): neither may be typed as a typo.
  const auto closer = typo_candidates("closer", TypoKind::kNeighbourKey);
  EXPECT_TRUE(has(closer, "closee"));
  EXPECT_FALSE(has(closer, "closet"));
  EXPECT_FALSE(has(closer, "closed"));
  EXPECT_TRUE(ood_words().count("closet"));
  EXPECT_TRUE(book().train_words().count("closed"));
  for (int k = 0; k < kNumTypoKinds; ++k) EXPECT_TRUE(typo_candidates("the", static_cast<TypoKind>(k)).empty());
  // over every training word (fillers included) and kind.
  size_t total = 0;
  for (const auto& w : book().train_words())
    for (int k = 0; k < kNumTypoKinds; ++k)
      for (const auto& t : typo_candidates(w, static_cast<TypoKind>(k))) {
        ++total;
        ASSERT_EQ(t[0], w[0]) << w << " -> " << t;
        EXPECT_FALSE(book().train_words().count(t)) << w << " -> " << t;
        EXPECT_FALSE(ood_words().count(t)) << w << " -> " << t;
      }
  EXPECT_GT(total, 1000u);
}

TEST(AnnotatorVariety, FillersAreTrainingWordsOutsideGrammarMakes) {
  const std::string& phrase = book().train(Task::kOpenDrawer).front();
  for (int k = 0; k < kNumFillers; ++k) {
    const auto& v = book().fillers(static_cast<Filler>(k));
    EXPECT_GE(v.size(), 10u) << k;
    std::mt19937_64 rng(k);
    for (int i = 0; i < 20; ++i) {
      const std::string s = book().sample_filler(static_cast<Filler>(k), rng);
      EXPECT_TRUE(std::binary_search(v.begin(), v.end(), s)) << s;
    }
    for (const auto& f : v) {
      EXPECT_EQ(canonicalize(f), f);
      for (const auto& w : split_words(f)) EXPECT_TRUE(book().train_words().count(w)) << w;
    }
  }
  // grammar_makes keeps its meaning (the phrasing grammar with one politeness prefix and suffix):
  // the fillers are not part of it.
  EXPECT_TRUE(book().grammar_makes("can you " + phrase + " please"));
  EXPECT_FALSE(book().grammar_makes(book().fillers(Filler::kOpener).front() + " " + phrase));
  EXPECT_FALSE(book().grammar_makes(phrase + " " + book().fillers(Filler::kCloser).front()));
}

TEST(AnnotatorVariety, TheTokenizerHasSeenWhatTheAnnotatorTypes) {
  // every id of typed text is a trained one, apart from the oov buckets typos land in: fillers
  // are known words, and the punctuation (". , ! ? - :") is in the tokenizer's corpus.
  const Tokenizer tok = Tokenizer::from_phrasebook(512);
  int buckets = 0;
  for (const Annotation& a : samples()) {
    for (int32_t id : tok.encode(a.text)) {
      if (tok.is_oov_bucket(id)) {
        ++buckets;
        continue;
      }
      ASSERT_TRUE(tok.seen_in_training(id)) << "'" << tok.token_bytes(id) << "' in '" << a.text << "'";
    }
  }
  EXPECT_GT(buckets, 0);  // the typos
  for (int k = 0; k < kNumFillers; ++k)
    for (const auto& f : book().fillers(static_cast<Filler>(k)))
      for (const auto& w : split_words(f)) EXPECT_TRUE(tok.known_word(w)) << w;
  // task words keep their own token (fillers are in the corpus once each, phrasings thousands of times).
  for (const char* w : {"drawer", "block", "the", "button"}) EXPECT_EQ(tok.encode(w).size(), 1u) << w;
}

TEST(AnnotatorVariety, NoTypedTextIsAPeopleLine) {
  std::unordered_set<std::string> people;
  for (int t = 0; t < sim::kNumTasks; ++t)
    for (const auto& s : people_instructions(static_cast<Task>(t))) people.insert(canonicalize(s));
  ASSERT_GE(people.size(), 100u);
  AnnotatorOptions heavy;
  heavy.lead_in_prob = heavy.opener_prob = heavy.closer_prob = heavy.drop_article_prob = heavy.typo_prob = 0.3;
  int checked = 0;
  for (const auto& label : synth_labels()) {
    for (uint64_t seed = 0; seed < 100; ++seed) {
      const Window w = make(label, seed, 16 + static_cast<int>(seed % 17));
      for (const AnnotatorOptions& o : {AnnotatorOptions{}, heavy}) {
        const Annotation a = annotate(w.s.data(), w.T, seed, PhraseSet::kTrain, o);
        EXPECT_FALSE(people.count(canonicalize(a.text))) << label << ": '" << a.text << "' is a people line";
        ++checked;
      }
    }
  }
  EXPECT_EQ(checked, 2 * 100 * static_cast<int>(synth_labels().size()));
}

}  // namespace
}  // namespace mcil::lang
