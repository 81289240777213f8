// Progress of a long-running command on a terminal: done/total, items/s, ETA, redrawn in place
// at most five times a second. Quiet when standard error is not a terminal.
#pragma once

#include <chrono>
#include <cstdint>
#include <string>

namespace fpc {

class Progress {
 public:
  Progress(std::string label, std::string unit, std::int64_t total);
  ~Progress();  // finishes the line
  void update(std::int64_t done);
  void finish();
  bool enabled() const { return enabled_; }

 private:
  void draw(bool final);
  std::string label_, unit_;
  std::int64_t total_, done_ = 0;
  bool enabled_, finished_ = false;
  std::chrono::steady_clock::time_point start_, last_draw_;
};

}  // namespace fpc
