// the standard benchmark, the one every reported figure uses (`mcil eval --benchmark standard`):
// over each of five eval seeds, Multi-18 with the test instructions and with people's
// instructions (lang/people.h; language methods only), 10 episodes per task, and Chain-2/3/4 on a
// fixed sample of sequences stratified over the first task (the same sequences for every seed and
// every checkpoint; start states and instructions from the eval seed), chains scored by the paper's
// protocol. Each row is reported per seed and pooled with a 95% interval: Wilson over episodes for
// Multi-18; for Chain-N, whose pooled rate is stages done / (N x sequences) = the mean over
// sequences of done / N, a bootstrap over sequences (stages of one sequence are not independent:
// under the paper's protocol one timeout zeroes the rest).
#pragma once
#include <cstdint>
#include <map>
#include <string>
#include <vector>

#include "evaluator/episode.h"
#include "evaluator/results.h"

namespace mcil::eval {

struct StandardBenchmark {
  static constexpr uint64_t kEvalSeeds[] = {100, 303, 404, 505, 606};
  static constexpr int kEpisodesPerTask = 10;
  // per chain length at least (stratified_chains); Chain-2 has only 241 valid sequences: all of them.
  static constexpr int kChainSequences = 300;
  static constexpr uint64_t kChainSampleSeed = 2026;  // fixes which sequences; never change it
};

// the whole work list, indices 0..n-1: per eval seed, Multi-18 (test), Multi-18 (people) when
// `with_people`, then Chain-2, -3, -4. the Multi-18 episodes of seed S are exactly those of
// `mcil eval --episodes-per-task 10 --set eval.seed=S [--instructions people]`: the people row has
// the test row's starts, so the two compare pairwise.
std::vector<EpisodeSpec> standard_work_list(bool with_people);

// one row of the table: successes / trials per eval seed and pooled (Multi-18: episodes; Chain-N:
// stages).
struct StandardRow {
  std::string name;                                  // "Multi-18 (test)", "Multi-18 (people)", "Chain-2", ...
  std::map<uint64_t, std::pair<int, int>> per_seed;  // eval seed -> (ok, n)
  int ok = 0, n = 0;
  int sequences = 0;                    // chains: sequences per seed
  std::vector<double> sequence_scores;  // chains: done / N of every sequence, all seeds
  double rate() const { return n ? static_cast<double>(ok) / n : 0.0; }
  Interval interval95() const;  // Wilson over episodes, or a bootstrap over sequences for chains
};
// the rows found in `recs`, in table order; lost episodes are skipped and counted in `lost`.
// throws std::runtime_error when the records are of more than one checkpoint (method, param step,
// param version), or hold episodes that did not start neutral (EpisodeRecord::starts).
std::vector<StandardRow> standard_rows(const std::vector<EpisodeRecord>& recs, int* lost = nullptr);
// the markdown table: one column per seed, then the pooled rate with its count and 95% interval.
std::string format_standard(const std::vector<StandardRow>& rows);
// the rows as one JSON object {"rows":[{"name","ok","n","rate","interval95":[lo,hi],"interval",
// "per_seed":{...}}]}
// plus `extra` fields (checkpoint, step, seconds, ...).
std::string standard_json(const std::vector<StandardRow>& rows, const std::map<std::string, std::string>& extra);

}  // namespace mcil::eval
