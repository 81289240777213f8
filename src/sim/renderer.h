// Offscreen rendering of a Scene with MuJoCo's renderer on OSMesa (software GL, headless).
// libOSMesa (which pulls in LLVM, ~18 ms to load) is opened with dlopen on first use, so only
// commands that render pay for it; it is loaded RTLD_GLOBAL so MuJoCo's GL loader finds it.
// Link neither EGL nor GLX into the same program: MuJoCo's loader would pick the wrong one.
#pragma once

#include <cstdint>
#include <memory>
#include <vector>

#include "sim/world.h"

namespace fpc::sim {

struct Image {
  int width = 0, height = 0;
  std::vector<std::uint8_t> rgb;  // top row first
};

class Renderer {
 public:
  // One renderer per thread: it owns an OSMesa context made current on this thread.
  Renderer(const World& world, int width, int height);
  ~Renderer();
  Renderer(const Renderer&) = delete;
  Renderer& operator=(const Renderer&) = delete;

  // Renders camera `camera` (a model camera id) of the scene.
  void render(const Scene& scene, int camera, Image& out);
  int width() const { return width_; }
  int height() const { return height_; }

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
  int width_, height_;
};

}  // namespace fpc::sim
