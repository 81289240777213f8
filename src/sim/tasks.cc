#include "sim/tasks.h"

#include <algorithm>
#include <cmath>
#include <random>
#include <stdexcept>

namespace fpc::sim {

namespace {

const Color kBlockColors[] = {
    {"red", {0.85f, 0.1f, 0.1f, 1}},     {"green", {0.1f, 0.65f, 0.2f, 1}},  {"blue", {0.15f, 0.3f, 0.9f, 1}},
    {"yellow", {0.95f, 0.85f, 0.1f, 1}}, {"orange", {1.0f, 0.5f, 0.05f, 1}}, {"purple", {0.55f, 0.2f, 0.75f, 1}},
};
const Color kPlateColors[] = {
    {"white", {0.95f, 0.95f, 0.95f, 1}},
    {"pink", {0.95f, 0.55f, 0.7f, 1}},
    {"cyan", {0.3f, 0.85f, 0.9f, 1}},
    {"black", {0.12f, 0.12f, 0.12f, 1}},
};
constexpr double kPlateTop = 0.008, kPlateRadius = 0.065, kBasketHalf = 0.067, kBasketWall = 0.07;

using Rng = std::mt19937_64;
double uniform(Rng& rng, double a, double b) { return std::uniform_real_distribution<double>(a, b)(rng); }

struct Spot {
  double x, y, r;
};

// Rejection-samples a free spot of radius r in the table region.
bool sample_spot(Rng& rng, std::vector<Spot>& used, double r, double x0, double x1, double y0, double y1, Spot& out) {
  for (int attempt = 0; attempt < 200; ++attempt) {
    const Spot s{uniform(rng, x0, x1), uniform(rng, y0, y1), r};
    bool ok = true;
    for (const Spot& u : used)
      if (std::hypot(s.x - u.x, s.y - u.y) < s.r + u.r + 0.02) ok = false;
    if (ok) {
      used.push_back(s);
      out = s;
      return true;
    }
  }
  return false;
}

void set_geom_color(mjModel* m, int geom, const float* rgba) { std::copy(rgba, rgba + 4, m->geom_rgba + 4 * geom); }

void apply_variant(Scene& scene, Rng& rng) {
  mjModel* m = scene.model();
  const World& w = scene.world();
  // Table: wood to grey tones of varying brightness, never as saturated as the objects.
  const double shade = uniform(rng, 0.4, 0.85);
  const float table[4] = {static_cast<float>(shade + uniform(rng, -0.06, 0.06)),
                          static_cast<float>(shade * 0.9 + uniform(rng, -0.06, 0.06)),
                          static_cast<float>(shade * 0.75 + uniform(rng, -0.06, 0.06)), 1};
  std::copy(table, table + 4, m->mat_rgba + 4 * w.table_mat);
  const float light = static_cast<float>(uniform(rng, 0.3, 0.85));
  for (int k = 0; k < 3; ++k) m->light_diffuse[3 * w.key_light + k] = light;
  m->light_pos[3 * w.key_light] += uniform(rng, -0.3, 0.3);
  m->light_pos[3 * w.key_light + 1] += uniform(rng, -0.3, 0.3);
  // Camera jitter: +-2 cm and a small rotation about the vertical.
  const int c = w.camera_image0;
  for (int k = 0; k < 3; ++k) m->cam_pos[3 * c + k] += uniform(rng, -0.02, 0.02);
  const double a = uniform(rng, -0.035, 0.035);
  const double q[4] = {std::cos(a / 2), 0, 0, std::sin(a / 2)};
  double out[4];
  mju_mulQuat(out, q, m->cam_quat + 4 * c);
  std::copy(out, out + 4, m->cam_quat + 4 * c);
}

}  // namespace

std::string to_string(TaskFamily f) {
  switch (f) {
    case TaskFamily::kPickPlace:
      return "pick_place";
    case TaskFamily::kStack:
      return "stack";
    case TaskFamily::kPutIn:
      return "put_in";
    case TaskFamily::kDrawer:
      return "drawer";
  }
  return "?";
}

TaskFamily parse_task_family(const std::string& s) {
  for (TaskFamily f : all_task_families())
    if (to_string(f) == s) return f;
  throw std::invalid_argument("unknown task '" + s + "' (expected pick_place, stack, put_in, drawer or all)");
}

const std::vector<TaskFamily>& all_task_families() {
  static const std::vector<TaskFamily> all = {TaskFamily::kPickPlace, TaskFamily::kStack, TaskFamily::kPutIn,
                                              TaskFamily::kDrawer};
  return all;
}

TaskInstance setup_task(Scene& scene, TaskFamily family, std::uint64_t seed, bool variant) {
  // Each (family, seed) has its own stream, so adding a family never changes another's episodes.
  Rng rng(seed * 1000003ull + static_cast<std::uint64_t>(family) * 7919ull + 17ull);
  // Appearance: restore the base model's look, then randomise this episode's.
  const World& w = scene.world();
  mj_copyModel(scene.model(), w.model());
  mjModel* m = scene.model();
  if (variant) apply_variant(scene, rng);

  TaskInstance task;
  task.family = family;
  task.seed = seed;
  task.variant = variant;
  scene.reset({uniform(rng, 0.4, 0.5), uniform(rng, -0.05, 0.05), 0.22, 0});

  std::vector<int> colors = {0, 1, 2, 3, 4, 5};
  std::shuffle(colors.begin(), colors.end(), rng);
  std::vector<int> blocks = {0, 1, 2, 3, 4};
  std::shuffle(blocks.begin(), blocks.end(), rng);
  for (int i = 0; i < kBlocks; ++i) set_geom_color(m, w.block_geom[blocks[i]], kBlockColors[colors[i]].rgba);
  auto color_of_block = [&](int slot) { return std::string(kBlockColors[colors[slot]].name); };

  std::vector<Spot> used;
  const double x0 = 0.32, x1 = 0.68, y0 = -0.26, y1 = 0.26;
  Spot s{};
  int n_distractors = variant ? 3 : 2;
  auto place_block = [&](int slot) {
    const int b = blocks[slot];
    if (!sample_spot(rng, used, w.block_half[b] * 1.5, x0, x1, y0, y1, s)) return false;
    scene.place_block(b, s.x, s.y, uniform(rng, -0.7, 0.7));
    return true;
  };

  switch (family) {
    case TaskFamily::kPickPlace: {
      const int plate = static_cast<int>(rng() % kPlates);
      std::vector<int> plate_colors = {0, 1, 2, 3};
      std::shuffle(plate_colors.begin(), plate_colors.end(), rng);
      for (int p = 0; p < kPlates; ++p) {
        set_geom_color(m, w.plate_geom[p], kPlateColors[plate_colors[p]].rgba);
        sample_spot(rng, used, kPlateRadius, x0, x1, y0, y1, s);
        scene.place_mocap(w.plate_mocap[p], s.x, s.y, 0.004, 0);
      }
      task.goal_plate = plate;
      task.target_block = blocks[0];
      place_block(0);
      task.instruction = "put the " + color_of_block(0) + " block on the " +
                         std::string(kPlateColors[plate_colors[plate]].name) + " plate";
      break;
    }
    case TaskFamily::kStack: {
      task.target_block = blocks[0];
      task.goal_block = blocks[1];
      place_block(1);
      place_block(0);
      task.instruction = "stack the " + color_of_block(0) + " block on the " + color_of_block(1) + " block";
      break;
    }
    case TaskFamily::kPutIn: {
      sample_spot(rng, used, kBasketHalf * 1.3, x0 + 0.04, x1 - 0.04, y0 + 0.04, y1 - 0.04, s);
      scene.place_mocap(w.basket_mocap, s.x, s.y, 0, uniform(rng, -0.3, 0.3));
      task.target_block = blocks[0];
      place_block(0);
      task.instruction = "put the " + color_of_block(0) + " block in the basket";
      break;
    }
    case TaskFamily::kDrawer: {
      const double cy = uniform(rng, -0.12, 0.12), cx = uniform(rng, 0.62, 0.66), yaw = uniform(rng, -0.2, 0.2);
      scene.place_mocap(w.cabinet_mocap, cx, cy, 0, yaw);
      used.push_back({cx + 0.11, cy, 0.2});  // the cabinet
      used.push_back({cx - 0.12, cy, 0.1});  // the drawer's travel and the hand's path
      n_distractors = variant ? 2 : 1;
      task.max_steps = 100;
      task.instruction = "open the drawer";
      break;
    }
  }
  const int first_distractor = family == TaskFamily::kStack ? 2 : (family == TaskFamily::kDrawer ? 0 : 1);
  for (int k = 0; k < n_distractors && first_distractor + k < kBlocks; ++k)
    if (place_block(first_distractor + k)) task.distractor_blocks.push_back(blocks[first_distractor + k]);

  scene.settle(0.3);
  if (task.target_block >= 0) task.target_rest_z = scene.body_pos(w.block_body[task.target_block])[2];
  return task;
}

namespace {
bool released(const Scene& scene, int geom) {
  return !scene.touching(scene.world().finger_geom[0], geom) && !scene.touching(scene.world().finger_geom[1], geom);
}
bool at_rest(const Scene& scene, int body) {
  const int dof = scene.model()->jnt_dofadr[scene.model()->body_jntadr[body]];
  const double* v = scene.data()->qvel + dof;
  return std::hypot(v[0], v[1], v[2]) < 0.05;
}
}  // namespace

bool task_done(const Scene& scene, const TaskInstance& task) {
  const World& w = scene.world();
  if (task.family == TaskFamily::kDrawer) return scene.drawer_opening() > kDrawerOpen;
  const int body = w.block_body[task.target_block], geom = w.block_geom[task.target_block];
  const auto p = scene.body_pos(body);
  const double half = w.block_half[task.target_block];
  if (!released(scene, geom) || !at_rest(scene, body)) return false;
  switch (task.family) {
    case TaskFamily::kPickPlace: {
      const auto plate = scene.body_pos(w.plate_body[task.goal_plate]);
      return std::hypot(p[0] - plate[0], p[1] - plate[1]) < kPlateRadius - 0.01 &&
             std::abs(p[2] - (kPlateTop + half)) < 0.012;
    }
    case TaskFamily::kStack: {
      const auto g = scene.body_pos(w.block_body[task.goal_block]);
      const double gh = w.block_half[task.goal_block];
      return std::hypot(p[0] - g[0], p[1] - g[1]) < gh && std::abs(p[2] - (g[2] + gh + half)) < 0.012 &&
             std::abs(g[2] - gh) < 0.01;
    }
    case TaskFamily::kPutIn: {
      const auto b = scene.body_pos(w.basket_body);
      const double yaw = scene.body_yaw(w.basket_body);
      const double dx = p[0] - b[0], dy = p[1] - b[1];
      const double lx = std::cos(yaw) * dx + std::sin(yaw) * dy, ly = -std::sin(yaw) * dx + std::cos(yaw) * dy;
      return std::abs(lx) < kBasketHalf && std::abs(ly) < kBasketHalf && p[2] < kBasketWall;
    }
    case TaskFamily::kDrawer:
      break;
  }
  return false;
}

std::string block_color_name(const Scene& scene, int block) {
  const float* rgba = scene.model()->geom_rgba + 4 * scene.world().block_geom[block];
  for (const Color& c : kBlockColors)
    if (std::equal(c.rgba, c.rgba + 4, rgba)) return c.name;
  return "?";
}

GoalRegion goal_region(const Scene& scene, const TaskInstance& task) {
  const World& w = scene.world();
  switch (task.family) {
    case TaskFamily::kPickPlace: {
      const auto p = scene.body_pos(w.plate_body[task.goal_plate]);
      return {p[0], p[1], 0.0, kPlateTop};
    }
    case TaskFamily::kStack: {
      const auto g = scene.body_pos(w.block_body[task.goal_block]);
      const double gh = w.block_half[task.goal_block];
      return {g[0], g[1], g[2] - gh, g[2] + gh};
    }
    case TaskFamily::kPutIn: {
      const auto b = scene.body_pos(w.basket_body);
      return {b[0], b[1], 0.0, kBasketWall};
    }
    case TaskFamily::kDrawer:
      break;
  }
  return {};
}

int nearest_block(const Scene& scene) {
  const World& w = scene.world();
  const Pose h = scene.hand();
  int nearest = 0;
  double best = 1e9;
  for (int b = 0; b < kBlocks; ++b) {
    const auto p = scene.body_pos(w.block_body[b]);
    const double d = std::hypot(p[0] - h.x, p[1] - h.y);
    if (d < best) best = d, nearest = b;
  }
  return nearest;
}

void update_metrics(const Scene& scene, const TaskInstance& task, int step, TaskMetrics& metrics) {
  const World& w = scene.world();
  if (!metrics.closed && scene.gripper_command() >= 0.5 && metrics.last_command < 0.5) {
    const Pose goal = task_geometry(scene, task).grasp, h = scene.hand();
    const double dx = h.x - goal.x, dy = h.y - goal.y, c = std::cos(goal.yaw), s = std::sin(goal.yaw);
    metrics.closed = true;
    metrics.close_offset = {c * dx + s * dy, -s * dx + c * dy, h.z - goal.z,
                            std::remainder(h.yaw - goal.yaw, 2 * M_PI)};
    if (task.family != TaskFamily::kDrawer) {
      const int nearest = nearest_block(scene);
      metrics.close_block = block_color_name(scene, nearest);
      metrics.close_on_target = nearest == task.target_block;
    }
  }
  metrics.last_command = scene.gripper_command();
  if (task.family == TaskFamily::kDrawer) {
    if (scene.fingers_hold(w.handle_geom)) metrics.grasped = true;
  } else {
    const int geom = w.block_geom[task.target_block];
    const double z = scene.body_pos(w.block_body[task.target_block])[2];
    if (z - task.target_rest_z >= 0.03 && scene.fingers_hold(geom)) metrics.grasped = true;
  }
  if (!metrics.success && task_done(scene, task)) {
    metrics.success = true;
    metrics.success_step = step;
  }
}

TaskGeometry task_geometry(const Scene& scene, const TaskInstance& task) {
  const World& w = scene.world();
  TaskGeometry g;
  if (task.family == TaskFamily::kDrawer) {
    const double* hp = scene.data()->geom_xpos + 3 * w.handle_geom;
    const double yaw = scene.body_yaw(w.cabinet_body);
    g.grasp = {hp[0], hp[1], hp[2] - 0.004, yaw};
    g.pull_dir = {-std::cos(yaw), -std::sin(yaw)};
    g.place = {hp[0] + 0.13 * g.pull_dir[0], hp[1] + 0.13 * g.pull_dir[1], g.grasp.z, yaw};
    return g;
  }
  const int b = task.target_block;
  const auto p = scene.body_pos(w.block_body[b]);
  const double half = w.block_half[b];
  // A cube grasps at any multiple of 90 degrees: take the one nearest the hand's yaw.
  const double block_yaw = scene.body_yaw(w.block_body[b]);
  const double hand_yaw = scene.hand().yaw;
  const double quarter = M_PI / 2;
  const double yaw = block_yaw + quarter * std::round((hand_yaw - block_yaw) / quarter);
  g.grasp = {p[0], p[1], std::max(p[2] - 0.004, 0.008), yaw};
  switch (task.family) {
    case TaskFamily::kPickPlace: {
      const auto plate = scene.body_pos(w.plate_body[task.goal_plate]);
      g.place = {plate[0], plate[1], kPlateTop + half + 0.012, yaw};
      break;
    }
    case TaskFamily::kStack: {
      const auto gb = scene.body_pos(w.block_body[task.goal_block]);
      g.place = {gb[0], gb[1], gb[2] + w.block_half[task.goal_block] + half + 0.01, yaw};
      break;
    }
    case TaskFamily::kPutIn: {
      const auto bk = scene.body_pos(w.basket_body);
      g.place = {bk[0], bk[1], kBasketWall + half + 0.01, yaw};
      break;
    }
    case TaskFamily::kDrawer:
      break;
  }
  return g;
}

}  // namespace fpc::sim
