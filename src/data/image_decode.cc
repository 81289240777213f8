// decode_image: JPEG through libjpeg-turbo, the other formats through stb_image (libstb-dev).
#define STB_IMAGE_IMPLEMENTATION
#define STBI_NO_JPEG  // libjpeg-turbo decodes JPEG (faster, and CMYK)
#define STBI_NO_HDR
#define STBI_NO_PSD
#define STBI_NO_PIC
#define STBI_NO_STDIO
#include <stb/stb_image.h>

#include <algorithm>
#include <cstdint>
#include <limits>
#include <memory>

#include "core/error.h"
#include "data/jpeg.h"

namespace fpc {

RgbImage decode_image(std::string_view bytes, const std::string& what, std::int64_t max_pixels) {
  if (bytes.size() >= 3 && static_cast<unsigned char>(bytes[0]) == 0xFF && static_cast<unsigned char>(bytes[1]) == 0xD8)
    return decode_jpeg(bytes, what, max_pixels);
  // A PNG's size is in its IHDR chunk, right after the signature: read it first, since stb_image
  // gives up on a header over its own limits with only "unknown image type" (a PNG bomb).
  static constexpr unsigned char kPng[] = {0x89, 'P', 'N', 'G', '\r', '\n', 0x1a, '\n'};
  if (max_pixels > 0 && bytes.size() >= 24 &&
      std::equal(kPng, kPng + 8, reinterpret_cast<const unsigned char*>(bytes.data()))) {
    auto be32 = [&](std::size_t at) {
      std::uint32_t v = 0;
      for (std::size_t i = 0; i < 4; ++i) v = v << 8 | static_cast<unsigned char>(bytes[at + i]);
      return static_cast<std::int64_t>(v);
    };
    const std::int64_t pw = be32(16), ph = be32(20);
    if (pw * ph > max_pixels)
      throw DataError(what + ": a " + std::to_string(pw) + "x" + std::to_string(ph) + " PNG is over the limit of " +
                      std::to_string(max_pixels) + " pixels");
  }
  if (bytes.size() > static_cast<std::size_t>(std::numeric_limits<int>::max()))
    throw DataError(what + ": " + std::to_string(bytes.size()) + " bytes is too large an image");
  const auto* data = reinterpret_cast<const stbi_uc*>(bytes.data());
  const int n = static_cast<int>(bytes.size());
  int w = 0, h = 0, c = 0;
  if (!stbi_info_from_memory(data, n, &w, &h, &c))
    throw DataError(what + ": not an image fpc reads (JPEG, PNG, BMP, GIF, TGA, PNM): " + stbi_failure_reason());
  if (max_pixels > 0 && static_cast<std::int64_t>(w) * h > max_pixels)
    throw DataError(what + ": a " + std::to_string(w) + "x" + std::to_string(h) + " image is over the limit of " +
                    std::to_string(max_pixels) + " pixels");
  std::unique_ptr<stbi_uc, void (*)(void*)> pixels(stbi_load_from_memory(data, n, &w, &h, &c, 3), stbi_image_free);
  if (!pixels) throw DataError(what + ": cannot decode (" + std::string(stbi_failure_reason()) + ")");
  RgbImage out;
  out.width = w;
  out.height = h;
  out.pixels.assign(pixels.get(), pixels.get() + static_cast<std::size_t>(w) * h * 3);
  return out;
}

}  // namespace fpc
