// The oracle: at any step, the ideal correction from privileged state, the pose the hand must
// reach for the next gripper change (grasp for a close, release at the goal for an open) minus
// the hand's pose, in the paper's four axes [dx, dy, dz, drz]. Rendered through the answer
// renderer it is the answer a perfect supervisor gives; the runtime uses it as the upper-bound
// supervisor backend.
#pragma once

#include "sim/tasks.h"
#include "supervisor/answer.h"
#include "supervisor/prompt.h"

namespace fpc::sim {

AxisDelta oracle_correction(const Scene& scene, const TaskInstance& task, GripperEvent next_event);
// The oracle's answer: "Yes." when the hand is within the language's delta_small of the ideal
// pose on every axis, else "No." with the clauses of the correction.
Answer oracle_answer(const Scene& scene, const TaskInstance& task, GripperEvent next_event,
                     const LanguageConfig& language = {});

}  // namespace fpc::sim
