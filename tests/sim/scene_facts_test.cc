// the scene's facts (sim/scene_facts.h) against the compiled playroom, read by name: each number
// the oracles, skills, annotator and synthetic windows use must be what the MJCF says, so moving a
// part of the scene without updating the facts fails here (checked below by moving a few).
#include "sim/scene_facts.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <string>
#include <vector>

#include "sim/env.h"

namespace mcil::sim {
namespace {

// a float literal against the model's double: as close as a float literal can be.
constexpr double kTol = 1e-6;

// reads the model by name at its reference pose (qpos0: door and drawer closed, buttons up, the
// gripper's joints at 0) and collects every fact that disagrees with it.
class FactCheck {
 public:
  explicit FactCheck(const mjModel* m) : m_(m), d_(mj_makeData(m)) { mj_kinematics(m_, d_); }
  ~FactCheck() { mj_deleteData(d_); }
  FactCheck(const FactCheck&) = delete;
  FactCheck& operator=(const FactCheck&) = delete;

  // world centre of a geom or a body, component k (0 x, 1 y, 2 z).
  double geom_at(const char* g, int k) {
    const int i = id(mjOBJ_GEOM, g);
    return i < 0 ? NAN : d_->geom_xpos[3 * i + k];
  }
  double body_at(const char* b, int k) {
    const int i = id(mjOBJ_BODY, b);
    return i < 0 ? NAN : d_->xpos[3 * i + k];
  }
  // a box's half extent along world axis k (the geom must be axis-aligned), or a cylinder's
  // radius (k 0) and half height (k 1).
  double geom_size(const char* g, int k) {
    const int i = id(mjOBJ_GEOM, g);
    if (i < 0) return NAN;
    for (int r = 0; r < 3; ++r)
      for (int c = 0; c < 3; ++c)
        if (std::abs(d_->geom_xmat[9 * i + 3 * r + c] - (r == c ? 1.0 : 0.0)) > kTol)
          bad_.push_back(std::string("geom ") + g + " is not axis-aligned");
    return m_->geom_size[3 * i + k];
  }
  double joint_range(const char* j, int k) {
    const int i = id(mjOBJ_JOINT, j);
    return i < 0 ? NAN : m_->jnt_range[2 * i + k];
  }
  double joint_axis(const char* j, int k) {
    const int i = id(mjOBJ_JOINT, j);
    return i < 0 ? NAN : m_->jnt_axis[3 * i + k];
  }

  // the fact `what` (its value `fact`) is `model`, what the scene says.
  void same(const std::string& what, double fact, double model) {
    if (std::abs(fact - model) <= kTol) return;  // false for NaN too
    char buf[160];
    std::snprintf(buf, sizeof(buf), " is %.9g but the scene says %.9g", fact, model);
    bad_.push_back(what + buf);
  }

  const std::vector<std::string>& bad() const { return bad_; }

 private:
  int id(mjtObj type, const char* name) {
    const int i = mj_name2id(m_, type, name);
    if (i < 0) bad_.push_back(std::string("the scene has no ") + name);
    return i;
  }

