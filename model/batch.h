// one context dataset's training batch for the MCIL loss (model/README.md §Batch).
//
// B sequences (windows of play or demonstrations), each padded to T steps; sequence b has
// lengths[b] valid steps (2 <= lengths[b] <= T), frames past it are ignored (any value).
// Observations are raw (the model normalizes them with its stored statistics):
//   obs "state":  states  [B,T,19] float
//   obs "pixels": pixels  [B,T,S,S,3] uint8 RGB (row 0 at the top), proprio [B,T,8] float
// Actions are quantized: actions [B,T,8] int32 bins in [0, action_bins) (ActionQuantizer).
// The goal is one of (GoalKind):
//   kObs:            the goal frame in the obs format: goal_states [B,19], or goal_pixels
//                    [B,S,S,3] + goal_proprio [B,8]. For relabeled play it is the last valid
//                    frame of the window (fill_obs_goal_from_last() does that).
//   kLangScratch:    tokens [B,L] int32 subword ids (< vocab), token_lengths [B] in 1..L;
//                    ids past a sequence's length are ignored.
//   kLangPretrained: lang_embed [B,pretrained_dim] float (a frozen sentence embedding).
//   kTaskId:         task_ids [B] int32 in [0, num_tasks).
// The vectors are resized by the producer (resize once and refill in place: no allocation in
// steady state). check_batch() names the first field that is inconsistent.
#pragma once
#include <cstdint>
#include <stdexcept>
#include <string>
#include <vector>

namespace mcil::model {

inline constexpr int kStateDim = 19, kProprioDim = 8, kActionDim = 8;

enum class GoalKind { kObs = 0, kLangScratch = 1, kLangPretrained = 2, kTaskId = 3 };
inline constexpr int kNumGoalKinds = 4;

// "state"/"image" -> kObs, "lang_scratch", "lang_pretrained", "task_id"; throws
// std::invalid_argument naming the accepted values.
GoalKind goal_kind_from_string(const std::string& s);
const char* goal_kind_name(GoalKind k);

struct Batch {
  int B = 0;                     // sequences
  int T = 0;                     // padded steps
  int image_size = 0;            // S for pixel batches (0 for state batches)
  std::vector<int32_t> lengths;  // [B]
  std::vector<float> states;     // [B,T,19]      obs "state"
  std::vector<uint8_t> pixels;   // [B,T,S,S,3]   obs "pixels"
  std::vector<float> proprio;    // [B,T,8]       obs "pixels"
  std::vector<int32_t> actions;  // [B,T,8] bins

  GoalKind goal = GoalKind::kObs;
  std::vector<float> goal_states;      // [B,19]
  std::vector<uint8_t> goal_pixels;    // [B,S,S,3]
  std::vector<float> goal_proprio;     // [B,8]
  int L = 0;                           // padded token count
  std::vector<int32_t> tokens;         // [B,L]
  std::vector<int32_t> token_lengths;  // [B]
  std::vector<float> lang_embed;       // [B,pretrained_dim]
  std::vector<int32_t> task_ids;       // [B]

  // resizes the obs/action vectors for B x T (and S for pixels); keeps capacity.
  void resize(int b, int t, bool pixel_obs, int s = 0);
  // copies each sequence's last valid frame into the goal_* fields and sets goal = kObs.
  void fill_obs_goal_from_last();
};

struct BatchError : std::runtime_error {
  using std::runtime_error::runtime_error;
};

// what the model needs to check a batch against.
struct BatchShape {
  bool pixel_obs = false;
  int image_size = 0;
  int action_bins = 256;
  int vocab = 0;  // token ids must be < vocab
  int pretrained_dim = 512;
  int num_tasks = 18;
  int max_T = 32;  // workspace capacity
  int max_B = 64;
  int max_L = 64;
};
// throws BatchError naming the field and the index that is wrong.
void check_batch(const Batch& b, const BatchShape& shape);

// 8-d continuous actions <-> bins: `bins` uniform levels per dimension over [lo, hi]; bin k
// decodes to lo + (hi - lo) * k / (bins - 1). Absolute coding: [lo, hi] is the sim's action
// range and the action itself is coded. Relative coding (`relative`): the coded value is
// action - pose (the current gripper position, euler and fingers, state[0,8) or proprio), so
// [lo, hi] = [-range, +range] and a bin is a fraction of a millimetre instead of ~4.5 mm; the
// decoded action is pose + value, clipped to `clip_lo/clip_hi` (the sim's range).
struct ActionQuantizer {
  float lo[kActionDim], hi[kActionDim];
  int bins = 256;
  bool relative = false;
  float clip_lo[kActionDim], clip_hi[kActionDim];
  ActionQuantizer(const float* lo8, const float* hi8, int bins);
  // relative coding over +-range8, decoded actions clipped to [clip_lo8, clip_hi8].
  static ActionQuantizer make_relative(const float* range8, const float* clip_lo8, const float* clip_hi8, int bins);
  // pose8 is needed (non-null) with relative coding and ignored with absolute coding.
  void quantize(const float* a8, const float* pose8, int32_t* bins8) const;  // clipped to range, rounded
  void dequantize(const int32_t* bins8, const float* pose8, float* a8) const;
  // absolute coding only (throws std::logic_error on a relative quantizer).
  void quantize(const float* a8, int32_t* bins8) const;
  void dequantize(const int32_t* bins8, float* a8) const;
  float dequantize(int d, double bin) const;  // the coded value; fractional bins allowed
};

// the default relative half-ranges (m, m, m, rad, rad, rad, m, m): the 99.9th percentile of
// |action - pose| in scripted play is 3.2 cm, 5.7 cm (z), 0.18 rad and 2.7 cm (fingers).
inline constexpr float kDefaultRelativeRange[kActionDim] = {0.04f, 0.04f, 0.06f, 0.25f, 0.15f, 0.25f, 0.05f, 0.05f};

}  // namespace mcil::model
