#include "sim/perturbation.h"

#include <cmath>
#include <stdexcept>

namespace fpc::sim {

PerturbConfig parse_perturb(const std::string& spec) {
  PerturbConfig c;
  if (spec == "0" || spec == "none" || spec.empty()) {
    c.min = c.max = 0;
    return c;
  }
  const auto colon = spec.find(':');
  try {
    if (colon == std::string::npos) {
      c.min = c.max = std::stod(spec);
    } else {
      c.min = std::stod(spec.substr(0, colon));
      c.max = std::stod(spec.substr(colon + 1));
    }
  } catch (const std::logic_error&) {
    throw std::invalid_argument("--perturb '" + spec + "': expected MIN:MAX metres, e.g. 0.01:0.1");
  }
  if (!(c.min >= 0 && c.max >= c.min && c.max <= 0.5))
    throw std::invalid_argument("--perturb '" + spec + "': need 0 <= MIN <= MAX <= 0.5");
  return c;
}

bool Perturber::draw(std::array<double, 3>& offset) {
  std::uniform_real_distribution<double> u(0.0, 1.0);
  if (!config_.enabled() || u(rng_) >= config_.probability) return false;
  const double magnitude = config_.min + (config_.max - config_.min) * u(rng_);
  double x, y, z;
  if (config_.vertical) {
    // A uniformly random direction on the sphere.
    z = 2 * u(rng_) - 1;
    const double phi = 2 * M_PI * u(rng_), r = std::sqrt(1 - z * z);
    x = r * std::cos(phi);
    y = r * std::sin(phi);
  } else {
    const double phi = 2 * M_PI * u(rng_);
    x = std::cos(phi);
    y = std::sin(phi);
    z = 0;
  }
  offset = {magnitude * x, magnitude * y, magnitude * z};
  return true;
}

}  // namespace fpc::sim
