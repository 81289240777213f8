// PNG encoding with libpng, for pictures a person looks at (renders, contact sheets, plots).
#pragma once

#include <cstdint>
#include <string>

namespace fpc {

std::string encode_png(const std::uint8_t* rgb, int width, int height, int level = 6);  // zlib level 0-9

}  // namespace fpc
