// running a list of episodes in M forked evaluator processes.
//
// item i goes to evaluator i mod M (no overlap). each evaluator builds its own state (Env,
// Policy) in the child, then for each item writes "S <i>" before and "R <i> <line>" after it to
// a pipe that only the parent reads; the parent hands every result line to `sink` (in the
// order they finish) and so is the only writer of the results file. when an evaluator dies
// (crash, SIGKILL), the parent logs it, reports its in-flight item as lost, and forks a
// replacement for the items it had not finished; a replacement that dies before finishing any
// item ends that share (those items are reported lost too).
#pragma once
#include <functional>
#include <string>
#include <vector>

namespace mcil::eval {

// called in the child, once per evaluator process: returns the per-item function, which maps an
// item index to one result line (no newline). exceptions end the evaluator (its items are lost).
using MakeWorker = std::function<std::function<std::string(int item)>(int evaluator)>;

struct ParallelReport {
  int done = 0;
  std::vector<int> lost;     // items not run (in flight when their evaluator died, or never started)
  int deaths = 0;            // evaluator processes that ended abnormally
  bool cancelled = false;    // `cancelled()` returned true: every evaluator was killed
  std::vector<int> not_run;  // items never started because of the cancel (in-flight ones are in `lost`)
};

// runs items [0, n) over `evaluators` processes; `sink(item, evaluator, line)` runs in the parent.
// `cancelled` (optional) is polled at least once a second and after every signal that interrupts
// the wait (install handlers without SA_RESTART): when it returns true the evaluators are killed
// (SIGKILL) and reaped, and run_parallel returns at once (live evaluation stops on SIGTERM this way).
ParallelReport run_parallel(int n, int evaluators, const MakeWorker& make_worker,
                            const std::function<void(int item, int evaluator, const std::string& line)>& sink,
                            const std::function<bool()>& cancelled = {});

}  // namespace mcil::eval
