// every `mcil` subcommand: int cmd_<name>(int argc, char** argv), argv[0] being the first flag.
// each is defined in the folder of the part it belongs to and listed in cli/main.cc.
#pragma once

namespace mcil {
int cmd_config(int argc, char** argv);        // cli/: print the resolved config
int cmd_skills(int argc, char** argv);        // actors/: scripted skill success table, chain counts
int cmd_embed(int argc, char** argv);         // lang/use/: embed texts with the pretrained sentence encoder
int cmd_phrases(int argc, char** argv);       // lang/: instruction sets, counts, tokenizer vocab, annotator quality
int cmd_collect(int argc, char** argv);       // actors/collect/: parallel actors writing episode shards
int cmd_inspect(int argc, char** argv);       // actors/collect/: what shards hold, checksums, oracle events
int cmd_render(int argc, char** argv);        // actors/collect/: an episode of a shard to PNG frames
int cmd_annotate(int argc, char** argv);      // replay/: hindsight instructions for a share of play windows
int cmd_loader(int argc, char** argv);        // replay/: build batches from the shards, send them to the learner ranks
int cmd_batch_sink(int argc, char** argv);    // net/: stand-in learner rank, validates and counts batches
int cmd_batch_source(int argc, char** argv);  // net/: stand-in loader, sends synthetic batches
int cmd_net_keygen(int argc, char** argv);    // net/: CURVE key pairs for net.curve_key_dir
int cmd_train_synthetic(int argc, char** argv);  // model/: train on in-memory synthetic play, print the loss curve
int cmd_eval(int argc, char** argv);  // evaluator/: Multi-18 and Chain-N from a checkpoint in parallel evaluators
int cmd_results(int argc, char** argv);
int cmd_fit_check(int argc, char** argv);  // evaluator/: teacher-forced and closed-loop checks on play windows  //
                                           // evaluator/: paper-style table (and PNG) of a results file
int cmd_overfit(int argc, char** argv);    // evaluator/: fit one fixed batch of play windows (docs/learning.md)
int cmd_dashboard(int argc, char** argv);  // evaluator/: live terminal view of metrics, eval results, process health
int cmd_interact(int argc, char** argv);   // evaluator/: type instructions while a checkpoint's policy acts
int cmd_run(int argc, char** argv);        // deploy/: collect, annotate, learn, eval on one machine
int cmd_learn(int argc, char** argv);      // learner/: data-parallel MCIL training from shards (mpirun -np R)
}  // namespace mcil
