// `fpc eval compare`: configurations of different eval runs, paired by (task, scene seed).
#include <filesystem>
#include <fstream>
#include <map>
#include <set>
#include <stdexcept>

#include "core/strings.h"
#include "runtime/eval.h"
#include "runtime/eval_stats.h"

namespace fpc::runtime {

namespace fs = std::filesystem;

namespace {

// One run's successes by configuration, keyed by (task, scene seed).
using Trials = std::map<std::pair<std::string, std::uint64_t>, int>;

Trials read_trials(const std::string& dir, const std::string& config) {
  const fs::path file = fs::path(dir) / "episodes.jsonl";
  std::ifstream f(file);
  if (!f) throw std::invalid_argument("eval compare: '" + file.string() + "' cannot be read (not an fpc eval output)");
  Trials out;
  std::string line;
  int n = 0;
  std::set<std::string> configs;
  while (std::getline(f, line)) {
    ++n;
    try {
      const nlohmann::json row = nlohmann::json::parse(line);
      const std::string c = row.at("config").get<std::string>();
      configs.insert(c);
      if (c != config) continue;
      out[{row.at("task").get<std::string>(), row.at("seed").get<std::uint64_t>()}] = row.at("success").get<bool>();
    } catch (const nlohmann::json::exception& e) {
      throw std::invalid_argument("eval compare: '" + file.string() + "' line " + std::to_string(n) + ": " + e.what());
    }
  }
  if (out.empty())
    throw std::invalid_argument("eval compare: '" + file.string() + "' has no episodes of configuration '" + config +
                                "' (it has: " + join({configs.begin(), configs.end()}) + ")");
  return out;
}

std::pair<std::string, std::string> split_spec(const std::string& spec) {
  const auto colon = spec.rfind(':');
  if (colon == std::string::npos || colon == 0 || colon + 1 == spec.size())
    throw std::invalid_argument("eval compare: '" + spec + "': expected DIR:CONFIG");
  return {spec.substr(0, colon), spec.substr(colon + 1)};
}

}  // namespace

nlohmann::json compare_evals(const std::vector<std::string>& pairs, const std::vector<std::string>& drop_runs) {
  if (pairs.empty() && drop_runs.empty()) throw std::invalid_argument("eval compare: no --pair and no --drop");
  nlohmann::json out = {{"pairs", nlohmann::json::array()}};
  std::vector<int> all_a, all_b;
  for (const std::string& pair : pairs) {
    const auto comma = pair.find(',');
    if (comma == std::string::npos)
      throw std::invalid_argument("eval compare --pair '" + pair + "': expected A_DIR:A_CONFIG,B_DIR:B_CONFIG");
    const std::string a_spec = pair.substr(0, comma), b_spec = pair.substr(comma + 1);
    const auto [a_dir, a_config] = split_spec(a_spec);
    const auto [b_dir, b_config] = split_spec(b_spec);
    const Trials a = read_trials(a_dir, a_config), b = read_trials(b_dir, b_config);
    std::vector<int> va, vb;
    for (const auto& [key, success] : a) {
      const auto it = b.find(key);
      if (it == b.end()) continue;
      va.push_back(success);
      vb.push_back(it->second);
    }
    if (va.empty())
      throw std::invalid_argument("eval compare: '" + a_spec + "' and '" + b_spec +
                                  "' share no (task, scene seed) trial");
    nlohmann::json row = paired(va, vb);
    row["a"] = a_spec;
    row["b"] = b_spec;
    row["a_rate"] = std::accumulate(va.begin(), va.end(), 0.0) / static_cast<double>(va.size());
    row["b_rate"] = std::accumulate(vb.begin(), vb.end(), 0.0) / static_cast<double>(vb.size());
    out["pairs"].push_back(row);
    all_a.insert(all_a.end(), va.begin(), va.end());
    all_b.insert(all_b.end(), vb.begin(), vb.end());
  }
  if (!pairs.empty()) out["pooled"] = paired(all_a, all_b);
  if (!drop_runs.empty()) {
    // Per trial: FPC's loss under disturbance and no supervisor's, paired by (task, seed).
    std::vector<std::pair<int, int>> units;
    for (const std::string& dir : drop_runs) {
      const Trials f = read_trials(dir, "fpc"), fp = read_trials(dir, "fpc+perturb"),
                   n = read_trials(dir, "no-supervisor"), np = read_trials(dir, "no-supervisor+perturb");
      for (const auto& [key, success] : f)
        if (fp.count(key) && n.count(key) && np.count(key))
          units.emplace_back(success - fp.at(key), n.at(key) - np.at(key));
    }
    if (units.empty())
      throw std::invalid_argument("eval compare: the --drop runs share no trial across their configurations");
    // The mean drops (FPC's, no supervisor's) over the trials `pick` names.
    auto drops = [&](const std::vector<std::size_t>& pick) {
      double a = 0, b = 0;
      for (std::size_t i : pick) a += units[i].first, b += units[i].second;
      const double m = static_cast<double>(pick.size());
      return std::pair<double, double>{a / m, b / m};
    };
    std::vector<std::size_t> pick(units.size());
    std::iota(pick.begin(), pick.end(), std::size_t{0});
    const auto [fpc_drop, nosup_drop] = drops(pick);
    std::mt19937_64 rng(0);
    std::uniform_int_distribution<std::size_t> draw(0, units.size() - 1);
    std::vector<double> ratios;
    for (int r = 0; r < 10000; ++r) {
      for (auto& i : pick) i = draw(rng);
      const auto [a, b] = drops(pick);
      if (b > 0) ratios.push_back(a / b);
    }
    std::sort(ratios.begin(), ratios.end());
    nlohmann::json drop = {{"runs", drop_runs},
                           {"trials", units.size()},
                           {"fpc", fpc_drop},
                           {"no-supervisor", nosup_drop},
                           {"ratio", nosup_drop > 0 ? nlohmann::json(fpc_drop / nosup_drop) : nlohmann::json(nullptr)}};
    if (!ratios.empty()) drop["ratio_ci95"] = {percentile(ratios, 0.025), percentile(ratios, 0.975)};
    drop["bootstrap_resamples"] = ratios.size();
    out["disturbance_drop"] = drop;
  }
  return out;
}

}  // namespace fpc::runtime
