// The failure taxonomy of the tabletop suite (issue 50, section 1): why a failed episode failed,
// one class an episode, read from privileged state (MuJoCo's contacts between the two fingers and
// the objects, the objects' poses) by an observer of every step and classified when the episode
// ends. The classes, their names and their order of precedence are the LIBERO eval's
// (python/fpc/libero/taxonomy.py); the rules, adapted to this suite, are in docs/manual/eval.md.
//
// "The task's object" is the block the instruction names (the drawer: its handle, and the drawer
// it moves); "its target" the plate, the basket or the block to stack on. Held: both fingers touch
// the object's geom while the gripper is commanded closed, kHoldSteps steps in a row; a hold ends
// at the first of kLostSteps steps in a row without that. Objects are the blocks on the table and,
// in the drawer family, the handle.
#pragma once

#include <array>
#include <optional>
#include <string>
#include <vector>

#include "sim/tasks.h"
#include "sim/taxonomy_classes.h"

namespace fpc::sim {

inline constexpr int kHoldSteps = 3;        // steps in a row both fingers touch an object while closed: a hold
inline constexpr int kLostSteps = 3;        // steps in a row without: the hold ended (at the first of them)
inline constexpr double kCarried = 0.03;    // m the object moved while held for it to have been carried
inline constexpr double kNearXy = 0.05;     // m between the object's middle and its target's in x and y
inline constexpr double kAbove = 0.15;      // m: the object's bottom at most this over the target's top
inline constexpr double kMoved = 0.03;      // m an object moved while not held: pushed away
inline constexpr double kTipped = 45.0;     // degrees its up axis turned while not held: knocked over
inline constexpr double kSettled = 0.001;   // m a step: an object let go has come to rest
inline constexpr double kNearlyOpen = 0.5;  // of the drawer's goal opening: nearly open

// Per-episode state: constructed once the task is set up, observe() after every step, classify()
// at the end.
class FailureObserver {
 public:
  FailureObserver(const Scene& scene, const TaskInstance& task);
  // The step just taken; reads the commanded gripper and, while closed or a hold is under way,
  // the contact list.
  void observe(const Scene& scene);
  // `stopped`: the controller ended the episode before its step limit.
  FailureReading classify(const Scene& scene, bool success, int steps, int max_steps, bool stopped) const;

 private:
  struct Object {
    int geom = -1, body = -1;
    std::string name;
    int run = 0, free = 0;  // steps in a row held, and not held
    bool holding = false;
  };
  // The task's object's holds, and where it was when it last came to rest.
  struct Track {
    bool at_rest = true;  // false: let go, not yet at rest
    std::array<double, 3> rest_pos{}, rest_up{}, prev{};
    std::array<double, 3> hold_from{};
    double hold_far = 0;
    int held_steps = 0, slip_step = -1, placed_step = -1;
    bool knocked = false;
  };
  static constexpr std::size_t kMaxObjects = 1 + kBlocks;  // the handle and every block
  bool moved_from_rest(const Track& k, const Scene& scene) const;
  // The task's object's hold ends at `step` (its first step not held) with the object at `pos`.
  void end_hold(Track& k, const Scene& scene, int step, const std::array<double, 3>& pos) const;
  bool away_from_target(const Scene& scene, const std::array<double, 3>& pos) const;

  TaskInstance task_;
  std::vector<Object> objects_;  // the task's object first
  Track track_;
  int target_body_ = -1;  // a target that can move (stack's block): its body and pose at the start
  std::array<double, 3> target_pos_{}, target_up_{};
  std::vector<bool> closed_;  // the gripper command at each step
  int t_ = 0, first_close_ = -1;
  std::string held_other_;
  bool pending_ = false;  // a hold under way or starting: read the contacts even with the gripper open
  double cost_s_ = 0;
};

}  // namespace fpc::sim
