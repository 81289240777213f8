#include "core/progress.h"

#include <unistd.h>

#include <cstdio>

namespace fpc {

Progress::Progress(std::string label, std::string unit, std::int64_t total)
    : label_(std::move(label)),
      unit_(std::move(unit)),
      total_(total),
      enabled_(::isatty(STDERR_FILENO) == 1),
      start_(std::chrono::steady_clock::now()),
      last_draw_(start_) {}

Progress::~Progress() { finish(); }

void Progress::update(std::int64_t done) {
  done_ = done;
  if (!enabled_) return;
  const auto now = std::chrono::steady_clock::now();
  if (now - last_draw_ < std::chrono::milliseconds(200)) return;
  last_draw_ = now;
  draw(false);
}

void Progress::finish() {
  if (finished_) return;
  finished_ = true;
  if (enabled_) draw(true);
}

void Progress::draw(bool final) {
  const double elapsed = std::chrono::duration<double>(std::chrono::steady_clock::now() - start_).count();
  const double rate = elapsed > 0 ? static_cast<double>(done_) / elapsed : 0.0;
  char eta[32] = "?";
  if (total_ > 0 && rate > 0) std::snprintf(eta, sizeof eta, "%.0fs", static_cast<double>(total_ - done_) / rate);
  if (total_ > 0)
    std::fprintf(stderr, "\r%s: %lld/%lld %s, %.1f %s/s, ETA %s   ", label_.c_str(), static_cast<long long>(done_),
                 static_cast<long long>(total_), unit_.c_str(), rate, unit_.c_str(), final ? "0s" : eta);
  else
    std::fprintf(stderr, "\r%s: %lld %s, %.1f %s/s   ", label_.c_str(), static_cast<long long>(done_), unit_.c_str(),
                 rate, unit_.c_str());
  if (final) std::fprintf(stderr, "\n");
  std::fflush(stderr);
}

}  // namespace fpc
