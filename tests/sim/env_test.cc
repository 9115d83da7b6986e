// the playroom environment: scene loads, state round trip, clipping, determinism, pixels.
#include "sim/env.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstring>
#include <thread>
#include <vector>

#include "sim/tasks.h"

namespace mcil::sim {
namespace {

proto::SimConfig default_cfg() { return proto::SimConfig(); }

TEST(Scene, LoadsWithEveryNamedPart) {
  auto scene = Scene::load_default();
  const mjModel* m = scene->model();
  ASSERT_NE(m, nullptr);
  for (const char* j : {"gx", "gy", "gz", "groll", "gpitch", "gyaw", "finger_l", "finger_r", "block", "door", "drawer",
                        "red", "green", "blue"})
    EXPECT_GE(mj_name2id(m, mjOBJ_JOINT, j), 0) << j;
  for (const char* g :
       {"desk_top", "shelf", "door_handle", "drawer_bar", "bin_floor", "light_red", "light_green", "light_blue"})
    EXPECT_GE(mj_name2id(m, mjOBJ_GEOM, g), 0) << g;
  EXPECT_EQ(m->nu, kActionDim);
  EXPECT_GE(mj_name2id(m, mjOBJ_CAMERA, "fixed"), 0);
  EXPECT_NE(playroom_xml().find("autolimits=\"true\""), std::string::npos);
}

TEST(Scene, BadXmlIsAClearError) {
  try {
    Scene::from_xml("<mujoco><worldbody><geom type='nosuchtype'/></worldbody></mujoco>");
    FAIL() << "expected an error";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("does not compile"), std::string::npos) << e.what();
  }
}

TEST(Env, TimestepMismatchIsRefused) {
  proto::SimConfig cfg;
  cfg.set_substeps(5);  // the default scene is built for 10
  EXPECT_THROW(Env(Scene::load_default(), cfg), std::runtime_error);
  EXPECT_NO_THROW(Env(Scene::load(cfg), cfg));
}

TEST(Env, ResetToReproducesTheSceneStateWithNeutralGripper) {
  auto cfg = default_cfg();
  Env env(Scene::load(cfg), cfg);
  Rng rng(3);
  for (int k = 0; k < 20; ++k) {
    float s[kStateDim], out[kStateDim];
    sample_any_start(rng, s);
    s[kGripperPos] = 0.3f;  // ignored by reset_to
    env.reset_to(s);
    env.state(out);
    for (int i = 0; i < kProprioDim; ++i) EXPECT_NEAR(out[i], neutral_pose()[i], 1e-6) << i;
    for (int i = kBlockPos; i < kStateDim; ++i) {
      if (i == kBlockEuler || i == kBlockEuler + 2) continue;  // euler angles compared as rotations below
      EXPECT_NEAR(out[i], s[i], 1e-5) << "index " << i;
    }
    // upright blocks sit at the pitch singularity: roll and yaw trade off; compare the long axis.
    float ax0 = -std::sin(s[kBlockEuler + 1]), ax1 = -std::sin(out[kBlockEuler + 1]);
    EXPECT_NEAR(ax0, ax1, 1e-5);
  }
}

TEST(Env, PoseSetsTheGripperToo) {
  auto cfg = default_cfg();
  Env env(Scene::load(cfg), cfg);
  float s[kStateDim], out[kStateDim];
  Rng rng(4);
  sample_any_start(rng, s);
  const float g[kProprioDim] = {0.1f, 0.05f, 0.3f, 0.2f, -0.1f, 1.0f, 0.01f, 0.03f};
  std::memcpy(s, g, sizeof(g));
  env.pose(s);
  env.state(out);
  for (int i = 0; i < kProprioDim; ++i) EXPECT_NEAR(out[i], g[i], 1e-6) << i;
}

TEST(Env, ActionsAreClippedToTheBounds) {
  auto cfg = default_cfg();
  Env env(Scene::load(cfg), cfg);
  env.reset(1);
  const ActionBounds& b = action_bounds();
  float a[kActionDim];
  for (int i = 0; i < kActionDim; ++i) a[i] = b.hi[i] + 10.0f;
  a[0] = std::nanf("");
  env.step(a);
  for (int i = 1; i < kActionDim; ++i) EXPECT_FLOAT_EQ(static_cast<float>(env.data()->ctrl[i]), b.hi[i]) << i;
  EXPECT_FLOAT_EQ(static_cast<float>(env.data()->ctrl[0]), b.lo[0]);  // NaN -> low bound, never NaN in physics
  for (int i = 0; i < kActionDim; ++i) EXPECT_LT(b.lo[i], b.hi[i]);
}

TEST(Env, GripperFollowsItsTarget) {
  auto cfg = default_cfg();
  Env env(Scene::load(cfg), cfg);
  env.reset(2);
  float a[kActionDim], s[kStateDim];
  std::copy(neutral_pose().begin(), neutral_pose().end(), a);
  a[0] = 0.2f;
  a[2] = 0.3f;
  a[5] = 0.5f;
  for (int t = 0; t < 30; ++t) env.step(a);
  env.state(s);
  EXPECT_NEAR(s[0], 0.2f, 0.005f);
  EXPECT_NEAR(s[2], 0.3f, 0.005f);
  EXPECT_NEAR(s[5], 0.5f, 0.01f);
}

TEST(Env, SameSeedAndActionsGiveTheSameTrajectoryBitForBit) {
  auto cfg = default_cfg();
  auto scene = Scene::load(cfg);
  Env e1(scene, cfg), e2(scene, cfg);  // two Envs share one model
  std::vector<float> t1, t2;
  for (Env* e : {&e1, &e2}) {
    auto& out = e == &e1 ? t1 : t2;
    e->reset(42);
    Rng rng(9);
    std::uniform_real_distribution<float> u(-1.0f, 1.0f);
    float a[kActionDim], s[kStateDim];
    for (int t = 0; t < 100; ++t) {
      e->state(s);
      for (int i = 0; i < kActionDim; ++i) a[i] = s[i] + 0.03f * u(rng);
      e->step(a);
      out.insert(out.end(), s, s + kStateDim);
    }
  }
  ASSERT_EQ(t1.size(), t2.size());
  EXPECT_EQ(0, std::memcmp(t1.data(), t2.data(), t1.size() * sizeof(float)));
}

TEST(Env, ButtonPressTogglesItsLight) {
  auto cfg = default_cfg();
  Env env(Scene::load(cfg), cfg);
  float s[kStateDim];
  Rng rng(5);
  sample_any_start(rng, s);
  env.reset_to(s);
  EXPECT_EQ(env.lights(), 0u);
  // press the red button (x 0.12, y 0.26) from above with closed fingers, then lift.
  float a[kActionDim] = {0.12f, 0.26f, 0.12f, 0, 0, 0, 0, 0};
  for (int t = 0; t < 40; ++t) env.step(a);
  a[2] = 0.032f;
  float pressed = 0;
  for (int t = 0; t < 30; ++t) {
    env.step(a);
    env.state(s);
    pressed = std::max(pressed, s[kRed]);
  }
  EXPECT_GT(pressed, kButtonLightOn);
  a[2] = 0.12f;
  for (int t = 0; t < 30; ++t) env.step(a);
  env.state(s);
  EXPECT_LT(s[kRed], 0.004f);   // sprung back
  EXPECT_EQ(env.lights(), 1u);  // red on, blue and green off
}

TEST(Env, PixelsRenderTheSceneAndChangeWithIt) {
  proto::SimConfig cfg;
  cfg.set_pixels(true);
  cfg.set_image_size(64);
  Env env(Scene::load(cfg), cfg);
  float s[kStateDim];
  Rng rng(6);
  sample_any_start(rng, s);
  env.reset_to(s);
  ASSERT_EQ(env.image_size(), 64);
  std::vector<uint8_t> a(env.pixels(), env.pixels() + 64 * 64 * 3);
  long sum = 0;
  for (uint8_t v : a) sum += v;
  EXPECT_GT(sum, 64 * 64 * 3 * 20);  // not black
  std::vector<uint8_t> again(env.pixels(), env.pixels() + 64 * 64 * 3);
  EXPECT_EQ(a, again);                       // rendering is a pure function of the state
  s[kDoor] = s[kDoor] > 0.1f ? 0.0f : 0.2f;  // move the door: the image must change
  env.reset_to(s);
  std::vector<uint8_t> b(env.pixels(), env.pixels() + 64 * 64 * 3);
  EXPECT_NE(a, b);
}

TEST(Env, PixelsFromSeveralThreadsAgree) {
  // one OSMesa context per thread, one shared model: the same state renders the same everywhere.
  proto::SimConfig cfg;
  cfg.set_pixels(true);
  auto scene = Scene::load(cfg);
  float s[kStateDim];
  Rng rng(8);
  sample_any_start(rng, s);
  std::vector<uint8_t> img[3];
  auto work = [&](int i) {
    Env env(scene, cfg);
    env.reset_to(s);
    const uint8_t* p = env.pixels();
    img[i].assign(p, p + 64 * 64 * 3);
  };
  std::thread a(work, 0), b(work, 1);
  a.join();
  b.join();
  work(2);
  EXPECT_EQ(img[0], img[1]);
  EXPECT_EQ(img[0], img[2]);
}

TEST(Env, PixelsWithoutEnablingIsAClearError) {
  auto cfg = default_cfg();
  Env env(Scene::load(cfg), cfg);
  EXPECT_THROW(env.pixels(), std::runtime_error);
}

}  // namespace
}  // namespace mcil::sim
