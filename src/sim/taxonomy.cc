#include "sim/taxonomy.h"

#include <algorithm>
#include <chrono>
#include <cmath>

namespace fpc::sim {

namespace {

using Vec3 = std::array<double, 3>;

Vec3 position(const Scene& scene, int body) { return scene.body_pos(body); }

// The body's up axis in the world (the third column of its rotation).
Vec3 up_axis(const Scene& scene, int body) {
  const double* m = scene.data()->xmat + 9 * body;
  return {m[2], m[5], m[8]};
}

double distance(const Vec3& a, const Vec3& b) { return std::hypot(a[0] - b[0], a[1] - b[1], a[2] - b[2]); }

double tilt_degrees(const Vec3& a, const Vec3& b) {
  const double c = std::clamp(a[0] * b[0] + a[1] * b[1] + a[2] * b[2], -1.0, 1.0);
  return std::acos(c) * 180.0 / M_PI;
}

}  // namespace

FailureObserver::FailureObserver(const Scene& scene, const TaskInstance& task) : task_(task) {
  const World& w = scene.world();
  auto add_block = [&](int b) {
    objects_.push_back({w.block_geom[b], w.block_body[b], block_color_name(scene, b) + " block"});
  };
  if (task.family == TaskFamily::kDrawer) {
    objects_.push_back({w.handle_geom, w.drawer_body, "drawer handle"});  // the drawer moves with it
  } else {
    add_block(task.target_block);
  }
  if (task.goal_block >= 0) add_block(task.goal_block);  // held, it is a wrong object: the goal does not move it
  for (int b : task.distractor_blocks) add_block(b);
  const int body = objects_.front().body;
  track_.rest_pos = track_.prev = position(scene, body);
  track_.rest_up = up_axis(scene, body);
  if (task.goal_block >= 0) {
    target_body_ = w.block_body[task.goal_block];
    target_pos_ = position(scene, target_body_);
    target_up_ = up_axis(scene, target_body_);
  }
  closed_.reserve(static_cast<std::size_t>(task.max_steps));
}

bool FailureObserver::moved_from_rest(const Track& k, const Scene& scene) const {
  if (!k.at_rest) return false;
  const int body = objects_.front().body;
  return tilt_degrees(k.rest_up, up_axis(scene, body)) > kTipped ||
         distance(k.rest_pos, position(scene, body)) > kMoved;
}

bool FailureObserver::away_from_target(const Scene& scene, const Vec3& pos) const {
  if (task_.family == TaskFamily::kDrawer) return true;  // a drawer at its goal has ended the episode
  const GoalRegion g = goal_region(scene, task_);
  return std::hypot(pos[0] - g.x, pos[1] - g.y) > kNearXy;
}

void FailureObserver::end_hold(Track& k, const Scene& scene, int step, const Vec3& pos) const {
  const bool closed = step >= 0 && step < static_cast<int>(closed_.size()) && closed_[static_cast<std::size_t>(step)];
  if (closed && away_from_target(scene, pos)) {  // lost from a closed hand: a slip
    if (k.slip_step < 0) k.slip_step = step;
    k.placed_step = -1;
  } else {
    k.placed_step = k.hold_far >= kCarried ? step : -1;
  }
}

void FailureObserver::observe(const Scene& scene) {
  const auto t0 = std::chrono::steady_clock::now();
  const int t = t_++;
  const bool closed = scene.gripper_command() >= 0.5;
  closed_.push_back(closed);
  if (closed && first_close_ < 0) first_close_ = t;
  bool started = false, ended = false, held = false;  // the task's object's, this step
  // An open gripper holds nothing: with no hold under way either, the contacts are not read (most
  // steps of most episodes).
  if (closed || pending_) {
    const World& w = scene.world();
    const mjData* d = scene.data();
    std::array<unsigned, kMaxObjects> touch{};  // per object: bit 1 the left finger touches it, bit 2 the right
    if (closed)
      for (int i = 0; i < d->ncon; ++i) {
        const int g1 = d->contact[i].geom1, g2 = d->contact[i].geom2;
        const unsigned side = (g1 == w.finger_geom[0] || g2 == w.finger_geom[0])   ? 1u
                              : (g1 == w.finger_geom[1] || g2 == w.finger_geom[1]) ? 2u
                                                                                   : 0u;
        if (!side) continue;
        for (std::size_t o = 0; o < objects_.size(); ++o)
          if (g1 == objects_[o].geom || g2 == objects_[o].geom) touch[o] |= side;
      }
    pending_ = false;
    for (std::size_t o = 0; o < objects_.size(); ++o) {
      Object& ob = objects_[o];
      const bool now = touch[o] == 3u;
      ob.run = now ? ob.run + 1 : 0;
      ob.free = now ? 0 : ob.free + 1;
      const bool starts = !ob.holding && ob.run >= kHoldSteps, ends = ob.holding && ob.free >= kLostSteps;
      ob.holding = (ob.holding || starts) && !ends;
      pending_ = pending_ || ob.holding || ob.run > 0;
      if (o == 0) {
        started = starts, ended = ends, held = now;
      } else if (starts && held_other_.empty()) {
        held_other_ = ob.name;
      }
    }
  }
  const Object& ob = objects_.front();
  Track& k = track_;
  if (started) {
    k.knocked = k.knocked || moved_from_rest(k, scene);
    k.at_rest = false;
    k.hold_from = position(scene, ob.body);
    k.hold_far = 0;
    k.held_steps += kHoldSteps;
  } else if (ended) {
    k.prev = position(scene, ob.body);
    end_hold(k, scene, t - kLostSteps + 1, k.prev);
  } else if (ob.holding) {
    k.held_steps += held;
    k.hold_far = std::max(k.hold_far, distance(position(scene, ob.body), k.hold_from));
  } else if (!k.at_rest) {  // let go: where it comes to rest
    const Vec3 pos = position(scene, ob.body);
    if (distance(pos, k.prev) < kSettled) {
      k.at_rest = true;
      k.rest_pos = pos;
      k.rest_up = up_axis(scene, ob.body);
    }
    k.prev = pos;
  }
  cost_s_ += std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

FailureReading FailureObserver::classify(const Scene& scene, bool success, int steps, int max_steps,
                                         bool stopped) const {
  const World& w = scene.world();
  const Object& ob = objects_.front();
  Track k = track_;
  const Vec3 pos = position(scene, ob.body);
  bool holding = ob.holding;
  if (holding && ob.free > 0) {  // a hold ending in the last steps ends at its first free step
    end_hold(k, scene, t_ - ob.free, pos);
    holding = false;
  }
  FailureReading r;
  FailureFacts& f = r.facts;
  if (!holding) k.knocked = k.knocked || moved_from_rest(k, scene);
  if (k.knocked) {
    f.knocked = ob.name;
  } else if (target_body_ >= 0 && (distance(position(scene, target_body_), target_pos_) > kMoved ||
                                   tilt_degrees(target_up_, up_axis(scene, target_body_)) > kTipped)) {
    f.knocked = objects_[1].name;  // the block to stack on
  }
  if (task_.family == TaskFamily::kDrawer) {
    const double opening = scene.drawer_opening();
    f.goal_gap_m = std::max(0.0, kDrawerOpen - opening);
    f.nearly_met = !success && opening >= kNearlyOpen * kDrawerOpen;
  } else {
    const GoalRegion g = goal_region(scene, task_);
    const double bottom = pos[2] - w.block_half[task_.target_block];
    f.goal_gap_m = std::hypot(pos[0] - g.x, pos[1] - g.y);
    f.nearly_met = !success && f.goal_gap_m <= kNearXy && g.bottom - 0.01 <= bottom && bottom <= g.top + kAbove;
  }
  f.goal_gap_m = std::round(f.goal_gap_m * 1e4) / 1e4;
  f.object = ob.name;
  f.first_close_step = first_close_;
  f.held_steps = k.held_steps;
  f.held_other = held_other_;
  f.slip_step = k.slip_step;
  f.placed_step = k.placed_step;
  f.held_at_end = holding;
  f.observe_ms = 1000 * cost_s_ / std::max(t_, 1);
  if (success) return r;
  // Every family of the suite needs a grasp: the drawer opens only by its handle, pulled.
  const bool held_any = k.held_steps > 0 || !held_other_.empty();
  if (first_close_ < 0)
    r.failure = FailureClass::kNeverClosed;
  else if (!held_any)
    r.failure = FailureClass::kClosedOnNothing;
  else if (!held_other_.empty() && k.held_steps == 0)
    r.failure = FailureClass::kWrongObject;
  else if (k.slip_step >= 0)
    r.failure = FailureClass::kDropped;
  else if (k.placed_step >= 0 && !holding)
    r.failure = FailureClass::kWrongPlace;
  else if (!f.knocked.empty())
    r.failure = FailureClass::kKnockedOver;
  else if (f.nearly_met && steps >= max_steps && !stopped)
    r.failure = FailureClass::kNearlyMet;
  else
    r.failure = FailureClass::kOther;
  return r;
}

}  // namespace fpc::sim
