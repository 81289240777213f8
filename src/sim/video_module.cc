// libfpc_video.so: MP4 writing with libav (libavformat, libavcodec, libswscale): H.264 through
// libx264, MPEG-4 part 2 where libx264 is absent.
#include <stdexcept>
#include <string>

#include "data/mp4_encoder.h"
#include "sim/video.h"

extern "C" void fpc_video_write_mp4(const std::string& path, const std::vector<fpc::sim::Image>& frames, int fps) {
  if (frames.empty()) throw std::invalid_argument("MP4 '" + path + "': no frames");
  const int w = frames[0].width, h = frames[0].height;
  fpc::mp4::encode(
      path, w, h, fps, frames.size(),
      [&](std::size_t i) {
        if (frames[i].width != w || frames[i].height != h) throw std::invalid_argument("MP4: frames differ in size");
        return frames[i].rgb.data();
      },
      {"libx264", "mpeg4"},
      [&](const AVCodec* codec, AVCodecContext* c, AVDictionary** options) {
        c->gop_size = 2 * fps;
        if (codec->id == AV_CODEC_ID_MPEG4) c->bit_rate = 800000;
        if (codec->id == AV_CODEC_ID_H264) {
          av_dict_set(options, "preset", "veryfast", 0);
          av_dict_set(options, "crf", "20", 0);
        }
      });
}
