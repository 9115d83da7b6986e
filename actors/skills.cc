// scripted skills (skills.h): each task is a few phases of wide waypoints, planned from the
// state at the start of each phase (so a block that moved is seen where it is), followed by a
// command that moves smoothly toward each waypoint at a randomized speed.
#include "actors/skills.h"

#include <algorithm>
#include <cmath>
#include <random>
#include <stdexcept>
#include <vector>

#include "sim/geometry.h"
#include "sim/scene_facts.h"

namespace mcil::actors {

using namespace mcil::sim;

namespace {

constexpr float kOpen = 0.045f;  // finger opening for grasps (block short side 0.05 -> 2 cm margin)

// R = Rz(yaw) Ry(pitch) Rx(roll), row-major.
void euler_mat(const float* e, float* r) {
  float cr = std::cos(e[0]), sr = std::sin(e[0]), cp = std::cos(e[1]), sp = std::sin(e[1]);
  float cy = std::cos(e[2]), sy = std::sin(e[2]);
  r[0] = cy * cp;
  r[1] = cy * sp * sr - sy * cr;
  r[2] = cy * sp * cr + sy * sr;
  r[3] = sy * cp;
  r[4] = sy * sp * sr + cy * cr;
  r[5] = sy * sp * cr - cy * sr;
  r[6] = -sp;
  r[7] = cp * sr;
  r[8] = cp * cr;
}

// gripper yaw that closes the fingers across the block's most horizontal short axis.
float grasp_yaw(const float* s) {
  float r[9];
  euler_mat(s + kBlockEuler, r);
  int ax = std::abs(r[7]) < std::abs(r[8]) ? 1 : 2;  // column with the smaller z component
  return wrap_half(std::atan2(r[3 + ax], r[ax]));
}

// half extent of the block along world x (dir 0) or y (dir 1), from its rotation.
float extent(const float* s, int dir) {
  float r[9];
  euler_mat(s + kBlockEuler, r);
  float e = 0;
  for (int k = 0; k < 3; ++k) e += std::abs(r[dir * 3 + k]) * kBlockHalf[k];
  return e;
}

struct Waypoint {
  float pose[kActionDim];
  float speed;  // m per control step for the position; angles and fingers follow in proportion
  int hold;     // control steps to wait once there
};

class Scripted : public Skill {
 public:
  explicit Scripted(uint64_t seed) : rng_(seed) { q_.reserve(16); }
  void set_speed(float speed) { speed_scale_ = speed; }

  bool act(const float* s, float* a) final {
    if (!started_) {
      std::copy(s, s + kProprioDim, cmd_);
      // a block held from the previous behaviour stays gripped (the measured opening is the
      // block's width; commanding it would let go).
      if (block_place(s) == BlockPlace::kHeld) cmd_[kFingers] = cmd_[kFingers + 1] = 0.0f;
      started_ = true;
    }
    while (qi_ >= q_.size()) {
      q_.clear();
      qi_ = 0;
      if (done_ || !plan(s, phase_++)) {
        done_ = true;
        std::copy(cmd_, cmd_ + kActionDim, a);
        return false;
      }
    }
    Waypoint& w = q_[qi_];
    if (advance(w)) {
      if (w.hold-- <= 0) ++qi_;
    }
    std::copy(cmd_, cmd_ + kActionDim, a);
    return true;
  }

 protected:
  // pushes the waypoints of `phase` (0, 1, ...) planned from state s; false when finished.
  virtual bool plan(const float* s, int phase) = 0;

  float uni(float lo, float hi) { return std::uniform_real_distribution<float>(lo, hi)(rng_); }
  int hold() { return std::uniform_int_distribution<int>(0, 4)(rng_); }
  float fast() { return uni(0.010f, 0.018f) * speed_scale_; }
  float slow() { return uni(0.005f, 0.009f) * speed_scale_; }

