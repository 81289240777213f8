#include "runtime/eval_stats.h"

#include <algorithm>
#include <cmath>

namespace fpc::runtime {

double percentile(std::vector<double> v, double q) {
  if (v.empty()) return 0;
  std::sort(v.begin(), v.end());
  const double pos = q * static_cast<double>(v.size() - 1);
  const auto lo = static_cast<std::size_t>(std::floor(pos));
  const auto hi = std::min(lo + 1, v.size() - 1);
  return v[lo] + (v[hi] - v[lo]) * (pos - static_cast<double>(lo));
}

// Paired difference of task success (a - b) over shared (family, trial) seeds, with a normal
// 95% interval of the mean difference, and the discordant pair counts (McNemar).
nlohmann::json paired(const std::vector<int>& a, const std::vector<int>& b) {
  const std::size_t n = std::min(a.size(), b.size());
  if (n == 0) return nullptr;
  double sum = 0, sq = 0;
  int a_only = 0, b_only = 0;
  for (std::size_t i = 0; i < n; ++i) {
    const double d = a[i] - b[i];
    sum += d;
    sq += d * d;
    a_only += a[i] && !b[i];
    b_only += b[i] && !a[i];
  }
  const double mean = sum / static_cast<double>(n);
  const double var = n > 1 ? (sq - static_cast<double>(n) * mean * mean) / static_cast<double>(n - 1) : 0.0;
  const double half = 1.959963984540054 * std::sqrt(std::max(var, 0.0) / static_cast<double>(n));
  return {
      {"pairs", n}, {"difference", mean}, {"ci95", {mean - half, mean + half}}, {"a_only", a_only}, {"b_only", b_only}};
}

}  // namespace fpc::runtime
