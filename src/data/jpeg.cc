#include "data/jpeg.h"

#include <csetjmp>
#include <cstdio>
#include <cstdlib>
// clang-format off
#include <jpeglib.h>
#include <jerror.h>
// clang-format on

#include "core/error.h"

namespace fpc {

namespace {
struct ErrorManager {
  jpeg_error_mgr mgr;
  std::jmp_buf jump;
  char message[JMSG_LENGTH_MAX];
};

void on_error(j_common_ptr info) {
  auto* err = reinterpret_cast<ErrorManager*>(info->err);
  (*info->err->format_message)(info, err->message);
  std::longjmp(err->jump, 1);
}
// Nothing is printed; libjpeg's warnings (level -1: corrupt or truncated data) are counted, as its
// own emit_message does, so decode_jpeg can refuse such an image.
void on_message(j_common_ptr info, int level) {
  if (level < 0) ++info->err->num_warnings;
}
}  // namespace

std::string encode_jpeg(const std::uint8_t* rgb, int width, int height, int quality, bool rotate180) {
  jpeg_compress_struct c{};
  ErrorManager err{};
  c.err = jpeg_std_error(&err.mgr);
  err.mgr.error_exit = on_error;
  unsigned char* out = nullptr;
  unsigned long size = 0;
  std::vector<std::uint8_t> row(static_cast<std::size_t>(width) * 3);
  if (setjmp(err.jump)) {
    jpeg_destroy_compress(&c);
    std::free(out);
    throw std::runtime_error(std::string("JPEG encoding failed: ") + err.message);
  }
  jpeg_create_compress(&c);
  jpeg_mem_dest(&c, &out, &size);
  c.image_width = static_cast<JDIMENSION>(width);
  c.image_height = static_cast<JDIMENSION>(height);
  c.input_components = 3;
  c.in_color_space = JCS_RGB;
  jpeg_set_defaults(&c);
  jpeg_set_quality(&c, quality, TRUE);
  jpeg_start_compress(&c, TRUE);
  while (c.next_scanline < c.image_height) {
    const int y = static_cast<int>(c.next_scanline);
    const std::uint8_t* src = rgb + static_cast<std::size_t>(rotate180 ? height - 1 - y : y) * width * 3;
    if (rotate180) {
      for (int x = 0; x < width; ++x)
        for (int ch = 0; ch < 3; ++ch) row[static_cast<std::size_t>(x) * 3 + ch] = src[(width - 1 - x) * 3 + ch];
    } else {
      std::copy(src, src + static_cast<std::size_t>(width) * 3, row.begin());
    }
    JSAMPROW rows[1] = {row.data()};
    jpeg_write_scanlines(&c, rows, 1);
  }
  jpeg_finish_compress(&c);
  std::string bytes(reinterpret_cast<const char*>(out), size);
  jpeg_destroy_compress(&c);
  std::free(out);
  return bytes;
}

RgbImage decode_jpeg(std::string_view bytes, const std::string& what, std::int64_t max_pixels) {
  jpeg_decompress_struct d{};
  ErrorManager err{};
  d.err = jpeg_std_error(&err.mgr);
  err.mgr.error_exit = on_error;
  err.mgr.emit_message = on_message;
  RgbImage image;
  if (setjmp(err.jump)) {
    jpeg_destroy_decompress(&d);
    throw DataError(what + ": not a valid JPEG (" + err.message + ")");
  }
  jpeg_create_decompress(&d);
  jpeg_mem_src(&d, reinterpret_cast<const unsigned char*>(bytes.data()), static_cast<unsigned long>(bytes.size()));
  jpeg_read_header(&d, TRUE);
  if (max_pixels > 0 && static_cast<std::int64_t>(d.image_width) * d.image_height > max_pixels) {
    const std::string size = std::to_string(d.image_width) + "x" + std::to_string(d.image_height);
    jpeg_destroy_decompress(&d);
    throw DataError(what + ": a " + size + " image is over the limit of " + std::to_string(max_pixels) + " pixels");
  }
  const bool cmyk = d.jpeg_color_space == JCS_CMYK || d.jpeg_color_space == JCS_YCCK;
  d.out_color_space = cmyk ? JCS_CMYK : JCS_RGB;
  jpeg_start_decompress(&d);
  image.width = static_cast<int>(d.output_width);
  image.height = static_cast<int>(d.output_height);
  image.pixels.resize(static_cast<std::size_t>(image.width) * image.height * 3);
  std::vector<std::uint8_t> four(cmyk ? static_cast<std::size_t>(image.width) * 4 : 0);
  const bool inverted = d.saw_Adobe_marker;  // Adobe writes CMYK inverted (0 = full ink)
  while (d.output_scanline < d.output_height) {
    std::uint8_t* out = image.pixels.data() + static_cast<std::size_t>(d.output_scanline) * image.width * 3;
    JSAMPROW rows[1] = {cmyk ? four.data() : out};
    jpeg_read_scanlines(&d, rows, 1);
    if (!cmyk) continue;
    for (int x = 0; x < image.width; ++x) {
      const std::uint8_t* p = four.data() + static_cast<std::size_t>(x) * 4;
      const int k = inverted ? p[3] : 255 - p[3];
      for (int ch = 0; ch < 3; ++ch)
        out[x * 3 + ch] = static_cast<std::uint8_t>((inverted ? p[ch] : 255 - p[ch]) * k / 255);
    }
  }
  jpeg_finish_decompress(&d);
  if (err.mgr.num_warnings > 0) {
    char message[JMSG_LENGTH_MAX] = "";
    (*d.err->format_message)(reinterpret_cast<j_common_ptr>(&d), message);  // the last warning
    jpeg_destroy_decompress(&d);
    throw DataError(what + ": corrupt or truncated JPEG data (" + std::string(message) + ")");
  }
  jpeg_destroy_decompress(&d);
  return image;
}

}  // namespace fpc
