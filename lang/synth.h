// synthetic windows with a known meaning, for the annotator's tests and quality measure
// (`mcil phrases --quality`): a valid start from the sim's samplers, then keyframes of what a
// behaviour does to the 19-float state (the hand goes to a handle, the drawer slides 20 cm,
// ...), interpolated over T steps with a little hand jitter. no physics: real play windows come
// from `mcil collect` shards.
#pragma once
#include <cstdint>
#include <string>
#include <string_view>
#include <vector>

namespace mcil::lang {

// every label synth_window can build: the 18 task names, then every non-task label.
const std::vector<std::string>& synth_labels();

// writes T x 19 floats to `states` (resized) showing `label`. deterministic in (label, seed, T).
// throws std::invalid_argument for an unknown label or T < 4.
void synth_window(std::string_view label, uint64_t seed, int T, std::vector<float>* states);

struct QualityReport {
  int windows = 0;
  int oracle_agree = 0;               // label_agrees(): every described task is an oracle event, else no event
  int truth_agree = 0;                // the main label is the behaviour the window was built to show
  int distinct_texts = 0;             // distinct instructions as typed
  int distinct_words = 0;             // distinct words of those (canonicalized; typos count as words)
  std::vector<std::string> failures;  // "built X, annotated Y: text" (the first 20)
};

// annotates `per_label` windows of every synth label (T drawn from [16, 32]).
QualityReport synth_quality(int per_label, uint64_t seed);

}  // namespace mcil::lang
