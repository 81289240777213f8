// Dual-stream action fusion, paper Sec. 3.3, Algorithm 1, as written:
//   sim_k = p_k . p_0 / (|p_k| |p_0| + eps)          (6-D pose only)
//   s_k   = sigmoid(alpha * sim_k),  d_k = exp(-lambda k)
//   w_k   = max(0, (1 - beta) s_k d_k) / sum_j max(0, (1 - beta) s_j d_j)
//   p_hat = sum_k w_k p_k,  g_hat = sum_k (d_k / sum_j d_j) g_k
// The sums are accumulated in one pass, so no per-step storage is needed.
#include <cmath>
#include <limits>
#include <stdexcept>

#include "fusion/fuser.h"

namespace fpc {

namespace {
double pose_dot(const Action& a, const Action& b) {
  double s = 0;
  for (int i = 0; i < kPoseDim; ++i) s += a.v[i] * b.v[i];
  return s;
}

double pose_similarity(const Action& a, const Action& newest, double newest_norm, double eps) {
  return pose_dot(a, newest) / (std::sqrt(pose_dot(a, a)) * newest_norm + eps);
}
}  // namespace

Action fuse_dual_stream(std::span<const Action> predictions, double alpha, double lambda, double beta, double eps) {
  if (predictions.empty()) throw std::invalid_argument("fusion: no predictions for this step");
  const Action& newest = predictions[0];
  const double newest_norm = std::sqrt(pose_dot(newest, newest));
  Action fused;
  double weight_sum = 0, decay_sum = 0, gripper = 0;
  for (std::size_t k = 0; k < predictions.size(); ++k) {
    const Action& a = predictions[k];
    const double sim = pose_similarity(a, newest, newest_norm, eps);
    const double s = 1.0 / (1.0 + std::exp(-alpha * sim));
    const double d = std::exp(-lambda * static_cast<double>(k));
    const double w = std::max(0.0, (1.0 - beta) * s * d);
    for (int i = 0; i < kPoseDim; ++i) fused.v[i] += w * a.v[i];
    weight_sum += w;
    decay_sum += d;
    gripper += d * a.gripper();
  }
  for (int i = 0; i < kPoseDim; ++i) fused.v[i] /= weight_sum;
  fused.gripper() = gripper / decay_sum;
  return fused;
}

double pose_agreement(std::span<const Action> predictions, double eps) {
  if (predictions.size() < 2) return std::numeric_limits<double>::quiet_NaN();
  const Action& newest = predictions[0];
  const double newest_norm = std::sqrt(pose_dot(newest, newest));
  double sum = 0;
  for (std::size_t k = 1; k < predictions.size(); ++k) sum += pose_similarity(predictions[k], newest, newest_norm, eps);
  return sum / static_cast<double>(predictions.size() - 1);
}

}  // namespace fpc