  // a waypoint from the last queued (or commanded) pose, with some fields changed.
  Waypoint& go(float x, float y, float z, float speed, int h = 0) {
    Waypoint w;
    const float* last = q_.empty() ? cmd_ : q_.back().pose;
    std::copy(last, last + kActionDim, w.pose);
    w.pose[0] = x;
    w.pose[1] = y;
    w.pose[2] = z;
    w.speed = speed;
    w.hold = h;
    q_.push_back(w);
    return q_.back();
  }
  const float* last() const { return q_.empty() ? cmd_ : q_.back().pose; }

  // moves over to (x, y) at a safe height and then down to z: up first, across at no less than
  // 15 cm (an upright block is 10 cm tall), and 25 cm when the way crosses the cabinet/shelf.
  void transit(float x, float y, float z, float speed) {
    const float* l = last();
    float lx = l[0], ly = l[1], h = std::max({l[2], z, 0.15f});
    bool over_cabinet = false;
    for (int i = 0; i <= 20; ++i) {
      float px = lx + (x - lx) * i / 20.0f, py = ly + (y - ly) * i / 20.0f;
      over_cabinet = over_cabinet || (px > -0.56f && px < 0.0f && py > 0.12f && py < 0.4f);
    }
    if (over_cabinet) h = std::max(h, 0.25f);
    if (std::abs(x - lx) + std::abs(y - ly) > 0.02f) {
      go(lx, ly, h, speed);
      go(x, y, h, speed);
    }
    go(x, y, z, speed);
  }
  void fingers(float f, int h = 3) {
    const float* l = last();
    go(l[0], l[1], l[2], 0.01f, h).pose[kFingers] = f;
    q_.back().pose[kFingers + 1] = f;
  }
  void yaw(float y) {
    const float* l = last();
    go(l[0], l[1], l[2], 0.01f).pose[kGripperEuler + 2] = y;
  }
  void pause(int steps) {
    const float* l = last();
    go(l[0], l[1], l[2], 0.01f, steps);
  }

  std::mt19937_64 rng_;
  float speed_scale_ = 1.0f;

 private:
  // moves the command one step toward w; true once there.
  bool advance(const Waypoint& w) {
    float d[3], n = 0;
    for (int i = 0; i < 3; ++i) {
      d[i] = w.pose[i] - cmd_[i];
      n += d[i] * d[i];
    }
    n = std::sqrt(n);
    float f = n > w.speed ? w.speed / n : 1.0f;
    for (int i = 0; i < 3; ++i) cmd_[i] += d[i] * f;
    bool there = n <= w.speed;
    // angles at up to 0.09 rad per step, fingers at up to 0.005 m per step (times the speed).
    for (int i = 3; i < kActionDim; ++i) {
      float lim = (i < kFingers ? 0.09f : 0.005f) * speed_scale_;
      float e = w.pose[i] - cmd_[i];
      if (std::abs(e) > lim) {
        cmd_[i] += e > 0 ? lim : -lim;
        there = false;
      } else {
        cmd_[i] = w.pose[i];
      }
    }
    return there;
  }

  std::vector<Waypoint> q_;
  size_t qi_ = 0;
  float cmd_[kActionDim] = {};
  bool started_ = false, done_ = false;
  int phase_ = 0;
};

// --- door: push its handle sideways with closed fingers ---
class SlideDoor : public Scripted {
 public:
  SlideDoor(uint64_t seed, float target) : Scripted(seed), target_(target) {}
  bool plan(const float* s, int phase) override {
    if (phase > 0) return false;
    const float hx = kDoorHandleX0 + s[kDoor];  // handle x
    const float th = kDoorHandleX0 + target_;   // handle x wanted
    const float side = th > hx ? -1.0f : 1.0f;  // start on the side away from the motion
    // handle half width + closed fingers half width + 2 mm
    const float contact = kDoorHandleHalfX + kFingersClosedHalfX + 0.002f;
    float y = uni(0.124f, 0.134f), z = uni(0.065f, 0.09f), hover = uni(0.19f, 0.24f);
    float x0 = hx + side * uni(0.045f, 0.06f);
    go(last()[0], last()[1], std::max(last()[2], hover), fast()).pose[kGripperEuler + 2] = 0.0f;
    q_back_fingers(0.0f);
    transit(x0, y, hover, fast());
    pause(hold());
    go(x0, y, z, slow());
    go(th + side * contact, y, z, slow(), hold());
    go(th + side * (contact + 0.02f), y, z, slow());  // back off so the handle is free
    go(th + side * (contact + 0.02f), y, hover, fast(), hold());
    return true;
  }
  void q_back_fingers(float f) {
    Waypoint& w = go(last()[0], last()[1], last()[2], 0.02f);
    w.pose[kFingers] = w.pose[kFingers + 1] = f;
  }

