// the same weights and batches through our model and through the independent PyTorch
// reference (tests/model/torch_reference.py): loss terms and EVERY parameter gradient agree.
//
// tolerances (per tensor, relative to the tensor's largest reference gradient entry):
//   double: max |g - g_ref| <= 1e-9 * max|g_ref| (+1e-12); loss terms within 1e-9 relative.
//   float:  max |g - g_ref| <= 2e-4 * max|g_ref| (+1e-7); loss terms within 1e-5 relative
//           (our float model against torch in double on the same float weights).
// skipped with a message when /usr/bin/python3 cannot import torch.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <map>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "model/model.h"
#include "tests/model/test_util.h"

namespace mcil::model {
namespace {

using testing::random_batch;
using json = nlohmann::json;

const char* kPython = "/usr/bin/python3";
const std::string kScript = MCIL_SOURCE_DIR "/tests/model/torch_reference.py";

bool have_torch() {
  static int ok = -1;
  if (ok < 0) ok = std::system((std::string(kPython) + " -c 'import torch' >/dev/null 2>&1").c_str()) == 0;
  return ok == 1;
}

// writer of the exchange format (see torch_reference.py).
struct Exchange {
  json tensors = json::array();
  std::string raw;
  template <class T>
  void add(const std::string& name, const char* dtype, const T* x, std::vector<int64_t> shape) {
    size_t n = 1;
    for (auto s : shape) n *= size_t(s);
    tensors.push_back({{"name", name}, {"dtype", dtype}, {"shape", shape}, {"offset", raw.size()}});
    raw.append(reinterpret_cast<const char*>(x), n * sizeof(T));
  }
  template <class T>
  void add_f64(const std::string& name, const T* x, std::vector<int64_t> shape) {
    size_t n = 1;
    for (auto s : shape) n *= size_t(s);
    std::vector<double> v(x, x + n);
    add(name, "f64", v.data(), shape);
  }
  void write(const std::string& path, const json& config, const json& datasets) const {
    json meta = {{"config", config}, {"datasets", datasets}, {"tensors", tensors}};
    const std::string j = meta.dump();
    std::ofstream out(path, std::ios::binary);
    const uint32_t hdr[2] = {1, uint32_t(j.size())};
    out.write("MCILTREF", 8);
    out.write(reinterpret_cast<const char*>(hdr), 8);
    out << j << raw;
  }
};

std::map<std::string, std::vector<double>> read_exchange(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  std::string data((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  std::map<std::string, std::vector<double>> out;
  if (data.size() < 16 || data.compare(0, 8, "MCILTREF") != 0) return out;
  uint32_t hdr[2];
  std::memcpy(hdr, data.data() + 8, 8);
  const json meta = json::parse(data.substr(16, hdr[1]));
  const char* raw = data.data() + 16 + hdr[1];
  for (const auto& t : meta["tensors"]) {
    size_t n = 1;
    for (auto s : t["shape"]) n *= s.get<size_t>();
    std::vector<double> v(n);
    std::memcpy(v.data(), raw + t["offset"].get<size_t>(), n * sizeof(double));
    out[t["name"].get<std::string>()] = std::move(v);
  }
  return out;
}

template <class F>
void compare_with_torch(const ModelDims& d, const std::vector<GoalKind>& kinds, int B, int T, int L, double tol,
                        double loss_tol, const std::string& tag) {
  if (!have_torch()) GTEST_SKIP() << kPython << " cannot import torch (install python3-torch to run this check)";
  ModelT<F> m(d, 21);
  std::vector<float> mean(d.norm_dim()), sd(d.norm_dim());
  for (int i = 0; i < d.norm_dim(); ++i) mean[i] = 0.05f * i - 0.3f, sd[i] = 0.7f + 0.05f * i;
  m.set_normalization(mean.data(), sd.data());

  nn::Rng rng(33);
  std::vector<Batch> batches;
  std::vector<std::vector<F>> eps;
  for (GoalKind k : kinds) {
    batches.push_back(random_batch(d, k, B, T, L, rng));
    eps.emplace_back(size_t(B) * d.P);
    rng.fill_normal(eps.back().data(), eps.back().size());
  }
  std::vector<const Batch*> bp;
  std::vector<const F*> ep;
  for (auto& b : batches) bp.push_back(&b);
  for (auto& e : eps) ep.push_back(e.data());
  std::vector<LossTerms> terms(kinds.size());
  const double loss = m.loss_and_grad_eps(bp.data(), int(bp.size()), ep.data(), terms.data());

  Exchange ex;
  const auto& p = m.params();
  for (int id = 0; id < p.count(); ++id) ex.add_f64("param/" + p.info(id).name, p.value(id), p.info(id).shape);
  json datasets = json::array();
  for (size_t k = 0; k < batches.size(); ++k) {
    const Batch& b = batches[k];
    const std::string pre = "data/" + std::to_string(k) + "/";
    datasets.push_back({{"goal", goal_kind_name(b.goal)}});
    ex.add(pre + "lengths", "i32", b.lengths.data(), {b.B});
    ex.add(pre + "actions", "i32", b.actions.data(), {b.B, b.T, kActionDim});
    if (d.pixels) {
      ex.add(pre + "pixels", "u8", b.pixels.data(), {b.B, b.T, d.image_size, d.image_size, 3});
      ex.add_f64(pre + "proprio", b.proprio.data(), {b.B, b.T, kProprioDim});
    } else {
      ex.add_f64(pre + "states", b.states.data(), {b.B, b.T, kStateDim});
    }
    switch (b.goal) {
      case GoalKind::kObs:
        if (d.pixels) {
          ex.add(pre + "goal_pixels", "u8", b.goal_pixels.data(), {b.B, d.image_size, d.image_size, 3});
          ex.add_f64(pre + "goal_proprio", b.goal_proprio.data(), {b.B, kProprioDim});
        } else {
          ex.add_f64(pre + "goal_states", b.goal_states.data(), {b.B, kStateDim});
        }
        break;
      case GoalKind::kLangScratch:
        ex.add(pre + "tokens", "i32", b.tokens.data(), {b.B, b.L});
        ex.add(pre + "token_lengths", "i32", b.token_lengths.data(), {b.B});
        break;
      case GoalKind::kLangPretrained:
        ex.add_f64(pre + "lang_embed", b.lang_embed.data(), {b.B, d.Dpre});
        break;
      case GoalKind::kTaskId:
        ex.add(pre + "task_ids", "i32", b.task_ids.data(), {b.B});
        break;
    }
    ex.add_f64(pre + "eps", eps[k].data(), {b.B, d.P});
  }
  json enc = json::array();
  for (int g = 0; g < kNumGoalKinds; ++g)
    if (d.has_goal[g]) enc.push_back(goal_kind_name(GoalKind(g)));
  json config = {{"obs", d.pixels ? "pixels" : "state"},
                 {"image_size", d.image_size},
                 {"mlp_hidden", d.Hm},
                 {"rnn_hidden", d.Hr},
                 {"posterior_hidden", d.post_H()},
                 {"plan_dim", d.P},
                 {"goal_dim", d.G},
                 {"token_embed_dim", d.E},
                 {"pretrained_dim", d.Dpre},
                 {"mixtures", d.M},
                 {"action_bins", d.NB},
                 {"beta", double(d.beta)},
                 {"posterior_layers", d.post_layers},
                 {"prior_layers", d.prior_layers},
                 {"policy_layers", d.policy_layers},
                 {"goal_layers", d.goal_layers},
                 {"num_tasks", d.num_tasks},
                 {"vocab_size", d.vocab},
                 {"encoders", enc},
                 {"dtype", "f64"}};
  const std::string dir = MCIL_BINARY_DIR "/tests/model";
  const std::string in = dir + "/torch_ref_in_" + tag + ".bin", out = dir + "/torch_ref_out_" + tag + ".bin";
  ex.write(in, config, datasets);
  std::remove(out.c_str());
  const std::string cmd = std::string(kPython) + " " + kScript + " " + in + " " + out;
  ASSERT_EQ(std::system(cmd.c_str()), 0) << "the reference failed: " << cmd;
  auto ref = read_exchange(out);
  ASSERT_FALSE(ref.empty()) << "no reference output in " << out;

  auto rel = [](double a, double b) { return std::abs(a - b) / std::max(1e-12, std::abs(b)); };
  EXPECT_LE(rel(loss, ref["loss"][0]), loss_tol) << "loss " << loss << " vs torch " << ref["loss"][0];
  for (size_t k = 0; k < terms.size(); ++k) {
    EXPECT_LE(rel(terms[k].nll, ref["nll/" + std::to_string(k)][0]), loss_tol) << "nll of dataset " << k;
    EXPECT_LE(rel(terms[k].kl, ref["kl/" + std::to_string(k)][0]), std::max(loss_tol, 1e-7)) << "kl of dataset " << k;
  }
  int compared = 0;
  for (int id = 0; id < p.count(); ++id) {
    const auto& info = p.info(id);
    if (m.is_frozen(id)) continue;
    auto it = ref.find("grad/" + info.name);
    ASSERT_NE(it, ref.end()) << "the reference has no gradient for " << info.name;
    ASSERT_EQ(it->second.size(), info.size) << info.name;
    double gmax = 0, err = 0;
    for (size_t i = 0; i < info.size; ++i) {
      gmax = std::max(gmax, std::abs(it->second[i]));
      err = std::max(err, std::abs(double(p.grad(id)[i]) - it->second[i]));
    }
    EXPECT_LE(err, tol * gmax + (sizeof(F) == 4 ? 1e-7 : 1e-12))
        << info.name << ": max gradient difference " << err << " (largest reference entry " << gmax << ")";
    EXPECT_GT(gmax, 0) << info.name << " has an all-zero reference gradient";
    ++compared;
  }
  std::printf("%s: loss %.9g (torch %.9g), %d gradient tensors compared\n", tag.c_str(), loss, ref["loss"][0],
              compared);
}

TEST(TorchReference, StateAllEncodersDouble) {
  compare_with_torch<double>(testing::tiny_dims(false),
                             {GoalKind::kObs, GoalKind::kLangScratch, GoalKind::kLangPretrained, GoalKind::kTaskId}, 4,
                             7, 5, 1e-9, 1e-9, "state_f64");
}

TEST(TorchReference, StateFloatCpuLike) {
  // wider than the gradient check, float as in training
  ModelDims d = testing::tiny_dims(false);
  d.Hm = 48, d.Hr = 40, d.Hq = 24, d.P = 8, d.G = 8, d.M = 4;
  d.beta = 0.01f;
  d.post_layers = 1, d.policy_layers = 1;
  d.has_goal[int(GoalKind::kLangPretrained)] = false;
  d.has_goal[int(GoalKind::kTaskId)] = false;
  compare_with_torch<float>(d, {GoalKind::kObs, GoalKind::kLangScratch}, 6, 12, 5, 2e-4, 1e-5, "state_f32");
}

TEST(TorchReference, PixelsDouble) {
  ModelDims d = testing::tiny_dims(true);
  d.image_size = 48;
  d.Hm = 16;  // with 6 units and 2 sequences a prior layer can be all dead (no gradient to compare)
  d.has_goal[int(GoalKind::kTaskId)] = false;
  compare_with_torch<double>(d, {GoalKind::kObs, GoalKind::kLangScratch, GoalKind::kLangPretrained}, 2, 4, 3, 1e-9,
                             1e-9, "pixels_f64");
}

}  // namespace
}  // namespace mcil::model
