// instructions written by hand in people's style (filler words, word orders, questions,
// fragments, casing, punctuation, typos) for the 18 tasks: the "people" row of the standard
// benchmark (`mcil eval --instructions people`). none of them is a phrasing the grammar of
// phrases.h produces (tested), so they measure what the grammar does not cover.
#pragma once
#include <string>
#include <vector>

#include "sim/tasks.h"

namespace mcil::lang {

// the instructions of task t, as typed (not canonicalized); 10 per task.
const std::vector<std::string>& people_instructions(sim::Task t);

}  // namespace mcil::lang
