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

// how training text (PhraseSet::kTrain) is typed. each decoration is drawn on its own, in a fixed
// order (decorate() in annotator.cc). the test instructions are canonical, so most training text
// stays close to them: with the defaults, the product of the word-changing kinds leaves ~56% of
// single-clause annotations with canonical words only (canonicalize() gives a training phrasing;
// casing, punctuation and spacing do not count; tests/lang/annotator_variety_test.cc checks the
// range). kTest / kOodSyn annotations are never decorated.
struct AnnotatorOptions {
  double join_prob = 0.3;  // two clauses when the window shows two things
  // words in front: the grammar's politeness prefix, or else a lead-in (exclusive).
  double prefix_prob = 0.12;   // "please", "now", "can you", "i want you to", ... (Phrasebook prefixes)
  double lead_in_prob = 0.05;  // "go ahead and", "i need you to", "let's", "would you", ... (Filler::kLeadIn)
  // words in front of that: a framing tag, or else a filler opener (exclusive).
  double tag_prob = 0.03;     // "task: ...", "your goal - ...", "this time, ..." (Filler::kTag)
  double opener_prob = 0.08;  // "hey, ...", "alright ...", "robot! ...", "so... ..." (Filler::kOpener)
  // words after the request: the grammar's suffix, then a closer after everything.
  double suffix_prob = 0.06;  // "please", "now", "gently", ... (Phrasebook suffixes)
  double closer_prob = 0.06;  // "... thanks", "..., if you can", "... - when you're ready" (Filler::kCloser)
  // telegraphic style: every "the" left out ("open drawer", "put block in shelf").
  double drop_article_prob = 0.05;
  // one misspelt word of 4+ letters, never its first letter, one of TypoKind (uniform): a letter
  // dropped, two neighbours swapped, a letter doubled, a neighbouring key hit instead.
  double typo_prob = 0.09;
  // a doubled space, or no space after a comma or colon (invisible to the tokenizer).
  double spacing_prob = 0.04;
  // "?" at the end: of a plain request ("open the drawer?"), and of one worded as a question
  // ("can you ...", "would you ...", "..., will you", "..., ok").
  double question_prob = 0.05;
  double asked_question_prob = 0.6;
  // the people set (lang/people.h) is held out: a typed text that is one of its lines (compared
  // canonically) is decorated again, so training text never reproduces a people line.
  bool avoid_people_lines = true;
};

// the kinds of typo the annotator makes.
enum class TypoKind : int { kDrop, kSwap, kDouble, kNeighbourKey };
inline constexpr int kNumTypoKinds = 4;

// every misspelling of one kind the annotator may type for the lowercase ASCII word `w`: none
// for words under 4 letters; never at the first letter (and a drop never at the last one);
// never a word of training text or an OOD-syn synonym word, so a typo is always an
// unknown word and OOD-syn words stay unseen in training. sorted, distinct.
std::vector<std::string> typo_candidates(std::string_view w, TypoKind kind);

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

// "mcil-annotator/<version>": recorded in annotation files (proto/annotation.proto); bumped when
// the grammar or the decoration changes what is typed.
std::string_view annotator_version();

}  // namespace mcil::lang
