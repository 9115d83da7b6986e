// the learner's checkpoint directory: one file per saved step, "ckpt-<step, 9 digits>.ckpt",
// each an nn checkpoint (nn/checkpoint.h: params incl. normalization, Adam m/v, the running
// average of the params when train.ema_decay > 0, step, crc32)
// carrying the evaluator's model keys (evaluator/trained_model.h: mcil.model_format,
// mcil.config, mcil.tokenizer), so `mcil eval --checkpoint <file>` loads any of them directly.
// extra learner keys: "learner.ranks", "learner.seed" (decimal text).
#pragma once
#include <cstdint>
#include <optional>
#include <stdexcept>
#include <string>
#include <vector>

#include "lang/tokenizer.h"
#include "model/model.h"
#include "nn/checkpoint.h"
#include "proto/config.pb.h"

namespace mcil::learner {

// the evaluator's keys (same strings as evaluator/trained_model.h).
inline constexpr const char* kModelFormatKey = "mcil.model_format";
inline constexpr const char* kConfigKey = "mcil.config";
inline constexpr const char* kTokenizerKey = "mcil.tokenizer";
inline constexpr const char* kModelFormat = "1";

std::string checkpoint_path(const std::string& dir, int64_t step);
// checkpoint files in `dir` (by name: ckpt-*.ckpt, temporaries ignored), newest step first.
// an absent directory gives an empty list.
std::vector<std::string> list_checkpoints(const std::string& dir);

// writes dir/ckpt-<step>.ckpt atomically (write_file_atomic through nn::save_checkpoint), then
// keeps the newest `keep` good checkpoints (nn::verify_checkpoint: checksums and finite values)
// and deletes the older ones. the file just written is always kept; a damaged file does not
// count toward `keep`: newer than the keep-th good file it is renamed to <name>.damaged (no
// longer listed), older it is deleted with the rest. returns the path. non-finite parameters or
// moments throw (nn::check_finite) before anything is written or deleted. `average`: the running
// average of the params (m.params().size() floats) or null.
std::string write_checkpoint(const std::string& dir, int64_t step, const model::Model& m, const nn::Adam& adam,
                             const proto::Config& cfg, const lang::Tokenizer* tok, int ranks, int keep,
                             const float* average = nullptr);

// the fields of a stored config that differ in `requested` and matter to a resumed run, each
// "path stored -> requested" (text format values: model.rnn_hidden 256 -> 512,
// model.action_coding "absolute" -> "relative", repeated fields as [a, b], datasets by index:
// train.datasets[1].goal). Every field is compared except those a resumed run may change (the
// list is in checkpoints.cc): how long to train, where checkpoints, logs and data live, how
// often to checkpoint and publish, the transport and the evaluation settings.
std::vector<std::string> resume_config_differences(const proto::Config& stored, const proto::Config& requested);

// resuming with a config that differs from the checkpoint's in a field that matters, or with a
// model whose tensors are not the file's (a shape change): the message names the fields (or the
// tensors) and the file. never "damaged".
struct ConfigDiffers : std::runtime_error {
  using std::runtime_error::runtime_error;
};

struct Resumed {
  std::string path;
  int64_t step = 0;
  std::vector<std::string> skipped;  // "path: why" for each damaged newer checkpoint
};
// loads the newest checkpoint of `dir` that checks out into m and adam (and its running average
// into *average when given: empty when the file has none), skipping (and
// reporting in `skipped`, and in the log) the damaged ones and those holding non-finite values.
// nullopt when there is none at all or none is good (then m and adam are untouched).
// with `requested` (the config the run was started with), the newest good file's stored config
// (mcil.config) is compared with it first (resume_config_differences), and a difference, or a
// file whose tensors are not the model's, throws ConfigDiffers before m or adam is changed;
// without it a file of other tensors is skipped like a damaged one.
std::optional<Resumed> load_latest_checkpoint(const std::string& dir, model::Model& m, nn::Adam& adam,
                                              const proto::Config* requested = nullptr,
                                              std::vector<float>* average = nullptr);

}  // namespace mcil::learner
