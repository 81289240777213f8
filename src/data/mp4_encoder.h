// MP4 encoding with libav, shared by the two modules that link libav: libfpc_video.so (the sim's
// episode videos, H.264) and libfpc_lerobot.so (LeRobot's AV1 video features). Header-only, so
// each module carries its own copy and fpc's core links no libav.
#pragma once

extern "C" {
#include <libavcodec/avcodec.h>
#include <libavformat/avformat.h>
#include <libavutil/log.h>
#include <libswscale/swscale.h>
}

#include <unistd.h>

#include <cstdint>
#include <cstdio>
#include <filesystem>
#include <functional>
#include <initializer_list>
#include <stdexcept>
#include <string>

namespace fpc::mp4 {

inline std::string av_error(int code) {
  char buf[AV_ERROR_MAX_STRING_SIZE] = {0};
  av_strerror(code, buf, sizeof buf);
  return buf;
}

inline void check(int code, const std::string& what) {
  if (code < 0) throw std::runtime_error("MP4: " + what + ": " + av_error(code));
}

// Encodes `frames` RGB frames of width x height (frame_at(i): frame i's pixels, valid until the
// next call) at fps into path, atomically (a temporary file beside it, renamed at the end), in
// yuv420p with the first of `encoders` this libavcodec has. configure(codec, context, options)
// sets the encoder's own options before it is opened.
inline void encode(const std::string& path, int width, int height, int fps, std::size_t frames,
                   const std::function<const std::uint8_t*(std::size_t)>& frame_at,
                   std::initializer_list<const char*> encoders,
                   const std::function<void(const AVCodec*, AVCodecContext*, AVDictionary**)>& configure) {
  if (frames == 0) throw std::invalid_argument("MP4 '" + path + "': no frames");
  if (width < 2 || height < 2 || width % 2 || height % 2)
    throw std::invalid_argument("MP4 '" + path + "': width and height must be even, not " + std::to_string(width) +
                                "x" + std::to_string(height));
  av_log_set_level(AV_LOG_ERROR);  // encoders report statistics per file otherwise
  const std::filesystem::path parent = std::filesystem::path(path).parent_path();
  if (!parent.empty()) std::filesystem::create_directories(parent);
  const std::string temp = path + ".tmp." + std::to_string(::getpid()) + ".mp4";
  struct Out {
    AVFormatContext* format = nullptr;
    AVCodecContext* codec = nullptr;
    AVFrame* frame = nullptr;
    AVPacket* packet = nullptr;
    SwsContext* sws = nullptr;
    bool flushed = false;
    ~Out() {
      // An encoder opened and left without its end of stream (an error on the way) is flushed
      // first: SVT-AV1's deinit waits forever for an EOS that never comes.
      if (codec && avcodec_is_open(codec) && !flushed) {
        if (avcodec_send_frame(codec, nullptr) >= 0) {
          AVPacket* rest = av_packet_alloc();
          while (rest && avcodec_receive_packet(codec, rest) >= 0) av_packet_unref(rest);
          av_packet_free(&rest);
        }
      }
      sws_freeContext(sws);
      av_packet_free(&packet);
      av_frame_free(&frame);
      avcodec_free_context(&codec);
      if (format) {
        if (format->pb) avio_closep(&format->pb);
        avformat_free_context(format);
      }
    }
  };
  try {
    Out v;
    check(avformat_alloc_output_context2(&v.format, nullptr, "mp4", temp.c_str()), "output context");
    const AVCodec* codec = nullptr;
    std::string tried;
    for (const char* name : encoders) {
      tried += (tried.empty() ? "" : ", ") + std::string(name);
      if ((codec = avcodec_find_encoder_by_name(name))) break;
    }
    if (!codec) throw std::runtime_error("MP4: this libavcodec has none of the encoders " + tried);
    AVStream* stream = avformat_new_stream(v.format, nullptr);
    v.codec = avcodec_alloc_context3(codec);
    v.codec->width = width;
    v.codec->height = height;
    v.codec->time_base = AVRational{1, fps};
    v.codec->framerate = AVRational{fps, 1};
    v.codec->pix_fmt = AV_PIX_FMT_YUV420P;
    if (v.format->oformat->flags & AVFMT_GLOBALHEADER) v.codec->flags |= AV_CODEC_FLAG_GLOBAL_HEADER;
    // The file first: nothing is left to unwind in an encoder that never started.
    check(avio_open(&v.format->pb, temp.c_str(), AVIO_FLAG_WRITE), "open '" + temp + "'");
    AVDictionary* options = nullptr;
    configure(codec, v.codec, &options);
    const int opened = avcodec_open2(v.codec, codec, &options);
    av_dict_free(&options);
    check(opened, std::string("open the ") + codec->name + " encoder");
    check(avcodec_parameters_from_context(stream->codecpar, v.codec), "stream parameters");
    stream->time_base = v.codec->time_base;
    check(avformat_write_header(v.format, nullptr), "header");
    v.frame = av_frame_alloc();
    v.packet = av_packet_alloc();
    v.frame->format = AV_PIX_FMT_YUV420P;
    v.frame->width = width;
    v.frame->height = height;
    check(av_frame_get_buffer(v.frame, 0), "frame buffer");
    v.sws = sws_getContext(width, height, AV_PIX_FMT_RGB24, width, height, AV_PIX_FMT_YUV420P, SWS_BILINEAR, nullptr,
                           nullptr, nullptr);
    auto drain = [&] {
      while (true) {
        const int rc = avcodec_receive_packet(v.codec, v.packet);
        if (rc == AVERROR(EAGAIN) || rc == AVERROR_EOF) return;
        check(rc, "encode");
        // Every frame lasts 1/fps: with no duration the MP4 muxer gives the last frame none, its
        // edit list ends before it, and FFmpeg 6+ (PyAV, LeRobot, players) drop it.
        if (v.packet->duration <= 0) v.packet->duration = 1;
        av_packet_rescale_ts(v.packet, v.codec->time_base, stream->time_base);
        v.packet->stream_index = stream->index;
        check(av_interleaved_write_frame(v.format, v.packet), "write frame");
      }
    };
    for (std::size_t i = 0; i < frames; ++i) {
      check(av_frame_make_writable(v.frame), "frame");
      const std::uint8_t* src[1] = {frame_at(i)};
      const int stride[1] = {3 * width};
      sws_scale(v.sws, src, stride, 0, height, v.frame->data, v.frame->linesize);
      v.frame->pts = static_cast<std::int64_t>(i);
      check(avcodec_send_frame(v.codec, v.frame), "send frame");
      drain();
    }
    check(avcodec_send_frame(v.codec, nullptr), "flush");
    v.flushed = true;
    drain();
    check(av_write_trailer(v.format), "trailer");
  } catch (...) {
    std::remove(temp.c_str());
    throw;
  }
  if (std::rename(temp.c_str(), path.c_str()) != 0) {
    std::remove(temp.c_str());
    throw std::runtime_error("MP4: cannot rename into place '" + path + "'");
  }
}

}  // namespace fpc::mp4
