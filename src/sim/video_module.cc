// libfpc_video.so: MP4 writing with libav (libavformat, libavcodec, libswscale).
extern "C" {
#include <libavcodec/avcodec.h>
#include <libavformat/avformat.h>
#include <libavutil/log.h>
#include <libavutil/opt.h>
#include <libswscale/swscale.h>
}

#include <unistd.h>

#include <cstdio>
#include <filesystem>
#include <stdexcept>
#include <string>

#include "sim/video.h"

namespace {

std::string av_error(int code) {
  char buf[AV_ERROR_MAX_STRING_SIZE] = {0};
  av_strerror(code, buf, sizeof buf);
  return buf;
}

void check(int code, const std::string& what) {
  if (code < 0) throw std::runtime_error("MP4: " + what + ": " + av_error(code));
}

struct Writer {
  AVFormatContext* format = nullptr;
  AVCodecContext* codec = nullptr;
  AVFrame* frame = nullptr;
  AVPacket* packet = nullptr;
  SwsContext* sws = nullptr;
  AVStream* stream = nullptr;
  ~Writer() {
    sws_freeContext(sws);
    av_packet_free(&packet);
    av_frame_free(&frame);
    avcodec_free_context(&codec);
    if (format) {
      if (format->pb) avio_closep(&format->pb);
      avformat_free_context(format);
    }
  }
  void drain() {
    while (true) {
      const int rc = avcodec_receive_packet(codec, packet);
      if (rc == AVERROR(EAGAIN) || rc == AVERROR_EOF) return;
      check(rc, "encode");
      // Every frame lasts 1/fps: with no duration the MP4 muxer gives the last frame none, its
      // edit list ends before it, and FFmpeg 6+ players drop it.
      if (packet->duration <= 0) packet->duration = 1;
      av_packet_rescale_ts(packet, codec->time_base, stream->time_base);
      packet->stream_index = stream->index;
      check(av_interleaved_write_frame(format, packet), "write frame");
    }
  }
};

}  // namespace

extern "C" void fpc_video_write_mp4(const std::string& path, const std::vector<fpc::sim::Image>& frames, int fps) {
  if (frames.empty()) throw std::invalid_argument("MP4 '" + path + "': no frames");
  av_log_set_level(AV_LOG_ERROR);  // libx264 reports statistics per file otherwise
  const int w = frames[0].width, h = frames[0].height;
  if (w % 2 || h % 2) throw std::invalid_argument("MP4 '" + path + "': width and height must be even");
  std::filesystem::create_directories(std::filesystem::path(path).parent_path());
  const std::string temp = path + ".tmp." + std::to_string(::getpid()) + ".mp4";
  {
    Writer v;
    check(avformat_alloc_output_context2(&v.format, nullptr, "mp4", temp.c_str()), "output context");
    const AVCodec* codec = avcodec_find_encoder_by_name("libx264");
    if (!codec) codec = avcodec_find_encoder(AV_CODEC_ID_MPEG4);
    if (!codec) throw std::runtime_error("MP4: no H.264 or MPEG-4 encoder in this libavcodec");
    v.stream = avformat_new_stream(v.format, nullptr);
    v.codec = avcodec_alloc_context3(codec);
    v.codec->width = w;
    v.codec->height = h;
    v.codec->time_base = AVRational{1, fps};
    v.codec->framerate = AVRational{fps, 1};
    v.codec->pix_fmt = AV_PIX_FMT_YUV420P;
    v.codec->gop_size = 2 * fps;
    if (codec->id == AV_CODEC_ID_MPEG4) v.codec->bit_rate = 800000;
    if (v.format->oformat->flags & AVFMT_GLOBALHEADER) v.codec->flags |= AV_CODEC_FLAG_GLOBAL_HEADER;
    AVDictionary* options = nullptr;
    if (codec->id == AV_CODEC_ID_H264) {
      av_dict_set(&options, "preset", "veryfast", 0);
      av_dict_set(&options, "crf", "20", 0);
    }
    const int opened = avcodec_open2(v.codec, codec, &options);
    av_dict_free(&options);
    check(opened, "open encoder");
    check(avcodec_parameters_from_context(v.stream->codecpar, v.codec), "stream parameters");
    v.stream->time_base = v.codec->time_base;
    check(avio_open(&v.format->pb, temp.c_str(), AVIO_FLAG_WRITE), "open '" + temp + "'");
    check(avformat_write_header(v.format, nullptr), "header");
    v.frame = av_frame_alloc();
    v.packet = av_packet_alloc();
    v.frame->format = AV_PIX_FMT_YUV420P;
    v.frame->width = w;
    v.frame->height = h;
    check(av_frame_get_buffer(v.frame, 0), "frame buffer");
    v.sws = sws_getContext(w, h, AV_PIX_FMT_RGB24, w, h, AV_PIX_FMT_YUV420P, SWS_BILINEAR, nullptr, nullptr, nullptr);
    for (std::size_t i = 0; i < frames.size(); ++i) {
      if (frames[i].width != w || frames[i].height != h) throw std::invalid_argument("MP4: frames differ in size");
      check(av_frame_make_writable(v.frame), "frame");
      const std::uint8_t* src[1] = {frames[i].rgb.data()};
      const int stride[1] = {3 * w};
      sws_scale(v.sws, src, stride, 0, h, v.frame->data, v.frame->linesize);
      v.frame->pts = static_cast<std::int64_t>(i);
      check(avcodec_send_frame(v.codec, v.frame), "send frame");
      v.drain();
    }
    check(avcodec_send_frame(v.codec, nullptr), "flush");
    v.drain();
    check(av_write_trailer(v.format), "trailer");
  }
  if (std::rename(temp.c_str(), path.c_str()) != 0) {
    std::remove(temp.c_str());
    throw std::runtime_error("MP4: cannot rename into place '" + path + "'");
  }
}