  const mjModel* m_;
  mjData* d_;
  std::vector<std::string> bad_;
};

// every fact of scene_facts.h against the model; empty when they agree.
std::vector<std::string> scene_fact_mismatches(const mjModel* m) {
  FactCheck c(m);
  // the block.
  for (int k = 0; k < 3; ++k) c.same("kBlockHalf[" + std::to_string(k) + "]", kBlockHalf[k], c.geom_size("block", k));
  c.same("kBlockHalfLong", kBlockHalfLong, c.geom_size("block", 0));
  c.same("kBlockHalfShort", kBlockHalfShort, c.geom_size("block", 1));
  c.same("kBlockHalfShort (the block's other short side)", kBlockHalfShort, c.geom_size("block", 2));

  // the desk: its top at z = 0 (the resting heights above assume it).
  c.same("the desk top's z", 0.0, c.geom_at("desk_top", 2) + c.geom_size("desk_top", 2));
  c.same("kDeskYLo", kDeskYLo, c.geom_at("desk_top", 1) - c.geom_size("desk_top", 1));
  c.same("kDeskYHi", kDeskYHi, c.geom_at("desk_top", 1) + c.geom_size("desk_top", 1));
  c.same("kDeskUsableX", kDeskUsableX, c.geom_at("desk_top", 0) + c.geom_size("desk_top", 0) - 0.02);
  c.same("kDeskUsableX (left side)", -kDeskUsableX, c.geom_at("desk_top", 0) - c.geom_size("desk_top", 0) + 0.02);

  // the cabinet and its shelf.
  c.same("kCabXLo", kCabXLo, c.geom_at("shelf", 0) - c.geom_size("shelf", 0));
  c.same("kCabXHi", kCabXHi, c.geom_at("shelf", 0) + c.geom_size("shelf", 0));
  c.same("kCabYLo", kCabYLo, c.geom_at("shelf", 1) - c.geom_size("shelf", 1));
  c.same("kCabYHi", kCabYHi, c.geom_at("shelf", 1) + c.geom_size("shelf", 1));
  c.same("kShelfTopZ", kShelfTopZ, c.geom_at("shelf", 2) + c.geom_size("shelf", 2));

  // the sliding door: opens along +x from 0.
  c.same("the door's closed end", 0.0, c.joint_range("door", 0));
  c.same("kDoorTravel", kDoorTravel, c.joint_range("door", 1));
  for (int k = 0; k < 3; ++k) c.same("the door's axis", k == 0 ? 1.0 : 0.0, c.joint_axis("door", k));
  c.same("kDoorHandleX0", kDoorHandleX0, c.geom_at("door_handle", 0));
  c.same("kDoorHandleY", kDoorHandleY, c.geom_at("door_handle", 1));
  c.same("kDoorHandleZ", kDoorHandleZ, c.geom_at("door_handle", 2));
  c.same("kDoorHandleHalfX", kDoorHandleHalfX, c.geom_size("door_handle", 0));

  // the drawer: opens along -y from 0.
  c.same("the drawer's closed end", 0.0, c.joint_range("drawer", 0));
  c.same("kDrawerTravel", kDrawerTravel, c.joint_range("drawer", 1));
  for (int k = 0; k < 3; ++k) c.same("the drawer's axis", k == 1 ? -1.0 : 0.0, c.joint_axis("drawer", k));
  c.same("kDrawerXLo", kDrawerXLo, c.geom_at("drawer_floor", 0) - c.geom_size("drawer_floor", 0));
  c.same("kDrawerXHi", kDrawerXHi, c.geom_at("drawer_floor", 0) + c.geom_size("drawer_floor", 0));
  c.same("kDrawerYLo0", kDrawerYLo0, c.geom_at("drawer_front", 1) + c.geom_size("drawer_front", 1));
  c.same("kDrawerYHi0", kDrawerYHi0, c.geom_at("drawer_back", 1) - c.geom_size("drawer_back", 1));
  c.same("kDrawerFloorZ", kDrawerFloorZ, c.geom_at("drawer_floor", 2) + c.geom_size("drawer_floor", 2));
  c.same("kDrawerHandleX", kDrawerHandleX, c.geom_at("drawer_bar", 0));
  c.same("kDrawerHandleY0", kDrawerHandleY0, c.geom_at("drawer_bar", 1));
  c.same("kDrawerHandleZ", kDrawerHandleZ, c.geom_at("drawer_bar", 2));
  const double bar_front = c.geom_at("drawer_bar", 1) - c.geom_size("drawer_bar", 1);
  const double bar_back = c.geom_at("drawer_bar", 1) + c.geom_size("drawer_bar", 1);
  const double drawer_front = c.geom_at("drawer_front", 1) - c.geom_size("drawer_front", 1);
  const double finger_depth = c.geom_size("finger_l", 1);
  c.same("kDrawerBarFrontY0", kDrawerBarFrontY0, bar_front);
  c.same("kDrawerPushY0", kDrawerPushY0, bar_front - finger_depth);
  c.same("kDrawerHookY0", kDrawerHookY0, bar_back + finger_depth);
  c.same("kDrawerHookEntryY0", kDrawerHookEntryY0, 0.5 * (bar_back + drawer_front));

  // the buttons, in scene order red, green, blue.
  const char* const bodies[3] = {"button_red", "button_green", "button_blue"};
  const char* const joints[3] = {"red", "green", "blue"};
  for (int i = 0; i < 3; ++i) {
    const std::string n = std::to_string(i);
    c.same("kButtonX[" + n + "]", kButtonX[i], c.body_at(bodies[i], 0));
    c.same("button_row_x(" + n + ")", button_row_x(i), c.body_at(bodies[i], 0));
    c.same("kButtonY", kButtonY, c.body_at(bodies[i], 1));
    c.same("kButtonTopZ", kButtonTopZ, c.geom_at(bodies[i], 2) + c.geom_size(bodies[i], 1));
    c.same("a button's up end", 0.0, c.joint_range(joints[i], 0));
    c.same("kButtonTravel", kButtonTravel, c.joint_range(joints[i], 1));
    for (int k = 0; k < 3; ++k) c.same("a button's axis", k == 2 ? -1.0 : 0.0, c.joint_axis(joints[i], k));
  }
  c.same("kButtonPitch (red to green)", kButtonPitch, c.body_at("button_green", 0) - c.body_at("button_red", 0));
  c.same("kButtonPitch (green to blue)", kButtonPitch, c.body_at("button_blue", 0) - c.body_at("button_green", 0));

  // the fingers, closed (joints at 0), about the grasp point (the origin of body "hand").
  for (const char* f : {"finger_l", "finger_r"}) {
    c.same("kFingerHalfDepth", kFingerHalfDepth, c.geom_size(f, 1));
    c.same("kFingersClosedHalfX", kFingersClosedHalfX,
           std::abs(c.geom_at(f, 0) - c.body_at("hand", 0)) + c.geom_size(f, 0));
  }
  return c.bad();
}

std::string lines(const std::vector<std::string>& v) {
  std::string out;
  for (const auto& s : v) out += "  " + s + "\n";
  return out;
}

TEST(SceneFacts, AgreeWithTheCompiledPlayroom) {
  auto scene = Scene::load_default();
  const std::vector<std::string> bad = scene_fact_mismatches(scene->model());
  EXPECT_TRUE(bad.empty()) << "sim/scene_facts.h disagrees with sim/playroom_xml.cc:\n" << lines(bad);
}

// the two values of the blue button's x (scene_facts.h): one float apart, both within a float
// literal's tolerance of the scene.
TEST(SceneFacts, TheButtonRowAsComputedDiffersFromTheTableOnlyForBlue) {
  EXPECT_EQ(button_row_x(0), kButtonX[0]);
  EXPECT_EQ(button_row_x(1), kButtonX[1]);
  EXPECT_NE(button_row_x(2), kButtonX[2]);
  EXPECT_EQ(std::nextafter(button_row_x(2), 1.0f), kButtonX[2]);
}

// a part moved in the MJCF is caught, named by the fact it breaks.
TEST(SceneFacts, AMovedPartIsCaught) {
  struct Edit {
    const char* from;
    const char* to;
    const char* fact;
  };
  const Edit edits[] = {
      {"<body name=\"door\" pos=\"-0.105 -0.1 0.075\">", "<body name=\"door\" pos=\"-0.095 -0.1 0.075\">",
       "kDoorHandleX0"},
      {"<body name=\"button_blue\" pos=\"0.36 0.26 0\">", "<body name=\"button_blue\" pos=\"0.37 0.26 0\">",
       "kButtonX[2]"},
      {"name=\"drawer_bar\" type=\"box\" pos=\"0 -0.20 0.015\"",
       "name=\"drawer_bar\" type=\"box\" pos=\"0 -0.21 0.015\"", "kDrawerHandleY0"},
      {"name=\"shelf\" class=\"fixedpart\" type=\"box\" pos=\"0 0 0.15\"",
       "name=\"shelf\" class=\"fixedpart\" type=\"box\" pos=\"0 0 0.16\"", "kShelfTopZ"},
  };
  for (const Edit& e : edits) {
    std::string xml = playroom_xml();
    const size_t at = xml.find(e.from);
    ASSERT_NE(at, std::string::npos) << e.from;
    xml.replace(at, std::string(e.from).size(), e.to);
    auto scene = Scene::from_xml(xml);
    const std::vector<std::string> bad = scene_fact_mismatches(scene->model());
    bool named = false;
    for (const auto& b : bad) named = named || b.rfind(e.fact, 0) == 0;
    EXPECT_TRUE(named) << e.to << " should break " << e.fact << "; mismatches:\n" << lines(bad);
  }
}

}  // namespace
}  // namespace mcil::sim
