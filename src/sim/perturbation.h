// Motion disturbance (paper Sec. 4.5 ablation): a random end-effector offset with magnitude in
// [min, max] metres, applied to the hand's target at chosen moments (by default the step before a
// gripper change), seeded. The servos carry the hand to the offset pose within the step.
#pragma once

#include <array>
#include <cstdint>
#include <random>
#include <string>

namespace fpc::sim {

struct PerturbConfig {
  double min = 0.01, max = 0.1;  // metres
  double probability = 1.0;      // of disturbing each eligible moment
  bool vertical = false;         // also along z (downward offsets are clipped at the table)
  bool enabled() const { return max > 0; }
};

// "MIN:MAX" (e.g. 0.01:0.1) or "0" for none. Throws std::invalid_argument.
PerturbConfig parse_perturb(const std::string& spec);

class Perturber {
 public:
  Perturber(const PerturbConfig& config, std::uint64_t seed)
      : config_(config), rng_(seed * 0x9E3779B97F4A7C15ull + 5) {}
  // Whether to disturb this eligible moment, and the offset (dx, dy, dz) if so.
  bool draw(std::array<double, 3>& offset);
  const PerturbConfig& config() const { return config_; }

 private:
  PerturbConfig config_;
  std::mt19937_64 rng_;
};

}  // namespace fpc::sim
