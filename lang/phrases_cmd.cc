// `mcil phrases`: prints the instruction sets and their counts, writes the tokenizer vocabulary,
// shows annotator samples and measures annotator precision on synthetic windows.
#include <cstdio>
#include <set>
#include <string>

#include "common/flags.h"
#include "common/log.h"
#include "lang/annotator.h"
#include "lang/grammar.h"
#include "lang/phrases.h"
#include "lang/synth.h"
#include "lang/tokenizer.h"
#include "proto/config.h"

namespace mcil {

namespace {

struct SetStats {
  size_t instructions = 0;
  std::set<std::string> words;
};

void add_stats(SetStats* st, const std::vector<std::string>& v) {
  st->instructions += v.size();
  for (const auto& s : v)
    for (const auto& w : lang::split_words(s)) st->words.insert(w);
}

}  // namespace

int cmd_phrases(int argc, char** argv) {
  Flags f("phrases",
          "Instruction sets of the 18 tasks (train, test, ood_syn) and non-task training phrasings; their "
          "counts; the tokenizer vocabulary; annotator samples and precision.");
  f.add_config_flags();
  f.add("list", "test", "which set to print: train, test, ood_syn or non_task");
  f.add("task", "", "only this task (a task name; for --list non_task a non-task label)");
  f.add_bool("count", "print counts instead of instructions");
  f.add("write-vocab", "", "train the tokenizer on the training phrasings (lang.vocab_size) and write it here");
  f.add("quality", "0", "annotate this many synthetic windows per label and report precision");
  f.add("samples", "0", "print this many annotator outputs on synthetic windows of every label");
  f.add("seed", "1", "seed for --quality and --samples");
  if (!f.parse(argc, argv)) return 0;
  const proto::Config cfg = load_config(f.str("config"), f.overrides());
  const lang::Phrasebook& book = lang::Phrasebook::get();

  if (!f.str("write-vocab").empty()) {
    const lang::Tokenizer tok = lang::Tokenizer::from_phrasebook(cfg.lang().vocab_size());
    tok.save(f.str("write-vocab"));
    int seen = 0;
    for (int i = 0; i < tok.vocab_size(); ++i) seen += tok.seen_in_training(i);
    std::printf("wrote %s: %d ids (%d merges, %d seen in training), fingerprint %08x\n", f.str("write-vocab").c_str(),
                tok.vocab_size(), tok.num_merges(), seen, tok.fingerprint());
    return 0;
  }
  if (f.i64("quality") > 0) {
    const lang::QualityReport r = lang::synth_quality(static_cast<int>(f.i64("quality")), f.i64("seed"));
    for (const auto& s : r.failures) std::printf("miss: %s\n", s.c_str());
    std::printf("windows %d  oracle precision %.4f (%d)  construction precision %.4f (%d)\n", r.windows,
                static_cast<double>(r.oracle_agree) / r.windows, r.oracle_agree,
                static_cast<double>(r.truth_agree) / r.windows, r.truth_agree);
    std::printf("distinct instructions typed %d, distinct words %d\n", r.distinct_texts, r.distinct_words);
    return 0;
  }
  if (f.i64("samples") > 0) {
    std::vector<float> w;
    std::mt19937_64 rng(f.i64("seed"));
    for (const auto& label : lang::synth_labels())
      for (int i = 0; i < f.i64("samples"); ++i) {
        const int T = 16 + static_cast<int>(rng() % 17);
        const uint64_t s = rng();
        lang::synth_window(label, s, T, &w);
        const lang::Annotation a = lang::annotate(w.data(), T, s);
        std::printf("%-22s %-22s %s\n", label.c_str(), a.label.c_str(), a.text.c_str());
      }
    return 0;
  }

  const std::string which = f.str("list");
  const std::string only = f.str("task");
  if (which == "non_task") {
    SetStats st;
    for (auto l : lang::kNonTaskLabels) {
      if (!only.empty() && l != only) continue;
      const auto& v = book.non_task(l);
      add_stats(&st, v);
      if (!f.on("count"))
        for (const auto& s : v) std::printf("%s\t%s\n", std::string(l).c_str(), s.c_str());
    }
    if (!only.empty() && !lang::is_non_task_label(only))
      throw FlagError("phrases: --task '" + only + "' is not a non-task label");
    if (f.on("count"))
      std::printf("non_task: %zu instructions, %zu distinct words\n", st.instructions, st.words.size());
    return 0;
  }
  const auto set = lang::phrase_set_from_name(which);
  if (!set) throw FlagError("phrases: --list must be train, test, ood_syn or non_task, got '" + which + "'");
  std::optional<sim::Task> task;
  if (!only.empty()) {
    task = sim::task_from_name(only);
    if (!task) throw FlagError("phrases: --task '" + only + "' is not one of the 18 task names");
  }
  SetStats st;
  size_t in_train = 0, test_total = 0, train_in_test = 0, train_total = 0;
  for (int t = 0; t < sim::kNumTasks; ++t) {
    const auto T = static_cast<sim::Task>(t);
    if (task && *task != T) continue;
    const auto& v = book.set(*set, T);
    add_stats(&st, v);
    const auto& tr = book.train(T);
    const std::set<std::string> test(book.test(T).begin(), book.test(T).end());
    for (const auto& s : book.test(T)) in_train += std::binary_search(tr.begin(), tr.end(), s);
    for (const auto& s : tr) train_in_test += test.count(s);
    test_total += book.test(T).size();
    train_total += tr.size();
    if (!f.on("count"))
      for (const auto& s : v) std::printf("%s\t%s\n", std::string(sim::task_name(T)).c_str(), s.c_str());
  }
  if (f.on("count")) {
    std::printf("%s: %zu instructions, %zu distinct words\n", which.c_str(), st.instructions, st.words.size());
    std::printf("test instructions that are training phrasings: %zu / %zu = %.1f%%\n", in_train, test_total,
                100.0 * static_cast<double>(in_train) / static_cast<double>(test_total));
    std::printf("training phrasings that never appear in test: %zu / %zu = %.1f%%\n", train_total - train_in_test,
                train_total,
                100.0 * static_cast<double>(train_total - train_in_test) / static_cast<double>(train_total));
    std::printf("words of all training text (incl. non-task and decorations): %zu\n", book.train_words().size());
  }
  return 0;
}

}  // namespace mcil