 private:
  float target_;
};

// --- drawer: hook the bar to pull it open, push the bar to close it ---
class SlideDrawer : public Scripted {
 public:
  SlideDrawer(uint64_t seed, float target) : Scripted(seed), target_(target) {}
  bool plan(const float* s, int phase) override {
    if (phase > 0) return false;
    const float r = s[kDrawer];
    const float x = kDrawerHandleX + uni(-0.025f, 0.025f), z = uni(-0.075f, -0.065f), hover = uni(0.05f, 0.09f);
    Waypoint& w0 = go(last()[0], last()[1], std::max(last()[2], 0.1f), fast());
    w0.pose[kGripperEuler + 2] = 0.0f;
    w0.pose[kFingers] = w0.pose[kFingers + 1] = 0.0f;
    if (target_ < r) {  // close: push the bar's front face from the front
      float y0 = kDrawerBarFrontY0 - r - kFingerHalfDepth - uni(0.015f, 0.03f);
      float y1 = kDrawerPushY0 - target_ + 0.008f;
      transit(x, y0, hover, fast());
      pause(hold());
      go(x, y0, z, slow());
      go(x, y1, z, slow(), hold());
      go(x, y1 - 0.03f, z, slow());
      go(x, y1 - 0.03f, hover, fast(), hold());
    } else {  // open: fingers down between the bar and the drawer front, then pull the bar's back face
      float y0 = kDrawerHookEntryY0 - r;
      float y1 = kDrawerHookY0 - target_;
      transit(x, y0, hover, fast());
      pause(hold());
      go(x, y0, z, slow() * 0.8f);
      go(x, y1, z, slow(), hold());
      go(x, y1 + 0.01f, z, slow());
      go(x, y1 + 0.01f, hover, fast(), hold());
    }
    return true;
  }

 private:
  float target_;
};

// --- buttons: press from above with closed fingers ---
class PushButton : public Scripted {
 public:
  PushButton(uint64_t seed, float bx) : Scripted(seed), bx_(bx) {}
  bool plan(const float* s, int phase) override {
    if (phase > 0) return false;
    float x = bx_ + uni(-0.01f, 0.01f), y = kButtonY + uni(-0.01f, 0.01f), hover = uni(0.09f, 0.14f);
    Waypoint& w0 = go(last()[0], last()[1], std::max(last()[2], hover), fast());
    w0.pose[kGripperEuler + 2] = uni(-0.3f, 0.3f);
    w0.pose[kFingers] = w0.pose[kFingers + 1] = 0.0f;
    transit(x, y, hover, fast());
    pause(hold());
    // the grasp point down to the button's top: the fingertips, 2.5 cm below it, press it in.
    go(x, y, uni(kButtonTopZ, 0.036f), slow(), 2 + hold());
    go(x, y, hover, fast(), hold());
    return true;
  }

 private:
  float bx_;
};

// --- everything that grasps the block: grasp, lift, carry, place, rotate ---
class BlockSkill : public Scripted {
 public:
  enum Kind { kGrasp, kCarryToShelf, kCarryToDesk, kRotate, kStandUp, kPlace };
  BlockSkill(uint64_t seed, Kind kind, float param = 0) : Scripted(seed), kind_(kind), param_(param) {}

