// the playroom environment (env.h): model loading, reset/step/state, OSMesa pixels.
#include "sim/env.h"

#include <GL/osmesa.h>

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <cstring>
#include <mutex>
#include <stdexcept>
#include <vector>

#include "sim/tasks.h"

namespace mcil::sim {

namespace {

mjModel* compile(const std::string& xml) {
  char err[1024] = {0};
  mjVFS vfs;
  mj_defaultVFS(&vfs);
  // the VFS wants a file; the name is only used inside MuJoCo.
  if (mj_makeEmptyFileVFS(&vfs, "playroom.xml", static_cast<int>(xml.size())) != 0) {
    mj_deleteVFS(&vfs);
    throw std::runtime_error("sim: cannot allocate the MuJoCo VFS for the scene XML");
  }
  int idx = mj_findFileVFS(&vfs, "playroom.xml");
  std::memcpy(vfs.filedata[idx], xml.data(), xml.size());
  mjModel* m = mj_loadXML("playroom.xml", &vfs, err, sizeof(err));
  mj_deleteVFS(&vfs);
  if (!m) throw std::runtime_error(std::string("sim: the scene XML does not compile: ") + err);
  return m;
}

int joint_qpos(const mjModel* m, const char* name) {
  int id = mj_name2id(m, mjOBJ_JOINT, name);
  if (id < 0) throw std::runtime_error(std::string("sim: the scene has no joint '") + name + "'");
  return m->jnt_qposadr[id];
}
int joint_dof(const mjModel* m, const char* name) { return m->jnt_dofadr[mj_name2id(m, mjOBJ_JOINT, name)]; }

// R = Rz(yaw) Ry(pitch) Rx(roll) as a MuJoCo quaternion (w, x, y, z).
void euler_to_quat(const float* e, mjtNum* q) {
  double cr = std::cos(e[0] * 0.5), sr = std::sin(e[0] * 0.5);
  double cp = std::cos(e[1] * 0.5), sp = std::sin(e[1] * 0.5);
  double cy = std::cos(e[2] * 0.5), sy = std::sin(e[2] * 0.5);
  q[0] = cy * cp * cr + sy * sp * sr;
  q[1] = cy * cp * sr - sy * sp * cr;
  q[2] = cy * sp * cr + sy * cp * sr;
  q[3] = sy * cp * cr - cy * sp * sr;
}

void quat_to_euler(const mjtNum* q, float* e) {
  mjtNum r[9];
  mju_quat2Mat(r, q);
  e[0] = static_cast<float>(std::atan2(r[7], r[8]));
  e[1] = static_cast<float>(std::asin(std::clamp(-r[6], -1.0, 1.0)));
  e[2] = static_cast<float>(std::atan2(r[3], r[0]));
}

// joint names in action/proprioception order.
const char* const kGripperJoints[kProprioDim] = {"gx", "gy", "gz", "groll", "gpitch", "gyaw", "finger_l", "finger_r"};
const char* const kButtonJoints[3] = {"red", "blue", "green"};  // state order 16, 17, 18
const char* const kLightGeoms[3] = {"light_red", "light_blue", "light_green"};
const float kLightOn[3][3] = {{1.0f, 0.15f, 0.1f}, {0.2f, 0.35f, 1.0f}, {0.2f, 1.0f, 0.2f}};

// one OSMesa context (and MuJoCo render context) per thread, made on first use and freed when
// the thread ends. it holds the scene it was made for, so a freed model's address can never be
// mistaken for the one its textures and meshes came from.
struct GLThread {
  OSMesaContext ctx = nullptr;
  std::vector<unsigned char> buf;
  mjrContext con;
  std::shared_ptr<const Scene> scene;
  GLThread() { mjr_defaultContext(&con); }
  ~GLThread() {
    if (scene) mjr_freeContext(&con);
    if (ctx) OSMesaDestroyContext(ctx);
  }
  void bind(const std::shared_ptr<const Scene>& sc) {
    const mjModel* m = sc->model();
    if (!ctx) {
      // one core per actor: llvmpipe's own render threads would oversubscribe the cores that
      // parallel actors already fill (an explicit LP_NUM_THREADS wins).
      static std::once_flag once;
      std::call_once(once, [] { setenv("LP_NUM_THREADS", "0", 0); });
      ctx = OSMesaCreateContextExt(OSMESA_RGBA, 24, 8, 0, nullptr);
      if (!ctx) throw std::runtime_error("sim: OSMesaCreateContextExt failed (is OSMesa installed?)");
      buf.assign(static_cast<size_t>(m->vis.global.offwidth) * m->vis.global.offheight * 4, 0);
      if (!OSMesaMakeCurrent(ctx, buf.data(), GL_UNSIGNED_BYTE, m->vis.global.offwidth, m->vis.global.offheight))
        throw std::runtime_error("sim: OSMesaMakeCurrent failed");
    }
    if (scene != sc) {
      if (scene) mjr_freeContext(&con);
      mjr_makeContext(m, &con, mjFONTSCALE_50);
      mjr_setBuffer(mjFB_OFFSCREEN, &con);
      scene = sc;
    }
  }
};
thread_local std::unique_ptr<GLThread> t_gl;

}  // namespace

Scene::~Scene() { mj_deleteModel(m_); }

std::shared_ptr<const Scene> Scene::from_xml(const std::string& xml) {
  return std::shared_ptr<const Scene>(new Scene(compile(xml)));
}

std::shared_ptr<const Scene> Scene::load_default() { return from_xml(playroom_xml()); }

std::shared_ptr<const Scene> Scene::load(const proto::SimConfig& cfg) {
  if (cfg.control_hz() <= 0 || cfg.substeps() <= 0)
    throw std::runtime_error("sim: sim.control_hz and sim.substeps must be positive");
  mjModel* m = compile(playroom_xml());
  m->opt.timestep = 1.0 / (static_cast<double>(cfg.control_hz()) * cfg.substeps());
  return std::shared_ptr<const Scene>(new Scene(m));
}

const ActionBounds& action_bounds() {
  // the actuators' ctrlrange (playroom_xml.cc), in action order (sim/action_space.h).
  static const ActionBounds b = [] {
    ActionBounds x;
    for (int i = 0; i < kActionDim; ++i) x.lo[i] = kActionLo[i], x.hi[i] = kActionHi[i];
    return x;
  }();
  return b;
}

const std::array<float, kProprioDim>& neutral_pose() {
  static const std::array<float, kProprioDim> p = {0.0f, -0.05f, 0.25f, 0.0f, 0.0f, 0.0f, 0.04f, 0.04f};
  return p;
}

struct Env::Render {
  mjvScene scn;
  mjvCamera cam;
  mjvOption opt;
  std::vector<uint8_t> rgb;  // H*W*3, row 0 at the top
  int light_geom[3];
  Render() {
    mjv_defaultScene(&scn);
    mjv_defaultCamera(&cam);
    mjv_defaultOption(&opt);
  }
  ~Render() { mjv_freeScene(&scn); }
};

Env::Env(std::shared_ptr<const Scene> scene, const proto::SimConfig& cfg)
    : scene_(std::move(scene)),
      m_(scene_->model()),
      substeps_(cfg.substeps()),
      image_size_(cfg.image_size()),
      shadows_(cfg.shadows()) {
  if (substeps_ <= 0 || cfg.control_hz() <= 0)
    throw std::runtime_error("sim: sim.control_hz and sim.substeps must be positive");
  double want = 1.0 / (static_cast<double>(cfg.control_hz()) * substeps_);
  if (std::abs(want - m_->opt.timestep) > 1e-9)
    throw std::runtime_error("sim: the scene timestep " + std::to_string(m_->opt.timestep) +
                             " s does not match 1/(sim.control_hz*sim.substeps) = " + std::to_string(want) +
                             " s; load the scene with Scene::load(cfg)");
  if (image_size_ <= 0 || image_size_ > m_->vis.global.offwidth || image_size_ > m_->vis.global.offheight)
    throw std::runtime_error("sim: sim.image_size must be in 1.." + std::to_string(m_->vis.global.offwidth));
  for (int i = 0; i < kProprioDim; ++i) gq_[i] = joint_qpos(m_, kGripperJoints[i]);
  for (int i = 0; i < 3; ++i) bq_[i] = joint_qpos(m_, kButtonJoints[i]);
  block_q_ = joint_qpos(m_, "block");
  block_v_ = joint_dof(m_, "block");
  door_q_ = joint_qpos(m_, "door");
  drawer_q_ = joint_qpos(m_, "drawer");
  d_ = mj_makeData(m_);
  if (cfg.pixels()) enable_pixels();
  reset(0);
}

Env::~Env() { mj_deleteData(d_); }

void Env::enable_pixels() {
  if (render_) return;
  render_ = std::make_unique<Render>();
  mjv_makeScene(m_, &render_->scn, 1000);
  render_->cam.type = mjCAMERA_FIXED;
  render_->cam.fixedcamid = mj_name2id(m_, mjOBJ_CAMERA, "fixed");
  if (render_->cam.fixedcamid < 0) throw std::runtime_error("sim: the scene has no camera 'fixed'");
  render_->scn.flags[mjRND_SHADOW] = shadows_;
  render_->scn.flags[mjRND_REFLECTION] = shadows_;
  render_->scn.flags[mjRND_SKYBOX] = 0;
  for (int i = 0; i < 3; ++i) render_->light_geom[i] = mj_name2id(m_, mjOBJ_GEOM, kLightGeoms[i]);
  render_->rgb.assign(static_cast<size_t>(image_size_) * image_size_ * 3, 0);
}

void Env::set_scene(const float* s, bool gripper_from_state) {
  mj_resetData(m_, d_);
  const float* g = gripper_from_state ? s : neutral_pose().data();
  for (int i = 0; i < kProprioDim; ++i) {
    d_->qpos[gq_[i]] = g[i];
    d_->ctrl[i] = g[i];
  }
  mjtNum* b = d_->qpos + block_q_;
  for (int i = 0; i < 3; ++i) b[i] = s[kBlockPos + i];
  euler_to_quat(s + kBlockEuler, b + 3);
  d_->qpos[door_q_] = s[kDoor];
  d_->qpos[drawer_q_] = s[kDrawer];
  for (int i = 0; i < 3; ++i) d_->qpos[bq_[i]] = s[kRed + i];
  mj_forward(m_, d_);
  for (int i = 0; i < 3; ++i) pressed_[i] = s[kRed + i] > kButtonLightOn;
  steps_ = 0;
}

void Env::reset(uint64_t seed) {
  Rng rng(seed);
  float s[kStateDim];
  sample_any_start(rng, s);
  reset_to(s);
}

void Env::reset_to(const float* state19) {
  set_scene(state19, false);
  lights_ = 0;
}

void Env::pose(const float* state19) { set_scene(state19, true); }

void Env::step(const float* a) {
  const ActionBounds& b = action_bounds();
  for (int i = 0; i < kActionDim; ++i) {
    float v = a[i];
    if (!(v >= b.lo[i])) v = b.lo[i];  // also catches NaN
    if (v > b.hi[i]) v = b.hi[i];
    d_->ctrl[i] = v;
  }
  for (int k = 0; k < substeps_; ++k) mj_step(m_, d_);
  update_lights();
  ++steps_;
}

void Env::update_lights() {
  // a light toggles on each press (rising edge with hysteresis, so a held press toggles once).
  for (int i = 0; i < 3; ++i) {
    double p = d_->qpos[bq_[i]];
    if (!pressed_[i] && p > kButtonLightOn) {
      pressed_[i] = true;
      lights_ ^= 1u << i;
    } else if (pressed_[i] && p < kButtonLightOff) {
      pressed_[i] = false;
    }
  }
}

void Env::proprio(float* out) const {
  for (int i = 0; i < kProprioDim; ++i) out[i] = static_cast<float>(d_->qpos[gq_[i]]);
}

void Env::state(float* out) const {
  proprio(out);
  const mjtNum* b = d_->qpos + block_q_;
  for (int i = 0; i < 3; ++i) out[kBlockPos + i] = static_cast<float>(b[i]);
  quat_to_euler(b + 3, out + kBlockEuler);
  out[kDoor] = static_cast<float>(d_->qpos[door_q_]);
  out[kDrawer] = static_cast<float>(d_->qpos[drawer_q_]);
  for (int i = 0; i < 3; ++i) out[kRed + i] = static_cast<float>(d_->qpos[bq_[i]]);
}

const uint8_t* Env::pixels() {
  if (!render_) throw std::runtime_error("sim: pixels() needs sim.pixels=true or enable_pixels()");
  if (!t_gl) t_gl = std::make_unique<GLThread>();
  t_gl->bind(scene_);
  Render& r = *render_;
  mjv_updateScene(m_, d_, &r.opt, nullptr, &r.cam, mjCAT_ALL, &r.scn);
  // lights are not in the (immutable) model: colour their geoms in the scene copy.
  for (int g = 0; g < r.scn.ngeom; ++g) {
    mjvGeom& vg = r.scn.geoms[g];
    if (vg.objtype != mjOBJ_GEOM) continue;
    for (int i = 0; i < 3; ++i) {
      if (vg.objid == r.light_geom[i] && (lights_ >> i & 1u)) {
        vg.rgba[0] = kLightOn[i][0];
        vg.rgba[1] = kLightOn[i][1];
        vg.rgba[2] = kLightOn[i][2];
        vg.emission = 0.8f;
      }
    }
  }
  mjrRect view = {0, 0, image_size_, image_size_};
  mjr_render(view, &r.scn, &t_gl->con);
  mjr_readPixels(r.rgb.data(), nullptr, view, &t_gl->con);
  // OpenGL rows run bottom-up; flip in place so row 0 is the top of the image.
  const size_t row = static_cast<size_t>(image_size_) * 3;
  for (int y = 0; y < image_size_ / 2; ++y)
    std::swap_ranges(r.rgb.begin() + y * row, r.rgb.begin() + (y + 1) * row,
                     r.rgb.begin() + (image_size_ - 1 - y) * row);
  return r.rgb.data();
}

}  // namespace mcil::sim
