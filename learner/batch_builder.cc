#include "learner/batch_builder.h"

#include <algorithm>
#include <cmath>
#include <stdexcept>

#include "common/log.h"
#include "model/model.h"
#include "replay/annotations.h"
#include "sim/env.h"

namespace mcil::learner {

lang::Tokenizer training_tokenizer(const proto::Config& cfg) {
  return lang::Tokenizer::from_phrasebook(cfg.lang().vocab_size());
}

void state_normalization(const replay::ShardSet& play, float* mean, float* sd) {
  constexpr int n = model::kStateDim;
  double s[n] = {}, s2[n] = {};
  double count = 0;
  for (size_t e = 0; e < play.num_episodes(); ++e) {
    const replay::EpisodeRef& ep = play.episode(e);
    const replay::FrameSpan f = play.frames(e, 0, ep.frames);
    for (int t = 0; t < f.count; ++t) {
      const float* x = f.states + size_t(t) * n;
      for (int j = 0; j < n; ++j) s[j] += x[j], s2[j] += double(x[j]) * x[j];
    }
    count += f.count;
  }
  if (count == 0) throw std::invalid_argument("state_normalization: the play shards hold no frames");
  for (int j = 0; j < n; ++j) {
    const double m = s[j] / count;
    mean[j] = float(m);
    sd[j] = float(std::max(1e-3, std::sqrt(std::max(0.0, s2[j] / count - m * m))));
  }
}

struct BatchBuilder::Dataset {
  std::string name;
  model::GoalKind goal = model::GoalKind::kObs;
  const replay::ShardSet* set = nullptr;
  // play datasets: uniform over every window.
  std::unique_ptr<replay::WindowSampler> sampler;
  // language datasets: the resolved annotation windows and their padded token rows.
  std::vector<replay::Window> windows;  // [N]
  std::vector<int32_t> tokens;          // [N, L]
  std::vector<int32_t> token_lengths;   // [N]
  int L = 0;
  replay::Rng rng;                      // language: which annotation
  std::vector<replay::Window> draw;     // [B] scratch
  std::vector<uint32_t> pick;           // [B] language: annotation index of each row
};

BatchBuilder::BatchBuilder(const proto::Config& cfg, const lang::Tokenizer* tok, uint64_t seed, uint64_t stream)
    : T_(cfg.train().window_max()), wmin_(cfg.train().window_min()), seed_(seed), stream_(stream) {
  if (cfg.model().obs() != "state")
    throw std::invalid_argument("learner batch builder: model.obs \"" + cfg.model().obs() +
                                "\" is not supported yet (state observations only)");
  const sim::ActionBounds& ab = sim::action_bounds();
  quant_ = std::make_unique<model::ActionQuantizer>(model::action_quantizer(cfg.model(), ab.lo, ab.hi));
  if (cfg.train().datasets_size() == 0) throw std::invalid_argument("train.datasets is empty: nothing to train on");
  for (const auto& dc : cfg.train().datasets()) {
    auto d = std::make_unique<Dataset>();
    d->name = dc.name();
    d->goal = model::goal_kind_from_string(dc.goal());
    if (dc.goal() == "state") {
      const std::string dir = dc.source().empty() ? cfg.replay().play_dir() : dc.source();
      d->set = &open_set(dir);
      d->sampler = std::make_unique<replay::WindowSampler>(replay::episode_lengths(*d->set, "play"), wmin_, T_, seed);
    } else if (dc.goal() == "lang_scratch") {
      if (!tok) throw std::invalid_argument("dataset '" + dc.name() + "': lang_scratch needs a tokenizer");
      const std::string file = dc.source().empty() ? cfg.replay().annotations() : dc.source();
      const proto::AnnotationSet ann = replay::read_annotations(file);
      if (ann.annotations_size() == 0)
        throw std::invalid_argument("dataset '" + dc.name() + "': annotation file " + file + " holds no annotation");
      d->set = &open_set(cfg.replay().play_dir());
      const int n = ann.annotations_size();
      d->L = tok->max_tokens();
      d->windows.resize(n);
      d->tokens.assign(size_t(n) * d->L, 0);
      d->token_lengths.resize(n);
      int longest = 1;
      for (int i = 0; i < n; ++i) {
        replay::Window w = replay::resolve_annotation(ann, i, *d->set);
        if (w.length < 2 || w.length > T_)
          throw std::invalid_argument("annotation " + std::to_string(i) + " of " + file + ": window length " +
                                      std::to_string(w.length) + " outside 2.." + std::to_string(T_) +
                                      " (train.window_max)");
        d->windows[i] = w;
        const int len = tok->encode_padded(ann.annotations(i).instruction(), &d->tokens[size_t(i) * d->L], d->L);
        if (len < 1)
          throw std::invalid_argument("annotation " + std::to_string(i) + " of " + file + ": empty instruction");
        d->token_lengths[i] = len;
        longest = std::max(longest, len);
      }
      // keep the rows as wide as the longest instruction: less padding for the encoder.
      if (longest < d->L) {
        for (int i = 0; i < n; ++i)
          std::copy_n(&d->tokens[size_t(i) * d->L], longest, &d->tokens[size_t(i) * longest]);
        d->tokens.resize(size_t(n) * longest);
        d->L = longest;
      }
    } else {
      throw std::invalid_argument("dataset '" + dc.name() + "': goal \"" + dc.goal() +
                                  "\" is not supported by the learner's batch builder yet (state, lang_scratch)");
    }
    ds_.push_back(std::move(d));
  }
  set_step(0);
}

BatchBuilder::~BatchBuilder() = default;

const replay::ShardSet& BatchBuilder::open_set(const std::string& dir) {
  for (size_t i = 0; i < set_dirs_.size(); ++i)
    if (set_dirs_[i] == dir) return *sets_[i];
  sets_.push_back(std::make_unique<replay::ShardSet>(replay::ShardSet::open_dir(dir)));
  set_dirs_.push_back(dir);
  return *sets_.back();
}

const std::string& BatchBuilder::name(int k) const { return ds_.at(k)->name; }
model::GoalKind BatchBuilder::goal(int k) const { return ds_.at(k)->goal; }
uint64_t BatchBuilder::num_windows(int k) const {
  const Dataset& d = *ds_.at(k);
  return d.sampler ? d.sampler->num_windows() : d.windows.size();
}

const replay::ShardSet& BatchBuilder::play_shards() const {
  for (const auto& d : ds_)
    if (d->sampler) return *d->set;
  if (!sets_.empty()) return *sets_[0];
  throw std::logic_error("BatchBuilder: no play dataset");
}

void BatchBuilder::set_step(int64_t step) {
  for (size_t k = 0; k < ds_.size(); ++k) {
    const uint64_t s = replay::derive_seed({seed_, stream_, uint64_t(step), uint64_t(k)});
    if (ds_[k]->sampler)
      ds_[k]->sampler->set_rng_state(s);
    else
      ds_[k]->rng.set_state(s);
  }
}

void BatchBuilder::build(int k, int B, model::Batch& out) {
  Dataset& d = *ds_.at(k);
  if (B <= 0) throw std::invalid_argument("BatchBuilder::build: B must be positive");
  d.draw.resize(B);  // no reallocation once B has been seen
  if (d.sampler) {
    d.sampler->sample(d.draw.data(), B);
  } else {
    d.pick.resize(B);
    for (int b = 0; b < B; ++b) {
      d.pick[b] = uint32_t(d.rng.below(d.windows.size()));
      d.draw[b] = d.windows[d.pick[b]];
    }
  }
  out.resize(B, T_, false);
  for (int b = 0; b < B; ++b) {
    const replay::Window& w = d.draw[b];
    const replay::FrameSpan f = d.set->frames(size_t(w.episode), w.start, w.length);
    out.lengths[b] = w.length;
    float* st = &out.states[size_t(b) * T_ * model::kStateDim];
    int32_t* ac = &out.actions[size_t(b) * T_ * model::kActionDim];
    std::copy_n(f.states, size_t(w.length) * model::kStateDim, st);
    for (int t = 0; t < w.length; ++t) quant_->quantize(f.actions + size_t(t) * model::kActionDim, f.states + size_t(t) * model::kStateDim,
                                                    ac + size_t(t) * model::kActionDim);
    // padding past the length is ignored by the model; repeat the last frame to keep it finite.
    for (int t = w.length; t < T_; ++t) {
      std::copy_n(st + size_t(w.length - 1) * model::kStateDim, model::kStateDim, st + size_t(t) * model::kStateDim);
      std::copy_n(ac + size_t(w.length - 1) * model::kActionDim, model::kActionDim, ac + size_t(t) * model::kActionDim);
    }
  }
  if (d.goal == model::GoalKind::kObs) {
    out.fill_obs_goal_from_last();
  } else {
    // the chosen annotations' token rows
    out.goal = model::GoalKind::kLangScratch;
    out.L = d.L;
    out.tokens.resize(size_t(B) * d.L);
    out.token_lengths.resize(B);
    for (int b = 0; b < B; ++b) {
      std::copy_n(&d.tokens[size_t(d.pick[b]) * d.L], d.L, &out.tokens[size_t(b) * d.L]);
      out.token_lengths[b] = d.token_lengths[d.pick[b]];
    }
  }
}

}  // namespace mcil::learner