  bool plan(const float* s, int phase) override {
    bool held = block_place(s) == BlockPlace::kHeld;
    if (phase == 0 && !held) {
      grasp(s);
      return true;
    }
    if (phase > 1 || (phase == 1 && skipped_)) return false;
    if (phase == 0) skipped_ = true;
    const float bz = s[kBlockPos + 2];
    switch (kind_) {
      case kGrasp: {
        float lift = uni(0.13f, 0.18f);
        go(last()[0] + uni(-0.02f, 0.02f), last()[1] + uni(-0.02f, 0.02f), bz + lift, slow(), 4 + hold());
        break;
      }
      case kCarryToShelf: {  // over the cabinet top (the shelf), set down, let go
        float tx = uni(-0.37f, -0.19f), ty = uni(0.245f, 0.265f), travel = uni(0.26f, 0.30f);
        go(last()[0], last()[1], std::max(travel, last()[2]), fast());
        transit(tx, ty, travel, fast());
        pause(hold());
        go(tx, ty, kShelfTopZ + kBlockHalfShort + uni(0.004f, 0.01f) + grip_dz_, slow(), 1);
        release(0.28f);
        break;
      }
      case kCarryToDesk:
      case kPlace: {  // onto the open desk
        float tx = uni(-0.10f, 0.28f), ty = uni(-0.13f, 0.03f),
              travel = kind_ == kPlace ? uni(0.08f, 0.15f) : uni(0.12f, 0.26f);
        go(last()[0], last()[1], std::max(travel, last()[2]), fast());
        transit(tx, ty, travel, fast());
        go(tx, ty, 0.08f, fast(), hold());
        go(tx, ty, kBlockHalfShort + uni(0.004f, 0.01f) + grip_dz_, slow(), 1);
        release(0.12f);
        break;
      }
      case kRotate: {  // lift 2 cm, turn, set down
        float z = last()[2];
        go(last()[0], last()[1], z + 0.02f, slow());
        yaw(last()[kGripperEuler + 2] + param_ * uni(0.85f, 1.15f));
        pause(hold());
        go(last()[0], last()[1], z + 0.004f, slow(), 1);
        release(0.12f);
        break;
      }
      case kStandUp: {  // lift, roll the block's long axis vertical, set it on its end
        float z = uni(0.16f, 0.2f);
        go(last()[0], last()[1], z, slow());
        Waypoint& w = go(last()[0], last()[1], z, 0.01f, hold());
        w.pose[kGripperEuler] = 1.5708f;
        go(last()[0], last()[1], 0.052f, slow(), 2);
        fingers(kOpen, 3);
        // retreat against the finger direction (the gripper's z axis, now horizontal) and up.
        float yw = last()[kGripperEuler + 2];
        float ux = std::sin(yw), uy = -std::cos(yw);  // gripper z after roll +90 about its x
        go(last()[0] + 0.08f * ux, last()[1] + 0.08f * uy, 0.06f, slow());
        go(last()[0], last()[1], 0.2f, fast());
        Waypoint& w2 = go(last()[0], last()[1], 0.2f, 0.01f);
        w2.pose[kGripperEuler] = 0.0f;
        break;
      }
    }
    return true;
  }

 private:
  void grasp(const float* s) {
    const float* b = s + kBlockPos;
    bool upright = block_place(s) == BlockPlace::kUpright;
    bool drawer = block_place(s) == BlockPlace::kDrawer;
    bool shelf = block_place(s) == BlockPlace::kShelf;
    float yw = grasp_yaw(s);
    float open = drawer ? 0.035f : kOpen;
    // grasp a little above the centre of an upright block so the palm clears its top.
    grip_dz_ = upright ? uni(0.012f, 0.02f) : uni(0.0f, 0.004f);
    float hover = b[2] + (upright ? 0.12f : 0.09f) + uni(0.0f, 0.04f);
    float safe = shelf || last()[2] < b[2] + 0.05f ? std::max(hover, 0.24f) : hover;
    if (drawer) safe = std::max(0.05f, b[2] + 0.15f);
    Waypoint& w0 = go(last()[0], last()[1], std::max(last()[2], safe), fast());
    w0.pose[kGripperEuler] = 0.0f;
    w0.pose[kGripperEuler + 1] = 0.0f;
    w0.pose[kGripperEuler + 2] = yw;
    w0.pose[kFingers] = w0.pose[kFingers + 1] = open;
    float ox = uni(-0.004f, 0.004f), oy = uni(-0.004f, 0.004f);
    transit(b[0] + ox, b[1] + oy, hover, fast());
    pause(hold());
    go(b[0] + ox, b[1] + oy, b[2] + grip_dz_, slow(), 1);
    fingers(0.0f, 6);
  }
  void release(float up) {
    fingers(kOpen, 2);
    go(last()[0], last()[1], up, slow(), hold());
  }

