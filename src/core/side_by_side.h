// Images side by side: several RGB images of one height as one, left to right (a supervisor's
// views, fpc sim failures --camera wrist+image_0). Works for any {width, height, rgb} image type.
#pragma once

#include <algorithm>
#include <cstddef>
#include <stdexcept>
#include <string>
#include <vector>

namespace fpc {

template <class Image>
void side_by_side(const std::vector<const Image*>& views, Image& out) {
  out.height = views.front()->height;
  out.width = 0;
  for (const Image* v : views) {
    if (v->height != out.height)
      throw std::invalid_argument("images of " + std::to_string(v->height) + " and " + std::to_string(out.height) +
                                  " rows cannot sit side by side");
    out.width += v->width;
  }
  out.rgb.resize(static_cast<std::size_t>(out.width) * out.height * 3);
  for (int y = 0; y < out.height; ++y) {
    std::size_t x0 = 0;
    for (const Image* v : views) {
      const std::size_t row = static_cast<std::size_t>(v->width) * 3;
      std::copy_n(v->rgb.data() + static_cast<std::size_t>(y) * row, row,
                  out.rgb.data() + static_cast<std::size_t>(y) * out.width * 3 + x0);
      x0 += row;
    }
  }
}

}  // namespace fpc
