// in-process batches for the MCIL loss, straight from the episode shards (and the annotation
// file): one model::Batch per context dataset of cfg.train.datasets. The learner uses it while
// no loader process exists; a future `mcil loader` builds the same batches with it and sends
// them over net/.
//
// datasets (DatasetConfig.goal):
//   "state"        relabeled play (paper Algorithm 2): windows uniform over every (episode,
//                  start, length) of the play shards, goal = the window's last state.
//   "lang_scratch" hindsight language (Algorithm 3): windows uniform over the annotations,
//                  goal = the instruction's subword ids (lang::Tokenizer).
//   others ("image", "lang_pretrained", "task_id") are refused with a message naming the
//   dataset (not built here yet).
// every batch is padded to T = train.window_max (lengths[b] = the window length), actions are
// quantized to the model's bins over sim::action_bounds(). DatasetConfig.source overrides the
// play directory / annotation file of that dataset.
//
// sampling is a pure function of (seed, stream, step, dataset): set_step() reseeds every
// dataset's generator from derive_seed({seed, stream, step, k}), so a rank resumed at step s
// draws exactly the batches it would have drawn without the interruption, and no generator
// state has to be checkpointed.
#pragma once
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "lang/tokenizer.h"
#include "model/batch.h"
#include "proto/annotation.pb.h"
#include "proto/config.pb.h"
#include "replay/shard.h"
#include "replay/windows.h"

namespace mcil::learner {

// the scratch-language vocabulary the learner trains with: learned deterministically from the
// training phrasings (lang::Tokenizer::from_phrasebook(lang.vocab_size)).
lang::Tokenizer training_tokenizer(const proto::Config& cfg);

// mean and std of the 19 state floats over every frame of `play` (std floored at 1e-3, as
// model::normalization_from_batches). throws std::invalid_argument on an empty set.
void state_normalization(const replay::ShardSet& play, float* mean19, float* std19);

class BatchBuilder {
 public:
  // opens the shards and annotation files the datasets need (replay.play_dir,
  // replay.annotations, or each dataset's source). `tok` is needed (and must outlive the
  // builder) when a dataset is "lang_scratch". `stream` separates ranks (distinct batches).
  // throws std::runtime_error (ShardError, AnnotationError, ...) naming the file or dataset.
  BatchBuilder(const proto::Config& cfg, const lang::Tokenizer* tok, uint64_t seed, uint64_t stream);
  ~BatchBuilder();

  int num_datasets() const { return static_cast<int>(ds_.size()); }
  const std::string& name(int k) const;
  model::GoalKind goal(int k) const;
  // windows available to dataset k (play windows, or annotations).
  uint64_t num_windows(int k) const;
  // the play shards of the first play dataset (normalization statistics); throws if none.
  const replay::ShardSet& play_shards() const;

  // reseeds every dataset's generator for training step `step`.
  void set_step(int64_t step);
  // fills `out` with B sequences of dataset k (B x window_max). no allocation once `out` has
  // had a batch of this size.
  void build(int k, int B, model::Batch& out);

 private:
  struct Dataset;
  std::vector<std::unique_ptr<Dataset>> ds_;
  std::vector<std::unique_ptr<replay::ShardSet>> sets_;  // owned shard sets (by directory)
  std::vector<std::string> set_dirs_;
  int T_ = 0, wmin_ = 0;
  uint64_t seed_, stream_;
  std::unique_ptr<model::ActionQuantizer> quant_;
  const replay::ShardSet& open_set(const std::string& dir);
};

}  // namespace mcil::learner
