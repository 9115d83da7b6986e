// the instruction phrasebook: a paraphrase grammar per task and per non-task behaviour, and
// the instruction sets built from it deterministically (no files, no randomness beyond fixed
// seeds): training phrasings, test phrasings (~74% of them also training phrasings, as in the
// paper's appendix "Datasets") and OOD-syn (test phrasings with words swapped for synonyms that
// never occur in any training text). see lang/README.md for the design and the counts.
//
// phrasings in the sets are canonical: lowercase ASCII words separated by single spaces, no
// punctuation. the annotator (annotator.h) decorates them (politeness, fillers, casing,
// punctuation, rare typos) the way people type; canonicalize() undoes casing, punctuation and
// spacing only.
#pragma once
#include <cstdint>
#include <memory>
#include <optional>
#include <random>
#include <set>
#include <string>
#include <string_view>
#include <vector>

#include "sim/tasks.h"

namespace mcil::lang {

enum class PhraseSet : int { kTrain, kTest, kOodSyn };
std::string_view phrase_set_name(PhraseSet);  // "train", "test", "ood_syn"
std::optional<PhraseSet> phrase_set_from_name(std::string_view);

// behaviours that are not one of the 18 tasks, each with its own training phrasings.
// reach_<dir>: the hand moved mostly along one axis; open/close_gripper: the fingers moved;
// reach_block: the hand ended near the block; move/rotate/hold/drop_block: the block moved
// without a task being done; <open|close>_<drawer|sliding>_slightly: part of a task's motion;
// reach_<thing>: the hand ended at a handle or button without using it; do_nothing: nothing moved.
enum class NonTask : int {
  kReachLeft,
  kReachRight,
  kReachForward,
  kReachBack,
  kReachUp,
  kReachDown,
  kOpenGripper,
  kCloseGripper,
  kReachBlock,
  kMoveBlock,
  kRotateBlock,
  kHoldBlock,
  kDropBlock,
  kOpenDrawerSlightly,
  kCloseDrawerSlightly,
  kOpenSlidingSlightly,
  kCloseSlidingSlightly,
  kReachDoorHandle,
  kReachDrawerHandle,
  kReachRedButton,
  kReachGreenButton,
  kReachBlueButton,
  kDoNothing,
};
inline constexpr int kNumNonTask = 23;
static_assert(static_cast<int>(NonTask::kDoNothing) + 1 == kNumNonTask);
// the label of each, in NonTask order: written into annotation files and the phrasebook's keys,
// so a name never changes.
inline constexpr std::string_view kNonTaskLabels[kNumNonTask] = {
    "reach_left",
    "reach_right",
    "reach_forward",
    "reach_back",
    "reach_up",
    "reach_down",
    "open_gripper",
    "close_gripper",
    "reach_block",
    "move_block",
    "rotate_block",
    "hold_block",
    "drop_block",
    "open_drawer_slightly",
    "close_drawer_slightly",
    "open_sliding_slightly",
    "close_sliding_slightly",
    "reach_door_handle",
    "reach_drawer_handle",
    "reach_red_button",
    "reach_green_button",
    "reach_blue_button",
    "do_nothing",
};
constexpr std::string_view non_task_name(NonTask l) { return kNonTaskLabels[static_cast<int>(l)]; }
std::optional<NonTask> non_task_from_name(std::string_view);
bool is_non_task_label(std::string_view);
// the reach_* labels: the hand went along an axis (reach_left .. reach_down) or to a thing
// (reach_block, reach_door_handle .. reach_blue_button).
constexpr bool is_reach(NonTask l) {
  return l <= NonTask::kReachDown || l == NonTask::kReachBlock ||
         (l >= NonTask::kReachDoorHandle && l <= NonTask::kReachBlueButton);
}

// kinds of filler the annotator adds to training text besides the politeness prefix and suffix.
enum class Filler : int { kOpener, kLeadIn, kCloser, kTag };
inline constexpr int kNumFillers = 4;

// lowercase ASCII, punctuation (.,!?;:") turned into spaces, runs of spaces collapsed, trimmed.
std::string canonicalize(std::string_view text);

class Phrasebook {
 public:
  // the one phrasebook of the process, built on first use (about 100 ms), then immutable and
  // safe to share between threads.
  static const Phrasebook& get();

