#include "model/batch.h"

#include <algorithm>
#include <cmath>

namespace mcil::model {

GoalKind goal_kind_from_string(const std::string& s) {
  if (s == "state" || s == "image" || s == "obs") return GoalKind::kObs;
  if (s == "lang_scratch") return GoalKind::kLangScratch;
  if (s == "lang_pretrained") return GoalKind::kLangPretrained;
  if (s == "task_id") return GoalKind::kTaskId;
  throw std::invalid_argument("unknown goal kind '" + s + "' (state, image, lang_scratch, lang_pretrained, task_id)");
}

const char* goal_kind_name(GoalKind k) {
  switch (k) {
    case GoalKind::kObs:
      return "obs";
    case GoalKind::kLangScratch:
      return "lang_scratch";
    case GoalKind::kLangPretrained:
      return "lang_pretrained";
    case GoalKind::kTaskId:
      return "task_id";
  }
  return "?";
}

void Batch::resize(int b, int t, bool pixel_obs, int s) {
  B = b, T = t;
  image_size = pixel_obs ? s : 0;
  const size_t n = size_t(b) * t;
  lengths.resize(b);
  actions.resize(n * kActionDim);
  if (pixel_obs) {
    pixels.resize(n * s * s * 3);
    proprio.resize(n * kProprioDim);
  } else {
    states.resize(n * kStateDim);
  }
}

void Batch::fill_obs_goal_from_last() {
  goal = GoalKind::kObs;
  if (image_size > 0) {
    const size_t frame = size_t(image_size) * image_size * 3;
    goal_pixels.resize(size_t(B) * frame);
    goal_proprio.resize(size_t(B) * kProprioDim);
    for (int b = 0; b < B; ++b) {
      const size_t last = size_t(b) * T + (lengths[b] - 1);
      std::copy_n(&pixels[last * frame], frame, &goal_pixels[b * frame]);
      std::copy_n(&proprio[last * kProprioDim], kProprioDim, &goal_proprio[b * kProprioDim]);
    }
  } else {
    goal_states.resize(size_t(B) * kStateDim);
    for (int b = 0; b < B; ++b) {
      const size_t last = size_t(b) * T + (lengths[b] - 1);
      std::copy_n(&states[last * kStateDim], kStateDim, &goal_states[b * kStateDim]);
    }
  }
}

namespace {
[[noreturn]] void fail(const std::string& what) { throw BatchError(what); }

// `shape` is a callable returning the expected shape as text: built only on failure, so that
// checking a good batch allocates nothing (a training step after the first must not allocate).
template <class Shape>
void need(size_t have, size_t want, const char* field, const Shape& shape) {
  if (have != want)
    fail(std::string("field '") + field + "' has " + std::to_string(have) + " values, expected " +
         std::to_string(want) + " (" + std::string(shape()) + ")");
}

bool finite(const std::vector<float>& v) {
  return std::all_of(v.begin(), v.end(), [](float x) { return std::isfinite(x); });
}
}  // namespace

void check_batch(const Batch& b, const BatchShape& s) {
  if (b.B <= 0 || b.B > s.max_B) fail("B = " + std::to_string(b.B) + " must be in 1.." + std::to_string(s.max_B));
  if (b.T < 2 || b.T > s.max_T) fail("T = " + std::to_string(b.T) + " must be in 2.." + std::to_string(s.max_T));
  const size_t B = b.B, N = size_t(b.B) * b.T;
  const auto bt = [&b] { return "B=" + std::to_string(b.B) + ", T=" + std::to_string(b.T); };
  need(b.lengths.size(), B, "lengths", [] { return "[B]"; });
  for (int i = 0; i < b.B; ++i)
    if (b.lengths[i] < 2 || b.lengths[i] > b.T)
      fail("lengths[" + std::to_string(i) + "] = " + std::to_string(b.lengths[i]) +
           " must be in 2..T=" + std::to_string(b.T));
  if (s.pixel_obs) {
    if (b.image_size != s.image_size)
      fail("image_size " + std::to_string(b.image_size) + " differs from the model's " + std::to_string(s.image_size));
    const size_t frame = size_t(s.image_size) * s.image_size * 3;
    need(b.pixels.size(), N * frame, "pixels", [&] { return "[B,T,S,S,3], " + bt(); });
    need(b.proprio.size(), N * kProprioDim, "proprio", [&] { return "[B,T,8], " + bt(); });
    if (!finite(b.proprio)) fail("field 'proprio' has a non-finite value");
  } else {
    need(b.states.size(), N * kStateDim, "states", [&] { return "[B,T,19], " + bt(); });
    if (!finite(b.states)) fail("field 'states' has a non-finite value");
  }
  need(b.actions.size(), N * kActionDim, "actions", [&] { return "[B,T,8], " + bt(); });
  for (int i = 0; i < b.B; ++i)
    for (int t = 0; t < b.lengths[i]; ++t)
      for (int a = 0; a < kActionDim; ++a) {
        const int32_t k = b.actions[(size_t(i) * b.T + t) * kActionDim + a];
        if (k < 0 || k >= s.action_bins)
          fail("actions[" + std::to_string(i) + "," + std::to_string(t) + "," + std::to_string(a) +
               "] = " + std::to_string(k) + " is not a bin in 0.." + std::to_string(s.action_bins - 1));
      }
  switch (b.goal) {
    case GoalKind::kObs:
      if (s.pixel_obs) {
        need(b.goal_pixels.size(), B * s.image_size * s.image_size * 3, "goal_pixels", [] { return "[B,S,S,3]"; });
        need(b.goal_proprio.size(), B * kProprioDim, "goal_proprio", [] { return "[B,8]"; });
        if (!finite(b.goal_proprio)) fail("field 'goal_proprio' has a non-finite value");
      } else {
        need(b.goal_states.size(), B * kStateDim, "goal_states", [] { return "[B,19]"; });
        if (!finite(b.goal_states)) fail("field 'goal_states' has a non-finite value");
      }
      break;
    case GoalKind::kLangScratch:
      if (b.L <= 0 || b.L > s.max_L) fail("L = " + std::to_string(b.L) + " must be in 1.." + std::to_string(s.max_L));
      need(b.tokens.size(), B * b.L, "tokens", [&] { return "[B,L], L=" + std::to_string(b.L); });
      need(b.token_lengths.size(), B, "token_lengths", [] { return "[B]"; });
      for (int i = 0; i < b.B; ++i) {
        const int n = b.token_lengths[i];
        if (n < 1 || n > b.L)
          fail("token_lengths[" + std::to_string(i) + "] = " + std::to_string(n) +
               " must be in 1..L=" + std::to_string(b.L));
        for (int l = 0; l < n; ++l) {
          const int32_t id = b.tokens[size_t(i) * b.L + l];
          if (id < 0 || id >= s.vocab)
            fail("tokens[" + std::to_string(i) + "," + std::to_string(l) + "] = " + std::to_string(id) +
                 " is outside the vocabulary 0.." + std::to_string(s.vocab - 1));
        }
      }
      break;
    case GoalKind::kLangPretrained:
      need(b.lang_embed.size(), B * s.pretrained_dim, "lang_embed",
           [&] { return "[B," + std::to_string(s.pretrained_dim) + "]"; });
      if (!finite(b.lang_embed)) fail("field 'lang_embed' has a non-finite value");
      break;
    case GoalKind::kTaskId:
      need(b.task_ids.size(), B, "task_ids", [] { return "[B]"; });
      for (int i = 0; i < b.B; ++i)
        if (b.task_ids[i] < 0 || b.task_ids[i] >= s.num_tasks)
          fail("task_ids[" + std::to_string(i) + "] = " + std::to_string(b.task_ids[i]) + " must be in 0.." +
               std::to_string(s.num_tasks - 1));
      break;
  }
}

ActionQuantizer::ActionQuantizer(const float* lo8, const float* hi8, int nbins) : bins(nbins) {
  if (nbins < 2) throw std::invalid_argument("ActionQuantizer: bins must be >= 2");
  for (int d = 0; d < kActionDim; ++d) {
    if (!(hi8[d] > lo8[d]))
      throw std::invalid_argument("ActionQuantizer: dimension " + std::to_string(d) + " has hi <= lo");
    lo[d] = lo8[d];
    hi[d] = hi8[d];
  }
}

ActionQuantizer ActionQuantizer::make_relative(const float* range8, const float* clip_lo8, const float* clip_hi8,
                                               int nbins) {
  float lo8[kActionDim], hi8[kActionDim];
  for (int d = 0; d < kActionDim; ++d) {
    if (!(range8[d] > 0) || !std::isfinite(range8[d]))
      throw std::invalid_argument("ActionQuantizer: relative range of dimension " + std::to_string(d) +
                                  " must be positive");
    lo8[d] = -range8[d];
    hi8[d] = range8[d];
  }
  ActionQuantizer q(lo8, hi8, nbins);
  q.relative = true;
  for (int d = 0; d < kActionDim; ++d) q.clip_lo[d] = clip_lo8[d], q.clip_hi[d] = clip_hi8[d];
  return q;
}

void ActionQuantizer::quantize(const float* a8, const float* pose8, int32_t* out) const {
  if (relative && !pose8) throw std::invalid_argument("ActionQuantizer: relative coding needs the pose");
  for (int d = 0; d < kActionDim; ++d) {
    const double v = relative ? double(a8[d]) - pose8[d] : double(a8[d]);
    const double u = (v - lo[d]) / (double(hi[d]) - lo[d]) * (bins - 1);
    const double r = std::nearbyint(std::clamp(std::isfinite(u) ? u : 0.0, 0.0, double(bins - 1)));
    out[d] = static_cast<int32_t>(r);
  }
}

void ActionQuantizer::dequantize(const int32_t* b8, const float* pose8, float* a8) const {
  if (relative && !pose8) throw std::invalid_argument("ActionQuantizer: relative coding needs the pose");
  for (int d = 0; d < kActionDim; ++d) {
    a8[d] = dequantize(d, b8[d]);
    if (relative) a8[d] = std::clamp(pose8[d] + a8[d], clip_lo[d], clip_hi[d]);
  }
}

void ActionQuantizer::quantize(const float* a8, int32_t* out) const {
  if (relative) throw std::logic_error("ActionQuantizer: relative coding needs the pose");
  quantize(a8, nullptr, out);
}

void ActionQuantizer::dequantize(const int32_t* b8, float* a8) const {
  if (relative) throw std::logic_error("ActionQuantizer: relative coding needs the pose");
  dequantize(b8, nullptr, a8);
}

float ActionQuantizer::dequantize(int d, double bin) const {
  return static_cast<float>(lo[d] + (double(hi[d]) - lo[d]) * bin / (bins - 1));
}

}  // namespace mcil::model
