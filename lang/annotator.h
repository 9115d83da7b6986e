// the hindsight annotator (paper Algorithm 3 without people): reads what happened in a window
// of play states, with the task oracles (sim/tasks.h) and simple motion facts, and writes one
// instruction the way a person would, from the phrasebook (phrases.h).
#pragma once
#include <cstdint>
#include <string>
#include <string_view>
#include <vector>

#include "lang/phrases.h"
#include "sim/tasks.h"

namespace mcil::lang {

// a task the oracles say was done in the window: valid at the window's first state, and
// task_success(first, s_t) at step `first_step` (the first such t).
struct Event {
  sim::Task task;
  int first_step = 0;
  bool holds_at_end = false;  // success(first, last) as well
};

// every oracle event of the window, ordered by first_step (ties by task id). states: T x 19.
std::vector<Event> find_events(const float* states, int T);

// the non-task reading of a window (a kNonTaskLabels entry), from motion facts alone: what
// moved between the first and last state and by how much (thresholds in annotator.cc).
std::string_view motion_label(const float* first19, const float* last19);

struct Annotation {
  std::string text;                    // the instruction as typed (decorated, maybe two clauses)
  std::string label;                   // the main action: a task name or a non-task label
  std::vector<std::string> described;  // label of each clause, in text order (label is one of them)
  std::vector<Event> events;           // every oracle event found in the window
};

struct AnnotatorOptions {
  double join_prob = 0.3;     // two clauses when the window shows two things
  double prefix_prob = 0.12;  // "please", "now", "can you", ...
  double suffix_prob = 0.06;  // "please", "now", "gently", ...
  double typo_prob = 0.03;    // one letter dropped or two swapped in one word
};

// annotates a window (states: T x 19 floats, T >= 2). deterministic in (states, seed, set).
// set kTrain: training phrasings, decorated like typed text, sometimes two clauses.
// set kTest / kOodSyn: the main action only, as a canonical test / OOD-syn instruction of its
// task (non-task windows use training phrasings: the sets hold tasks only).
// throws std::invalid_argument if T < 2 or states is null.
Annotation annotate(const float* states, int T, uint64_t seed, PhraseSet set = PhraseSet::kTrain,
                    const AnnotatorOptions& opt = {});

// does the annotation agree with the oracle events of its window? every clause naming a task is
// an event; a window whose main label is a non-task label has no event holding at its end, and
// its non-task clauses agree with motion_label() (for the whole window or the part after the
// event they follow).
bool label_agrees(const Annotation& a, const float* states, int T);

// "mcil-annotator/<grammar version>": recorded in annotation files (proto/annotation.proto).
std::string_view annotator_version();

}  // namespace mcil::lang