  Kind kind_;
  float param_;
  float grip_dz_ = 0;
  bool skipped_ = false;
};

// --- pushes along the desk with the fingers spread as a fork over the block's face ---
class Push : public Scripted {
 public:
  // dir: 0 = -x (left), 1 = +x (right), 2 = sweep into the drawer (-y).
  Push(uint64_t seed, int dir) : Scripted(seed), dir_(dir) {}

  bool plan(const float* s, int phase) override {
    const float bx = s[kBlockPos], by = s[kBlockPos + 1];
    if (dir_ == 2) {
      // line the block up with the drawer first if it is not in front of it.
      if (phase == 0 && (bx < 0.17f || bx > 0.33f)) {
        push_x(s, uni(0.21f, 0.29f) - bx);
        return true;
      }
      if (phase > 1 || swept_) return false;
      swept_ = true;
      float ey = extent(s, 1), ex = extent(s, 0);
      float open = std::clamp(ex - 0.02f, 0.0f, 0.035f);
      float x = bx + uni(-0.008f, 0.008f), y0 = by + ey + kFingerHalfDepth + uni(0.025f, 0.04f),
            z = uni(0.028f, 0.034f);
      approach(x, y0, z, 0.0f, open);
      // past the desk edge (y -0.25) far enough that the block drops well out from under the desk.
      go(x, -0.35f + ey + uni(0.0f, 0.015f), z, slow() * 1.2f, hold());
      go(last()[0], last()[1], 0.10f, fast());
      return true;
    }
    // push, look where the block went, push again (at most twice more) until it has gone far enough.
    if (phase == 0) {
      x0_ = bx;
      float d = uni(0.13f, 0.18f);
      if (dir_ == 0)
        d = -std::min(d, bx - (-kDeskUsableX + extent(s, 0)));
      else
        d = std::min(d, kDeskUsableX - extent(s, 0) - bx);
      goal_ = bx + d;
      push_x(s, d);
      return true;
    }
    if (phase > 2 || std::abs(goal_ - bx) < 0.02f || block_place(s) != BlockPlace::kFlat) return false;
    push_x(s, goal_ - bx + (goal_ > bx ? 0.01f : -0.01f));
    return true;
  }

