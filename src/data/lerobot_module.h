// LeRobot support lives in a module (libfpc_lerobot.so) that fpc loads only when it reads a
// LeRobot dataset: parquet through DuckDB's C library (libduckdb.so, 65 MB) and video through
// libav (~130 libraries). This is the module's entry point: two primitives, a query over parquet
// files and a video decoder; what a LeRobot dataset means is in data/lerobot.h.
#pragma once

#include <cstdint>
#include <functional>
#include <string>
#include <vector>

namespace fpc {

// One column of a query's result. DOUBLE, BIGINT and BOOLEAN columns arrive as numbers, VARCHAR
// and BLOB as texts, LIST(DOUBLE) as numbers with offsets; the caller casts in SQL.
struct QueryColumn {
  enum Kind { kNumber, kList, kText };
  std::string name;
  std::string type;  // DuckDB's name of the column's type
  Kind kind = kNumber;
  std::vector<double> numbers;        // kNumber: one per row; kList: every row's values in a row
  std::vector<std::int64_t> offsets;  // kList: row r is numbers[offsets[r], offsets[r + 1])
  std::vector<std::string> texts;     // kText: one per row
  std::vector<std::uint8_t> valid;    // one per row: 0 where the value is NULL (a list with a NULL element too)
};

struct QueryTable {
  std::int64_t rows = 0;
  std::vector<QueryColumn> columns;
  const QueryColumn* find(const std::string& name) const {
    for (const auto& c : columns)
      if (c.name == name) return &c;
    return nullptr;
  }
};

struct VideoInfo {
  std::string codec;  // libav's name: av1, h264, hevc, ...
  int width = 0, height = 0;
  std::int64_t frames = 0;  // the container's count (0 when it has none)
  double duration = 0;      // seconds
  double fps = 0;           // the stream's average frame rate
};

struct LeRobotApi {
  // Runs one SQL statement (DuckDB's dialect; read_parquet('FILE') in it) and returns its whole
  // result. Throws std::runtime_error with DuckDB's message.
  void (*query)(const std::string& sql, QueryTable& out);
  // The first video stream's codec, size, frame count and duration. Throws std::runtime_error.
  VideoInfo (*probe_video)(const std::string& path);
  // Decodes the first video stream from `from` seconds on and calls frame(i, rgb, width, height)
  // for each wanted time times[i] (seconds in the file, ascending) with the decoded frame nearest
  // to it, which must lie within `tolerance` seconds. Throws std::runtime_error naming the time
  // (and the nearest frame's) when none does, or when the video ends first.
  void (*decode_video)(const std::string& path, double from, const std::vector<double>& times, double tolerance,
                       const std::function<void(std::size_t, const std::uint8_t*, int, int)>& frame);
  // Encodes `frames` RGB frames of width x height (frame(i) returns frame i's pixels, valid until
  // the next call) as LeRobot encodes video: AV1 through libsvtav1, yuv420p, g=2, crf=30, preset
  // 12, one frame every 1/fps s. Writes path atomically. Throws std::runtime_error.
  void (*encode_video)(const std::string& path, int width, int height, int fps, std::size_t frames,
                       const std::function<const std::uint8_t*(std::size_t)>& frame);
};

}  // namespace fpc

extern "C" __attribute__((visibility("default"))) const fpc::LeRobotApi* fpc_lerobot_api();
