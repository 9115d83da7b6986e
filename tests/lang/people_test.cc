#include "lang/people.h"

#include <gtest/gtest.h>

#include <set>

#include "lang/phrases.h"

namespace mcil::lang {
namespace {

TEST(People, TenDistinctInstructionsPerTask) {
  for (int t = 0; t < sim::kNumTasks; ++t) {
    const auto& v = people_instructions(static_cast<sim::Task>(t));
    SCOPED_TRACE(std::string(sim::task_name(static_cast<sim::Task>(t))));
    EXPECT_EQ(v.size(), 10u);
    std::set<std::string> canon;
    for (const auto& s : v) {
      EXPECT_FALSE(canonicalize(s).empty());
      canon.insert(canonicalize(s));
    }
    EXPECT_EQ(canon.size(), v.size()) << "two instructions of the task differ only in casing or punctuation";
  }
}

TEST(People, NoneIsAPhrasingTheGrammarMakes) {
  const Phrasebook& pb = Phrasebook::get();
  for (int t = 0; t < sim::kNumTasks; ++t)
    for (const auto& s : people_instructions(static_cast<sim::Task>(t)))
      EXPECT_FALSE(pb.grammar_makes(canonicalize(s))) << sim::task_name(static_cast<sim::Task>(t)) << ": '" << s << "'";
}

TEST(People, GrammarMakesSeesThroughTheAnnotatorsDecorations) {
  // the check above could pass by never matching: it must recognise grammar text, decorated or not.
  const Phrasebook& pb = Phrasebook::get();
  const std::string& phrase = pb.train(sim::Task::kOpenDrawer).front();
  EXPECT_TRUE(pb.grammar_makes(phrase));
  EXPECT_TRUE(pb.grammar_makes("can you " + phrase));
  EXPECT_TRUE(pb.grammar_makes(phrase + " please"));
  EXPECT_TRUE(pb.grammar_makes("now " + phrase + " for me"));
  for (const auto& s : pb.test(sim::Task::kPushRed)) EXPECT_TRUE(pb.grammar_makes(s)) << s;  // held-out ones too
  EXPECT_TRUE(pb.grammar_makes(pb.non_task("do_nothing").front()));
  EXPECT_FALSE(pb.grammar_makes("can you " + phrase + " and dance"));
  EXPECT_FALSE(pb.grammar_makes(""));
}

}  // namespace
}  // namespace mcil::lang
