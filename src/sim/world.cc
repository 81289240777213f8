#include "sim/world.h"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <stdexcept>

#include "sim/tabletop_xml.h"

namespace fpc::sim {

namespace {

int id_of(const mjModel* m, mjtObj type, const std::string& name) {
  const int id = mj_name2id(m, type, name.c_str());
  if (id < 0) throw std::runtime_error("tabletop.xml: missing " + std::string(mju_type2Str(type)) + " '" + name + "'");
  return id;
}

int qpos_of(const mjModel* m, const std::string& joint) { return m->jnt_qposadr[id_of(m, mjOBJ_JOINT, joint)]; }

}  // namespace

World::World() : xml(kTabletopXml) {
  mjVFS vfs;
  mj_defaultVFS(&vfs);
  const char* name = "tabletop.xml";
  if (mj_makeEmptyFileVFS(&vfs, name, static_cast<int>(xml.size())) != 0)
    throw std::runtime_error("MuJoCo VFS: cannot add tabletop.xml");
  std::memcpy(vfs.filedata[mj_findFileVFS(&vfs, name)], xml.data(), xml.size());
  char error[1024] = "";
  model_ = mj_loadXML(name, &vfs, error, sizeof error);
  mj_deleteVFS(&vfs);
  if (!model_) throw std::runtime_error(std::string("tabletop.xml: ") + error);
  const mjModel* m = model_;
  const char* ee[4] = {"ee_x", "ee_y", "ee_z", "ee_yaw"};
  for (int i = 0; i < 4; ++i) {
    ee_qpos[i] = qpos_of(m, ee[i]);
    ee_act[i] = id_of(m, mjOBJ_ACTUATOR, ee[i]);
  }
  ee_dof_z = m->jnt_dofadr[id_of(m, mjOBJ_JOINT, "ee_z")];
  const char* fingers[2] = {"finger_left", "finger_right"};
  for (int i = 0; i < 2; ++i) {
    finger_qpos[i] = qpos_of(m, fingers[i]);
    finger_act[i] = id_of(m, mjOBJ_ACTUATOR, fingers[i]);
    finger_geom[i] = id_of(m, mjOBJ_GEOM, fingers[i]);
  }
  for (int i = 0; i < kBlocks; ++i) {
    const std::string n = "block" + std::to_string(i);
    block_body[i] = id_of(m, mjOBJ_BODY, n);
    block_geom[i] = id_of(m, mjOBJ_GEOM, n);
    block_qpos[i] = qpos_of(m, n);
    block_half[i] = m->geom_size[3 * block_geom[i]];
  }
  for (int i = 0; i < kPlates; ++i) {
    const std::string n = "plate" + std::to_string(i);
    plate_body[i] = id_of(m, mjOBJ_BODY, n);
    plate_mocap[i] = m->body_mocapid[plate_body[i]];
    plate_geom[i] = id_of(m, mjOBJ_GEOM, n);
  }
  basket_body = id_of(m, mjOBJ_BODY, "basket");
  basket_mocap = m->body_mocapid[basket_body];
  cabinet_body = id_of(m, mjOBJ_BODY, "cabinet");
  cabinet_mocap = m->body_mocapid[cabinet_body];
  drawer_qpos = qpos_of(m, "drawer");
  drawer_body = id_of(m, mjOBJ_BODY, "drawer");
  handle_geom = id_of(m, mjOBJ_GEOM, "handle");
  table_geom = id_of(m, mjOBJ_GEOM, "table");
  table_mat = id_of(m, mjOBJ_MATERIAL, "table");
  key_light = id_of(m, mjOBJ_LIGHT, "key");
  camera_image0 = id_of(m, mjOBJ_CAMERA, "image_0");
  camera_wrist = id_of(m, mjOBJ_CAMERA, "wrist");
  camera_side = id_of(m, mjOBJ_CAMERA, "side");
  hand_mass = m->body_subtreemass[id_of(m, mjOBJ_BODY, "hand")];
}

World::~World() { mj_deleteModel(model_); }

int World::substeps() const { return static_cast<int>(std::lround(control_dt() / model_->opt.timestep)); }

const World& world() {
  static const World w;
  return w;
}

Scene::Scene(const World& world) : world_(&world) {
  model_ = mj_copyModel(nullptr, world.model());
  data_ = mj_makeData(model_);
}

Scene::Scene(const Scene& o) : world_(o.world_), target_(o.target_), gripper_(o.gripper_) {
  model_ = mj_copyModel(nullptr, o.model_);
  data_ = mj_makeData(model_);
  mj_copyData(data_, model_, o.data_);
}

Scene::~Scene() {
  mj_deleteData(data_);
  mj_deleteModel(model_);
}

void Scene::reset(const Pose& hand) {
  mj_resetData(model_, data_);
  const World& w = *world_;
  data_->qpos[w.ee_qpos[0]] = hand.x;
  data_->qpos[w.ee_qpos[1]] = hand.y;
  data_->qpos[w.ee_qpos[2]] = hand.z;
  data_->qpos[w.ee_qpos[3]] = hand.yaw;
  for (int i = 0; i < 2; ++i) data_->qpos[w.finger_qpos[i]] = World::kFingerOpen;
  target_ = hand;
  gripper_ = 0.0;
  for (int i = 0; i < kBlocks; ++i) park_block(i);
  for (int i = 0; i < kPlates; ++i) place_mocap(w.plate_mocap[i], 3.0, 1.0 + 0.3 * i, -0.746, 0);
  place_mocap(w.basket_mocap, 3.0, 2.0, -0.75, 0);
  place_mocap(w.cabinet_mocap, 3.0, 3.0, -0.75, 0);
  apply_controls();
  mj_forward(model_, data_);
}

void Scene::apply_controls() {
  const World& w = *world_;
  data_->ctrl[w.ee_act[0]] = target_.x;
  data_->ctrl[w.ee_act[1]] = target_.y;
  data_->ctrl[w.ee_act[2]] = target_.z;
  data_->ctrl[w.ee_act[3]] = target_.yaw;
  const double finger = World::kFingerOpen * (1.0 - gripper_) + World::kFingerClosed * gripper_;
  for (int i = 0; i < 2; ++i) data_->ctrl[w.finger_act[i]] = finger;
  // Gravity compensation of the gantry's z slide (it carries the hand, not what the hand holds).
  data_->qfrc_applied[w.ee_dof_z] = w.hand_mass * -model_->opt.gravity[2];
}

void Scene::step(const Action& a) {
  const Workspace& ws = world_->workspace();
  target_.x = std::clamp(target_.x + a[kDx], ws.x_min, ws.x_max);
  target_.y = std::clamp(target_.y + a[kDy], ws.y_min, ws.y_max);
  target_.z = std::clamp(target_.z + a[kDz], ws.z_min, ws.z_max);
  target_.yaw = std::clamp(target_.yaw + a[kDrz], -ws.yaw_limit, ws.yaw_limit);
  gripper_ = std::clamp(a.gripper(), 0.0, 1.0);
  apply_controls();
  for (int s = 0, n = world_->substeps(); s < n; ++s) mj_step(model_, data_);
}

void Scene::settle(double seconds) {
  apply_controls();
  const int n = static_cast<int>(seconds / model_->opt.timestep);
  for (int s = 0; s < n; ++s) mj_step(model_, data_);
}

void Scene::offset_target(double dx, double dy, double dz) {
  const Workspace& ws = world_->workspace();
  target_.x = std::clamp(target_.x + dx, ws.x_min, ws.x_max);
  target_.y = std::clamp(target_.y + dy, ws.y_min, ws.y_max);
  target_.z = std::clamp(target_.z + dz, ws.z_min, ws.z_max);
  apply_controls();
}

Pose Scene::hand() const {
  const World& w = *world_;
  return {data_->qpos[w.ee_qpos[0]], data_->qpos[w.ee_qpos[1]], data_->qpos[w.ee_qpos[2]], data_->qpos[w.ee_qpos[3]]};
}

double Scene::gripper_closure() const {
  const World& w = *world_;
  const double opening = 0.5 * (data_->qpos[w.finger_qpos[0]] + data_->qpos[w.finger_qpos[1]]);
  return std::clamp(1.0 - opening / World::kFingerOpen, 0.0, 1.0);
}

std::array<double, 7> Scene::state() const {
  const Pose p = hand();
  return {p.x, p.y, p.z, 0.0, 0.0, p.yaw, gripper_closure()};
}

std::array<double, 3> Scene::body_pos(int body) const {
  return {data_->xpos[3 * body], data_->xpos[3 * body + 1], data_->xpos[3 * body + 2]};
}

double Scene::body_yaw(int body) const {
  const double* q = data_->xquat + 4 * body;  // w, x, y, z
  return std::atan2(2.0 * (q[0] * q[3] + q[1] * q[2]), 1.0 - 2.0 * (q[2] * q[2] + q[3] * q[3]));
}

void Scene::place_block(int i, double x, double y, double yaw) {
  const World& w = *world_;
  const int g = w.block_geom[i];
  model_->geom_contype[g] = w.model()->geom_contype[g];
  model_->geom_conaffinity[g] = w.model()->geom_conaffinity[g];
  const int dof = model_->jnt_dofadr[model_->body_jntadr[w.block_body[i]]];
  data_->qfrc_applied[dof + 2] = 0;
  double* q = data_->qpos + w.block_qpos[i];
  q[0] = x;
  q[1] = y;
  q[2] = w.block_half[i] + 0.0005;
  q[3] = std::cos(yaw / 2);
  q[4] = 0;
  q[5] = 0;
  q[6] = std::sin(yaw / 2);
  for (int k = 0; k < 6; ++k) data_->qvel[dof + k] = 0;
}

// A parked block floats out of view with its weight cancelled and its contacts off, so it costs
// the solver nothing (8 of the 20 contacts of a pick_place scene otherwise).
void Scene::park_block(int i) {
  const World& w = *world_;
  const int g = w.block_geom[i];
  model_->geom_contype[g] = 0;
  model_->geom_conaffinity[g] = 0;
  const int body = w.block_body[i];
  const int dof = model_->jnt_dofadr[model_->body_jntadr[body]];
  data_->qfrc_applied[dof + 2] = model_->body_mass[body] * -model_->opt.gravity[2];
  double* q = data_->qpos + w.block_qpos[i];
  q[0] = 3.0 + 0.2 * i;
  q[1] = -1.0;
  q[2] = -0.5;
  q[3] = 1;
  q[4] = q[5] = q[6] = 0;
  for (int k = 0; k < 6; ++k) data_->qvel[dof + k] = 0;
}

void Scene::place_mocap(int mocap, double x, double y, double z, double yaw) {
  data_->mocap_pos[3 * mocap] = x;
  data_->mocap_pos[3 * mocap + 1] = y;
  data_->mocap_pos[3 * mocap + 2] = z;
  data_->mocap_quat[4 * mocap] = std::cos(yaw / 2);
  data_->mocap_quat[4 * mocap + 1] = 0;
  data_->mocap_quat[4 * mocap + 2] = 0;
  data_->mocap_quat[4 * mocap + 3] = std::sin(yaw / 2);
}

bool Scene::touching(int a, int b) const {
  for (int i = 0; i < data_->ncon; ++i) {
    const mjContact& c = data_->contact[i];
    if ((c.geom1 == a && c.geom2 == b) || (c.geom1 == b && c.geom2 == a)) return true;
  }
  return false;
}

bool Scene::fingers_hold(int geom) const {
  return touching(world_->finger_geom[0], geom) && touching(world_->finger_geom[1], geom);
}

double Scene::drawer_opening() const { return data_->qpos[world_->drawer_qpos]; }

}  // namespace fpc::sim
