// `mcil eval --live`: evaluation of the learner's parameters while it trains (evaluator/README.md
// "Live evaluation").
//
// every live evaluator process subscribes to the learner's params (net::ParamsSubscriber,
// conflated: when a round ends, the newest version wins) and, for each new version, runs one
// benchmark round (the same work list every round, so versions are comparable) in its own fork
// pool (evaluator/parallel.h: an evaluator process that dies loses only its in-flight episode).
// processes split a round without overlap by claiming episodes: before running episode i of
// version V a worker creates `<results>.claims/step<S>-<crc>/<i>` with O_EXCL; whoever creates
// it runs it. so a late joiner takes a share of the round in progress and of every later one,
// and the share of a process that dies is picked up by the others (except its in-flight
// episode). results are appended (one write per line, O_APPEND) to the shared results file,
// tagged with the parameter step, and sent as EvalResult messages to the dashboard.
#pragma once
#include <cstdint>
#include <string>
#include <vector>

#include "evaluator/episode.h"
#include "evaluator/results.h"
#include "evaluator/trained_model.h"
#include "proto/messages.pb.h"

namespace mcil::eval {

// a model of the learner's config with fresh parameters (they arrive over the network) and the
// learner's tokenizer (replay::training_tokenizer) when the model reads scratch language.
TrainedModel live_model(const proto::Config& cfg);

struct LiveOptions {
  int evaluators = 1;  // worker processes of this live evaluator (its fork pool)
  uint32_t id = 0;     // telemetry sender "evaluator-<id>"; results carry evaluator id + worker
  int rounds = 0;      // stop after this many rounds (0: until SIGTERM/SIGINT)
  // a version less than this many steps past the last one this process evaluated is skipped
  // (0: every version): the evaluator then sleeps instead of taking the learner's cores.
  int64_t every_steps = 0;
  std::string results;                            // shared results file (appended to)
  std::string params_endpoint, results_endpoint;  // empty: net.params_endpoint / net.results_endpoint
};

// the EvalResult of one episode record (suite "multi18" or "chain<N>", chains' task "a>b>c").
proto::EvalResult make_eval_result(const EpisodeRecord& r);

// runs until SIGTERM/SIGINT (installed here) or opt.rounds rounds; returns 0, or 3 when episodes
// were lost (an evaluator died mid-episode).
int run_live(TrainedModel& tm, Method method, const std::vector<EpisodeSpec>& work, const StageTiming& timing,
             const EmbeddingTable& emb, const LiveOptions& opt);

}  // namespace mcil::eval
