#include "learner/checkpoints.h"

#include <google/protobuf/descriptor.h>
#include <google/protobuf/message.h>
#include <google/protobuf/text_format.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>

#include "common/atomic_file.h"
#include "common/log.h"
#include "proto/config.h"

namespace mcil::learner {

namespace fs = std::filesystem;

namespace {

namespace pb = google::protobuf;

// the config fields (proto/config.proto) a resumed run may change, by path: an entry names a
// field or a whole message; repeated messages are named without their index. Every other field,
// and every field added to the schema later, must be the checkpoint's.
//   name                          the config's label (an embedded config or a file's copy of it)
//   base                          what a config file was written against (a loaded config has
//                                 none: its text is the whole effective config)
//   collect.*                     read by `mcil collect` only: the learner trains on what
//                                 replay.play_dir holds
//   lang.pretrained_dir           where the pretrained encoder lives (a path of data)
//   lang.embedding_cache          where its embeddings are cached (a path of data)
//   train.steps, train.minutes    how long to train: the point of resuming
//   train.checkpoint_dir          where checkpoints go (copied or moved directories resume)
//   train.checkpoint_every        how often it checkpoints
//   train.publish_every           how often it publishes parameters to live evaluators
//   train.ema_decay               the running average of the parameters, which never feeds back
//                                 into training (turned on, it starts from the parameters)
//   train.datasets[i].source      where a dataset's files live (its other fields are compared)
//   replay.*                      paths of data, `mcil annotate`'s settings, the loaders' queues
//   net.*                         endpoints, keys, ranks, credits, heartbeats, message sizes
//   eval.*                        evaluation settings (`mcil eval` takes its own anyway)
// and so a change is refused to sim.* (the control rate and observations the data and policy
// share), lang.encoder, lang.vocab_size and lang.seed (the tokenizer), model.* (shapes, action
// coding, loss, seed) and the optimisation: train.batch_sequences, window_min, window_max, lr,
// grad_clip, seed, lr_decay_share, lr_final and every field of a dataset but its source.
constexpr const char* kMayChangeOnResume[] = {
    "name",
    "base",
    "collect",
    "lang.pretrained_dir",
    "lang.embedding_cache",
    "train.steps",
    "train.minutes",
    "train.checkpoint_dir",
    "train.checkpoint_every",
    "train.publish_every",
    "train.ema_decay",
    "train.datasets.source",
    "replay",
    "net",
    "eval",
};

bool may_change_on_resume(const std::string& key) {
  for (const char* a : kMayChangeOnResume) {
    const size_t n = std::strlen(a);
    if (key.compare(0, n, a) == 0 && (key.size() == n || key[n] == '.')) return true;
  }
  return false;
}

// a field's value as text format prints it (the default when unset; strings quoted).
std::string value_text(const pb::Message& m, const pb::FieldDescriptor* f, int index) {
  std::string s;
  pb::TextFormat::PrintFieldValueToString(m, f, index, &s);
  return s;
}

// a repeated scalar field as "[a, b]".
std::string list_text(const pb::Message& m, const pb::FieldDescriptor* f) {
  const int n = m.GetReflection()->FieldSize(m, f);
  std::string s = "[";
  for (int i = 0; i < n; ++i) s += (i ? ", " : "") + value_text(m, f, i);
  return s + "]";
}

// appends "path a -> b" for every field of `a` and `b` (same type) that differs and may not
// change on resume. `path` is shown (with indices), `key` is matched (without them).
void diff_messages(const pb::Message& a, const pb::Message& b, const std::string& path, const std::string& key,
                   std::vector<std::string>& out) {
  const pb::Descriptor* d = a.GetDescriptor();
  const pb::Reflection* ra = a.GetReflection();
  const pb::Reflection* rb = b.GetReflection();
  for (int i = 0; i < d->field_count(); ++i) {
    const pb::FieldDescriptor* f = d->field(i);
    const std::string name(f->name());
    const std::string p = path.empty() ? name : path + "." + name;
    const std::string k = key.empty() ? name : key + "." + name;
    if (may_change_on_resume(k)) continue;
    if (f->cpp_type() == pb::FieldDescriptor::CPPTYPE_MESSAGE) {
      if (!f->is_repeated()) {
        diff_messages(ra->GetMessage(a, f), rb->GetMessage(b, f), p, k, out);
        continue;
      }
      const int na = ra->FieldSize(a, f), nb = rb->FieldSize(b, f);
      if (na != nb) out.push_back(p + " " + std::to_string(na) + " entries -> " + std::to_string(nb) + " entries");
      for (int j = 0; j < std::min(na, nb); ++j)
        diff_messages(ra->GetRepeatedMessage(a, f, j), rb->GetRepeatedMessage(b, f, j),
                      p + "[" + std::to_string(j) + "]", k, out);
    } else if (f->is_repeated()) {
      const std::string va = list_text(a, f), vb = list_text(b, f);
      if (va != vb) out.push_back(p + " " + va + " -> " + vb);
    } else {
      const std::string va = value_text(a, f, -1), vb = value_text(b, f, -1);
      if (va != vb) out.push_back(p + " " + va + " -> " + vb);
    }
  }
}

}  // namespace

std::string checkpoint_path(const std::string& dir, int64_t step) {
  char name[64];
  std::snprintf(name, sizeof name, "ckpt-%09lld.ckpt", static_cast<long long>(step));
  return (fs::path(dir) / name).string();
}

std::vector<std::string> list_checkpoints(const std::string& dir) {
  std::vector<std::string> out;
  std::error_code ec;
  if (!fs::is_directory(dir, ec)) return out;
  for (const auto& e : fs::directory_iterator(dir, ec)) {
    const std::string n = e.path().filename().string();
    if (n.size() == 5 + 9 + 5 && n.rfind("ckpt-", 0) == 0 && n.substr(n.size() - 5) == ".ckpt" && e.is_regular_file())
      out.push_back(e.path().string());
  }
  // fixed-width step numbers: name order is step order
  std::sort(out.rbegin(), out.rend());
  return out;
}

std::string write_checkpoint(const std::string& dir, int64_t step, const model::Model& m, const nn::Adam& adam,
                             const proto::Config& cfg, const lang::Tokenizer* tok, int ranks, int keep,
                             const float* average) {
  nn::CheckpointState st;
  st.step = step;
  st.extra[kModelFormatKey] = kModelFormat;
  st.extra[kConfigKey] = config_to_text(cfg);
  if (tok) st.extra[kTokenizerKey] = tok->serialize();
  st.extra["learner.ranks"] = std::to_string(ranks);
  st.extra["learner.seed"] = std::to_string(cfg.train().seed());
  const std::string path = checkpoint_path(dir, step);
  nn::check_finite(path, m.params(), &adam, average);
  nn::save_checkpoint(path, m.params(), &adam, st, average);
  // `keep` counts good files, newest first, and the one just written is one of them wherever it
  // falls (damaged newer files may be left from before a resume): a damaged or non-finite file
  // never pushes the newest good one out. it is set aside as <name>.damaged (kept for a look, no
  // longer listed: the newest checkpoint listed is a good one, which `mcil run` evaluates). files
  // older than the keep-th good one go unread.
  const int want = std::max(1, keep);
  const fs::path written = fs::path(path).filename();
  int good = 0;
  for (const std::string& p : list_checkpoints(dir)) {
    if (fs::path(p).filename() == written) {
      ++good;
      continue;
    }
    if (good >= want) {
      std::error_code ec;
      fs::remove(p, ec);
      continue;
    }
    try {
      nn::verify_checkpoint(p);
      ++good;
    } catch (const std::exception& e) {
      const std::string aside = p + ".damaged";
      std::error_code ec;
      fs::rename(p, aside, ec);
      MCIL_LOG(warn) << "checkpoint " << p << " is damaged, not counted among the " << want << " kept"
                     << (ec ? "" : "; moved to " + aside) << ": " << e.what();
    }
  }
  return path;
}

std::vector<std::string> resume_config_differences(const proto::Config& stored, const proto::Config& requested) {
  std::vector<std::string> out;
  diff_messages(stored, requested, "", "", out);
  return out;
}

std::optional<Resumed> load_latest_checkpoint(const std::string& dir, model::Model& m, nn::Adam& adam,
                                              const proto::Config* requested, std::vector<float>* average) {
  Resumed r;
  auto skip = [&](const std::string& p, const std::string& why) {
    MCIL_LOG(warn) << "resume: skipping damaged checkpoint " << p << ": " << why;
    r.skipped.push_back(p + ": " + why);
  };
  for (const std::string& p : list_checkpoints(dir)) {
    // checksums and finite values first: only a good file's config is compared
    nn::CheckpointState st;
    try {
      st = nn::verify_checkpoint(p);
    } catch (const std::exception& e) {
      skip(p, e.what());
      continue;
    }
    const auto stored_text = st.extra.find(kConfigKey);
    if (requested && stored_text != st.extra.end()) {
      proto::Config stored;
      try {
        stored = parse_config_text(stored_text->second, p + " (" + kConfigKey + ")");
      } catch (const std::exception& e) {
        throw ConfigDiffers("config differs from the checkpoint's: its stored config does not parse in this build: " +
                            std::string(e.what()));
      }
      const std::vector<std::string> diff = resume_config_differences(stored, *requested);
      if (!diff.empty()) {
        std::string list;
        for (const std::string& x : diff) list += (list.empty() ? "" : "; ") + x;
        throw ConfigDiffers("config differs from the checkpoint's: " + list + " (checkpoint " + p +
                            "; resume with the checkpoint's values, or start afresh in another checkpoint directory)");
      }
    }
    try {
      // nn::load_checkpoint changes m and adam only when the whole file checks out
      r.step = nn::load_checkpoint(p, m.params(), &adam, average).step;
      r.path = p;
      return r;
    } catch (const nn::CheckpointMismatch& e) {
      if (requested)
        throw ConfigDiffers(
            "config differs from the checkpoint's: the model this config builds has other tensors "
            "than the file (" +
            std::string(e.what()) + ")");
      skip(p, e.what());
    } catch (const std::exception& e) {
      skip(p, e.what());
    }
  }
  return std::nullopt;
}

}  // namespace mcil::learner