  // sorted, distinct canonical phrasings.
  const std::vector<std::string>& train(sim::Task t) const { return train_[static_cast<int>(t)]; }
  // the test instructions of a task, in a fixed order (kTestPerTask of them).
  const std::vector<std::string>& test(sim::Task t) const { return test_[static_cast<int>(t)]; }
  // every test instruction with one or more words replaced by out-of-training synonyms, sorted.
  const std::vector<std::string>& ood_syn(sim::Task t) const { return ood_[static_cast<int>(t)]; }
  const std::vector<std::string>& set(PhraseSet s, sim::Task t) const;
  // training phrasings of a non-task label; throws std::invalid_argument for an unknown label.
  const std::vector<std::string>& non_task(std::string_view label) const;

  // a canonical training phrasing for `label` (a task name or a non-task label), drawn by
  // random expansion of its grammar (common short forms come up more often than rare ones),
  // never one held out for test. throws std::invalid_argument for an unknown label.
  std::string sample_train(std::string_view label, std::mt19937_64& rng) const;
  // a test instruction of the task, uniformly.
  const std::string& sample_test(sim::Task t, std::mt19937_64& rng) const;
  // the decorations the annotator uses (canonical words): politeness prefixes and suffixes,
  // joiners between two clauses ("then", "and then", ...).
  std::string sample_prefix(std::mt19937_64& rng) const;
  std::string sample_suffix(std::mt19937_64& rng) const;
  std::string sample_joiner(std::mt19937_64& rng) const;
  // the annotator's other filler (annotator.h, AnnotatorOptions), kept apart from the politeness
  // prefixes and suffixes so that grammar_makes() keeps its meaning: openers ("hey", "alright",
  // "robot"), lead-ins ("go ahead and", "i need you to", "let's"), closers ("thanks", "if you
  // can") and framing tags ("task", "your goal"). canonical words; their words are training words.
  std::string sample_filler(Filler kind, std::mt19937_64& rng) const;
  const std::vector<std::string>& fillers(Filler kind) const;  // every expansion, sorted

  // whether the grammar can make this canonical text as one clause: a phrasing of any task
  // (training or held out) or non-task label, with or without one politeness prefix and one
  // suffix as the annotator adds them. the "people" set (people.h) holds none of these. the
  // fillers (sample_filler) are deliberately not part of this: people_test's check is about the
  // phrasing grammar, and the annotator keeps its typed text off the people lines itself
  // (AnnotatorOptions::avoid_people_lines).
  bool grammar_makes(std::string_view canonical) const;

  // every word any training text can contain (task and non-task phrasings, decorations, fillers).
  const std::set<std::string>& train_words() const { return train_words_; }
  // the out-of-training synonym table: a key (1 or 2 words of test text) -> its synonyms.
  const std::vector<std::pair<std::string, std::vector<std::string>>>& synonyms() const { return synonyms_; }

  static constexpr int kTestPerTask = 27;
  static constexpr int kTestFromTrain = 20;  // 20/27 = 74.1% of test phrasings are training ones

 private:
  Phrasebook();
  struct Rules;
  std::vector<std::string> train_[sim::kNumTasks], test_[sim::kNumTasks], ood_[sim::kNumTasks];
  std::vector<std::string> held_out_[sim::kNumTasks];
  std::vector<std::vector<std::string>> non_task_;
  std::set<std::string> train_words_;
  std::vector<std::pair<std::string, std::vector<std::string>>> synonyms_;
  std::shared_ptr<const Rules> rules_;
};

// convenience forms of Phrasebook::get().
const std::vector<std::string>& train_instructions(sim::Task);
const std::vector<std::string>& test_instructions(sim::Task);
const std::vector<std::string>& ood_syn_instructions(sim::Task);

// all substitutions of `synonyms` into the canonical `text`: every non-empty combination of
// matched keys (longest match first, non-overlapping), each key replaced by one of its synonyms.
// sorted, distinct; the original text is not included.
std::vector<std::string> synonym_variants(
    std::string_view text, const std::vector<std::pair<std::string, std::vector<std::string>>>& synonyms);

}  // namespace mcil::lang
