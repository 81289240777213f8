// LeRobot episodes: their rows from parquet and their frames from video (see data/lerobot.h);
// meta/ is read in lerobot_meta.cc.
#include "data/lerobot.h"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <filesystem>
#include <sstream>

#include "core/error.h"
#include "core/geometry.h"
#include "core/strings.h"
#include "data/jpeg.h"
#include "data/lerobot_module.h"
#include "data/lerobot_query.h"

namespace fpc {

namespace fs = std::filesystem;
using json = nlohmann::json;

namespace {

// LeRobot's own default for matching a row's timestamp to a video frame (LeRobotDataset's
// tolerance_s).
constexpr double kTimestampTolerance = 1e-4;
constexpr std::int64_t kMaxEpisodeBytes = std::int64_t{4} << 30;
// A task is an instruction; it goes into every record gen-data writes of its episodes.
constexpr std::size_t kMaxTaskBytes = 4096;

bool is_list_type(const std::string& type) { return !type.empty() && type.back() == ']'; }

// An expression giving a scalar feature as DOUBLE, whether it is stored as a number or as a
// one-element list (shape [1]).
std::string scalar_expr(const std::string& column, const std::string& type) {
  return is_list_type(type) ? "CAST(" + sql_ident(column) + " AS DOUBLE[])[1]"
                            : "CAST(" + sql_ident(column) + " AS DOUBLE)";
}

}  // namespace

std::string lerobot_codec_family(std::string c) {
  std::transform(c.begin(), c.end(), c.begin(), [](unsigned char x) { return std::tolower(x); });
  if (c.find("av1") != std::string::npos) return "av1";  // av1, libsvtav1, libaom-av1
  if (c == "h264" || c == "libx264" || c == "avc" || c == "avc1") return "h264";
  if (c == "hevc" || c == "h265" || c == "libx265") return "hevc";
  return c;
}

std::string lerobot_video_mismatch(const LeRobotFeature* f, const VideoInfo& v) {
  if (!f) return "";
  if (!f->codec.empty() && lerobot_codec_family(f->codec) != lerobot_codec_family(v.codec))
    return "meta/info.json says video.codec '" + f->codec + "', but the file is " + v.codec;
  if (f->width > 0 && (v.width != f->width || v.height != f->height))
    return "the file's frames are " + std::to_string(v.width) + "x" + std::to_string(v.height) +
           ", but meta/info.json says " + std::to_string(f->width) + "x" + std::to_string(f->height);
  return "";
}

VideoInfo lerobot_probe_video(const std::string& file) {
  try {
    return lerobot_api().probe_video(file);
  } catch (const DataError&) {
    throw;
  } catch (const std::exception& e) {
    throw DataError("'" + file + "': " + e.what());
  }
}

std::string lerobot_camera_feature(const LeRobotInfo& info, const std::string& camera) {
  for (const std::string& name : {camera, "observation.images." + camera})
    if (const LeRobotFeature* f = info.feature(name); f && (f->dtype == "video" || f->dtype == "image")) return name;
  std::string have;
  for (const auto& f : info.features)
    if (f.dtype == "video" || f.dtype == "image") have += (have.empty() ? "" : ", ") + f.name;
  throw DataError("'" + info.dir + "': no video or image feature '" + camera +
                  "' (it has: " + (have.empty() ? "none" : have) + "); pass --camera");
}

std::string lerobot_camera_name(const std::string& feature) {
  const std::string prefix = "observation.images.";
  return feature.rfind(prefix, 0) == 0 ? feature.substr(prefix.size()) : feature;
}

std::string lerobot_action_problem(const LeRobotInfo& info, const DatasetSpec& spec) {
  const LeRobotFeature* a = info.feature(spec.lerobot_action);
  if (!a) {
    std::string have;
    for (const auto& f : info.features)
      if (f.dtype != "video" && f.dtype != "image") have += (have.empty() ? "" : ", ") + f.name;
    return "no action feature '" + spec.lerobot_action + "' (spec " + spec.name + "; features: " + have + ")";
  }
  if (a->shape.size() == 1 && a->shape[0] == 7) return "";
  std::string shape, names;
  for (auto d : a->shape) shape += (shape.empty() ? "" : ", ") + std::to_string(d);
  json flat = a->names;
  if (flat.is_object() && !flat.empty()) flat = flat.begin().value();
  while (flat.is_array() && !flat.empty() && flat[0].is_array()) flat = flat[0];
  if (flat.is_array())
    for (std::size_t i = 0; i < flat.size() && i < 4; ++i)
      if (flat[i].is_string()) names += (names.empty() ? "" : ", ") + flat[i].get<std::string>();
  if (flat.is_array() && flat.size() > 4) names += ", ...";
  return "feature '" + a->name + "' has shape [" + shape + "]" + (names.empty() ? "" : " (" + names + ")") +
         ", not the 7 values (x y z roll pitch yaw gripper: an end-effector delta and the gripper) that fpc's "
         "failure generator perturbs; actions that are joint positions have no Cartesian delta to perturb";
}

void decode_lerobot_video(const LeRobotInfo& info, const LeRobotEpisodeMeta& meta, const std::string& feature,
                          const std::vector<double>& timestamps,
                          const std::function<void(std::size_t, const std::uint8_t*, int, int)>& frame) {
  const LeRobotFeature* f = info.feature(feature);
  const std::string video = info.video_file(meta, feature);
  const std::string vwhere = "'" + video + "' (episode " + std::to_string(meta.index) + ", " + feature + ")";
  const VideoInfo vi = lerobot_probe_video(video);
  if (const std::string why = lerobot_video_mismatch(f, vi); !why.empty()) throw DataError(vwhere + ": " + why);
  const auto rows = static_cast<std::int64_t>(timestamps.size());
  if (static_cast<std::int64_t>(vi.width) * vi.height * 3 * rows > kMaxEpisodeBytes)
    throw DataError(vwhere + ": " + std::to_string(vi.width) + "x" + std::to_string(vi.height) + " x " +
                    std::to_string(rows) + " frames is more than " + std::to_string(kMaxEpisodeBytes >> 20) +
                    " MB of pixels an episode");
  if (timestamps.empty()) return;
  const double from = meta.videos.count(feature) ? meta.videos.at(feature).from_timestamp : 0.0;
  std::vector<double> times(timestamps.size());
  for (std::size_t r = 0; r < times.size(); ++r) times[r] = from + timestamps[r];
  try {
    lerobot_api().decode_video(video, from, times, kTimestampTolerance, frame);
  } catch (const DataError&) {
    throw;
  } catch (const std::exception& e) {
    const double last = timestamps.back();
    const double expected_end = static_cast<double>(meta.length - 1) / info.fps;
    std::string hint;
    if (vi.frames > 0 && vi.frames < meta.length && !info.v3())
      hint =
          " (the file has " + std::to_string(vi.frames) + " frames, the episode " + std::to_string(meta.length) + ")";
    else if (last > expected_end + 0.5 / info.fps)
      hint = " (the last row's timestamp " + std::to_string(last) + " s lies past the episode's " +
             std::to_string(meta.length) + " frames at " + std::to_string(info.fps) + " fps)";
    throw DataError(vwhere + ": " + e.what() + hint);
  }
}

namespace {

// `select` over one episode's rows of its data file, in frame order (v3.0: the rows of its index
// range in the shared file), checked against the episode's length.
void query_episode_rows(const LeRobotInfo& info, const LeRobotEpisodeMeta& meta, const std::string& file,
                        const std::map<std::string, std::string>& columns, const std::string& select,
                        const std::string& where, QueryTable& t) {
  std::string filter;
  if (info.v3()) {
    if (!columns.count("index")) throw DataError(where + ": no column 'index' (v3.0 locates episodes by it)");
    filter =
        " WHERE \"index\" >= " + std::to_string(meta.from_index) + " AND \"index\" < " + std::to_string(meta.to_index);
  }
  // At most one row past the episode's length is loaded, so a file with many more rows than meta/
  // declares costs what meta/ declares; only then are its rows counted, for the message.
  std::string sql = select + " FROM read_parquet(" + sql_literal(file) + ")" + filter;
  if (columns.count("frame_index")) sql += " ORDER BY " + scalar_expr("frame_index", columns.at("frame_index"));
  lerobot_query(sql + " LIMIT " + std::to_string(meta.length + 1), t, where);
  if (t.rows != meta.length) {
    const std::int64_t rows = t.rows > meta.length ? parquet_rows(file, filter, where) : t.rows;
    throw DataError(where + ": " + std::to_string(rows) + " rows, but the episode's length in meta/ is " +
                    std::to_string(meta.length));
  }
}

}  // namespace

std::vector<double> lerobot_timestamps(const LeRobotInfo& info, const LeRobotEpisodeMeta& meta) {
  const std::string file = info.data_file(meta);
  const std::string where = "'" + file + "' episode " + std::to_string(meta.index);
  const auto columns = parquet_columns(file, where);
  if (!columns.count("timestamp")) throw DataError(where + ": no column 'timestamp'");
  QueryTable t;
  query_episode_rows(info, meta, file, columns, "SELECT " + scalar_expr("timestamp", columns.at("timestamp")), where,
                     t);
  for (std::int64_t r = 0; r < t.rows; ++r)
    if (!t.columns[0].valid[r] || !std::isfinite(t.columns[0].numbers[r]) ||
        (r > 0 && t.columns[0].numbers[r] < t.columns[0].numbers[r - 1]))
      throw DataError(where + " row " + std::to_string(r) +
                      ": timestamp is NULL, not finite, or earlier than the previous row's");
  return t.columns[0].numbers;
}

void for_each_lerobot_episode(const LeRobotInfo& info, const DatasetSpec& spec, const std::string& camera,
                              bool need_state, const std::function<bool(std::int64_t)>& want,
                              const std::function<void(Episode&)>& use,
                              const std::function<void(std::int64_t, const std::string&)>& bad,
                              const std::function<void(std::int64_t, const std::vector<std::string>&)>& absent) {
  if (const std::string why = lerobot_action_problem(info, spec); !why.empty())
    throw DataError("'" + info.dir + "/meta/info.json': " + why);
  const LeRobotFeature* cam = camera.empty() ? nullptr : info.feature(camera);
  if (!camera.empty() && (!cam || (cam->dtype != "video" && cam->dtype != "image")))
    throw DataError("'" + info.dir + "': camera '" + camera + "' is not a video or image feature");
  const LeRobotFeature* state = info.feature(spec.lerobot_state);
  const int pose_values = spec.lerobot_state_pose == PoseFormat::kQuaternion ? 7 : 6;
  if (need_state && !state)
    throw DataError("'" + info.dir + "/meta/info.json': no state feature '" + spec.lerobot_state +
                    "' (the end-effector pose that --delta state needs)");
  const std::string dataset = fs::path(info.dir).filename().string();
  for (const LeRobotEpisodeMeta& meta : info.episodes) {
    if (!want(meta.index)) continue;
    const std::vector<std::string> missing = info.absent_files(meta, cam && cam->dtype == "video" ? cam->name : "-");
    if (!missing.empty()) {
      absent(meta.index, missing);
      continue;
    }
    const std::string file = info.data_file(meta);
    const std::string where = "'" + file + "' episode " + std::to_string(meta.index);
    Episode ep;
    try {
      const auto columns = parquet_columns(file, where);
      auto need = [&](const std::string& c) {
        if (!columns.count(c)) throw DataError(where + ": no column '" + c + "'");
        return columns.at(c);
      };
      const std::string action_type = need(spec.lerobot_action);
      if (!is_list_type(action_type))
        throw DataError(where + ": column '" + spec.lerobot_action + "' is " + action_type + ", not a list");
      std::string sql = "SELECT CAST(" + sql_ident(spec.lerobot_action) + " AS DOUBLE[]) AS a, " +
                        scalar_expr("timestamp", need("timestamp")) + " AS ts, " +
                        scalar_expr("episode_index", need("episode_index")) + " AS ei, " +
                        scalar_expr("task_index", need("task_index")) + " AS ti";
      const bool with_state =
          state && columns.count(spec.lerobot_state) && is_list_type(columns.at(spec.lerobot_state));
      if (need_state && !with_state)
        throw DataError(where + ": no list column '" + spec.lerobot_state + "' (the pose that --delta state needs)");
      if (with_state) sql += ", CAST(" + sql_ident(spec.lerobot_state) + " AS DOUBLE[]) AS s";
      if (cam && cam->dtype == "image") {
        const std::string t = need(cam->name);
        sql += t.rfind("STRUCT", 0) == 0 ? ", " + sql_ident(cam->name) + ".bytes AS img"
                                         : ", CAST(" + sql_ident(cam->name) + " AS BLOB) AS img";
      }
      QueryTable t;
      query_episode_rows(info, meta, file, columns, sql, where, t);
      if (t.rows == 0) throw DataError(where + ": no rows");
      const QueryColumn& a = *t.find("a");
      const QueryColumn& ts = *t.find("ts");
      const QueryColumn& ei = *t.find("ei");
      const QueryColumn& ti = *t.find("ti");
      ep.actions.resize(t.rows);
      std::vector<double> raw(t.rows);
      for (std::int64_t r = 0; r < t.rows; ++r) {
        const std::string row = where + " row " + std::to_string(r);
        if (!ei.valid[r] || ei.numbers[r] != static_cast<double>(meta.index)) {
          char got[64];
          std::snprintf(got, sizeof got, "%.17g", ei.numbers[r]);
          throw DataError(row + ": episode_index " + (ei.valid[r] ? got : "NULL") + ", expected " +
                          std::to_string(meta.index));
        }
        if (!a.valid[r] || a.offsets[r + 1] - a.offsets[r] != 7)
          throw DataError(row + ": '" + spec.lerobot_action + "' has " +
                          std::to_string(a.offsets[r + 1] - a.offsets[r]) + " values (or a NULL), expected 7");
        for (int i = 0; i < 7; ++i) {
          const double v = a.numbers[a.offsets[r] + i];
          if (!std::isfinite(v))
            throw DataError(row + ": '" + spec.lerobot_action + "'[" + std::to_string(i) + "] is " + std::to_string(v));
          ep.actions[r][i] = v;
        }
        raw[r] = ep.actions[r][kGripper];
        if (!ts.valid[r] || !std::isfinite(ts.numbers[r]) || (r > 0 && ts.numbers[r] < ts.numbers[r - 1]))
          throw DataError(row + ": timestamp " + std::to_string(ts.numbers[r]) +
                          " is NULL, not finite, or earlier than the previous row's");
      }
      const std::vector<double> g = spec.convert_gripper(raw);
      for (std::int64_t r = 0; r < t.rows; ++r) ep.actions[r][kGripper] = g[r];
      spec.scale_actions(ep.actions);
      if (with_state) {
        const QueryColumn& s = *t.find("s");
        ep.states.resize(t.rows);
        for (std::int64_t r = 0; r < t.rows; ++r) {
          const std::int64_t n = s.valid[r] ? s.offsets[r + 1] - s.offsets[r] : 0;
          if (n < spec.lerobot_state_offset + pose_values)
            throw DataError(where + " row " + std::to_string(r) + ": '" + spec.lerobot_state + "' has " +
                            std::to_string(n) + " values, the spec's pose needs " +
                            std::to_string(spec.lerobot_state_offset + pose_values));
          const double* v = s.numbers.data() + s.offsets[r] + spec.lerobot_state_offset;
          for (int i = 0; i < pose_values; ++i)
            if (!std::isfinite(v[i]))
              throw DataError(where + " row " + std::to_string(r) + ": '" + spec.lerobot_state + "' is not finite");
          ep.states[r] = ee_pose_from(v, spec.lerobot_state_pose);
        }
      }
      if (!ti.valid[0]) throw DataError(where + " row 0: task_index is NULL");
      const std::int64_t task = index_of(ti.numbers[0], where + " row 0", "task_index");
      const auto it = info.tasks.find(task);
      if (it == info.tasks.end())
        throw DataError(where + ": task_index " + std::to_string(task) + " has no task in meta/tasks." +
                        (info.v3() ? "parquet" : "jsonl"));
      if (it->second.size() > kMaxTaskBytes)
        throw DataError(where + ": task " + std::to_string(task) + " is " + std::to_string(it->second.size()) +
                        " bytes long (an instruction; fpc takes at most " + std::to_string(kMaxTaskBytes) +
                        ", as it goes into every record of the episode): " + truncate(it->second, 80));
      ep.instruction = it->second;
      if (cam && cam->dtype == "image") {
        const QueryColumn& img = *t.find("img");
        ep.images.resize(t.rows);
        for (std::int64_t r = 0; r < t.rows; ++r) {
          if (!img.valid[r] || sniff_image(img.texts[r]) == ImageFormat::kUnknown)
            throw DataError(where + " row " + std::to_string(r) + ": '" + cam->name + "' holds no PNG or JPEG bytes");
          if (spec.lerobot_rotate180) {
            const RgbImage im =
                decode_image(img.texts[r], where + " row " + std::to_string(r) + " '" + cam->name + "'");
            ep.images[r] = encode_jpeg(im.pixels.data(), im.width, im.height, 95, true);
          } else {
            ep.images[r] = img.texts[r];
          }
        }
        ep.camera = lerobot_camera_name(cam->name);
      } else if (cam) {
        std::vector<double> times(t.rows);
        for (std::int64_t r = 0; r < t.rows; ++r) times[r] = ts.numbers[r];
        ep.images.resize(t.rows);
        decode_lerobot_video(info, meta, cam->name, times, [&](std::size_t r, const std::uint8_t* rgb, int w, int h) {
          ep.images[r] = encode_jpeg(rgb, w, h, 95, spec.lerobot_rotate180);
        });
        ep.camera = lerobot_camera_name(cam->name);
      }
    } catch (const DataError& e) {
      bad(meta.index, e.what());
      continue;
    } catch (const std::exception& e) {  // out of memory, an image the encoder refuses
      bad(meta.index, where + ": " + e.what());
      continue;
    }
    ep.dataset = dataset;
    ep.split = "train";
    ep.file = fs::relative(file, info.dir).string();
    ep.record = meta.index;
    ep.index = meta.index;
    use(ep);
  }
}

std::vector<std::int64_t> parse_episode_list(const std::string& text) {
  std::vector<std::int64_t> out;
  std::stringstream in(text);
  std::string part;
  while (std::getline(in, part, ',')) {
    if (part.empty()) continue;
    try {
      std::size_t used = 0;
      const std::size_t dash = part.find('-', 1);
      const long long lo = std::stoll(part.substr(0, dash), &used);
      if (used != (dash == std::string::npos ? part.size() : dash)) throw std::invalid_argument("");
      long long hi = lo;
      if (dash != std::string::npos) {
        hi = std::stoll(part.substr(dash + 1), &used);
        if (used != part.size() - dash - 1) throw std::invalid_argument("");
      }
      if (lo < 0 || hi < lo || hi - lo >= kMaxLeRobotEpisodes || out.size() + (hi - lo) >= kMaxLeRobotEpisodes)
        throw std::invalid_argument("");
      for (long long i = lo;; ++i) {  // never past hi: hi may be LLONG_MAX
        out.push_back(i);
        if (i == hi) break;
      }
    } catch (const std::exception&) {
      throw std::invalid_argument("--episodes: '" + part +
                                  "' is not an episode index or a range like 0-9 (10 million episodes at most)");
    }
  }
  if (out.empty()) throw std::invalid_argument("--episodes: no episodes in '" + text + "'");
  std::sort(out.begin(), out.end());
  out.erase(std::unique(out.begin(), out.end()), out.end());
  return out;
}

}  // namespace fpc