 private:
  void push_x(const float* s, float dx) {
    const float bx = s[kBlockPos], by = s[kBlockPos + 1];
    float ex = extent(s, 0), ey = extent(s, 1);
    float side = dx < 0 ? 1.0f : -1.0f;  // start on the far side from the motion
    float open = std::clamp(ey - 0.02f, 0.0f, 0.035f);
    float y = by + uni(-0.008f, 0.008f), z = uni(0.028f, 0.034f);
    float x0 = bx + side * (ex + kFingerHalfDepth + uni(0.025f, 0.04f));
    approach(x0, y, z, kPi / 2, open);
    go(bx + dx + side * (ex + kFingerHalfDepth), y, z, slow() * 1.2f, hold());
    go(last()[0] + side * 0.02f, y, z, slow());
    go(last()[0], last()[1], 0.10f, fast());
  }
  void approach(float x, float y, float z, float yw, float open) {
    float hover = uni(0.09f, 0.13f);
    Waypoint& w0 = go(last()[0], last()[1], std::max(last()[2], hover), fast());
    w0.pose[kGripperEuler] = w0.pose[kGripperEuler + 1] = 0.0f;
    w0.pose[kGripperEuler + 2] = yw;
    w0.pose[kFingers] = w0.pose[kFingers + 1] = open;
    transit(x, y, hover, fast());
    pause(hold());
    go(x, y, z, slow());
  }
  int dir_;
  bool swept_ = false;
  float x0_ = 0, goal_ = 0;
};

// --- knock: push an upright block over near its top ---
class Knock : public Scripted {
 public:
  explicit Knock(uint64_t seed) : Scripted(seed) {}
  bool plan(const float* s, int phase) override {
    if (phase > 0) return false;
    const float bx = s[kBlockPos], by = s[kBlockPos + 1];
    // push away from the desk's front edge and the cabinet: mostly sideways or backwards.
    float th = uni(-0.6f, 0.6f) + (rng_() & 1 ? 0.0f : kPi);  // +x or -x
    if (by < -0.08f) th = kPi / 2 + uni(-0.7f, 0.7f);         // near the front: push back
    // push at the top quarter of the block (pads reach 2.5 cm below the grasp point) so it tips, not slides.
    float ux = std::cos(th), uy = std::sin(th), z = uni(0.1f, 0.11f), hover = uni(0.16f, 0.2f);
    float x0 = bx - ux * uni(0.07f, 0.09f), y0 = by - uy * uni(0.07f, 0.09f);
    Waypoint& w0 = go(last()[0], last()[1], std::max(last()[2], hover), fast());
    w0.pose[kGripperEuler + 2] = wrap_half(th + kPi / 2);
    w0.pose[kFingers] = w0.pose[kFingers + 1] = 0.0f;
    transit(x0, y0, hover, fast());
    pause(hold());
    go(x0, y0, z, slow());
    go(bx + ux * 0.07f, by + uy * 0.07f, z, slow() * 1.5f, hold());
    go(last()[0], last()[1], hover, fast());
    return true;
  }
};

// --- untargeted motions for play ---
class Motion : public Scripted {
 public:
  Motion(uint64_t seed, int kind) : Scripted(seed), kind_(kind) {}
  bool plan(const float* s, int phase) override {
    if (phase > 0) return false;
    switch (kind_) {
      case 0: {  // reach somewhere in free space above the desk
        int n = 1 + (rng_() % 3);
        for (int i = 0; i < n; ++i) {
          Waypoint& w = go(uni(-0.3f, 0.45f), uni(-0.2f, 0.1f), uni(0.1f, 0.3f), fast(), hold());
          w.pose[kGripperEuler + 2] = uni(-1.2f, 1.2f);
        }
        break;
      }
      case 1: {  // hover over the block (or where it is), jitter, wait
        float x = std::clamp(s[kBlockPos], -0.45f, 0.5f), y = std::clamp(s[kBlockPos + 1], -0.5f, 0.3f);
        float z = std::max(s[kBlockPos + 2] + uni(0.1f, 0.18f), 0.1f);
        go(x, y, std::max(z, last()[2]), fast());
        go(x + uni(-0.03f, 0.03f), y + uni(-0.03f, 0.03f), z, slow(), 5 + hold() * 3);
        break;
      }
      case 4: {  // fiddle with the gripper in place
        for (int i = 0; i < 2; ++i) {
          fingers(uni(0.0f, 0.05f), hold());
          yaw(last()[kGripperEuler + 2] + uni(-0.5f, 0.5f));
        }
        break;
      }
      default:
        pause(10 + static_cast<int>(rng_() % 30));
        break;  // 5: pause
    }
    return true;
  }

