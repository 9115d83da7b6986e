// the playroom environment: one shared immutable MuJoCo model (Scene), one mjData per Env.
// control at cfg.control_hz with cfg.substeps physics steps inside; actions are 8 absolute
// targets (gripper position 3, euler 3, two finger openings), clipped to action_bounds().
#pragma once
#include <mujoco/mujoco.h>

#include <array>
#include <cstdint>
#include <memory>
#include <string>

#include "proto/config.pb.h"
#include "sim/action_space.h"

namespace mcil::sim {

inline constexpr int kStateDim = 19, kProprioDim = 8, kActionDim = 8;

// state layout (19 floats):
//   [0,3)  gripper position (m, world frame: x right, y away from the robot, z up; desk top z=0)
//   [3,6)  gripper euler (roll about x, pitch about y, yaw about z; rad; joint angles)
//   [6,8)  finger openings (m from the centre line, 0 = closed, 0.05 = open; per finger)
//   [8,11) block position (m, centre of the block)
//   [11,14) block euler (roll, pitch, yaw; rad; R = Rz(yaw) Ry(pitch) Rx(roll))
//   14 door open amount (m of slide, 0 closed .. 0.20 open)
//   15 drawer open amount (m of slide, 0 closed .. 0.25 open)
//   16 red, 17 blue, 18 green button pushed amount (m of travel, 0 .. 0.015)
enum StateIndex : int {
  kGripperPos = 0,
  kGripperEuler = 3,
  kFingers = 6,
  kBlockPos = 8,
  kBlockEuler = 11,
  kDoor = 14,
  kDrawer = 15,
  kRed = 16,
  kBlue = 17,
  kGreen = 18,
};

// the immutable model, shared by every Env of a process (threads read it, nobody writes it).
class Scene {
 public:
  // the playroom compiled from the MJCF embedded in the library (sim/playroom_xml.cc).
  static std::shared_ptr<const Scene> load_default();
  // the same scene with the physics timestep 1/(control_hz*substeps) from `cfg`.
  static std::shared_ptr<const Scene> load(const proto::SimConfig& cfg);
  // any MJCF text (tests); throws std::runtime_error with MuJoCo's message on failure.
  static std::shared_ptr<const Scene> from_xml(const std::string& xml);
  ~Scene();
  Scene(const Scene&) = delete;
  Scene& operator=(const Scene&) = delete;
  const mjModel* model() const { return m_; }

 private:
  explicit Scene(mjModel* m) : m_(m) {}
  mjModel* m_;
};

// the MJCF text of the playroom (with <compiler autolimits="true"/>).
const std::string& playroom_xml();

struct ActionBounds {
  float lo[kActionDim], hi[kActionDim];
};
// the workspace/action range used for clipping and 256-bin quantization.
const ActionBounds& action_bounds();

// the neutral gripper pose (8 floats: position, euler, fingers) used by reset().
const std::array<float, kProprioDim>& neutral_pose();

// a button counts as pressed (and toggles its light) past this travel; released below the second.
inline constexpr float kButtonLightOn = 0.010f, kButtonLightOff = 0.004f;

class Env {
 public:
  // throws std::runtime_error when cfg's control_hz*substeps disagrees with the scene timestep.
  Env(std::shared_ptr<const Scene> scene, const proto::SimConfig& cfg);
  ~Env();
  Env(const Env&) = delete;
  Env& operator=(const Env&) = delete;

  void reset(uint64_t seed);            // neutral gripper pose, scene sampled (any state, tasks.h)
  void reset_to(const float* state19);  // the given scene state (block, door, drawer, buttons), gripper at neutral
  void pose(const float* state19);      // set the whole scene (incl. gripper) to a state, for rendering
  void step(const float* action8);      // one control step; action clipped to action_bounds()
  void state(float* out19) const;       // the 19-float observation
  void proprio(float* out8) const;      // state[0,8)

  // lights toggle on each push of their button (rising edge); bit 0 red, 1 blue, 2 green.
  uint32_t lights() const { return lights_; }
  void set_lights(uint32_t bits) { lights_ = bits & 7u; }

  // image_size*image_size*3 RGB (row 0 at the top) of the fixed camera, rendered through
  // OSMesa; valid until the next call. needs cfg.pixels or enable_pixels().
  const uint8_t* pixels();
  void enable_pixels();
  int image_size() const { return image_size_; }
  int64_t steps() const { return steps_; }  // control steps since the last reset

  const mjModel* model() const { return m_; }
  const mjData* data() const { return d_; }

 private:
  void set_scene(const float* state19, bool gripper_from_state);
  void update_lights();

  std::shared_ptr<const Scene> scene_;
  const mjModel* m_;
  mjData* d_;
  int substeps_;
  int image_size_;
  bool shadows_;
  uint32_t lights_ = 0;
  bool pressed_[3] = {false, false, false};
  int64_t steps_ = 0;
  int gq_[kProprioDim], bq_[3], block_q_, block_v_, door_q_, drawer_q_;  // qpos/dof addresses
  struct Render;
  std::unique_ptr<Render> render_;
};

}  // namespace mcil::sim
