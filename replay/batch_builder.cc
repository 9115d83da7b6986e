#include "replay/batch_builder.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <filesystem>
#include <map>
#include <random>
#include <stdexcept>

#include "common/log.h"
#include "lang/phrases.h"
#include "model/model.h"
#include "replay/annotations.h"
#include "sim/env.h"

namespace mcil::replay {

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

std::string dataset_windows(const proto::DatasetConfig& dc) {
  if (!dc.windows().empty()) return dc.windows();
  if (dc.goal() == "lang_scratch" || dc.goal() == "lang_pretrained") return "annotations";
  return dc.goal() == "task_id" ? "demos" : "play";
}

DataNeeds data_needs(const proto::Config& cfg) {
  DataNeeds n;
  for (const auto& dc : cfg.train().datasets()) {
    const std::string windows = dataset_windows(dc);
    const bool own = dc.source().empty();  // reads the run's replay.* path
    if (windows == "play") n.play |= own;
    if (windows == "annotations") {
      n.play = true;  // annotations point into replay.play_dir's shards, with or without a source
      n.annotations |= own;
    }
    if (windows == "demos") n.demos |= own;
    if (dc.match_demo_frames()) n.demos = true;
  }
  return n;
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
  // demo datasets (sampler over demo episodes): items are the set's episodes (N = episodes).
  bool demos = false;
  std::vector<std::string> demo_text;  // [episodes] the demo's instruction ("" if no demo)
  std::vector<int32_t> task_of;        // [N] task_id goals: the item's task
  // lang_pretrained: one row per distinct instruction.
  int D = 0;
  std::vector<float> embed;        // [U, D]
  std::vector<int32_t> embed_row;  // [N] item -> row of embed
  // restricted play: sampler episode i is frames [seg_offset[i], ..) of set episode seg_episode[i].
  std::vector<int64_t> seg_episode;
  std::vector<int32_t> seg_offset;
  int64_t frames = 0;  // frames the windows are drawn from
  replay::Rng rng;     // language: which annotation
  // label_balance > 0: the annotations of each label, and the cumulative weight of the labels.
  std::vector<std::vector<uint32_t>> by_label;
  std::vector<double> label_cdf;
  std::vector<replay::Window> draw;  // [B] scratch
  std::vector<uint32_t> pick;        // [B] language: annotation index of each row
};

namespace {

// padded subword rows of `texts` into d.tokens [N, L] (rows as wide as the longest text). texts
// that are "" (items never drawn) get an all-padding row when `allow_empty`.
void tokenize_rows(const lang::Tokenizer& tok, const std::vector<std::string>& texts, bool allow_empty,
                   const std::string& what, int32_t L0, std::vector<int32_t>& tokens, std::vector<int32_t>& lengths,
                   int& L) {
  const int n = static_cast<int>(texts.size());
  L = L0;
  tokens.assign(size_t(n) * L, 0);
  lengths.assign(n, 0);
  int longest = 1;
  for (int i = 0; i < n; ++i) {
    if (allow_empty && texts[i].empty()) continue;
    const int len = tok.encode_padded(texts[i], &tokens[size_t(i) * L], L);
    if (len < 1) throw std::invalid_argument(what + " " + std::to_string(i) + ": empty instruction");
    lengths[i] = len;
    longest = std::max(longest, len);
  }
  // keep the rows as wide as the longest instruction: less padding for the encoder.
  if (longest < L) {
    for (int i = 0; i < n; ++i) std::copy_n(&tokens[size_t(i) * L], longest, &tokens[size_t(i) * longest]);
    tokens.resize(size_t(n) * longest);
    L = longest;
  }
}

// one embedding row per distinct text of `texts` ("" entries get row -1: never drawn).
void embed_rows(SentenceEncoder& enc, const std::vector<std::string>& texts, std::vector<float>& embed,
                std::vector<int32_t>& row_of) {
  std::map<std::string_view, int32_t> row;
  row_of.assign(texts.size(), -1);
  for (size_t i = 0; i < texts.size(); ++i)
    if (!texts[i].empty()) row_of[i] = row.emplace(texts[i], int32_t(row.size())).first->second;
  const int D = enc.dim();
  embed.assign(row.size() * size_t(D), 0.f);
  std::vector<std::pair<std::string_view, int32_t>> todo(row.begin(), row.end());
  // encoders are thread-safe; each row is written by one thread.
#pragma omp parallel for schedule(dynamic, 8)
  for (int64_t i = 0; i < int64_t(todo.size()); ++i)
    enc.encode(todo[size_t(i)].first, &embed[size_t(todo[size_t(i)].second) * D]);
}

constexpr uint64_t kDemoLangTag = 0x64656d6f6c616e67ull;  // "demolang"
constexpr uint64_t kRestrictTag = 0x7265737472696374ull;  // "restrict"

}  // namespace

BatchBuilder::BatchBuilder(const proto::Config& cfg, const lang::Tokenizer* tok, uint64_t seed, uint64_t stream,
                           SentenceEncoder* enc)
    : T_(cfg.train().window_max()),
      wmin_(cfg.train().window_min()),
      stride_(std::max(1, cfg.model().control_stride())),
      pixels_(cfg.model().obs() == "pixels"),
      S_(pixels_ ? cfg.sim().image_size() : 0),
      raw_min_(wmin_ * stride_),
      raw_max_(T_ * stride_),
      seed_(seed),
      stream_(stream) {
  if (cfg.model().obs() != "state" && cfg.model().obs() != "pixels")
    throw std::invalid_argument("learner batch builder: model.obs \"" + cfg.model().obs() +
                                "\" must be state or pixels");
  const sim::ActionBounds& ab = sim::action_bounds();
  quant_ = std::make_unique<model::ActionQuantizer>(model::action_quantizer(cfg.model(), ab.lo, ab.hi));
  if (cfg.train().datasets_size() == 0) throw std::invalid_argument("train.datasets is empty: nothing to train on");
  // the pretrained encoder, opened on first need (unless given) and closed after construction:
  // its cache file keeps the embeddings for the next run.
  std::unique_ptr<CachedSentenceEncoder> own_enc;
  auto encoder = [&](const proto::DatasetConfig& dc) -> SentenceEncoder& {
    if (!enc) {
      try {
        own_enc = std::make_unique<CachedSentenceEncoder>(open_sentence_encoder(cfg.lang().pretrained_dir()),
                                                          cfg.lang().embedding_cache());
      } catch (const std::exception& e) {
        throw std::runtime_error("dataset '" + dc.name() +
                                 "' (goal lang_pretrained, lang.pretrained_dir): " + e.what());
      }
      enc = own_enc.get();
    }
    if (enc->dim() != cfg.model().pretrained_dim())
      throw std::invalid_argument("dataset '" + dc.name() + "': the sentence encoder gives " +
                                  std::to_string(enc->dim()) + "-d embeddings but model.pretrained_dim is " +
                                  std::to_string(cfg.model().pretrained_dim()));
    return *enc;
  };
  for (const auto& dc : cfg.train().datasets()) {
    auto d = std::make_unique<Dataset>();
    d->name = dc.name();
    d->goal = model::goal_kind_from_string(dc.goal());
    const bool lang_goal = dc.goal() == "lang_scratch" || dc.goal() == "lang_pretrained";
    const std::string windows = dataset_windows(dc);
    if (windows != "play" && windows != "annotations" && windows != "demos")
      throw std::invalid_argument("dataset '" + dc.name() + "': windows \"" + windows +
                                  "\" must be play, annotations or demos");
    if (dc.goal() == "image" && !pixels_)
      throw std::invalid_argument("dataset '" + dc.name() +
                                  "': goal \"image\" needs model.obs \"pixels\" (a state model's goal is \"state\")");
    if (dc.goal() == "state" && pixels_)
      throw std::invalid_argument("dataset '" + dc.name() +
                                  "': goal \"state\" with model.obs \"pixels\": a pixel model's goal is \"image\"");
    if ((dc.max_frames() != 0 || dc.match_demo_frames()) && windows != "play")
      throw std::invalid_argument("dataset '" + dc.name() +
                                  "': max_frames / match_demo_frames restrict play windows only");
    if (dc.max_frames() < 0) throw std::invalid_argument("dataset '" + dc.name() + "': max_frames must be >= 0");
    if (!(dc.label_balance() >= 0 && dc.label_balance() <= 1))
      throw std::invalid_argument("dataset '" + dc.name() + "': label_balance must be in [0, 1], got " +
                                  std::to_string(dc.label_balance()));
    if (dc.label_balance() > 0 && windows != "annotations")
      throw std::invalid_argument("dataset '" + dc.name() + "': label_balance applies to annotation windows only");
    if (lang_goal && windows == "play")
      throw std::invalid_argument("dataset '" + dc.name() + "': a language goal needs windows annotations or demos");
    if (dc.goal() == "task_id" && windows != "demos")
      throw std::invalid_argument("dataset '" + dc.name() +
                                  "': goal task_id needs windows demos (play has no task labels)");
    if (dc.goal() == "lang_scratch" && !tok)
      throw std::invalid_argument("dataset '" + dc.name() + "': lang_scratch needs a tokenizer");
    if (windows == "play") {
      const std::string dir = dc.source().empty() ? cfg.replay().play_dir() : dc.source();
      d->set = &open_set(dir);
      if (dc.max_frames() == 0 && !dc.match_demo_frames()) {
        d->sampler =
            std::make_unique<replay::WindowSampler>(replay::episode_lengths(*d->set, "play"), raw_min_, raw_max_, seed);
        d->frames = d->set->total_frames();
      } else {
        int64_t budget = dc.max_frames();
        if (dc.match_demo_frames()) {
          const replay::ShardSet& demos = open_set(cfg.replay().demo_dir());
          int64_t n = 0;
          for (int32_t f : replay::episode_lengths(demos, "demo")) n += f;
          if (n == 0)
            throw std::invalid_argument("dataset '" + dc.name() + "': match_demo_frames but " +
                                        cfg.replay().demo_dir() + " (replay.demo_dir) holds no demonstration");
          budget = dc.max_frames() > 0 ? std::min(budget, n) : n;
        }
        init_restricted_play(*d, budget, seed);
      }
    } else if (windows == "demos") {
      init_demos(*d, dc, dc.source().empty() ? cfg.replay().demo_dir() : dc.source(), seed);
      if (dc.goal() == "lang_scratch")
        tokenize_rows(*tok, d->demo_text, true, "dataset '" + dc.name() + "': demo episode", tok->max_tokens(),
                      d->tokens, d->token_lengths, d->L);
      else if (dc.goal() == "lang_pretrained")
        embed_rows(encoder(dc), d->demo_text, d->embed, d->embed_row);
    } else {
      const std::string file = dc.source().empty() ? cfg.replay().annotations() : dc.source();
      const proto::AnnotationSet ann = replay::read_annotations(file);
      if (ann.annotations_size() == 0)
        throw std::invalid_argument("dataset '" + dc.name() + "': annotation file " + file + " holds no annotation");
      d->set = &open_set(cfg.replay().play_dir());
      // train.max_annotations: a fixed subset of the file (the same for every process that builds batches)
      const std::vector<int> kept = replay::kept_annotations(ann.annotations_size(), cfg.train().max_annotations(),
                                                             cfg.train().annotation_subset_seed());
      if (kept.size() < size_t(ann.annotations_size()))
        MCIL_LOG(info) << "dataset " << dc.name() << ": " << kept.size() << " of the " << ann.annotations_size()
                       << " annotations of " << file << " (train.max_annotations, subset seed "
                       << cfg.train().annotation_subset_seed() << ")";
      const int n = static_cast<int>(kept.size());
      d->windows.resize(n);
      std::vector<std::string> texts(n);
      for (int j = 0; j < n; ++j) {
        const int i = kept[size_t(j)];  // the annotation's index in the file (errors name it)
        replay::Window w = replay::resolve_annotation(ann, i, *d->set);
        if (w.length < 2 * stride_ || w.length > raw_max_)
          throw std::invalid_argument("annotation " + std::to_string(i) + " of " + file + ": window length " +
                                      std::to_string(w.length) + " frames outside " + std::to_string(2 * stride_) +
                                      ".." + std::to_string(raw_max_) +
                                      " (train.window_max x model.control_stride; annotate with the "
                                      "learner's config)");
        d->windows[j] = w;
        d->frames += w.length;
        texts[j] = ann.annotations(i).instruction();
        if (texts[j].empty())
          throw std::invalid_argument("annotation " + std::to_string(i) + " of " + file + ": empty instruction");
      }
      if (dc.label_balance() > 0) {
        // a label seen n times gets total weight n^(1 - balance), spread evenly over its n.
        std::map<std::string, std::vector<uint32_t>> of_label;
        for (int j = 0; j < n; ++j) of_label[ann.annotations(kept[size_t(j)]).label()].push_back(uint32_t(j));
        double total = 0;
        for (auto& [label, items] : of_label) {
          total += std::pow(double(items.size()), 1.0 - double(dc.label_balance()));
          d->label_cdf.push_back(total);
          d->by_label.push_back(std::move(items));
        }
        MCIL_LOG(info) << "dataset " << dc.name() << ": " << d->by_label.size() << " labels, drawn with label_balance "
                       << dc.label_balance();
      }
      if (dc.goal() == "lang_scratch") {
        tokenize_rows(*tok, texts, false, "annotation", tok->max_tokens(), d->tokens, d->token_lengths, d->L);
      } else {
        SentenceEncoder& e = encoder(dc);
        MCIL_LOG(info) << "dataset " << dc.name() << ": embedding the instructions of " << n << " annotations with "
                       << e.name() << " (cached in "
                       << (cfg.lang().embedding_cache().empty() ? "memory only" : cfg.lang().embedding_cache()) << ")";
        const auto t0 = std::chrono::steady_clock::now();
        embed_rows(e, texts, d->embed, d->embed_row);
        MCIL_LOG(info) << "dataset " << dc.name() << ": " << d->embed.size() / size_t(e.dim())
                       << " distinct instructions embedded in "
                       << std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count() << " s";
      }
    }
    if (d->goal == model::GoalKind::kLangPretrained) d->D = cfg.model().pretrained_dim();
    ds_.push_back(std::move(d));
  }
  if (own_enc) {
    try {
      const std::filesystem::path parent = std::filesystem::path(cfg.lang().embedding_cache()).parent_path();
      std::error_code ec;
      if (!parent.empty()) std::filesystem::create_directories(parent, ec);
      own_enc->save();
    } catch (const std::exception& e) {
      MCIL_LOG(warn) << "embedding cache not saved: " << e.what();
    }
  }
  set_step(0);
}

void BatchBuilder::init_demos(Dataset& d, const proto::DatasetConfig& dc, const std::string& dir, uint64_t seed) {
  d.set = &open_set(dir);
  d.demos = true;
  std::vector<int32_t> frames = replay::episode_lengths(*d.set, "demo");
  const size_t E = frames.size();
  d.demo_text.assign(E, "");
  d.task_of.assign(E, -1);
  const lang::Phrasebook& pb = lang::Phrasebook::get();
  int demos = 0, short_demos = 0;
  for (size_t e = 0; e < E; ++e) {
    const proto::Episode& m = d.set->episode_meta(e);
    if (m.mode() != "demo") continue;
    const auto task = sim::task_from_name(m.task());
    if (!task)
      throw std::invalid_argument("dataset '" + dc.name() + "': demo episode " + std::to_string(e) + " in " + dir +
                                  " names an unknown task '" + m.task() + "'");
    ++demos;
    // a window is at least two policy steps; shorter demos (none of the skills') hold none
    if (frames[e] < 2 * stride_) {
      frames[e] = 0;
      ++short_demos;
    }
    d.frames += frames[e];
    d.task_of[e] = static_cast<int32_t>(*task);
    // one instruction per demo, a function of the demo alone (not of the set or the run seed).
    std::mt19937_64 rng(replay::derive_seed({kDemoLangTag, uint64_t(*task), uint64_t(m.demo_index())}));
    d.demo_text[e] = pb.sample_train(sim::task_name(*task), rng);
  }
  if (demos == 0)
    throw std::invalid_argument("dataset '" + dc.name() + "': " + dir +
                                " holds no demonstration (collect some with `mcil collect --mode demos`)");
  if (short_demos > 0)
    MCIL_LOG(warn) << "dataset " << dc.name() << ": " << short_demos << " of " << demos << " demos are shorter than "
                   << 2 * stride_ << " frames (two policy steps) and hold no window";
  // every demo equally likely, then a window of it (replay/windows.h Draw::kEpisode): a demo
  // shorter than the windows is one window of its whole length
  d.sampler =
      std::make_unique<replay::WindowSampler>(frames, raw_min_, raw_max_, seed, replay::WindowSampler::Draw::kEpisode);
}

void BatchBuilder::init_restricted_play(Dataset& d, int64_t budget, uint64_t seed) {
  // chunks of the play episodes in a fixed random order (the same for every run and rank),
  // taken until the budget is spent; the last one is cut to fit.
  const std::vector<int32_t> frames = replay::episode_lengths(*d.set, "play");
  const int32_t chunk = 8 * raw_max_;
  std::vector<std::pair<int64_t, int32_t>> chunks;  // (episode, offset)
  for (size_t e = 0; e < frames.size(); ++e)
    for (int32_t o = 0; frames[e] - o >= raw_min_; o += chunk) chunks.push_back({int64_t(e), o});
  replay::Rng rng(replay::derive_seed({kRestrictTag, uint64_t(budget)}));
  for (size_t i = chunks.size(); i > 1; --i) std::swap(chunks[i - 1], chunks[rng.below(i)]);
  std::vector<std::tuple<int64_t, int32_t, int32_t>> take;  // (episode, offset, frames)
  int64_t left = budget;
  for (const auto& [e, o] : chunks) {
    const int32_t n = int32_t(std::min<int64_t>({chunk, frames[e] - o, left}));
    if (n < raw_min_) break;
    take.push_back({e, o, n});
    left -= n;
  }
  if (take.empty())
    throw std::invalid_argument("dataset '" + d.name + "': restricted play of " + std::to_string(budget) +
                                " frames holds no window of " + std::to_string(raw_min_) + " frames");
  std::sort(take.begin(), take.end());
  std::vector<int32_t> seg_frames;
  for (const auto& [e, o, n] : take) {
    d.seg_episode.push_back(e);
    d.seg_offset.push_back(o);
    seg_frames.push_back(n);
    d.frames += n;
  }
  MCIL_LOG(info) << "dataset " << d.name << ": restricted play, " << d.frames << " of " << d.set->total_frames()
                 << " play frames in " << take.size() << " chunks";
  d.sampler = std::make_unique<replay::WindowSampler>(std::move(seg_frames), raw_min_, raw_max_, seed);
}

BatchBuilder::~BatchBuilder() = default;

const replay::ShardSet& BatchBuilder::open_set(const std::string& dir) {
  for (size_t i = 0; i < set_dirs_.size(); ++i)
    if (set_dirs_[i] == dir) return *sets_[i];
  auto set = std::make_unique<replay::ShardSet>(replay::ShardSet::open_dir(dir));
  if (pixels_)
    for (size_t i = 0; i < set->num_shards(); ++i) {
      const Shard& sh = set->shard(i);
      if (!sh.has_pixels())
        throw std::invalid_argument(sh.path() +
                                    " holds no pixels, but model.obs is \"pixels\" (collect with sim.pixels: true)");
      if (sh.image_size() != S_)
        throw std::invalid_argument(sh.path() + " holds " + std::to_string(sh.image_size()) + "x" +
                                    std::to_string(sh.image_size()) + " images, the config's sim.image_size is " +
                                    std::to_string(S_));
    }
  sets_.push_back(std::move(set));
  set_dirs_.push_back(dir);
  return *sets_.back();
}

const std::string& BatchBuilder::name(int k) const { return ds_.at(k)->name; }
model::GoalKind BatchBuilder::goal(int k) const { return ds_.at(k)->goal; }
uint64_t BatchBuilder::num_windows(int k) const {
  const Dataset& d = *ds_.at(k);
  return d.sampler ? d.sampler->num_windows() : d.windows.size();
}
int64_t BatchBuilder::num_frames(int k) const { return ds_.at(k)->frames; }
const std::string& BatchBuilder::demo_instruction(int k, int64_t episode) const {
  static const std::string none;
  const Dataset& d = *ds_.at(k);
  return episode >= 0 && size_t(episode) < d.demo_text.size() ? d.demo_text[size_t(episode)] : none;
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
    // restricted play: sampler episodes are chunks of the set's episodes
    if (!d.seg_episode.empty())
      for (int b = 0; b < B; ++b) {
        replay::Window& w = d.draw[b];
        w.start += d.seg_offset[size_t(w.episode)];
        w.episode = d.seg_episode[size_t(w.episode)];
      }
    // demos: the item is the episode
    if (d.demos) {
      d.pick.resize(B);
      for (int b = 0; b < B; ++b) d.pick[b] = uint32_t(d.draw[b].episode);
    }
  } else {
    d.pick.resize(B);
    for (int b = 0; b < B; ++b) {
      if (d.label_cdf.empty()) {
        d.pick[b] = uint32_t(d.rng.below(d.windows.size()));
      } else {  // a label by its weight, then one of its annotations
        const double u = d.rng.uniform() * d.label_cdf.back();
        const size_t l =
            std::min(size_t(std::upper_bound(d.label_cdf.begin(), d.label_cdf.end(), u) - d.label_cdf.begin()),
                     d.by_label.size() - 1);
        d.pick[b] = d.by_label[l][d.rng.below(d.by_label[l].size())];
      }
      d.draw[b] = d.windows[d.pick[b]];
    }
  }
  out.resize(B, T_, pixels_, S_);
  const size_t frame_bytes = size_t(S_) * S_ * 3;
  for (int b = 0; b < B; ++b) {
    const replay::Window& w = d.draw[b];
    const replay::FrameSpan f = d.set->frames(size_t(w.episode), w.start, w.length);
    // policy step t observes recorded frame t*N and acts with the target commanded on frame
    // t*N + N-1, the last one before its next observation (N = model.control_stride).
    const int N = stride_, len = w.length / N;
    out.lengths[b] = len;
    int32_t* ac = &out.actions[size_t(b) * T_ * model::kActionDim];
    for (int t = 0; t < len; ++t) {
      const float* s = f.states + size_t(t) * N * model::kStateDim;
      quant_->quantize(f.actions + (size_t(t) * N + N - 1) * model::kActionDim, s, ac + size_t(t) * model::kActionDim);
    }
    // padding past the length is ignored by the model; repeat the last frame to keep it finite
    // (and every batch a function of its windows alone).
    for (int t = len; t < T_; ++t)
      std::copy_n(ac + size_t(len - 1) * model::kActionDim, model::kActionDim, ac + size_t(t) * model::kActionDim);
    if (pixels_) {
      // images from the memory-mapped shard (paged in as touched), proprio = the state's first 8
      uint8_t* px = &out.pixels[size_t(b) * T_ * frame_bytes];
      float* pr = &out.proprio[size_t(b) * T_ * model::kProprioDim];
      for (int t = 0; t < T_; ++t) {
        const int from = std::min(t, len - 1) * N;
        std::copy_n(f.pixels + size_t(from) * frame_bytes, frame_bytes, px + size_t(t) * frame_bytes);
        std::copy_n(f.states + size_t(from) * model::kStateDim, model::kProprioDim,
                    pr + size_t(t) * model::kProprioDim);
      }
    } else {
      float* st = &out.states[size_t(b) * T_ * model::kStateDim];
      for (int t = 0; t < T_; ++t)
        std::copy_n(f.states + size_t(std::min(t, len - 1)) * N * model::kStateDim, model::kStateDim,
                    st + size_t(t) * model::kStateDim);
    }
  }
  if (d.goal == model::GoalKind::kObs) {
    out.fill_obs_goal_from_last();
  } else if (d.goal == model::GoalKind::kLangPretrained) {
    // the chosen items' instruction embeddings
    out.goal = model::GoalKind::kLangPretrained;
    out.lang_embed.resize(size_t(B) * d.D);
    for (int b = 0; b < B; ++b)
      std::copy_n(&d.embed[size_t(d.embed_row[d.pick[b]]) * d.D], d.D, &out.lang_embed[size_t(b) * d.D]);
  } else if (d.goal == model::GoalKind::kTaskId) {
    out.goal = model::GoalKind::kTaskId;
    out.task_ids.resize(B);
    for (int b = 0; b < B; ++b) out.task_ids[b] = d.task_of[d.pick[b]];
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

int warm_embedding_cache(const proto::Config& cfg) {
  proto::Config pretrained = cfg;
  pretrained.mutable_train()->clear_datasets();
  for (const auto& dc : cfg.train().datasets())
    if (dc.goal() == "lang_pretrained") *pretrained.mutable_train()->add_datasets() = dc;
  if (pretrained.train().datasets_size() == 0 || cfg.lang().embedding_cache().empty()) return 0;
  BatchBuilder warm(pretrained, nullptr, 0, 0);  // embeds what the cache lacks, then saves it
  return warm.num_datasets();
}

}  // namespace mcil::replay