 private:
  int kind_;
};

std::unique_ptr<Scripted> scripted_skill(Task t, uint64_t seed) {
  switch (t) {
    case Task::kOpenSliding:
      return std::make_unique<SlideDoor>(seed, kDoorTravel);
    case Task::kCloseSliding:
      return std::make_unique<SlideDoor>(seed, 0.0f);
    case Task::kOpenDrawer:
      return std::make_unique<SlideDrawer>(seed, 0.245f);
    case Task::kCloseDrawer:
      return std::make_unique<SlideDrawer>(seed, 0.0f);
    case Task::kGraspFlat:
    case Task::kGraspUpright:
      return std::make_unique<BlockSkill>(seed, BlockSkill::kGrasp);
    case Task::kGraspLift:
    case Task::kPullOutShelf:
      return std::make_unique<BlockSkill>(seed, BlockSkill::kCarryToDesk);
    case Task::kPutInShelf:
      return std::make_unique<BlockSkill>(seed, BlockSkill::kCarryToShelf);
    case Task::kKnock:
      return std::make_unique<Knock>(seed);
    case Task::kPushRed:
      return std::make_unique<PushButton>(seed, kButtonX[0]);
    case Task::kPushGreen:
      return std::make_unique<PushButton>(seed, kButtonX[1]);
    case Task::kPushBlue:
      return std::make_unique<PushButton>(seed, kButtonX[2]);
    case Task::kRotateLeft:
      return std::make_unique<BlockSkill>(seed, BlockSkill::kRotate, 1.0f);
    case Task::kRotateRight:
      return std::make_unique<BlockSkill>(seed, BlockSkill::kRotate, -1.0f);
    case Task::kSweep:
      return std::make_unique<Push>(seed, 2);
    case Task::kSweepLeft:
      return std::make_unique<Push>(seed, 0);
    case Task::kSweepRight:
      return std::make_unique<Push>(seed, 1);
  }
  throw std::invalid_argument("actors: no skill for task id " + std::to_string(static_cast<int>(t)));
}

std::unique_ptr<Scripted> scripted_motion(int kind, uint64_t seed, const float* s) {
  std::mt19937_64 rng(seed ^ 0x9e3779b97f4a7c15ull);
  std::uniform_real_distribution<float> u(0.0f, 1.0f);
  switch (kind) {
    case 2:
      return std::make_unique<SlideDoor>(seed, s[kDoor] > 0.1f ? 0.02f + 0.1f * u(rng) : 0.08f + 0.1f * u(rng));
    case 3:
      return std::make_unique<SlideDrawer>(seed, s[kDrawer] > 0.12f ? 0.03f + 0.12f * u(rng) : 0.08f + 0.12f * u(rng));
    case 6:
      return std::make_unique<BlockSkill>(seed, BlockSkill::kPlace);
    case 7:
      return std::make_unique<BlockSkill>(seed, BlockSkill::kStandUp);
    case 0:
    case 1:
    case 4:
    case 5:
      return std::make_unique<Motion>(seed, kind);
  }
  throw std::invalid_argument("actors: no motion kind " + std::to_string(kind));
}

void check_speed(float speed) {
  // measured range (`mcil skills --set collect.play_speed=S`): every skill ends well inside
  // run_demo's and the play agent's step caps, and all 18 succeed.
  if (!(speed >= kMinSpeed && speed <= kMaxSpeed))
    throw std::invalid_argument("actors: skill speed must be in [" + std::to_string(kMinSpeed) + ", " +
                                std::to_string(kMaxSpeed) + "], got " + std::to_string(speed));
}
}  // namespace

std::unique_ptr<Skill> make_skill(Task t, uint64_t seed, float speed) {
  check_speed(speed);
  auto skill = scripted_skill(t, seed);
  skill->set_speed(speed);
  return skill;
}

const char* motion_name(int kind) {
  static const char* const names[kNumMotions] = {"reach",  "hover", "door_partial", "drawer_partial",
                                                 "fiddle", "pause", "place",        "stand_up"};
  return kind >= 0 && kind < kNumMotions ? names[kind] : "unknown";
}

std::unique_ptr<Skill> make_motion(int kind, uint64_t seed, const float* s, float speed) {
  check_speed(speed);
  auto motion = scripted_motion(kind, seed, s);
  motion->set_speed(speed);
  return motion;
}

}  // namespace mcil::actors
