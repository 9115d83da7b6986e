// the results file (JSON lines, one per episode) and the paper-style table made from it.
//
// a line: {"format":1,"method":"lang","kind":"multi"|"chain","tasks":["open_drawer",...],
//   "instructions":[...],"success":[true,...],"valid":[...],"steps":[...],"seed":N,
//   "episode":i,"evaluator":e,"param_step":S,"param_version":"<checkpoint path or publisher id>"}
// chain lines also carry "chain_protocol" ("paper" or "continue"; a line without it was made
// before the field existed, by the continue protocol); under the paper's protocol the stages after
// a timed-out one are not attempted: success and valid false, steps 0. optional fields:
// "instruction_set" (test, people, ... or a file), "eval_seed" (the benchmark seed),
// "other_done" (per stage, the other tasks done during it: StageResult::other_done) and "starts"
// (the start scheme, start_scheme_name, only when not neutral: "after_task"; a line without it
// started neutral).
// lost episodes are written as {"format":1,"lost":true,"episode":i,...} and counted apart.
#pragma once
#include <cstdint>
#include <cstdio>
#include <map>
#include <string>
#include <vector>

#include "evaluator/episode.h"

namespace mcil::eval {

inline constexpr int kResultsFormat = 1;

struct EpisodeRecord {
  std::string method, param_version;
  int64_t param_step = 0;
  EpisodeKind kind = EpisodeKind::kMulti;
  std::vector<std::string> tasks, instructions;
  std::vector<bool> success, valid;
  std::vector<int> steps;
  std::vector<std::vector<std::string>> other_done;  // per stage (empty: not recorded)
  uint64_t seed = 0;
  int episode = 0, evaluator = 0;
  bool lost = false;
  std::string chain_protocol = "paper";  // chains only: chain_protocol_name()
  std::string instruction_set;           // EpisodeSpec::instruction_set ("" if not recorded)
  uint64_t eval_seed = 0;
  std::string starts = "neutral";  // start_scheme_name(EpisodeSpec::starts); written only when not neutral
};

std::string record_to_json(const EpisodeRecord& r);
// throws std::runtime_error naming `origin` (file:line) and the bad field.
EpisodeRecord record_from_json(const std::string& line, const std::string& origin);
EpisodeRecord make_record(const EpisodeSpec& ep, const std::vector<StageResult>& stages, Method m, int64_t param_step,
                          const std::string& param_version, int evaluator,
                          ChainProtocol protocol = ChainProtocol::kPaper);

// reads every line of `path`; throws std::runtime_error naming the file and line. a torn last
// line (no newline at the end of the file and not a whole record: a write cut short by a full
// disk or a crash) is skipped with a warning naming the file and line; a bad line anywhere else,
// or a bad last line that ends with its newline, is an error.
std::vector<EpisodeRecord> read_results(const std::string& path);
// the same for the text of a results file already read (a pipe can be read once); `name` is the
// file errors name.
std::vector<EpisodeRecord> parse_results(std::string text, const std::string& name);

// the results file of `mcil eval`, written so that an existing file is never emptied before the
// run has its results: lines go to a temporary file in the same directory (<path>.tmp.<pid>,
// flushed per line) and commit() renames it over `path` (after fsync). with `append` the
// temporary file starts as a copy of the existing file (a torn last line dropped, with a
// warning, so that the new lines do not join it). a path that exists and is not a regular file
// (a pipe, /dev/full), and any path under /dev/ or /proc/ (/dev/stdout even when redirected to a
// file), is written directly. every write is checked: a failure (a full
// disk) throws std::runtime_error naming the file; a writer destroyed before commit() removes its
// temporary file and leaves `path` as it was.
class ResultsWriter {
 public:
  ResultsWriter(const std::string& path, bool append);
  ~ResultsWriter();
  ResultsWriter(const ResultsWriter&) = delete;
  ResultsWriter& operator=(const ResultsWriter&) = delete;
  // one line (without its newline), flushed.
  void write_line(const std::string& line);
  // flush, fsync, close, rename over the path (directly written: flush and close).
  void commit();
  const std::string& path() const { return path_; }
  const std::string& temp_path() const { return tmp_; }  // "" when written directly

 private:
  [[noreturn]] void fail(const std::string& what, int err) const;
  std::string path_, tmp_;
  std::FILE* f_ = nullptr;
  bool committed_ = false;
};

// 95% Wilson score interval of k successes in n trials, as fractions (n = 0: [0, 1]).
struct Interval {
  double lo = 0, hi = 1;
};
Interval wilson95(int k, int n);
// 95% percentile bootstrap interval of the mean of `x` (deterministic: fixed seed).
Interval bootstrap95(const std::vector<double>& x, int resamples = 2000, uint64_t seed = 1);

struct TaskCell {
  int ok = 0, n = 0;
  // over the failed episodes: how many did each other task instead (StageResult::other_done)
  std::map<std::string, int> failed_did;
};
struct ChainCell {
  std::vector<double> scores;  // share of stages completed, per sequence
  int stages_ok = 0, stages = 0;
  double mean() const;
};
// a task as a stage of the paper's chains (every length pooled): as the first stage (from the
// neutral start) and at a later stage (reached: every stage before it done), and how many
// sequences it ended (their first failed stage).
struct StageCell {
  int first_ok = 0, first_n = 0, later_ok = 0, later_n = 0, ended = 0;
};
// one table per (method, param_step, param_version, starts), in the order first seen.
struct Summary {
  std::string method, param_version;
  int64_t param_step = 0;
  std::string starts = "neutral";                 // EpisodeRecord::starts
  std::map<std::string, TaskCell> tasks;          // by task name
  std::map<int, ChainCell> chains;                // by length, the paper's protocol
  std::map<int, ChainCell> chains_continue;       // by length, the continue protocol (not the paper's)
  std::map<std::string, StageCell> chain_stages;  // by task name, the paper's protocol
  std::map<int, std::vector<int>> stages_done;    // by length: sequences that did 0, 1, .., N stages
  int lost = 0;
};
std::vector<Summary> summarize(const std::vector<EpisodeRecord>& recs);

// the paper-style table: per-task success % (k/n) [95% CI], Multi-18 average, Chain-N scores;
// beside each task, the other tasks its failed episodes did most often ("failed: grasp_lift 12").
std::string format_table(const Summary& s);
// the paper's chains by stage (`mcil results --stages`): per task, success as the first stage and
// at a later stage and the sequences it ended; per length, how many sequences did 0..N stages.
// empty when `s` has no chains by the paper's protocol.
std::string format_chain_stages(const Summary& s);
// charts (per-task bars, Chain-N, learning curves) are drawn by evaluator/plots.py (matplotlib);
// `mcil results --png` runs it.

}  // namespace mcil::eval
