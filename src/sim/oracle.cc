#include "sim/oracle.h"

#include <cmath>

namespace fpc::sim {

AxisDelta oracle_correction(const Scene& scene, const TaskInstance& task, GripperEvent next_event) {
  const TaskGeometry g = task_geometry(scene, task);
  const Pose& goal = next_event == GripperEvent::kClose ? g.grasp : g.place;
  const Pose h = scene.hand();
  return {goal.x - h.x, goal.y - h.y, goal.z - h.z, std::remainder(goal.yaw - h.yaw, 2 * M_PI)};
}

Answer oracle_answer(const Scene& scene, const TaskInstance& task, GripperEvent next_event,
                     const LanguageConfig& language) {
  return classify_delta(oracle_correction(scene, task, next_event), language);
}

}  // namespace fpc::sim
