#include "learner/checkpoints.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>

#include "common/atomic_file.h"
#include "common/log.h"
#include "proto/config.h"

namespace mcil::learner {

namespace fs = std::filesystem;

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
                             const proto::Config& cfg, const lang::Tokenizer* tok, int ranks, int keep) {
  nn::CheckpointState st;
  st.step = step;
  st.extra[kModelFormatKey] = kModelFormat;
  st.extra[kConfigKey] = config_to_text(cfg);
  if (tok) st.extra[kTokenizerKey] = tok->serialize();
  st.extra["learner.ranks"] = std::to_string(ranks);
  st.extra["learner.seed"] = std::to_string(cfg.train().seed());
  const std::string path = checkpoint_path(dir, step);
  nn::check_finite(path, m.params(), &adam);
  nn::save_checkpoint(path, m.params(), &adam, st);
  const std::vector<std::string> all = list_checkpoints(dir);
  for (size_t i = std::max(1, keep); i < all.size(); ++i) {
    std::error_code ec;
    fs::remove(all[i], ec);
  }
  return path;
}

std::optional<Resumed> load_latest_checkpoint(const std::string& dir, model::Model& m, nn::Adam& adam) {
  Resumed r;
  for (const std::string& p : list_checkpoints(dir)) {
    try {
      // nn::load_checkpoint changes m and adam only when the whole file checks out
      r.step = nn::load_checkpoint(p, m.params(), &adam).step;
      r.path = p;
      return r;
    } catch (const std::exception& e) {
      MCIL_LOG(warn) << "resume: skipping damaged checkpoint " << p << ": " << e.what();
      r.skipped.push_back(p + ": " + e.what());
    }
  }
  return std::nullopt;
}

}  // namespace mcil::learner
