#include "sim/video.h"

#include <algorithm>
#include <stdexcept>

#include "core/atomic_file.h"
#include "core/module.h"
#include "data/png.h"

namespace fpc::sim {

void write_mp4(const std::string& path, const std::vector<Image>& frames, int fps) {
  using WriteMp4 = void (*)(const std::string&, const std::vector<Image>&, int);
  static const WriteMp4 entry = reinterpret_cast<WriteMp4>(load_module_entry("video", "fpc_video_write_mp4"));
  entry(path, frames, fps);
}

void write_contact_sheet(const std::string& path, const std::vector<Image>& frames, int columns) {
  if (frames.empty()) throw std::invalid_argument("contact sheet: no frames");
  const int w = frames[0].width, h = frames[0].height, gap = 2;
  const int n = static_cast<int>(frames.size());
  const int cols = std::min(columns, n), rows = (n + cols - 1) / cols;
  const int W = cols * (w + gap) + gap, H = rows * (h + gap) + gap;
  std::vector<std::uint8_t> sheet(static_cast<std::size_t>(W) * H * 3, 255);
  for (int i = 0; i < n; ++i) {
    const Image& f = frames[i];
    if (f.width != w || f.height != h) throw std::invalid_argument("contact sheet: frames differ in size");
    const int x0 = gap + (i % cols) * (w + gap), y0 = gap + (i / cols) * (h + gap);
    for (int y = 0; y < h; ++y)
      std::copy_n(f.rgb.data() + static_cast<std::size_t>(y) * w * 3, static_cast<std::size_t>(w) * 3,
                  sheet.data() + (static_cast<std::size_t>(y0 + y) * W + x0) * 3);
  }
  write_file_atomic(path, encode_png(sheet.data(), W, H));
}

}  // namespace fpc::sim
