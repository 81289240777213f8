// JPEG encoding and decoding with libjpeg-turbo (Debian's libjpeg62-turbo).
#pragma once

#include <cstdint>
#include <string>
#include <string_view>
#include <vector>

namespace fpc {

struct RgbImage {
  int width = 0, height = 0;
  std::vector<std::uint8_t> pixels;  // height x width x 3
};

// Encodes height x width x 3 RGB; rotate180 flips both axes (LIBERO's renders are upside down).
std::string encode_jpeg(const std::uint8_t* rgb, int width, int height, int quality = 95, bool rotate180 = false);
// Decodes a JPEG; throws DataError with `what` (file/field) on anything that is not a valid JPEG.
// `max_pixels` > 0: refuse (before decoding) an image whose header claims more pixels. CMYK and
// YCCK JPEGs are converted to RGB (Adobe's inverted CMYK as Photoshop writes it).
RgbImage decode_jpeg(std::string_view bytes, const std::string& what, std::int64_t max_pixels = 0);
// Any image Debian's libraries read: JPEG (libjpeg-turbo), PNG, BMP, GIF (first frame), TGA, PNM
// (stb_image). Throws DataError naming `what`.
RgbImage decode_image(std::string_view bytes, const std::string& what, std::int64_t max_pixels = 0);

}  // namespace fpc
