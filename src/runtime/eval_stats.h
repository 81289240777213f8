// The statistics eval's summaries and `fpc eval compare` share (eval.cc, eval_compare.cc).
#pragma once

#include <nlohmann/json.hpp>
#include <vector>

namespace fpc::runtime {

// The q-quantile (0..1) of `v`, linear between order statistics; 0 when empty.
double percentile(std::vector<double> v, double q);

// Paired difference of task success (a - b) over shared (family, trial) seeds, with a normal
// 95% interval of the mean difference, and the discordant pair counts (McNemar).
nlohmann::json paired(const std::vector<int>& a, const std::vector<int>& b);

}  // namespace fpc::runtime
