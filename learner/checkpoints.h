// the learner's checkpoint directory: one file per saved step, "ckpt-<step, 9 digits>.ckpt",
// each an nn checkpoint (nn/checkpoint.h: params incl. normalization, Adam m/v, step, crc32)
// carrying the evaluator's model keys (evaluator/trained_model.h: mcil.model_format,
// mcil.config, mcil.tokenizer), so `mcil eval --checkpoint <file>` loads any of them directly.
// extra learner keys: "learner.ranks", "learner.seed" (decimal text).
#pragma once
#include <cstdint>
#include <optional>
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
// deletes all but the newest `keep` checkpoints. returns the path. non-finite parameters or
// moments throw (nn::check_finite) before anything is written or deleted.
std::string write_checkpoint(const std::string& dir, int64_t step, const model::Model& m, const nn::Adam& adam,
                             const proto::Config& cfg, const lang::Tokenizer* tok, int ranks, int keep);


struct Resumed {
  std::string path;
  int64_t step = 0;
  std::vector<std::string> skipped;  // "path: why" for each damaged newer checkpoint
};
// loads the newest checkpoint of `dir` that checks out into m and adam, skipping (and
// reporting in `skipped`, and in the log) the damaged ones and those holding non-finite values.
// nullopt when there is none at all or none is good (then m and adam are untouched).
std::optional<Resumed> load_latest_checkpoint(const std::string& dir, model::Model& m, nn::Adam& adam);

}  // namespace mcil::learner
