// The failure taxonomy's classes and an episode's reading (sim/taxonomy.h), apart from what reads
// them, with no MuJoCo: `fpc eval merge` checks a shard's rows against them (runtime/eval_rows.cc,
// fuzzed without MuJoCo), and runtime's Env carries a reading in its Outcome.
#pragma once

#include <optional>
#include <string>
#include <vector>

namespace fpc::sim {

// In their order of precedence: an episode gets the first whose rule holds; a success gets none.
// The names are the LIBERO eval's (python/fpc/libero/taxonomy.py).
enum class FailureClass {
  kNeverClosed,
  kClosedOnNothing,
  kWrongObject,
  kDropped,
  kWrongPlace,
  kKnockedOver,
  kNearlyMet,
  kOther,
};

// Every class's name, in order of precedence.
inline const std::vector<std::string>& failure_class_names() {
  static const std::vector<std::string> names = {
      "never closed", "closed on nothing",       "wrong object", "dropped", "wrong place",
      "knocked over", "out of time, nearly met", "other"};
  return names;
}
inline std::string to_string(FailureClass c) { return failure_class_names()[static_cast<std::size_t>(c)]; }

inline constexpr const char* kNotClassified = "not classified";  // a row of a log from before the taxonomy

// What a class rests on (episodes.jsonl's failure_facts). Steps count from 0; -1: none.
struct FailureFacts {
  std::string object;         // the task's object: "red block", "drawer handle"
  int first_close_step = -1;  // the gripper first commanded closed
  int held_steps = 0;         // steps the task's object was held
  std::string held_other;     // the first other object held ("" none)
  int slip_step = -1;         // the task's object lost with the gripper still closed, away from its target
  int placed_step = -1;       // its last hold ended (opened, or lost near the target) after carrying it
  bool held_at_end = false;
  std::string knocked;  // the object knocked over or pushed away ("" none)
  // The task's object's middle from its target's in x and y (the drawer: how much further it must
  // open), m, at the end.
  double goal_gap_m = 0;
  bool nearly_met = false;
  double observe_ms = 0;  // the observer's own mean cost a step
};

struct FailureReading {
  std::optional<FailureClass> failure;  // none: the episode succeeded
  FailureFacts facts;
};

}  // namespace fpc::sim
