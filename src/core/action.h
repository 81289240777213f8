// The action convention of the whole project (docs/design.md): a 7-D end-effector delta in the
// robot base frame, [dx, dy, dz, drx, dry, drz, g], metres and radians, g in [0, 1] with
// 1 = closed. Datasets with other conventions are converted at the edges.
#pragma once

#include <array>
#include <cstddef>
#include <span>

namespace fpc {

inline constexpr int kActionDim = 7;
inline constexpr int kPoseDim = 6;
inline constexpr int kGripper = 6;

// Indices of the four axes the supervisor's language speaks about (paper Sec. 3.4).
inline constexpr int kDx = 0, kDy = 1, kDz = 2, kDrz = 5;

struct Action {
  std::array<double, kActionDim> v{};

  double& operator[](std::size_t i) { return v[i]; }
  double operator[](std::size_t i) const { return v[i]; }
  std::span<const double, kPoseDim> pose() const { return std::span<const double, kPoseDim>(v.data(), kPoseDim); }
  double gripper() const { return v[kGripper]; }
  double& gripper() { return v[kGripper]; }

  friend bool operator==(const Action&, const Action&) = default;
};

inline Action operator+(Action a, const Action& b) {
  for (int i = 0; i < kActionDim; ++i) a.v[i] += b.v[i];
  return a;
}

}  // namespace fpc
