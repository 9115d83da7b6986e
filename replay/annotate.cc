// `mcil annotate` (paper Algorithm 3): pair a small random share of the play windows with a
// hindsight instruction from the annotator (lang/annotator.h) and write the annotation file.
#include <chrono>
#include <cmath>
#include <cstdio>
#include <map>
#include <set>

#include "common/flags.h"
#include "common/log.h"
#include "lang/annotator.h"
#include "proto/config.h"
#include "replay/annotations.h"
#include "replay/shard.h"
#include "replay/windows.h"

namespace mcil {

int cmd_annotate(int argc, char** argv) {
  Flags f("annotate",
          "Pair a random share of play windows (train.window_min..window_max policy steps, times model.control_stride "
          "frames) with hindsight "
          "instructions and write a versioned, checksummed annotation file.");
  f.add_config_flags();
  f.add("play", "", "directory of play shards (default: replay.play_dir)");
  f.add("out", "", "annotation file to write (default: replay.annotations)");
  f.add("count", "", "number of windows to annotate (default: replay.annotate_windows, 0 = use --share)");
  f.add("share", "", "share of all windows to annotate when --count is 0 (default: replay.annotate_share)");
  f.add("seed", "1", "which windows, and the annotator's choices");
  f.add("phrases", "train", "phrasing set: train (decorated, sometimes two clauses), test or ood_syn");
  f.add("print", "5", "print this many annotations as examples");
  if (!f.parse(argc, argv)) return 0;
  if (!f.positional().empty()) throw FlagError("annotate: unexpected argument '" + f.positional()[0] + "'");
  std::vector<std::string> sets = f.overrides();
  if (f.given("play")) sets.push_back("replay.play_dir=" + f.str("play"));
  if (f.given("out")) sets.push_back("replay.annotations=" + f.str("out"));
  if (f.given("count")) sets.push_back("replay.annotate_windows=" + f.str("count"));
  if (f.given("share")) sets.push_back("replay.annotate_share=" + f.str("share"));
  const proto::Config cfg = load_config(f.str("config"), sets);
  const auto phrase_set = lang::phrase_set_from_name(f.str("phrases"));
  if (!phrase_set)
    throw FlagError("annotate: --phrases must be train, test or ood_syn, got '" + f.str("phrases") + "'");
  const uint64_t seed = static_cast<uint64_t>(f.i64("seed"));
  const auto& rc = cfg.replay();
  // windows in recorded frames: the learner's policy steps times model.control_stride.
  const int stride = std::max(1, cfg.model().control_stride());
  const int wmin = cfg.train().window_min() * stride, wmax = cfg.train().window_max() * stride;

  const auto t0 = std::chrono::steady_clock::now();
  replay::ShardSet shards = replay::ShardSet::open_dir(rc.play_dir());
  // only play episodes hold relabeled windows; demonstrations have their own dataset.
  const std::vector<int32_t> lengths = replay::episode_lengths(shards, "play");
  size_t non_play = 0;
  for (size_t e = 0; e < lengths.size(); ++e) non_play += shards.episode_meta(e).mode() != "play";
  if (non_play) MCIL_LOG(warn) << non_play << " non-play episode(s) in " << rc.play_dir() << " left out";
  replay::WindowSampler sampler(lengths, wmin, wmax, replay::derive_seed({seed, 0x616e6e6f}));
  const uint64_t total = sampler.num_windows();
  uint64_t n = rc.annotate_windows() > 0
                   ? uint64_t(rc.annotate_windows())
                   : std::max<uint64_t>(1, uint64_t(std::llround(rc.annotate_share() * double(total))));
  if (n > total)
    throw FlagError("annotate: asked for " + std::to_string(n) + " windows, the play set has " + std::to_string(total));
  const std::vector<replay::Window> windows = sampler.sample_distinct(n);

  proto::AnnotationSet out;
  out.set_play_dir(rc.play_dir());
  out.set_annotator(std::string(lang::annotator_version()) + " phrases=" + f.str("phrases"));
  out.set_seed(seed);
  out.set_window_min(wmin);
  out.set_window_max(wmax);
  out.set_total_windows(total);
  for (size_t i = 0; i < shards.num_shards(); ++i) {
    auto* r = out.add_shards();
    r->set_name(shards.shard_name(i));
    r->set_states_crc32(shards.shard(i).header().states().crc32());
    r->set_frames(shards.shard(i).frames());
  }
  int64_t agree = 0, task_labels = 0;
  std::set<std::string> distinct;
  std::map<std::string, int> labels;
  for (size_t k = 0; k < windows.size(); ++k) {
    const replay::Window& w = windows[k];
    const replay::EpisodeRef& ep = shards.episode(size_t(w.episode));
    const replay::FrameSpan span = shards.frames(size_t(w.episode), w.start, w.length);
    // per-window seed from its place in the data, so one window's text does not depend on the others.
    const uint64_t wseed = replay::derive_seed({seed, uint64_t(w.episode), uint64_t(w.start), uint64_t(w.length)});
    const lang::Annotation a = lang::annotate(span.states, w.length, wseed, *phrase_set);
    agree += lang::label_agrees(a, span.states, w.length);
    task_labels += sim::task_from_name(a.label).has_value();
    distinct.insert(a.text);
    ++labels[a.label];
    auto* p = out.add_annotations();
    p->set_shard(ep.shard);
    p->set_episode(ep.index);
    p->set_start(w.start);
    p->set_length(w.length);
    p->set_instruction(a.text);
    p->set_label(a.label);
  }
  replay::write_annotations(rc.annotations(), out);
  const double dt = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();

  std::printf("annotated %zu of %llu windows (%.3f%%) from %zu shard(s), %llu frames, into %s in %.2f s\n",
              windows.size(), static_cast<unsigned long long>(total), 100.0 * double(windows.size()) / double(total),
              shards.num_shards(), static_cast<unsigned long long>(shards.total_frames()), rc.annotations().c_str(),
              dt);
  std::printf(
      "labels agreeing with the oracles: %lld/%zu (%.2f%%); task labels %lld, non-task %lld; distinct instructions "
      "%zu\n",
      static_cast<long long>(agree), windows.size(), 100.0 * double(agree) / double(windows.size()),
      static_cast<long long>(task_labels), static_cast<long long>(int64_t(windows.size()) - task_labels),
      distinct.size());
  std::string hist;
  for (auto& [l, c] : labels) hist += " " + l + ":" + std::to_string(c);
  std::printf("labels:%s\n", hist.c_str());
  const int64_t show = std::min<int64_t>(f.i64("print"), out.annotations_size());
  for (int64_t i = 0; i < show; ++i) {
    // spread over the file: it is ordered by window length first.
    const auto& a = out.annotations(static_cast<int>(i * out.annotations_size() / show));
    std::printf("  %s ep %d frames [%d, %d): \"%s\" (%s)\n", out.shards(a.shard()).name().c_str(), a.episode(),
                a.start(), a.start() + a.length(), a.instruction().c_str(), a.label().c_str());
  }
  return 0;
}

}  // namespace mcil
