// mcil: one binary, one subcommand per process role (see README.md and docs/design.md §1).
#include <google/protobuf/stubs/common.h>

#include <cstdio>
#include <cstring>
#include <exception>
#include <string>

#include "cli/commands.h"
#include "common/flags.h"
#include "proto/config.h"

namespace mcil {

int cmd_config(int argc, char** argv) {
  Flags f("config", "Print the resolved config (embedded defaults, file, --set overrides) as text format.");
  f.add_config_flags();
  f.add_bool("hash", "print only the config hash that messages between processes carry");
  if (!f.parse(argc, argv)) return 0;
  const proto::Config cfg = load_config(f.str("config"), f.overrides());
  if (f.on("hash")) {
    std::printf("%016llx\n", static_cast<unsigned long long>(config_hash(cfg)));
  } else {
    std::fputs(config_to_text(cfg).c_str(), stdout);
  }
  return 0;
}

namespace {

struct Command {
  const char* name;
  int (*fn)(int, char**);
  const char* summary;
};

// the table of subcommands; parts add their entry when they land.
const Command kCommands[] = {
    {"collect", cmd_collect, "run play/demo actors in parallel and write episode shards"},
    {"inspect", cmd_inspect, "what shards hold: frames, duration, oracle events, checksums"},
    {"render", cmd_render, "render an episode of a shard to PNG frames (and video with ffmpeg)"},
    {"annotate", cmd_annotate, "pair a share of play windows with hindsight instructions"},
    {"loader", cmd_loader, "build training batches from the shards and stream them to the learner ranks"},
    {"config", cmd_config, "print the resolved config"},
    {"batch-sink", cmd_batch_sink, "stand-in learner rank: receive, validate and count batches"},
    {"batch-source", cmd_batch_source, "stand-in loader: send synthetic batches"},
    {"net-keygen", cmd_net_keygen,
     "write a CURVE key pair per role (learner, dashboard, loader, evaluator) for net.curve_key_dir"},
    {"run", cmd_run, "the main job on one machine: collect, annotate, learn, evaluate (embedded defaults)"},
    {"learn", cmd_learn, "train the model on play shards + annotations (data parallel with mpirun -np R)"},
    {"train-synthetic", cmd_train_synthetic, "train the model on in-memory synthetic play; print the loss curve"},
    {"eval", cmd_eval, "run Multi-18 and Chain-N from a checkpoint (or --method scripted) in parallel evaluators"},
    {"fit-check", cmd_fit_check, "teacher-forced and closed-loop checks of a checkpoint on relabeled play windows"},
    {"overfit", cmd_overfit, "train a fresh model on one fixed batch of play windows: how far below holding still"},
    {"dashboard", cmd_dashboard, "live terminal view: loss curves, throughput, Multi-18/Chain-N success, who is alive"},
    {"interact", cmd_interact,
     "type instructions one after another while a checkpoint's policy acts; oracle events, frames"},
    {"results", cmd_results, "paper-style table (and --png chart, evaluator/plots.py) of an eval results file"},
    {"skills", cmd_skills, "scripted skill success table (and --chains counts)"},
    {"embed", cmd_embed, "embed texts with the pretrained sentence encoder (TransferLangLfP)"},
    {"phrases", cmd_phrases, "instruction sets (train/test/ood_syn), counts, tokenizer vocab, annotator quality"},
};

void usage() {
  std::fputs("usage: mcil <command> [flags]   (mcil <command> --help for its flags)\n\ncommands:\n", stderr);
  for (const auto& c : kCommands) std::fprintf(stderr, "  %-10s %s\n", c.name, c.summary);
}

}  // namespace
}  // namespace mcil

int main(int argc, char** argv) {
  GOOGLE_PROTOBUF_VERIFY_VERSION;
  if (argc < 2 || !std::strcmp(argv[1], "--help") || !std::strcmp(argv[1], "-h") || !std::strcmp(argv[1], "help")) {
    mcil::usage();
    return argc < 2 ? 2 : 0;
  }
  for (const auto& c : mcil::kCommands) {
    if (std::strcmp(argv[1], c.name) != 0) continue;
    try {
      return c.fn(argc - 2, argv + 2);
    } catch (const std::exception& e) {
      std::fprintf(stderr, "mcil %s: error: %s\n", c.name, e.what());
      return 1;
    }
  }
  std::fprintf(stderr, "mcil: unknown command '%s'\n\n", argv[1]);
  mcil::usage();
  return 2;
}
