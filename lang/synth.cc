#include "lang/synth.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <optional>
#include <set>
#include <stdexcept>

#include "lang/annotator.h"
#include "lang/grammar.h"
#include "lang/phrases.h"
#include "sim/scene_facts.h"
#include "sim/tasks.h"

namespace mcil::lang {

namespace S = sim;
using sim::Task;

namespace {

using St = std::array<float, S::kStateDim>;

float uni(S::Rng& rng, float lo, float hi) { return std::uniform_real_distribution<float>(lo, hi)(rng); }

void hand_to(St& s, float x, float y, float z) {
  s[S::kGripperPos] = x;
  s[S::kGripperPos + 1] = y;
  s[S::kGripperPos + 2] = z;
}
void hand_at_block(St& s, float dz) { hand_to(s, s[S::kBlockPos], s[S::kBlockPos + 1], s[S::kBlockPos + 2] + dz); }
// the hand at the door's / the drawer's handle, wherever the door / the drawer is.
void hand_to_door_handle(St& s) { hand_to(s, S::kDoorHandleX0 + s[S::kDoor], S::kDoorHandleY, S::kDoorHandleZ); }
void hand_to_drawer_handle(St& s) {
  hand_to(s, S::kDrawerHandleX, S::kDrawerHandleY0 - s[S::kDrawer], S::kDrawerHandleZ);
}
void fingers(St& s, float f) { s[S::kFingers] = s[S::kFingers + 1] = f; }
void block_to(St& s, float x, float y, float z) {
  s[S::kBlockPos] = x;
  s[S::kBlockPos + 1] = y;
  s[S::kBlockPos + 2] = z;
}
void lay_flat(St& s) {  // resting flat on the desk, keeping its yaw
  s[S::kBlockPos + 2] = S::kBlockHalfShort;
  s[S::kBlockEuler] = s[S::kBlockEuler + 1] = 0.0f;
}

St start_for(Task t, S::Rng& rng) {
  St s;
  S::sample_valid_start(t, rng, s.data());
  return s;
}
St start_sym(S::Rng& rng, bool door_open, bool drawer_open, S::BlockPlace b) {
  St s;
  S::sample_scene(rng, {door_open, drawer_open, b}, s.data());
  return s;
}
// a start with the block held 10 cm over the desk.
St held_start(S::Rng& rng) {
  St s = start_sym(rng, rng() & 1, rng() & 1, S::BlockPlace::kFlat);
  s[S::kBlockPos + 2] = 0.12f;
  hand_at_block(s, 0.0f);
  fingers(s, 0.026f);
  return s;
}

// the keyframes of `label`; the first is the start.
std::vector<St> keys_for(std::string_view label, S::Rng& rng) {
  std::vector<St> k;
  auto task = S::task_from_name(label);
  if (task) {
    const Task t = *task;
    St s = start_for(t, rng);
    k.push_back(s);
    switch (t) {
      case Task::kOpenSliding:
      case Task::kCloseSliding: {
        hand_to_door_handle(s);
        k.push_back(s);
        const float to = t == Task::kOpenSliding ? uni(rng, 0.16f, S::kDoorTravel) : uni(rng, 0.0f, 0.04f);
        s[S::kGripperPos] += to - s[S::kDoor];
        s[S::kDoor] = to;
        k.push_back(s);
        break;
      }
      case Task::kOpenDrawer:
      case Task::kCloseDrawer: {
        hand_to_drawer_handle(s);
        k.push_back(s);
        const float to = t == Task::kOpenDrawer ? uni(rng, 0.20f, S::kDrawerTravel) : uni(rng, 0.0f, 0.04f);
        s[S::kGripperPos + 1] -= to - s[S::kDrawer];
        s[S::kDrawer] = to;
        k.push_back(s);
        break;
      }
      case Task::kGraspFlat:
      case Task::kGraspUpright: {
        fingers(s, 0.045f);
        hand_at_block(s, 0.06f);
        k.push_back(s);
        hand_at_block(s, 0.0f);
        fingers(s, 0.025f);
        k.push_back(s);
        const float up = uni(rng, 0.07f, 0.12f);
        s[S::kBlockPos + 2] += up;
        s[S::kGripperPos + 2] += up;
        k.push_back(s);
        break;
      }
      case Task::kGraspLift: {
        hand_at_block(s, 0.0f);
        fingers(s, 0.025f);
        k.push_back(s);
        block_to(s, uni(rng, 0.0f, 0.3f), uni(rng, -0.15f, 0.0f), 0.12f);
        hand_at_block(s, 0.0f);
        k.push_back(s);
        lay_flat(s);
        fingers(s, 0.045f);
        hand_at_block(s, 0.04f);
        k.push_back(s);
        break;
      }
      case Task::kKnock: {
        hand_to(s, s[S::kBlockPos] - 0.06f, s[S::kBlockPos + 1], 0.09f);
        k.push_back(s);
        s[S::kBlockEuler + 1] = 0.0f;
        s[S::kBlockPos] += 0.03f;
        s[S::kBlockPos + 2] = S::kBlockHalfShort;
        s[S::kGripperPos] += 0.06f;
        k.push_back(s);
        break;
      }
      case Task::kPullOutShelf: {
        hand_at_block(s, 0.0f);
        fingers(s, 0.025f);
        k.push_back(s);
        s[S::kBlockPos + 1] = uni(rng, 0.0f, 0.1f);
        hand_at_block(s, 0.0f);
        k.push_back(s);
        lay_flat(s);
        hand_at_block(s, 0.0f);
        k.push_back(s);
        break;
      }
      case Task::kPutInShelf: {
        fingers(s, 0.045f);
        hand_at_block(s, 0.0f);
        k.push_back(s);
        fingers(s, 0.025f);
        s[S::kBlockPos + 2] = 0.25f;
        hand_at_block(s, 0.0f);
        k.push_back(s);
        block_to(s, uni(rng, -0.38f, -0.18f), uni(rng, 0.24f, 0.28f), 0.25f);
        hand_at_block(s, 0.0f);
        k.push_back(s);
        s[S::kBlockPos + 2] = S::kShelfTopZ + S::kBlockHalfShort;  // flat on the shelf
        hand_at_block(s, 0.0f);
        fingers(s, 0.045f);
        k.push_back(s);
        break;
      }
      case Task::kPushRed:
      case Task::kPushGreen:
      case Task::kPushBlue: {
        const int i = t == Task::kPushRed ? 0 : t == Task::kPushGreen ? 1 : 2;
        const int idx = t == Task::kPushRed ? S::kRed : t == Task::kPushGreen ? S::kGreen : S::kBlue;
        hand_to(s, S::button_row_x(i), S::kButtonY, 0.08f);
        k.push_back(s);
        s[S::kGripperPos + 2] = S::kButtonTopZ;
        s[idx] = uni(rng, 0.011f, S::kButtonTravel);
        k.push_back(s);
        if (rng() & 1) {  // released again inside the window
          s[S::kGripperPos + 2] = 0.08f;
          s[idx] = 0.0f;
          k.push_back(s);
        }
        break;
      }
      case Task::kRotateLeft:
      case Task::kRotateRight: {
        hand_at_block(s, 0.02f);
        k.push_back(s);
        const float d = (t == Task::kRotateLeft ? 1.0f : -1.0f) * uni(rng, 0.75f, 1.3f);
        s[S::kBlockEuler + 2] += d;
        s[S::kGripperEuler + 2] += d;
        s[S::kBlockPos] += uni(rng, -0.01f, 0.01f);
        k.push_back(s);
        break;
      }
      case Task::kSweep: {
        hand_to(s, s[S::kBlockPos], s[S::kBlockPos + 1] + 0.06f, 0.03f);
        k.push_back(s);
        block_to(s, std::clamp(s[S::kBlockPos], 0.12f, 0.38f), -0.2f, S::kBlockHalfShort);
        hand_to(s, s[S::kBlockPos], s[S::kBlockPos + 1] + 0.06f, 0.03f);
        k.push_back(s);
        block_to(s, s[S::kBlockPos], -0.13f - s[S::kDrawer], S::kDrawerFloorZ + S::kBlockHalfShort);
        k.push_back(s);
        break;
      }
      case Task::kSweepLeft:
      case Task::kSweepRight: {
        const float dir = t == Task::kSweepLeft ? -1.0f : 1.0f;
        hand_to(s, s[S::kBlockPos] - dir * 0.06f, s[S::kBlockPos + 1], 0.03f);
        k.push_back(s);
        float dx = uni(rng, 0.12f, 0.2f);
        if (dir > 0) dx = std::min(dx, 0.5f - s[S::kBlockPos]);
        s[S::kBlockPos] += dir * dx;
        s[S::kGripperPos] += dir * dx;
        k.push_back(s);
        break;
      }
    }
    return k;
  }

  const std::optional<NonTask> l = non_task_from_name(label);
  if (!l) throw std::invalid_argument("synth_window: unknown label '" + std::string(label) + "'");
  using N = NonTask;
  const auto any = [&]() {
    St s;
    S::sample_any_start(rng, s.data());
    return s;
  };
  switch (*l) {
    case N::kReachLeft:
    case N::kReachRight:
    case N::kReachForward:
    case N::kReachBack:
    case N::kReachUp:
    case N::kReachDown: {
      const int ax = (*l == N::kReachLeft || *l == N::kReachRight)     ? 0
                     : (*l == N::kReachForward || *l == N::kReachBack) ? 1
                                                                       : 2;
      const float sign = (*l == N::kReachRight || *l == N::kReachForward || *l == N::kReachUp) ? 1.0f : -1.0f;
      St s = any();
      k.push_back(s);
      for (int i = 0; i < 3; ++i)
        s[S::kGripperPos + i] += i == ax ? sign * uni(rng, 0.06f, 0.14f) : uni(rng, -0.015f, 0.015f);
      k.push_back(s);
      return k;
    }
    case N::kOpenGripper:
    case N::kCloseGripper: {
      const bool open = *l == N::kOpenGripper;
      St s = any();
      fingers(s, open ? 0.01f : 0.045f);
      k.push_back(s);
      fingers(s, open ? 0.045f : 0.01f);
      s[S::kGripperPos] += uni(rng, -0.01f, 0.01f);
      k.push_back(s);
      return k;
    }
    case N::kReachBlock: {
      St s = start_sym(rng, rng() & 1, rng() & 1, S::BlockPlace::kFlat);
      k.push_back(s);
      hand_at_block(s, 0.04f);
      k.push_back(s);
      return k;
    }
    case N::kReachDoorHandle:
    case N::kReachDrawerHandle:
    case N::kReachRedButton:
    case N::kReachGreenButton:
    case N::kReachBlueButton: {
      St s = start_sym(rng, rng() & 1, rng() & 1, S::BlockPlace::kFlat);
      k.push_back(s);
      if (*l == N::kReachDoorHandle) hand_to_door_handle(s);
      if (*l == N::kReachDrawerHandle) hand_to_drawer_handle(s);
      if (*l == N::kReachRedButton) hand_to(s, S::kButtonX[0], S::kButtonY, 0.06f);
      if (*l == N::kReachGreenButton) hand_to(s, S::kButtonX[1], S::kButtonY, 0.06f);
      if (*l == N::kReachBlueButton) hand_to(s, S::kButtonX[2], S::kButtonY, 0.06f);
      for (int i = 0; i < 3; ++i) s[S::kGripperPos + i] += uni(rng, -0.01f, 0.01f);
      k.push_back(s);
      return k;
    }
    case N::kMoveBlock:
    case N::kRotateBlock: {
      St s = start_sym(rng, rng() & 1, rng() & 1, S::BlockPlace::kFlat);
      k.push_back(s);
      hand_at_block(s, 0.02f);
      k.push_back(s);
      if (*l == N::kMoveBlock) {
        const float a = uni(rng, -3.14159f, 3.14159f), r = uni(rng, 0.03f, 0.07f);
        s[S::kBlockPos] += r * std::cos(a);
        s[S::kBlockPos + 1] += r * std::sin(a);
      } else {
        s[S::kBlockEuler + 2] += ((rng() & 1) ? 1.0f : -1.0f) * uni(rng, 0.2f, 0.45f);
      }
      hand_at_block(s, 0.02f);
      k.push_back(s);
      return k;
    }
    case N::kHoldBlock:
    case N::kDropBlock: {
      St s = held_start(rng);
      k.push_back(s);
      if (*l == N::kHoldBlock) {
        const float dx = uni(rng, -0.04f, 0.04f), dz = uni(rng, -0.02f, 0.04f);
        s[S::kBlockPos] += dx;
        s[S::kGripperPos] += dx;
        s[S::kBlockPos + 2] += dz;
        s[S::kGripperPos + 2] += dz;
        k.push_back(s);
      } else {
        fingers(s, 0.045f);
        k.push_back(s);
        lay_flat(s);
        k.push_back(s);
      }
      return k;
    }
    case N::kOpenDrawerSlightly:
    case N::kCloseDrawerSlightly: {
      const bool open = *l == N::kOpenDrawerSlightly;
      St s = start_sym(rng, rng() & 1, !open, S::BlockPlace::kFlat);
      hand_to_drawer_handle(s);  // already at the handle
      k.push_back(s);
      const float d = (open ? 1.0f : -1.0f) * uni(rng, 0.05f, 0.1f);
      s[S::kDrawer] += d;
      s[S::kGripperPos + 1] -= d;
      k.push_back(s);
      return k;
    }
    case N::kOpenSlidingSlightly:
    case N::kCloseSlidingSlightly: {
      const bool open = *l == N::kOpenSlidingSlightly;
      St s = start_sym(rng, !open, rng() & 1, S::BlockPlace::kFlat);
      hand_to_door_handle(s);
      k.push_back(s);
      const float d = (open ? 1.0f : -1.0f) * uni(rng, 0.05f, 0.09f);
      s[S::kDoor] += d;
      s[S::kGripperPos] += d;
      k.push_back(s);
      return k;
    }
    case N::kDoNothing: {
      St s = any();
      k.push_back(s);
      for (int i = 0; i < 3; ++i) s[S::kGripperPos + i] += uni(rng, -0.01f, 0.01f);
      k.push_back(s);
      return k;
    }
  }
  // not reached: every NonTask is a case above.
  throw std::logic_error("synth_window: no keyframes for label '" + std::string(label) + "'");
}

}  // namespace

const std::vector<std::string>& synth_labels() {
  static const std::vector<std::string> v = [] {
    std::vector<std::string> r;
    for (int t = 0; t < S::kNumTasks; ++t) r.emplace_back(S::task_name(static_cast<Task>(t)));
    for (auto l : kNonTaskLabels) r.emplace_back(l);
    return r;
  }();
  return v;
}

void synth_window(std::string_view label, uint64_t seed, int T, std::vector<float>* states) {
  if (T < 4) throw std::invalid_argument("synth_window: T must be at least 4, got " + std::to_string(T));
  S::Rng rng(seed * 0x9e3779b97f4a7c15ull + std::hash<std::string_view>()(label));
  const std::vector<St> k = keys_for(label, rng);
  states->assign(static_cast<size_t>(T) * S::kStateDim, 0.0f);
  const int segs = static_cast<int>(k.size()) - 1;
  for (int i = 0; i < T; ++i) {
    const float u = static_cast<float>(i) / static_cast<float>(T - 1) * static_cast<float>(segs);
    const int a = std::min(static_cast<int>(u), segs - 1);
    const float f = u - static_cast<float>(a);
    float* s = states->data() + static_cast<size_t>(i) * S::kStateDim;
    for (int j = 0; j < S::kStateDim; ++j) s[j] = k[a][j] + f * (k[a + 1][j] - k[a][j]);
    // hand jitter of a millimetre between the keyframes (never at the first and last frame).
    if (i > 0 && i < T - 1)
      for (int j = 0; j < 3; ++j) s[S::kGripperPos + j] += uni(rng, -0.001f, 0.001f);
  }
}

QualityReport synth_quality(int per_label, uint64_t seed) {
  QualityReport r;
  std::set<std::string> texts, words;
  std::vector<float> w;
  S::Rng rng(seed);
  for (const auto& label : synth_labels()) {
    for (int i = 0; i < per_label; ++i) {
      const int T = 16 + static_cast<int>(rng() % 17);
      const uint64_t s = rng();
      synth_window(label, s, T, &w);
      const Annotation a = annotate(w.data(), T, s);
      ++r.windows;
      if (texts.insert(a.text).second)
        for (auto& x : split_words(canonicalize(a.text))) words.insert(x);
      const bool oracle = label_agrees(a, w.data(), T);
      const bool truth = a.label == label;
      r.oracle_agree += oracle;
      r.truth_agree += truth;
      if ((!oracle || !truth) && r.failures.size() < 20)
        r.failures.push_back("built " + label + ", annotated " + a.label + (oracle ? "" : " (oracle disagrees)") +
                             ": " + a.text);
    }
  }
  r.distinct_texts = static_cast<int>(texts.size());
  r.distinct_words = static_cast<int>(words.size());
  return r;
}

}  // namespace mcil::lang
