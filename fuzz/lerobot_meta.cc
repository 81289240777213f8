// libFuzzer: a LeRobot dataset's meta/ on any bytes: info.json (features, sizes, path templates),
// tasks.jsonl and episodes.jsonl, each beside valid others, and all three from one input split at
// NUL bytes. Only a DataError may come out (an error naming the file); any other exception, a
// crash or a stack overflow aborts the fuzzer, and so does a path template that leaves the dataset.
#include <cstdint>
#include <filesystem>
#include <string>
#include <string_view>

#include "core/error.h"
#include "data/lerobot.h"

namespace {

const std::string kDir = "/fuzz/dataset";
const std::string kInfo =
    R"({"codebase_version": "v2.1", "fps": 5, "total_episodes": 2, "total_frames": 20, "total_tasks": 1,
        "chunks_size": 1000,
        "data_path": "data/chunk-{episode_chunk:03d}/episode_{episode_index:06d}.parquet",
        "video_path": "videos/chunk-{episode_chunk:03d}/{video_key}/episode_{episode_index:06d}.mp4",
        "features": {"observation.images.image_0": {"dtype": "video", "shape": [64, 64, 3],
                       "names": ["height", "width", "channels"], "info": {"video.codec": "av1"}},
                     "action": {"dtype": "float32", "shape": [7], "names": ["x", "y", "z", "r", "p", "w", "g"]}}})";
const std::string kTasks = "{\"task_index\": 0, \"task\": \"pick\"}\n";
const std::string kEpisodes =
    "{\"episode_index\": 0, \"tasks\": [\"pick\"], \"length\": 10}\n"
    "{\"episode_index\": 1, \"tasks\": [\"pick\"], \"length\": 10}\n";

// The file a template names lies under the dataset, however it is spelt ("data/./x" is inside).
void check_inside(const std::string& path) {
  const std::filesystem::path p = std::filesystem::path(path).lexically_normal();
  if (p.string().rfind(kDir + "/", 0) != 0) __builtin_trap();
  for (const auto& part : p)
    if (part == "..") __builtin_trap();
}

void parse(std::string_view info, std::string_view tasks, std::string_view episodes) {
  try {
    const fpc::LeRobotInfo meta = fpc::parse_lerobot_meta(kDir, info, tasks, episodes);
    int n = 0;
    for (const auto& ep : meta.episodes) {
      if (++n > 64) break;
      check_inside(meta.data_file(ep));
      for (const auto& f : meta.features)
        if (f.dtype == "video" && !meta.video_path.empty()) check_inside(meta.video_file(ep, f.name));
    }
  } catch (const fpc::DataError&) {
  }
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string_view text(reinterpret_cast<const char*>(data), size);
  parse(text, kTasks, kEpisodes);
  parse(kInfo, text, kEpisodes);
  parse(kInfo, kTasks, text);
  const std::size_t a = text.find('\0'), b = a == std::string_view::npos ? a : text.find('\0', a + 1);
  if (b != std::string_view::npos) parse(text.substr(0, a), text.substr(a + 1, b - a - 1), text.substr(b + 1));
  return 0;
}
