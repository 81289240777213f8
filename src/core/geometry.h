// Small rotation helpers for turning dataset state poses into a yaw (rotation about base z).
#pragma once

#include <cmath>

namespace fpc {

inline double wrap_angle(double a) {
  a = std::remainder(a, 2.0 * M_PI);
  return a;
}

// Yaw of a quaternion (x, y, z, w), ZYX convention.
inline double yaw_from_quaternion(double x, double y, double z, double w) {
  return std::atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z));
}

// Yaw of an axis-angle vector (rx, ry, rz): angle |r| about r / |r|, via its rotation matrix.
inline double yaw_from_axis_angle(double rx, double ry, double rz) {
  const double angle = std::sqrt(rx * rx + ry * ry + rz * rz);
  if (angle < 1e-12) return 0.0;
  const double half = 0.5 * angle, s = std::sin(half) / angle;
  return yaw_from_quaternion(rx * s, ry * s, rz * s, std::cos(half));
}

}  // namespace fpc
