#include "fusion/fusion_config.h"

#include <cmath>
#include <stdexcept>

namespace fpc {

namespace {
struct MethodName {
  FusionMethod method;
  const char* name;
};
constexpr MethodName kMethodNames[] = {
    {FusionMethod::kDualStream, "dual-stream"},
    {FusionMethod::kLatest, "latest"},
    {FusionMethod::kMean, "mean"},
    {FusionMethod::kNoDecay, "no-decay"},
    {FusionMethod::kAct, "act"},
    {FusionMethod::kAdaptive, "adaptive"},
};

void require(bool ok, const std::string& message) {
  if (!ok) throw std::invalid_argument("fusion config: " + message);
}
}  // namespace

void FusionConfig::validate() const {
  // CogACT's adaptive ensemble defaults to alpha = 0 (equal weights); the sigmoid needs alpha > 0.
  if (method == FusionMethod::kAdaptive)
    require(std::isfinite(alpha) && alpha >= 0, "alpha must be >= 0, got " + std::to_string(alpha));
  else
    require(std::isfinite(alpha) && alpha > 0, "alpha must be > 0, got " + std::to_string(alpha));
  require(std::isfinite(lambda) && lambda >= 0, "lambda must be >= 0, got " + std::to_string(lambda));
  require(std::isfinite(beta) && beta >= 0 && beta < 1, "beta must be in [0, 1), got " + std::to_string(beta));
  require(std::isfinite(eps) && eps >= 0, "eps must be >= 0, got " + std::to_string(eps));
  require(history >= 0, "history must be >= 1 (or 0 for the chunk length), got " + std::to_string(history));
  require(std::isfinite(act_k) && act_k >= 0, "act_k must be >= 0, got " + std::to_string(act_k));
}

std::string_view to_string(FusionMethod method) {
  for (const auto& m : kMethodNames)
    if (m.method == method) return m.name;
  return "unknown";
}

FusionMethod parse_fusion_method(std::string_view name) {
  for (const auto& m : kMethodNames)
    if (name == m.name) return m.method;
  std::string all;
  for (const auto& m : kMethodNames) all += (all.empty() ? "" : ", ") + std::string(m.name);
  throw std::invalid_argument("unknown fusion method '" + std::string(name) + "' (expected one of: " + all + ")");
}

const std::vector<std::string>& fusion_method_names() {
  static const std::vector<std::string> names = [] {
    std::vector<std::string> v;
    for (const auto& m : kMethodNames) v.emplace_back(m.name);
    return v;
  }();
  return names;
}

}  // namespace fpc
