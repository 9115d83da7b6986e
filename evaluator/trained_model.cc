#include "evaluator/trained_model.h"

#include <cstring>
#include <vector>

#include "common/atomic_file.h"
#include "common/checksum.h"
#include "proto/checkpoint.pb.h"
#include "proto/config.h"

namespace mcil::eval {

void save_trained_model(const std::string& path, const model::Model& m, const proto::Config& cfg,
                        const lang::Tokenizer* tok, const nn::Adam* adam, nn::CheckpointState state) {
  state.extra[kModelFormatKey] = kModelFormat;
  state.extra[kConfigKey] = config_to_text(cfg);
  if (tok) state.extra[kTokenizerKey] = tok->serialize();
  nn::check_finite(path, m.params(), adam);
  nn::save_checkpoint(path, m.params(), adam, state);
}

namespace {
// the header of an nn checkpoint (layout in nn/checkpoint.h), checked but without the payload.
proto::CheckpointHeader read_header(const std::string& path) {
  std::string bytes;
  try {
    bytes = read_file(path);
  } catch (const std::exception& e) {
    throw ModelFileError("model checkpoint " + path + ": cannot read: " + e.what());
  }
  if (bytes.size() < 16 || std::memcmp(bytes.data(), "MCILCKPT", 8) != 0)
    throw ModelFileError("model checkpoint " + path + ": not an mcil checkpoint (bad magic or too short, " +
                         std::to_string(bytes.size()) + " bytes)");
  uint32_t len = 0, crc = 0;
  std::memcpy(&len, bytes.data() + 8, 4);
  std::memcpy(&crc, bytes.data() + 12, 4);
  if (16ull + len > bytes.size())
    throw ModelFileError("model checkpoint " + path + ": truncated header (" + std::to_string(len) +
                         " bytes announced)");
  const std::string_view h(bytes.data() + 16, len);
  if (crc32(h) != crc) throw ModelFileError("model checkpoint " + path + ": header checksum mismatch (damaged file)");
  proto::CheckpointHeader hdr;
  if (!hdr.ParseFromArray(h.data(), static_cast<int>(h.size())))
    throw ModelFileError("model checkpoint " + path + ": header does not parse");
  return hdr;
}
}  // namespace

Weights weights_from_name(const std::string& name) {
  if (name == "average") return Weights::kAverage;
  if (name == "trained") return Weights::kTrained;
  throw std::invalid_argument("eval.weights is \"" + name +
                              "\": \"average\" (the running average, where the "
                              "checkpoint has one) or \"trained\"");
}

TrainedModel load_trained_model(const std::string& path, Weights weights) {
  const proto::CheckpointHeader hdr = read_header(path);
  const std::string* fmt = nullptr;
  const std::string* cfg_text = nullptr;
  const std::string* tok_text = nullptr;
  for (const auto& e : hdr.extra()) {
    if (e.key() == kModelFormatKey) fmt = &e.value();
    if (e.key() == kConfigKey) cfg_text = &e.value();
    if (e.key() == kTokenizerKey) tok_text = &e.value();
  }
  if (!cfg_text)
    throw ModelFileError("model checkpoint " + path + ": no stored config (extra '" + kConfigKey +
                         "'): a bare parameter checkpoint; write it with eval::save_trained_model");
  if (fmt && *fmt != kModelFormat)
    throw ModelFileError("model checkpoint " + path + ": unknown model format '" + *fmt + "' (this build reads " +
                         kModelFormat + ")");
  TrainedModel tm;
  tm.path = path;
  try {
    tm.cfg = parse_config_text(*cfg_text, path + " [" + kConfigKey + "]");
    validate_config(tm.cfg);
  } catch (const std::exception& e) {
    throw ModelFileError("model checkpoint " + path + ": stored config is invalid: " + e.what());
  }
  try {
    tm.model = std::make_unique<model::Model>(model::dims_from_config(tm.cfg), tm.cfg.model().seed());
  } catch (const std::exception& e) {
    throw ModelFileError("model checkpoint " + path + ": cannot build the model from its config: " + e.what());
  }
  try {
    std::vector<float> average;
    tm.step = nn::load_checkpoint(path, tm.model->params(), nullptr, &average).step;  // refuses non-finite values
    tm.has_average = !average.empty();
    if (weights == Weights::kAverage && tm.has_average) {
      std::memcpy(tm.model->params().value(), average.data(), average.size() * sizeof(float));
      tm.averaged = true;
    }
  } catch (const std::exception& e) {
    throw ModelFileError(std::string("model checkpoint: ") + e.what());
  }
  if (tok_text) {
    try {
      tm.tokenizer = lang::Tokenizer::parse(*tok_text, path + " [" + kTokenizerKey + "]");
    } catch (const std::exception& e) {
      throw ModelFileError("model checkpoint " + path + ": stored tokenizer is damaged: " + e.what());
    }
  }
  return tm;
}

}  // namespace mcil::eval
