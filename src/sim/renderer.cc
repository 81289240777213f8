#include "sim/renderer.h"

#include <dlfcn.h>

#include <algorithm>
#include <cstdlib>
#include <stdexcept>
#include <string>

namespace fpc::sim {

namespace {

// The few OSMesa entry points fpc calls (GL/osmesa.h types, spelled out to avoid linking it).
using OSMesaContext = void*;
constexpr unsigned kOSMesaRGBA = 0x1908;      // GL_RGBA
constexpr unsigned kGLUnsignedByte = 0x1401;  // GL_UNSIGNED_BYTE
struct OSMesa {
  OSMesaContext (*create)(unsigned format, int depth, int stencil, int accum, OSMesaContext share);
  unsigned char (*make_current)(OSMesaContext, void* buffer, unsigned type, int width, int height);
  void (*destroy)(OSMesaContext);
};

const OSMesa& osmesa() {
  static const OSMesa api = [] {
    // llvmpipe's worker threads cost more than they give at 128x128 (1.2 ms a frame without them,
    // 1.7 ms with two): render on the calling thread unless the user says otherwise.
    setenv("LP_NUM_THREADS", "0", /*overwrite=*/0);
    void* h = nullptr;
    for (const char* name : {"libOSMesa.so.8", "libOSMesa.so.6", "libOSMesa.so"})
      if ((h = ::dlopen(name, RTLD_NOW | RTLD_GLOBAL))) break;
    if (!h) throw std::runtime_error(std::string("cannot load libOSMesa (Debian package libosmesa6): ") + ::dlerror());
    OSMesa a{};
    a.create = reinterpret_cast<decltype(a.create)>(::dlsym(h, "OSMesaCreateContextExt"));
    a.make_current = reinterpret_cast<decltype(a.make_current)>(::dlsym(h, "OSMesaMakeCurrent"));
    a.destroy = reinterpret_cast<decltype(a.destroy)>(::dlsym(h, "OSMesaDestroyContext"));
    if (!a.create || !a.make_current || !a.destroy) throw std::runtime_error("libOSMesa lacks the OSMesa API");
    return a;
  }();
  return api;
}

}  // namespace

struct Renderer::Impl {
  OSMesaContext context = nullptr;
  std::vector<unsigned char> window;  // OSMesa's default framebuffer (unused: MuJoCo draws offscreen)
  mjvScene scene;
  mjvCamera camera;
  mjvOption option;
  mjrContext con;
  std::vector<unsigned char> pixels;
};

Renderer::Renderer(const World& world, int width, int height)
    : impl_(std::make_unique<Impl>()), width_(width), height_(height) {
  const mjModel* m = world.model();
  if (width > m->vis.global.offwidth || height > m->vis.global.offheight)
    throw std::invalid_argument("renderer: " + std::to_string(width) + "x" + std::to_string(height) +
                                " exceeds the offscreen buffer " + std::to_string(m->vis.global.offwidth) + "x" +
                                std::to_string(m->vis.global.offheight));
  const OSMesa& gl = osmesa();
  impl_->context = gl.create(kOSMesaRGBA, 24, 8, 0, nullptr);
  if (!impl_->context) throw std::runtime_error("OSMesaCreateContextExt failed");
  impl_->window.assign(16 * 16 * 4, 0);
  if (!gl.make_current(impl_->context, impl_->window.data(), kGLUnsignedByte, 16, 16))
    throw std::runtime_error("OSMesaMakeCurrent failed");
  mjv_defaultScene(&impl_->scene);
  mjv_defaultCamera(&impl_->camera);
  mjv_defaultOption(&impl_->option);
  mjr_defaultContext(&impl_->con);
  mjv_makeScene(m, &impl_->scene, 2000);
  mjr_makeContext(m, &impl_->con, mjFONTSCALE_100);
  mjr_setBuffer(mjFB_OFFSCREEN, &impl_->con);
  if (impl_->con.currentBuffer != mjFB_OFFSCREEN) throw std::runtime_error("MuJoCo: offscreen rendering not supported");
  impl_->pixels.resize(static_cast<std::size_t>(width) * height * 3);
}

Renderer::~Renderer() {
  mjr_freeContext(&impl_->con);
  mjv_freeScene(&impl_->scene);
  if (impl_->context) osmesa().destroy(impl_->context);
}

void Renderer::render(const Scene& scene, int camera, Image& out) {
  impl_->camera.type = mjCAMERA_FIXED;
  impl_->camera.fixedcamid = camera;
  mjv_updateScene(scene.model(), const_cast<mjData*>(scene.data()), &impl_->option, nullptr, &impl_->camera, mjCAT_ALL,
                  &impl_->scene);
  const mjrRect viewport{0, 0, width_, height_};
  mjr_render(viewport, &impl_->scene, &impl_->con);
  mjr_readPixels(impl_->pixels.data(), nullptr, viewport, &impl_->con);
  out.width = width_;
  out.height = height_;
  out.rgb.resize(impl_->pixels.size());
  const std::size_t row = static_cast<std::size_t>(width_) * 3;
  for (int y = 0; y < height_; ++y)  // GL rows are bottom-up
    std::copy_n(impl_->pixels.data() + (height_ - 1 - y) * row, row, out.rgb.data() + y * row);
}

}  // namespace fpc::sim
