// in-process batches for the MCIL loss, straight from the episode shards (and the annotation
// file): one model::Batch per context dataset of cfg.train.datasets. The learner uses it while
// no loader process exists; a future `mcil loader` builds the same batches with it and sends
// them over net/.
//
// datasets (DatasetConfig.goal x DatasetConfig.windows; replay/README.md §Context datasets):
//   state  x play         relabeled play (paper Algorithm 2): windows uniform over every (episode,
//                         start, length) of the play shards, goal = the window's last state.
//                         max_frames / match_demo_frames: restricted play, the windows of a fixed
//                         random subsample of the play frames (chunks of 8 * window_max frames).
//   lang_scratch x annotations     hindsight language (Algorithm 3): windows uniform over the
//                         annotations, goal = the instruction's subword ids (lang::Tokenizer).
//   lang_pretrained x annotations  the same windows, goal = the frozen sentence embedding of the
//                         instruction (lang/use/, model.pretrained_dim floats).
//   lang_* x demos        LangBC's demos + language: windows uniform over the windows of the
//                         demonstration episodes (replay.demo_dir); each demo is paired with one
//                         instruction, a training phrasing of its task drawn from
//                         derive_seed({task, demo_index}) (the paper pairs each demo with one).
//   task_id x demos       the same windows, goal = the demo's task id.
//   state x demos         the same windows, goal = the window's last state.
//   image  x play / demos  (model.obs "pixels") the same windows with the shard's images and
//                         proprio (state[0,8)) as observations, goal = the window's last image +
//                         proprio. a pixel model's obs goal is "image", a state model's "state";
//                         the other way round is refused, as are shards without images of
//                         sim.image_size.
// every batch is padded to T = train.window_max (lengths[b] = the window length), actions are
// quantized to the model's bins over sim::action_bounds(). DatasetConfig.source overrides the
// play directory / annotation file / demo directory of that dataset.
//
// pretrained embeddings are computed once per distinct instruction at construction, through
// the embedding cache file lang.embedding_cache (so a restart embeds nothing).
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
#include "lang/use/sentence_encoder.h"
#include "model/batch.h"
#include "proto/annotation.pb.h"
#include "proto/config.pb.h"
#include "replay/shard.h"
#include "replay/windows.h"

namespace mcil::replay {

// the scratch-language vocabulary the learner trains with: learned deterministically from the
// training phrasings (lang::Tokenizer::from_phrasebook(lang.vocab_size)).
lang::Tokenizer training_tokenizer(const proto::Config& cfg);

// the window source of a dataset: its `windows`, or where that is "" the default for its goal
// (annotations for lang_scratch / lang_pretrained, demos for task_id, play otherwise). Not
// checked here (the BatchBuilder refuses a bad one).
std::string dataset_windows(const proto::DatasetConfig& dc);

// the data of the run's own paths (replay.*) that cfg.train.datasets train on, i.e. what
// `mcil run` must collect and annotate before training. A dataset with a `source` reads its
// own shard directory or annotation file there instead, except that annotation windows always
// lie in replay.play_dir and restricted play's match_demo_frames always counts replay.demo_dir.
struct DataNeeds {
  bool play = false;         // replay.play_dir: windows "play" (no source) or "annotations"
  bool annotations = false;  // replay.annotations: windows "annotations" without a source
  bool demos = false;        // replay.demo_dir: windows "demos" without a source, or match_demo_frames
};
DataNeeds data_needs(const proto::Config& cfg);

// mean and std of the 19 state floats over every frame of `play` (std floored at 1e-3, as
// model::normalization_from_batches). throws std::invalid_argument on an empty set.
void state_normalization(const replay::ShardSet& play, float* mean19, float* std19);

// embeds every instruction the config's lang_pretrained datasets train on into the
// lang.embedding_cache file, so the processes that build batches next (the learner and each
// loader) find them all there instead of embedding the same instructions side by side. does
// nothing when no dataset is lang_pretrained or the cache is memory only; returns how many datasets were warmed. throws
// as BatchBuilder does.
int warm_embedding_cache(const proto::Config& cfg);

class BatchBuilder {
 public:
  // opens the shards and annotation files the datasets need (replay.play_dir,
  // replay.annotations, replay.demo_dir, or each dataset's source). `tok` is needed (and must
  // outlive the builder) when a dataset is "lang_scratch". `enc` embeds the instructions of
  // "lang_pretrained" datasets (used during construction only); null: the builder opens
  // lang.pretrained_dir behind the lang.embedding_cache file. `stream` separates ranks.
  // throws std::runtime_error (ShardError, AnnotationError, a missing encoder directory, ...)
  // naming the file or dataset.
  BatchBuilder(const proto::Config& cfg, const lang::Tokenizer* tok, uint64_t seed, uint64_t stream,
               SentenceEncoder* enc = nullptr);
  ~BatchBuilder();

  int num_datasets() const { return static_cast<int>(ds_.size()); }
  const std::string& name(int k) const;
  model::GoalKind goal(int k) const;
  // windows available to dataset k (play or demo windows, or annotations).
  uint64_t num_windows(int k) const;
  // frames the windows of dataset k are drawn from (restricted play: the subsample's).
  int64_t num_frames(int k) const;
  // the instruction paired with demo episode `episode` of dataset k (a lang_* x demos dataset;
  // "" for other datasets or episodes that are no demonstration).
  const std::string& demo_instruction(int k, int64_t episode) const;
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
  int T_ = 0, wmin_ = 0;           // policy steps
  int stride_ = 1;                 // model.control_stride
  bool pixels_ = false;            // model.obs "pixels": images + proprio instead of states
  int S_ = 0;                      // sim.image_size for pixel batches
  int raw_min_ = 0, raw_max_ = 0;  // window bounds in recorded frames
  uint64_t seed_, stream_;
  std::unique_ptr<model::ActionQuantizer> quant_;
  const replay::ShardSet& open_set(const std::string& dir);
  void init_demos(Dataset& d, const proto::DatasetConfig& dc, const std::string& dir, uint64_t seed);
  void init_restricted_play(Dataset& d, int64_t budget, uint64_t seed);
};

}  // namespace mcil::replay
