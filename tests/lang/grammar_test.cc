#include "lang/grammar.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <set>

namespace mcil::lang {
namespace {

TEST(Grammar, ExpandsAlternativesOptionalsAndClasses) {
  Grammar g;
  g.define("x", "(d|e f)");
  const int id = g.add_rule("(a|b) [c|g h] {x}");
  const auto all = g.expand_all(id);
  // 2 * 3 * 2 combinations, none repeated.
  ASSERT_EQ(all.size(), 12u);
  EXPECT_TRUE(std::is_sorted(all.begin(), all.end()));
  EXPECT_NE(std::find(all.begin(), all.end(), "a d"), all.end());  // empty optional leaves no double space
  EXPECT_NE(std::find(all.begin(), all.end(), "b g h e f"), all.end());
  EXPECT_EQ(std::find(all.begin(), all.end(), "a c g h d"), all.end());  // one alternative only
}

TEST(Grammar, SamplesAreExpansionsAndCoverThem) {
  Grammar g;
  g.define("obj", "(drawer|door)");
  const int id = g.add_rule("[please] (open|close) the {obj}");
  const auto all = g.expand_all(id);
  const std::set<std::string> set(all.begin(), all.end());
  std::mt19937_64 rng(3);
  std::set<std::string> seen;
  for (int i = 0; i < 500; ++i) {
    const std::string s = g.sample(id, rng);
    EXPECT_TRUE(set.count(s)) << s;
    seen.insert(s);
  }
  EXPECT_EQ(seen.size(), set.size());  // 8 forms, 500 draws: all come up
}

TEST(Grammar, DuplicateExpansionsAreMerged) {
  Grammar g;
  const int id = g.add_rule("(a|a) [b|b]");
  EXPECT_EQ(g.expand_all(id), (std::vector<std::string>{"a", "a b"}));
}

TEST(Grammar, SyntaxErrorsNameTheTemplate) {
  Grammar g;
  for (const char* bad : {"(open the", "open )", "[a", "{cls", "a } b", "{}"}) {
    try {
      g.add_rule(bad);
      FAIL() << "accepted " << bad;
    } catch (const GrammarError& e) {
      EXPECT_NE(std::string(e.what()).find(bad), std::string::npos) << e.what();
    }
  }
}

TEST(Grammar, UndefinedClassAndBlowUpAreErrors) {
  Grammar g;
  const int id = g.add_rule("open the {nothing}");
  EXPECT_THROW(g.expand_all(id), GrammarError);
  const int big = g.add_rule("(a|b|c|d) (a|b|c|d) (a|b|c|d) (a|b|c|d) (a|b|c|d)");  // 1024
  EXPECT_THROW(g.expand_all(big, 1000), GrammarError);
  EXPECT_EQ(g.expand_all(big, 2000).size(), 1024u);
  g.define("x", "a");
  EXPECT_THROW(g.define("x", "b"), GrammarError);
}

TEST(Grammar, CollectWordsListsEveryLiteral) {
  Grammar g;
  g.define("c", "(x|y z)");
  const int id = g.add_rule("a [b] {c}");
  std::vector<std::string> w;
  g.collect_words(id, &w);
  std::set<std::string> ws(w.begin(), w.end());
  EXPECT_EQ(ws, (std::set<std::string>{"a", "b", "x", "y", "z"}));
}

TEST(Grammar, SplitWords) {
  EXPECT_EQ(split_words("  a  bc d "), (std::vector<std::string>{"a", "bc", "d"}));
  EXPECT_TRUE(split_words("").empty());
}

}  // namespace
}  // namespace mcil::lang
