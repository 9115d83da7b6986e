// a trained model on disk: ONE nn checkpoint file (nn/checkpoint.h) whose extra state also
// carries what is needed to rebuild the Model without any other file (evaluator/README.md):
//   extra["mcil.model_format"]  "1"
//   extra["mcil.config"]        the whole config as text format (dims, lang, eval settings)
//   extra["mcil.tokenizer"]     lang::Tokenizer::serialize() of the scratch vocabulary (optional)
// the learner writes it with save_trained_model (or adds the same keys to its own checkpoints);
// evaluators read it with load_trained_model.
#pragma once
#include <cstdint>
#include <memory>
#include <optional>
#include <stdexcept>
#include <string>

#include "lang/tokenizer.h"
#include "model/model.h"
#include "nn/checkpoint.h"
#include "proto/config.pb.h"

namespace mcil::eval {

inline constexpr const char* kModelFormatKey = "mcil.model_format";
inline constexpr const char* kConfigKey = "mcil.config";
inline constexpr const char* kTokenizerKey = "mcil.tokenizer";
inline constexpr const char* kModelFormat = "1";

// a file that is not a usable model checkpoint; the message names the file and the problem.
struct ModelFileError : std::runtime_error {
  using std::runtime_error::runtime_error;
};

struct TrainedModel {
  proto::Config cfg;                         // the config the model was built from
  std::unique_ptr<model::Model> model;       // parameters (incl. normalization) from the file
  std::optional<lang::Tokenizer> tokenizer;  // present when the file carries one
  int64_t step = 0;                          // training step of the checkpoint
  std::string path;
  bool has_average = false;  // the file holds a running average (train.ema_decay)
  bool averaged = false;     // the parameters are that average
};

// which of a checkpoint's parameters act (eval.weights): its running average where it has one
// (train.ema_decay), or the trained parameters. throws std::invalid_argument naming the choices.
enum class Weights { kAverage, kTrained };
Weights weights_from_name(const std::string& name);

// writes params (and adam, may be null) plus the config and tokenizer (may be null) to `path`
// atomically. `state.extra` may hold more keys (the mcil.* keys are overwritten). throws
// nn::CheckpointError naming the tensor, writing nothing, if a value is NaN or infinite.
void save_trained_model(const std::string& path, const model::Model& m, const proto::Config& cfg,
                        const lang::Tokenizer* tok, const nn::Adam* adam = nullptr, nn::CheckpointState state = {});

// reads the header's extra state, rebuilds the Model from the stored config and loads the
// parameters (names and shapes checked by nn::load_checkpoint): with kAverage the file's
// averaged values where it has them (tm.averaged), else its trained ones. throws ModelFileError
// naming the path: missing file, bad magic, truncated/damaged header, no stored config, a config
// that does not parse or validate, any checkpoint error, or a NaN/infinite parameter (named).
TrainedModel load_trained_model(const std::string& path, Weights weights = Weights::kAverage);

}  // namespace mcil::eval
