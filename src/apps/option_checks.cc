#include "apps/option_checks.h"

#include <cmath>
#include <cstdio>
#include <limits>
#include <map>
#include <string>

namespace fpc::apps {

namespace {

struct Bounds {
  double lo, hi;
  bool lo_open = false;  // lo itself is refused
};

constexpr double kInf = std::numeric_limits<double>::infinity();

// By option name, wherever it appears. Options not named here keep their own checks.
const std::map<std::string, Bounds>& bounds() {
  static const std::map<std::string, Bounds> b = {
      {"--port", {0, 65535}},  // 0: any free port
      {"--window", {0, 10000}},
      {"--delta-g", {0, 1, true}},
      {"--noise", {0, 1}},
      {"--expert-noise", {0, 1}},
      {"--size", {16, 4096}},
      {"--image-size", {16, 4096}},
      {"--eps", {0, 1, true}},
      {"--alpha", {0, kInf}},
      {"--lambda", {0, kInf}},
      {"--beta", {0, 1}},
      {"--act-k", {0, kInf}},
      {"--history", {0, 100000}},
      {"--trials", {1, 100000000}},
      {"--episodes", {1, 100000000}},
      {"--jobs", {1, 4096}},
      {"--threads", {0, 4096}},
      {"--workers", {1, 4096}},
      {"--max-connections", {1, 100000}},
      {"--concurrency", {1, 4096}},
      {"--timeout", {0, 86400, true}},
      {"--policy-timeout", {0, 86400, true}},
      {"--retries", {0, 1000}},
      {"--policy-retries", {0, 1000}},
      {"--max-retries", {0, 1000}},
      {"--small-step", {0, 1}},
      {"--step-growth", {1, 100}},
      {"--large-step", {0, 1}},
      {"--max-translation", {0, 10, true}},
      {"--debounce", {0, 100000}},
      {"--lookahead", {0, 100000}},
      {"--hesitation-steps", {1, 100000}},
      {"--hesitation-motion", {0, 10}},
      {"--hesitation-agreement", {-1, 1}},
      {"--hesitation-cooldown", {1, 100000}},
      {"--after-grasp-steps", {1, 100000}},
      {"--after-grasp-closure", {0, 1}},
      {"--regrasp-open-steps", {1, 100000}},
      {"--regrasp-lift", {0, 1}},
      {"--regrasp-lift-steps", {0, 100000}},
      {"--max-regrasps", {0, 100000}},
      {"--replan", {1, 100000}},
      {"--sheets", {0, 1000}},
      {"--steps", {1, 100000000}},
      {"--batch", {1, 1000000}},
      {"--lr", {0, 10, true}},
      {"--perturb-fraction", {0, 1}},
      {"--episode-jump", {0, kInf, true}},
      {"--max-tries", {1, 1000}},
      {"--request-timeout", {0, 86400, true}},
      {"--http-threads", {1, 1024}},
      {"--max-body", {1, 1e12}},
      {"--max-pixels", {1, 1e12}},
  };
  return b;
}

// True when s is a number, all of it (what std::stod reads whole), with its value in v.
bool parse_number(const std::string& s, double& v) {
  if (s.empty()) return false;
  try {
    std::size_t used = 0;
    v = std::stod(s, &used);
    return used == s.size();
  } catch (const std::exception&) {
    return false;
  }
}

CLI::Validator checked(const std::string& name, const Bounds* b, bool floating) {
  return CLI::Validator(
      [name, b, floating](std::string& value) -> std::string {
        double v = 0;
        if (!parse_number(value, v)) return b ? "expected a number" : std::string();
        if (floating && !std::isfinite(v)) return "expected a finite number, not '" + value + "'";
        if (b && (v < b->lo || (b->lo_open && v == b->lo) || v > b->hi)) {
          char lo[32], hi[32];
          std::snprintf(lo, sizeof lo, "%g", b->lo);
          std::snprintf(hi, sizeof hi, "%g", b->hi);
          return "'" + value + "' is out of range: expected " + (b->lo_open ? "> " : ">= ") + lo +
                 (std::isinf(b->hi) ? std::string() : std::string(" and <= ") + hi);
        }
        return std::string();
      },
      "", "checked " + name);
}

void walk(CLI::App& app) {
  for (CLI::Option* opt : app.get_options()) {
    if (opt->get_lnames().empty() || opt->get_type_size() == 0) continue;  // positionals and flags
    const std::string name = "--" + opt->get_lnames().front();
    // A text option that shares a numeric option's name (inspect's --episodes 0-9,12) is its own.
    if (opt->get_type_name() == "TEXT") continue;
    const auto it = bounds().find(name);
    double v = 0;
    const std::string def = opt->get_default_str();
    const bool floating = parse_number(def, v) && def.find_first_of(".eE") != std::string::npos;
    if (it != bounds().end() || floating)
      opt->check(checked(name, it != bounds().end() ? &it->second : nullptr, floating || it != bounds().end()));
  }
  for (CLI::App* sub : app.get_subcommands([](CLI::App*) { return true; })) walk(*sub);
}

}  // namespace

void add_option_checks(CLI::App& app) { walk(app); }

}  // namespace fpc::apps
