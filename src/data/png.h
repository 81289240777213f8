// PNG encoding with libpng, for pictures a person looks at (renders, contact sheets, plots).
#pragma once

#include <cstdint>
#include <string>

namespace fpc {

// zlib level 0-9; at 0 and 1 the rows are filtered by Sub alone (fast), else libpng's adaptive choice.
std::string encode_png(const std::uint8_t* rgb, int width, int height, int level = 6);

}  // namespace fpc
