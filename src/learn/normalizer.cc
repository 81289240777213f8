#include "learn/normalizer.h"

#include <algorithm>
#include <cmath>
#include <stdexcept>

namespace fpc::learn {

namespace {
double quantile(std::vector<double> v, double q) {
  std::sort(v.begin(), v.end());
  const double pos = q * static_cast<double>(v.size() - 1);
  const std::size_t lo = static_cast<std::size_t>(std::floor(pos)), hi = std::min(lo + 1, v.size() - 1);
  return v[lo] + (v[hi] - v[lo]) * (pos - static_cast<double>(lo));
}
}  // namespace

ActionStatistics ActionStatistics::compute(const std::vector<Action>& actions, std::int64_t trajectories) {
  if (actions.empty()) throw std::invalid_argument("action statistics: no actions");
  ActionStatistics s;
  s.transitions = static_cast<std::int64_t>(actions.size());
  s.trajectories = trajectories;
  for (int d = 0; d < kActionDim; ++d) {
    std::vector<double> v(actions.size());
    double sum = 0;
    for (std::size_t i = 0; i < actions.size(); ++i) sum += v[i] = actions[i][d];
    s.mean[d] = sum / static_cast<double>(v.size());
    double var = 0;
    for (double x : v) var += (x - s.mean[d]) * (x - s.mean[d]);
    s.std[d] = std::sqrt(var / static_cast<double>(v.size()));
    s.min[d] = *std::min_element(v.begin(), v.end());
    s.max[d] = *std::max_element(v.begin(), v.end());
    s.q01[d] = quantile(v, 0.01);
    s.q99[d] = quantile(v, 0.99);
  }
  return s;
}

nlohmann::json ActionStatistics::to_json(const std::string& dataset) const {
  auto arr = [](const std::array<double, kActionDim>& a) { return std::vector<double>(a.begin(), a.end()); };
  return {{dataset,
           {{"action",
             {{"mean", arr(mean)},
              {"std", arr(std)},
              {"min", arr(min)},
              {"max", arr(max)},
              {"q01", arr(q01)},
              {"q99", arr(q99)},
              {"mask", std::vector<bool>(mask.begin(), mask.end())}}},
            {"num_transitions", transitions},
            {"num_trajectories", trajectories}}}};
}

ActionStatistics ActionStatistics::from_json(const nlohmann::json& j) {
  if (!j.is_object() || j.empty()) throw std::invalid_argument("dataset_statistics.json: no dataset entry");
  const auto& e = j.begin().value();
  const auto& a = e.at("action");
  ActionStatistics s;
  auto read = [&](const char* key, std::array<double, kActionDim>& out) {
    const auto v = a.at(key).get<std::vector<double>>();
    if (v.size() != kActionDim)
      throw std::invalid_argument(std::string("dataset_statistics.json: '") + key + "' is not 7-D");
    std::copy(v.begin(), v.end(), out.begin());
  };
  read("mean", s.mean);
  read("std", s.std);
  read("min", s.min);
  read("max", s.max);
  read("q01", s.q01);
  read("q99", s.q99);
  const auto mask = a.at("mask").get<std::vector<bool>>();
  for (int d = 0; d < kActionDim; ++d) s.mask[d] = mask.at(d);
  s.transitions = e.value("num_transitions", 0);
  s.trajectories = e.value("num_trajectories", 0);
  return s;
}

Action ActionStatistics::normalize(const Action& a) const {
  Action n = a;
  for (int d = 0; d < kActionDim; ++d) {
    if (!mask[d]) continue;
    const double span = std::max(q99[d] - q01[d], 1e-8);
    n[d] = std::clamp(2.0 * (a[d] - q01[d]) / span - 1.0, -1.0, 1.0);
  }
  return n;
}

Action ActionStatistics::unnormalize(const Action& n) const {
  Action a = n;
  for (int d = 0; d < kActionDim; ++d) {
    if (mask[d]) {
      a[d] = 0.5 * (std::clamp(n[d], -1.0, 1.0) + 1.0) * (q99[d] - q01[d]) + q01[d];
    } else if (d == kGripper) {
      a[d] = n[d] > 0.5 ? 1.0 : 0.0;
    }
  }
  return a;
}

}  // namespace fpc::learn
