// libfpc_lerobot.so: parquet through DuckDB's C API, video through libav (see lerobot_module.h).
extern "C" {
#include <libavcodec/avcodec.h>
#include <libavformat/avformat.h>
#include <libavutil/log.h>
#include <libswscale/swscale.h>
}

#include <duckdb.h>
#include <stdlib.h>
#include <unistd.h>

#include <cmath>
#include <cstdarg>
#include <cstdio>
#include <limits>
#include <memory>
#include <mutex>
#include <stdexcept>
#include <string>
#include <thread>
#include <vector>

#include "data/lerobot_module.h"
#include "data/mp4_encoder.h"

namespace fpc {

namespace {

// ---- parquet ---------------------------------------------------------------------------------

duckdb_database database() {
  static duckdb_database db = [] {
    duckdb_database d = nullptr;
    duckdb_config config = nullptr;
    if (duckdb_create_config(&config) != DuckDBSuccess) throw std::runtime_error("DuckDB: cannot create a config");
    // Nothing is fetched or installed at run time, and nothing is written beside the data.
    duckdb_set_config(config, "autoinstall_known_extensions", "false");
    duckdb_set_config(config, "autoload_known_extensions", "false");
    duckdb_set_config(config, "enable_external_access", "true");  // read_parquet needs the file system
    char* error = nullptr;
    const bool ok = duckdb_open_ext(nullptr, &d, config, &error) == DuckDBSuccess;
    duckdb_destroy_config(&config);
    if (!ok) {
      const std::string why = error ? error : "unknown error";
      duckdb_free(error);
      throw std::runtime_error("DuckDB: cannot open an in-memory database: " + why);
    }
    return d;
  }();
  return db;
}

bool is_numeric(duckdb_type t) {
  switch (t) {
    case DUCKDB_TYPE_BOOLEAN:
    case DUCKDB_TYPE_TINYINT:
    case DUCKDB_TYPE_SMALLINT:
    case DUCKDB_TYPE_INTEGER:
    case DUCKDB_TYPE_BIGINT:
    case DUCKDB_TYPE_UTINYINT:
    case DUCKDB_TYPE_USMALLINT:
    case DUCKDB_TYPE_UINTEGER:
    case DUCKDB_TYPE_UBIGINT:
    case DUCKDB_TYPE_FLOAT:
    case DUCKDB_TYPE_DOUBLE:
      return true;
    default:
      return false;
  }
}

double numeric_at(duckdb_type t, const void* data, idx_t i) {
  switch (t) {
    case DUCKDB_TYPE_BOOLEAN:
      return static_cast<const bool*>(data)[i] ? 1.0 : 0.0;
    case DUCKDB_TYPE_TINYINT:
      return static_cast<const std::int8_t*>(data)[i];
    case DUCKDB_TYPE_SMALLINT:
      return static_cast<const std::int16_t*>(data)[i];
    case DUCKDB_TYPE_INTEGER:
      return static_cast<const std::int32_t*>(data)[i];
    case DUCKDB_TYPE_BIGINT:
      return static_cast<double>(static_cast<const std::int64_t*>(data)[i]);
    case DUCKDB_TYPE_UTINYINT:
      return static_cast<const std::uint8_t*>(data)[i];
    case DUCKDB_TYPE_USMALLINT:
      return static_cast<const std::uint16_t*>(data)[i];
    case DUCKDB_TYPE_UINTEGER:
      return static_cast<const std::uint32_t*>(data)[i];
    case DUCKDB_TYPE_UBIGINT:
      return static_cast<double>(static_cast<const std::uint64_t*>(data)[i]);
    case DUCKDB_TYPE_FLOAT:
      return static_cast<const float*>(data)[i];
    case DUCKDB_TYPE_DOUBLE:
      return static_cast<const double*>(data)[i];
    default:
      return std::numeric_limits<double>::quiet_NaN();
  }
}

std::string type_name(duckdb_type t) {
  switch (t) {
    case DUCKDB_TYPE_BOOLEAN:
      return "BOOLEAN";
    case DUCKDB_TYPE_TINYINT:
      return "TINYINT";
    case DUCKDB_TYPE_SMALLINT:
      return "SMALLINT";
    case DUCKDB_TYPE_INTEGER:
      return "INTEGER";
    case DUCKDB_TYPE_BIGINT:
      return "BIGINT";
    case DUCKDB_TYPE_UTINYINT:
      return "UTINYINT";
    case DUCKDB_TYPE_USMALLINT:
      return "USMALLINT";
    case DUCKDB_TYPE_UINTEGER:
      return "UINTEGER";
    case DUCKDB_TYPE_UBIGINT:
      return "UBIGINT";
    case DUCKDB_TYPE_FLOAT:
      return "FLOAT";
    case DUCKDB_TYPE_DOUBLE:
      return "DOUBLE";
    case DUCKDB_TYPE_VARCHAR:
      return "VARCHAR";
    case DUCKDB_TYPE_BLOB:
      return "BLOB";
    case DUCKDB_TYPE_LIST:
      return "LIST";
    case DUCKDB_TYPE_ARRAY:
      return "ARRAY";
    case DUCKDB_TYPE_STRUCT:
      return "STRUCT";
    case DUCKDB_TYPE_MAP:
      return "MAP";
    default:
      return "type #" + std::to_string(static_cast<int>(t));
  }
}

struct LogicalType {
  duckdb_logical_type t;
  explicit LogicalType(duckdb_logical_type type) : t(type) {}
  ~LogicalType() { duckdb_destroy_logical_type(&t); }
  LogicalType(const LogicalType&) = delete;
  LogicalType& operator=(const LogicalType&) = delete;
};

void query(const std::string& sql, QueryTable& out) {
  out = QueryTable{};
  duckdb_connection con = nullptr;
  if (duckdb_connect(database(), &con) != DuckDBSuccess) throw std::runtime_error("DuckDB: cannot connect");
  std::unique_ptr<duckdb_connection, void (*)(duckdb_connection*)> con_guard(&con, duckdb_disconnect);
  duckdb_result result;
  if (duckdb_query(con, sql.c_str(), &result) != DuckDBSuccess) {
    const std::string why = duckdb_result_error(&result) ? duckdb_result_error(&result) : "query failed";
    duckdb_destroy_result(&result);
    throw std::runtime_error(why);
  }
  std::unique_ptr<duckdb_result, void (*)(duckdb_result*)> result_guard(&result, duckdb_destroy_result);
  const idx_t ncols = duckdb_column_count(&result);
  out.columns.resize(ncols);
  std::vector<duckdb_type> child_types(ncols, DUCKDB_TYPE_INVALID);
  for (idx_t c = 0; c < ncols; ++c) {
    QueryColumn& col = out.columns[c];
    col.name = duckdb_column_name(&result, c);
    LogicalType type(duckdb_column_logical_type(&result, c));
    const duckdb_type id = duckdb_get_type_id(type.t);
    col.type = type_name(id);
    if (is_numeric(id)) {
      col.kind = QueryColumn::kNumber;
    } else if (id == DUCKDB_TYPE_VARCHAR || id == DUCKDB_TYPE_BLOB) {
      col.kind = QueryColumn::kText;
    } else if (id == DUCKDB_TYPE_LIST) {
      LogicalType child(duckdb_list_type_child_type(type.t));
      child_types[c] = duckdb_get_type_id(child.t);
      col.type += "(" + type_name(child_types[c]) + ")";
      if (!is_numeric(child_types[c]))
        throw std::runtime_error("column '" + col.name + "' is " + col.type + ", a list of non-numbers");
      col.kind = QueryColumn::kList;
      col.offsets.push_back(0);
    } else {
      throw std::runtime_error("column '" + col.name + "' has type " + col.type +
                               " (fpc reads numbers, texts, blobs and lists of numbers)");
    }
  }
  while (true) {
    duckdb_data_chunk chunk = duckdb_fetch_chunk(result);
    if (!chunk) break;
    std::unique_ptr<duckdb_data_chunk, void (*)(duckdb_data_chunk*)> chunk_guard(&chunk, duckdb_destroy_data_chunk);
    const idx_t n = duckdb_data_chunk_get_size(chunk);
    for (idx_t c = 0; c < ncols; ++c) {
      QueryColumn& col = out.columns[c];
      duckdb_vector vec = duckdb_data_chunk_get_vector(chunk, c);
      std::uint64_t* validity = duckdb_vector_get_validity(vec);
      auto valid = [&](idx_t r) { return !validity || duckdb_validity_row_is_valid(validity, r); };
      const void* data = duckdb_vector_get_data(vec);
      if (col.kind == QueryColumn::kNumber) {
        LogicalType type(duckdb_vector_get_column_type(vec));
        const duckdb_type id = duckdb_get_type_id(type.t);
        for (idx_t r = 0; r < n; ++r) {
          col.valid.push_back(valid(r));
          col.numbers.push_back(valid(r) ? numeric_at(id, data, r) : std::numeric_limits<double>::quiet_NaN());
        }
      } else if (col.kind == QueryColumn::kText) {
        auto* strings = static_cast<duckdb_string_t*>(duckdb_vector_get_data(vec));
        for (idx_t r = 0; r < n; ++r) {
          col.valid.push_back(valid(r));
          if (!valid(r)) {
            col.texts.emplace_back();
            continue;
          }
          col.texts.emplace_back(duckdb_string_t_data(&strings[r]), duckdb_string_t_length(strings[r]));
        }
      } else {
        const auto* entries = static_cast<const duckdb_list_entry*>(data);
        duckdb_vector child = duckdb_list_vector_get_child(vec);
        const void* child_data = duckdb_vector_get_data(child);
        std::uint64_t* child_validity = duckdb_vector_get_validity(child);
        for (idx_t r = 0; r < n; ++r) {
          bool ok = valid(r);
          if (ok) {
            for (idx_t k = entries[r].offset; k < entries[r].offset + entries[r].length; ++k) {
              if (child_validity && !duckdb_validity_row_is_valid(child_validity, k)) ok = false;
              col.numbers.push_back(numeric_at(child_types[c], child_data, k));
            }
          }
          col.valid.push_back(ok);
          col.offsets.push_back(static_cast<std::int64_t>(col.numbers.size()));
        }
      }
    }
    out.rows += static_cast<std::int64_t>(n);
  }
}

// ---- video -----------------------------------------------------------------------------------

// libav's own messages never reach the terminal: the last error line of this thread is kept and
// quoted in the error fpc throws (libav logs from the thread that calls it).
thread_local std::string last_av_message;

void keep_av_message(void*, int level, const char* format, va_list args) {
  if (level > AV_LOG_ERROR || !format) return;
  char line[512];
  std::vsnprintf(line, sizeof line, format, args);
  std::string text = line;
  while (!text.empty() && (text.back() == '\n' || text.back() == '\r')) text.pop_back();
  if (!text.empty()) last_av_message = text;
}

std::string av_error(int code) {
  std::string why = mp4::av_error(code);
  if (!last_av_message.empty()) why += " (libav: " + last_av_message + ")";
  last_av_message.clear();
  return why;
}

// A LeRobot video is an MP4 file on disk: libav opens it with the MP4 demuxer only (never by
// probing: a playlist named .mp4 is not followed) and through the file protocol only (no
// network, no other file a container names).
struct Input {
  AVFormatContext* format = nullptr;
  int stream = -1;
  explicit Input(const std::string& path) {
    static std::once_flag quiet;
    std::call_once(quiet, [] { av_log_set_callback(keep_av_message); });
    last_av_message.clear();
    const AVInputFormat* mp4 = av_find_input_format("mp4");
    if (!mp4) throw std::runtime_error("this libavformat has no MP4 demuxer");
    AVDictionary* options = nullptr;
    av_dict_set(&options, "protocol_whitelist", "file", 0);
    av_dict_set(&options, "format_whitelist", "mov,mp4,m4a,3gp,3g2,mj2", 0);
    av_dict_set(&options, "enable_drefs", "0", 0);  // the MP4 demuxer's external data references: never
    const std::string url = "file:" + path;         // a path with ':' in it is a file, not a protocol
    int rc = avformat_open_input(&format, url.c_str(), mp4, &options);
    av_dict_free(&options);
    if (rc < 0) throw std::runtime_error("cannot open as an MP4 video: " + av_error(rc));
    rc = avformat_find_stream_info(format, nullptr);
    if (rc < 0) throw std::runtime_error("cannot read the video's streams: " + av_error(rc));
    stream = av_find_best_stream(format, AVMEDIA_TYPE_VIDEO, -1, -1, nullptr, 0);
    if (stream < 0) throw std::runtime_error("no video stream in the file");
    const AVCodecParameters* par = format->streams[stream]->codecpar;
    if (par->codec_id == AV_CODEC_ID_NONE)
      throw std::runtime_error("the video stream's codec is unknown (a damaged file?)");
    if (par->width < 1 || par->height < 1 || par->width > 32768 || par->height > 32768)
      throw std::runtime_error("the video stream's size " + std::to_string(par->width) + "x" +
                               std::to_string(par->height) + " is not a picture's (a damaged file?)");
  }
  ~Input() { avformat_close_input(&format); }
  Input(const Input&) = delete;
  Input& operator=(const Input&) = delete;
  AVStream* s() const { return format->streams[stream]; }
};

VideoInfo probe_video(const std::string& path) {
  Input in(path);
  VideoInfo info;
  const AVCodecParameters* par = in.s()->codecpar;
  info.codec = avcodec_get_name(par->codec_id);
  info.width = par->width;
  info.height = par->height;
  info.frames = in.s()->nb_frames;
  if (in.s()->duration != AV_NOPTS_VALUE)
    info.duration = static_cast<double>(in.s()->duration) * av_q2d(in.s()->time_base);
  else if (in.format->duration != AV_NOPTS_VALUE)
    info.duration = static_cast<double>(in.format->duration) / AV_TIME_BASE;
  if (in.s()->avg_frame_rate.den != 0) info.fps = av_q2d(in.s()->avg_frame_rate);
  return info;
}

void decode_video(const std::string& path, double from, const std::vector<double>& times, double tolerance,
                  const std::function<void(std::size_t, const std::uint8_t*, int, int)>& emit) {
  if (times.empty()) return;
  Input in(path);
  AVStream* st = in.s();
  const AVCodec* decoder = nullptr;
  if (st->codecpar->codec_id == AV_CODEC_ID_AV1) decoder = avcodec_find_decoder_by_name("libdav1d");
  if (!decoder) decoder = avcodec_find_decoder(st->codecpar->codec_id);
  if (!decoder)
    throw std::runtime_error(std::string("no decoder for ") + avcodec_get_name(st->codecpar->codec_id) +
                             " in this libavcodec");
  std::unique_ptr<AVCodecContext, void (*)(AVCodecContext*)> codec(avcodec_alloc_context3(decoder),
                                                                   [](AVCodecContext* c) { avcodec_free_context(&c); });
  int rc = avcodec_parameters_to_context(codec.get(), st->codecpar);
  if (rc < 0) throw std::runtime_error("decoder parameters: " + av_error(rc));
  codec->thread_count = static_cast<int>(std::max(1u, std::min(4u, std::thread::hardware_concurrency())));
  rc = avcodec_open2(codec.get(), decoder, nullptr);
  if (rc < 0) throw std::runtime_error(std::string("cannot open the ") + decoder->name + " decoder: " + av_error(rc));
  const double tb = av_q2d(st->time_base);
  if (from > 0) {
    const auto target = static_cast<std::int64_t>(std::floor(from / tb));
    rc = av_seek_frame(in.format, in.stream, target, AVSEEK_FLAG_BACKWARD);
    if (rc < 0) throw std::runtime_error("cannot seek to " + std::to_string(from) + " s: " + av_error(rc));
  }
  std::unique_ptr<AVPacket, void (*)(AVPacket*)> packet(av_packet_alloc(), [](AVPacket* p) { av_packet_free(&p); });
  std::unique_ptr<AVFrame, void (*)(AVFrame*)> frame(av_frame_alloc(), [](AVFrame* f) { av_frame_free(&f); });
  SwsContext* sws = nullptr;
  std::unique_ptr<SwsContext*, void (*)(SwsContext**)> sws_guard(&sws, [](SwsContext** s) { sws_freeContext(*s); });

  struct Kept {
    double t = 0;
    bool have = false, rgb_ready = false;
    std::int64_t index = -1;
    std::vector<std::uint8_t> rgb;
  } prev, cur;
  int width = 0, height = 0;
  std::size_t next = 0;
  std::int64_t decoded = 0;
  auto to_rgb = [&](Kept& k) {
    if (!sws || frame->width != width || frame->height != height) {
      width = frame->width;
      height = frame->height;
      sws = sws_getCachedContext(sws, width, height, static_cast<AVPixelFormat>(frame->format), width, height,
                                 AV_PIX_FMT_RGB24, SWS_BILINEAR, nullptr, nullptr, nullptr);
      if (!sws) throw std::runtime_error("cannot convert the video's pixel format to RGB");
    }
    k.rgb.resize(static_cast<std::size_t>(width) * height * 3);
    std::uint8_t* dst[1] = {k.rgb.data()};
    const int stride[1] = {width * 3};
    sws_scale(sws, frame->data, frame->linesize, 0, height, dst, stride);
    k.rgb_ready = true;
  };
  auto describe = [](const Kept& k) {
    return k.have ? "frame " + std::to_string(k.index) + " at " + std::to_string(k.t) + " s" : std::string("none");
  };
  auto choose = [&](double q) -> Kept& {
    const bool use_prev = prev.have && (!cur.have || q - prev.t <= cur.t - q);
    return use_prev ? prev : cur;
  };
  auto deliver = [&](Kept& k, double q) {
    if (!k.have || !(std::abs(k.t - q) <= tolerance))  // a NaN time matches no frame
      throw std::runtime_error("no frame within " + std::to_string(tolerance) + " s of " + std::to_string(q) +
                               " s (nearest: " + describe(k) + ")");
    emit(next, k.rgb.data(), width, height);
  };
  // One decoded frame: it and the one before bracket every wanted time up to it.
  auto on_frame = [&]() {
    const std::int64_t pts = frame->best_effort_timestamp != AV_NOPTS_VALUE ? frame->best_effort_timestamp : frame->pts;
    const double t = pts == AV_NOPTS_VALUE ? 0.0 : static_cast<double>(pts) * tb;
    std::swap(prev, cur);
    cur.have = true;
    cur.t = t;
    cur.index = decoded++;
    cur.rgb_ready = false;
    if (next < times.size() && t >= times[next] - tolerance) to_rgb(cur);
    while (next < times.size() && times[next] <= t) {
      Kept& k = choose(times[next]);
      if (!k.rgb_ready) {  // prev lay too far before the wanted time to be converted: it cannot be chosen
        deliver(cur, times[next]);
      } else {
        deliver(k, times[next]);
      }
      ++next;
    }
  };
  auto receive = [&]() {
    while (next < times.size()) {
      rc = avcodec_receive_frame(codec.get(), frame.get());
      if (rc == AVERROR(EAGAIN) || rc == AVERROR_EOF) return;
      if (rc < 0) throw std::runtime_error("decode: " + av_error(rc));
      on_frame();
      av_frame_unref(frame.get());
    }
  };
  while (next < times.size()) {
    rc = av_read_frame(in.format, packet.get());
    if (rc == AVERROR_EOF) break;
    if (rc < 0) throw std::runtime_error("read: " + av_error(rc));
    if (packet->stream_index == in.stream) {
      rc = avcodec_send_packet(codec.get(), packet.get());
      av_packet_unref(packet.get());
      if (rc < 0 && rc != AVERROR(EAGAIN)) throw std::runtime_error("decode: " + av_error(rc));
      receive();
    } else {
      av_packet_unref(packet.get());
    }
  }
  if (next < times.size()) {  // drain the decoder
    avcodec_send_packet(codec.get(), nullptr);
    receive();
  }
  // Past the last frame: the last one serves the times within tolerance of it.
  while (next < times.size()) {
    if (!cur.have || times[next] - cur.t > tolerance)
      throw std::runtime_error("the video ends (" + std::to_string(decoded) + " frames decoded, last: " +
                               describe(cur) + ") before " + std::to_string(times[next]) + " s");
    deliver(cur, times[next]);
    ++next;
  }
}

void encode_video(const std::string& path, int width, int height, int fps, std::size_t frames,
                  const std::function<const std::uint8_t*(std::size_t)>& frame_at) {
  ::setenv("SVT_LOG", "1", 0);  // SVT-AV1 prints its configuration to stderr otherwise (a user's setting stays)
  // LeRobot's encode_video_frames: libsvtav1, yuv420p, g=2, crf=30, preset 12.
  mp4::encode(path, width, height, fps, frames, frame_at, {"libsvtav1"},
              [](const AVCodec*, AVCodecContext* c, AVDictionary** options) {
                c->gop_size = 2;
                av_dict_set(options, "crf", "30", 0);
                av_dict_set(options, "preset", "12", 0);
              });
}

}  // namespace

}  // namespace fpc

extern "C" const fpc::LeRobotApi* fpc_lerobot_api() {
  static const fpc::LeRobotApi api{&fpc::query, &fpc::probe_video, &fpc::decode_video, &fpc::encode_video};
  return &api;
}
