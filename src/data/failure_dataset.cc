#include "data/failure_dataset.h"

#include <unistd.h>

#include <algorithm>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <functional>
#include <map>
#include <memory>
#include <optional>
#include <set>
#include <stdexcept>

#include "core/atomic_file.h"
#include "core/error.h"
#include "core/ordered_parallel.h"
#include "core/paths.h"
#include "core/progress.h"
#include "core/strings.h"
#include "data/example.h"
#include "data/hdf5_episodes.h"
#include "data/jpeg.h"
#include "data/lerobot.h"
#include "data/rlds.h"
#include "data/tfrecord.h"
#include "supervisor/language_json.h"

namespace fpc {

namespace fs = std::filesystem;
using ojson = nlohmann::ordered_json;

namespace {

// Episode bookkeeping for stats.json (the answer distribution is the writer's). Only counts and
// lists, so shard outputs merge by summing.
struct Stats {
  std::int64_t episodes_read = 0, episodes_labelled = 0, episodes_without_keyframes = 0,
               episodes_without_instruction = 0, episodes_skipped = 0, steps_read = 0, keyframes = 0;
  ojson skipped = ojson::array();

  void add(const Stats& b) {
    episodes_read += b.episodes_read;
    episodes_labelled += b.episodes_labelled;
    episodes_without_keyframes += b.episodes_without_keyframes;
    episodes_without_instruction += b.episodes_without_instruction;
    episodes_skipped += b.episodes_skipped;
    steps_read += b.steps_read;
    keyframes += b.keyframes;
    for (const auto& s : b.skipped) skipped.push_back(s);
  }

  ojson to_json() const {
    ojson j;
    j["episodes_read"] = episodes_read;
    j["episodes_labelled"] = episodes_labelled;
    j["episodes_without_keyframes"] = episodes_without_keyframes;
    j["episodes_without_instruction"] = episodes_without_instruction;
    j["episodes_skipped"] = episodes_skipped;
    j["skipped"] = skipped;
    j["steps_read"] = steps_read;
    j["keyframes"] = keyframes;
    return j;
  }
};

// Labels an episode's retained frames, writes their images and hands the prepared records to
// `emit` in frame order.
void write_episode(const Episode& ep, const LabelConfig& config, bool check_images, const FailureWriter& writer,
                   FailureWriter::PromptCache& cache, Stats& stats, const std::function<void(PreparedRecord&&)>& emit) {
  const std::vector<FrameLabel> labels = label_episode(ep, config);
  if (check_images)  // before any image is written: a bad frame skips the whole episode
    for (const FrameLabel& label : labels)
      decode_image(ep.images[label.step], "'" + ep.file + "' record " + std::to_string(ep.record) + " step " +
                                              std::to_string(label.step) + " " + ep.camera);
  if (labels.empty()) {
    ++stats.episodes_without_keyframes;
    return;
  }
  ++stats.episodes_labelled;
  int last_keyframe = -1;
  for (const FrameLabel& label : labels) {
    if (label.keyframe != last_keyframe) ++stats.keyframes;
    last_keyframe = label.keyframe;
    FailureRecord r;
    r.dataset = ep.dataset;
    r.split = ep.split;
    r.file = ep.file;
    r.camera = ep.camera;
    r.instruction = ep.instruction;
    r.episode = ep.index;
    r.step = label.step;
    r.keyframe = label.keyframe;
    r.event = label.event;
    r.delta = label.delta;
    r.answer = classify_delta(label.delta, writer.language());
    r.image = ep.images[label.step];
    emit(writer.prepare(r, cache));
  }
}

bool wanted(const GenDataOptions& o, std::int64_t index) {
  if (o.max_episodes >= 0 && index >= o.max_episodes) return false;
  return index % o.shard_count == o.shard_index;
}

void skip(Stats& stats, const std::string& file, std::int64_t record, std::int64_t episode, const std::string& why) {
  ++stats.episodes_skipped;
  stats.skipped.push_back({{"file", file}, {"record", record}, {"episode", episode}, {"reason", why}});
}

// This shard's episodes among indices [from, to).
std::int64_t wanted_in(const GenDataOptions& o, std::int64_t from, std::int64_t to) {
  if (o.max_episodes >= 0) to = std::min(to, o.max_episodes);
  if (to <= from) return 0;
  const auto below = [&](std::int64_t i) {  // how many of [0, i) are this shard's
    return i / o.shard_count + (i % o.shard_count > o.shard_index ? 1 : 0);
  };
  return below(to) - below(from);
}

// Uses one decoded episode: counts it and writes its frames, or skips it when it has no instruction.
void use_episode(Episode& ep, const GenDataOptions& o, const FailureWriter& writer, FailureWriter::PromptCache& cache,
                 Stats& stats, const std::function<void(PreparedRecord&&)>& emit) {
  ++stats.episodes_read;
  stats.steps_read += ep.steps();
  if (ep.instruction.empty() || ep.instruction.find_first_not_of(" \t\r\n") == std::string::npos) {
    ++stats.episodes_without_instruction;
    return;
  }
  write_episode(ep, o.labels, o.check_images, writer, cache, stats, emit);
}

// One record of a TFRecord file, as the sequential pass over its framing found it: an episode
// of this shard to decode, or a skip (with its reason) for a record that cannot be read.
struct RecordItem {
  std::int64_t record = 0, index = 0;
  std::uint64_t offset = 0;
  std::string_view bytes;  // into the mapped file; empty for a skip
  std::string error;       // a skip: why (thrown as it is without --skip-corrupt)
  bool counts = false;     // shows in the progress count (a readable record of this shard)
  std::int64_t run = 1;    // a skip of records [record, record + run): one item, whatever their number
  bool fatal = false;      // dataset_info.json contradicts the file: an error even with --skip-corrupt
};

// What decoding, labelling and writing the images of one record gave (on a worker thread), for
// the in-order consumer: the stats it adds, its prepared records, or the error that stopped it.
struct RecordResult {
  Stats stats;
  std::vector<PreparedRecord> records;
  std::string error;
};

// One TFRecord file of the split, framed: its records of this shard (to decode) and skips.
struct FramedFile {
  std::string path, file;
  std::unique_ptr<TFRecordReader> reader;  // keeps the mapping the items' views point into
  std::vector<RecordItem> items;
};

// Skips records [from, to) of a file, as one item (a shardLengths entry may claim billions).
void skip_run(const GenDataOptions& o, FramedFile& ff, std::int64_t first_index, std::int64_t from, std::int64_t to,
              const std::string& why) {
  if (wanted_in(o, first_index + from, first_index + to) > 0)
    ff.items.push_back({from, first_index + from, 0, {}, why, false, to - from, false});
}

// The framing of one file in a single pass (length CRCs; data CRCs are checked per record, by
// whoever decodes it). Read errors become items, so they surface in record order.
FramedFile frame_file(const GenDataOptions& o, const RldsSplit& split, std::size_t f, std::int64_t first_index,
                      std::vector<char>& buffer) {
  FramedFile ff;
  ff.path = split.files[f];
  ff.file = fs::path(ff.path).filename().string();
  const std::int64_t expected = split.shard_lengths[f];
  try {
    // One process reads whole files (into `buffer`); a shard touches only its own records.
    ff.reader = o.shard_count == 1 ? std::make_unique<TFRecordReader>(ff.path, true, &buffer)
                                   : std::make_unique<TFRecordReader>(ff.path, false);
  } catch (const DataError& e) {
    skip_run(o, ff, first_index, 0, expected, e.what());
    ff.items.push_back({-1, -1, 0, {}, e.what(), false});
    return ff;
  }
  // A record takes at least 16 bytes of framing: a count the file cannot hold is a wrong
  // dataset_info.json, not a corrupt record (episode numbers and image names follow from it).
  const std::int64_t fit = static_cast<std::int64_t>(ff.reader->size() / 16);
  if (expected > fit) {
    ff.items.push_back({-1,
                        -1,
                        0,
                        {},
                        "'" + ff.path + "': dataset_info.json says " + std::to_string(expected) + " records, but its " +
                            std::to_string(ff.reader->size()) + " bytes hold at most " + std::to_string(fit),
                        false,
                        1,
                        true});
    return ff;
  }
  std::int64_t record = 0;
  while (true) {
    const std::int64_t index = first_index + record;
    std::string_view bytes;
    try {
      if (!ff.reader->next(bytes, /*verify_data=*/false)) break;
    } catch (const DataError& e) {
      // The framing is lost: the rest of this file cannot be read.
      if (wanted(o, index)) ff.items.push_back({record, index, 0, {}, e.what(), false});
      ff.items.push_back({-1, -1, 0, {}, e.what(), false});
      skip_run(o, ff, first_index, record + 1, expected, "after an unreadable record");
      return ff;
    }
    if (record == expected) {  // one more than dataset_info.json says: its numbering is wrong
      ff.items.push_back({-1,
                          -1,
                          0,
                          {},
                          "'" + ff.path + "' holds more than the " + std::to_string(expected) +
                              " records dataset_info.json says (shardLengths)",
                          false,
                          1,
                          true});
      return ff;
    }
    if (wanted(o, index)) ff.items.push_back({record, index, ff.reader->record_offset(), bytes, {}, true});
    ++record;
    if (o.max_episodes >= 0 && first_index + record >= o.max_episodes) break;
  }
  const bool complete = o.max_episodes < 0 || first_index + expected <= o.max_episodes;
  if (complete && record != expected) {
    const std::string why = "'" + ff.path + "' holds " + std::to_string(record) + " records, dataset_info.json says " +
                            std::to_string(expected);
    ff.items.push_back({-1, -1, 0, {}, why, false});  // an error even when no missing record is this shard's
    skip_run(o, ff, first_index, record, expected, why);
  }
  return ff;
}

void generate_rlds(const GenDataOptions& o, const DatasetSpec& spec, const std::string& camera, FailureWriter& writer,
                   Stats& stats, ojson& inputs) {
  const RldsInfo info = read_rlds_info(o.rlds_dir);
  const RldsSplit& split = info.split(o.split);
  inputs.push_back({{"kind", "rlds"}, {"path", o.rlds_dir}, {"dataset", info.name}, {"split", split.name}});
  std::int64_t total = split.episodes();
  if (o.max_episodes >= 0) total = std::min(total, o.max_episodes);
  Progress progress("gen-data " + info.name + "/" + split.name, "episodes", total);
  std::int64_t seen = 0;
  const bool need_state = o.labels.delta == DeltaMode::kState;
  const int threads = o.threads > 0 ? o.threads : available_cores();
  std::vector<std::int64_t> first;  // the files to read and their first episode index
  for (std::int64_t f = 0, index = 0; f < static_cast<std::int64_t>(split.files.size()); ++f) {
    if (o.max_episodes >= 0 && index >= o.max_episodes) break;
    first.push_back(index);
    index += split.shard_lengths[static_cast<std::size_t>(f)];
  }

  // Decoding, labelling and writing a record's images: on any thread.
  struct State {
    ExampleRecord example;
    Episode ep;
    FailureWriter::PromptCache cache;
    std::vector<char> buffer;  // the file being read (whole files per thread)
  };
  auto work = [&](State& st, const FramedFile& ff, const RecordItem& item) {
    RecordResult out;
    if (!item.error.empty()) return out;
    try {
      if (!TFRecordReader::data_intact(item.bytes))
        throw DataError("'" + ff.path + "' record " + std::to_string(item.record) + " at byte " +
                        std::to_string(item.offset) + ": data CRC mismatch (corrupt record)");
      st.example.parse(item.bytes, "'" + ff.path + "' record " + std::to_string(item.record));
      st.ep = Episode{};
      decode_rlds_episode(st.example, spec, camera, need_state, st.ep);
      st.ep.dataset = info.name;
      st.ep.split = split.name;
      st.ep.file = ff.file;
      st.ep.record = item.record;
      st.ep.index = item.index;
      use_episode(st.ep, o, writer, st.cache, out.stats,
                  [&](PreparedRecord&& r) { out.records.push_back(std::move(r)); });
    } catch (const DataError& e) {
      out = RecordResult{};
      out.error = e.what();
    }
    return out;
  };
  // Counting and appending: on this thread, in record order, so the output is the same for any
  // number of threads.
  auto consume = [&](const FramedFile& ff, const RecordItem& item, RecordResult&& r) {
    const std::string& why = item.error.empty() ? r.error : item.error;
    if (!why.empty()) {
      if (!o.skip_corrupt || item.fatal) throw DataError(why);
      if (item.record >= 0 && item.run == 1) {
        skip(stats, ff.file, item.record, item.index, why);
      } else if (item.record >= 0) {  // a run: one entry with its count
        const std::int64_t n = wanted_in(o, item.index, item.index + item.run);
        stats.episodes_skipped += n;
        stats.skipped.push_back({{"file", ff.file},
                                 {"record", item.record},
                                 {"episode", item.index},
                                 {"records", item.run},
                                 {"skipped", n},
                                 {"reason", why}});
      }
    } else {
      stats.add(r.stats);
      for (auto& rec : r.records) writer.append(std::move(rec));
    }
    if (item.counts) progress.update(++seen);
  };

  const int files = static_cast<int>(first.size());
  if (files >= 2 * threads || threads == 1) {
    // Whole files per thread (real datasets have hundreds of shards): no barrier between files.
    struct FileResult {
      FramedFile ff;
      std::vector<RecordResult> results;
    };
    ordered_parallel(
        files, threads, [] { return std::make_unique<State>(); },
        [&](std::unique_ptr<State>& st, int f) {
          FileResult fr{
              frame_file(o, split, static_cast<std::size_t>(f), first[static_cast<std::size_t>(f)], st->buffer), {}};
          for (const RecordItem& item : fr.ff.items) {
            fr.results.push_back(work(*st, fr.ff, item));
            // A read error ends the run without --skip-corrupt: no point writing the rest.
            if (!o.skip_corrupt && !(item.error.empty() && fr.results.back().error.empty())) break;
          }
          fr.ff.reader.reset();  // the buffer is this thread's next file; the consumer needs no bytes
          for (RecordItem& item : fr.ff.items) item.bytes = {};
          return fr;
        },
        [&](int, FileResult&& fr) {
          for (std::size_t k = 0; k < fr.results.size(); ++k) consume(fr.ff, fr.ff.items[k], std::move(fr.results[k]));
        });
  } else {
    // Few files: the records of each file across the threads.
    std::vector<char> buffer;
    for (int f = 0; f < files; ++f) {
      const FramedFile ff =
          frame_file(o, split, static_cast<std::size_t>(f), first[static_cast<std::size_t>(f)], buffer);
      ordered_parallel(
          static_cast<int>(ff.items.size()), threads, [] { return std::make_unique<State>(); },
          [&](std::unique_ptr<State>& st, int k) { return work(*st, ff, ff.items[static_cast<std::size_t>(k)]); },
          [&](int k, RecordResult&& r) { consume(ff, ff.items[static_cast<std::size_t>(k)], std::move(r)); });
    }
  }
  progress.finish();
}

void generate_hdf5(const GenDataOptions& o, const DatasetSpec& spec, const std::string& camera, FailureWriter& writer,
                   Stats& stats, ojson& inputs) {
  std::int64_t index = 0;
  const bool need_state = o.labels.delta == DeltaMode::kState;
  std::int64_t total = 0;
  std::vector<std::int64_t> demos;
  for (const std::string& path : o.hdf5_files) demos.push_back(count_hdf5_demos(path));
  for (auto d : demos) total += d;
  if (o.max_episodes >= 0) total = std::min(total, o.max_episodes);
  Progress progress("gen-data hdf5", "episodes", total);
  std::int64_t seen = 0;
  FailureWriter::PromptCache cache;
  for (std::size_t f = 0; f < o.hdf5_files.size(); ++f) {
    const std::string& path = o.hdf5_files[f];
    inputs.push_back({{"kind", "hdf5"}, {"path", path}, {"split", o.split}});
    const std::string file = fs::path(path).filename().string();
    for_each_hdf5_episode(
        path, spec, spec.hdf5_camera_key(camera), need_state, o.instruction,
        [&](std::int64_t demo) { return wanted(o, index + demo); },
        [&](Episode& ep) {
          ep.camera = camera;  // fpc's name where the spec maps it (image_1 = eye_in_hand_rgb)
          ep.split = o.split;
          ep.index = index + ep.record;
          use_episode(ep, o, writer, cache, stats, [&](PreparedRecord&& r) { writer.append(std::move(r)); });
          progress.update(++seen);
        },
        [&](std::int64_t demo, const std::string& why) {
          if (!o.skip_corrupt) throw DataError(why);
          skip(stats, file, demo, index + demo, why);
        });
    index += demos[f];
  }
  progress.finish();
}

void generate_lerobot(const GenDataOptions& o, const DatasetSpec& spec, const std::string& camera,
                      FailureWriter& writer, Stats& stats, ojson& inputs) {
  const LeRobotInfo info = read_lerobot_info(o.lerobot_dir);
  if (const std::string why = lerobot_action_problem(info, spec); !why.empty())
    throw DataError("gen-data: '" + info.dir + "/meta/info.json': " + why + " (fpc inspect still describes it)");
  const std::string feature = lerobot_camera_feature(info, camera);
  std::vector<std::int64_t> chosen;
  if (!o.episodes.empty()) chosen = parse_episode_list(o.episodes);
  auto want = [&](std::int64_t e) {
    return (chosen.empty() || std::binary_search(chosen.begin(), chosen.end(), e)) && wanted(o, e);
  };
  std::int64_t total = 0;
  for (const auto& ep : info.episodes) total += want(ep.index) ? 1 : 0;
  std::vector<std::int64_t> in_meta;  // sorted: read_lerobot_info orders the episodes
  for (const auto& ep : info.episodes) in_meta.push_back(ep.index);
  for (std::int64_t e : chosen)
    if (!std::binary_search(in_meta.begin(), in_meta.end(), e))
      throw std::invalid_argument("gen-data: --episodes names episode " + std::to_string(e) + ", which '" + info.dir +
                                  "/meta' does not have (" + std::to_string(info.episodes.size()) + " episodes)");
  Progress progress("gen-data lerobot", "episodes", total);
  std::int64_t seen = 0;
  ojson absent = ojson::array();
  std::string first_absent;
  FailureWriter::PromptCache cache;
  const bool need_state = o.labels.delta == DeltaMode::kState;
  for_each_lerobot_episode(
      info, spec, feature, need_state, want,
      [&](Episode& ep) {
        use_episode(ep, o, writer, cache, stats, [&](PreparedRecord&& r) { writer.append(std::move(r)); });
        progress.update(++seen);
      },
      [&](std::int64_t episode, const std::string& why) {
        if (!o.skip_corrupt) throw DataError(why);
        const auto meta = std::find_if(info.episodes.begin(), info.episodes.end(),
                                       [&](const LeRobotEpisodeMeta& m) { return m.index == episode; });
        skip(stats, fs::relative(info.data_file(*meta), info.dir).string(), episode, episode, why);
        progress.update(++seen);
      },
      [&](std::int64_t episode, const std::vector<std::string>& files) {
        absent.push_back(episode);
        if (first_absent.empty() && !files.empty()) first_absent = files.front();
        progress.update(++seen);
      });
  progress.finish();
  if (total > 0 && static_cast<std::int64_t>(absent.size()) == total)
    throw DataError("gen-data: none of the " + std::to_string(total) + " episodes asked for is present in '" +
                    info.dir + "' (the first missing file: " + first_absent + ")");
  if (!absent.empty())
    std::fprintf(
        stderr,
        "gen-data: %zu of %lld episodes are absent from '%s' (their files are missing, first: %s); read the others\n",
        absent.size(), static_cast<long long>(total), info.dir.c_str(), first_absent.c_str());
  inputs.push_back({{"kind", "lerobot"},
                    {"path", info.dir},
                    {"codebase_version", info.version},
                    {"feature", feature},
                    {"absent_episodes", absent}});
}

// What an output was made from and with (stats.json "options"; the shard is its own field).
// Paths are absolute, so a resubmitted job from another directory still matches.
ojson options_json(const GenDataOptions& o) {
  auto absolute = [](const std::string& p) { return p.empty() ? p : fs::absolute(p).lexically_normal().string(); };
  ojson hdf5 = ojson::array();
  for (const auto& f : o.hdf5_files) hdf5.push_back(absolute(f));
  return {{"rlds", absolute(o.rlds_dir)},
          {"hdf5", hdf5},
          {"lerobot", absolute(o.lerobot_dir)},
          {"episodes", o.episodes},
          {"spec", o.spec},
          {"split", o.split},
          {"camera", o.camera},
          {"window", o.labels.window},
          {"delta_g", o.labels.delta_g},
          {"delta", to_string(o.labels.delta)},
          {"format", to_string(o.format)},
          {"examples", o.prompt.examples},
          {"base_frame_note", o.prompt.base_frame_note},
          {"corrections", o.corrections},
          {"max_episodes", o.max_episodes},
          {"skip_corrupt", o.skip_corrupt},
          {"check_images", o.check_images},
          {"instruction", o.instruction}};
}

// The output must not be, contain or lie inside an input: writing there would overwrite the
// dataset (its dataset_info.json) or make the next run read its own records.
void check_output_apart(const GenDataOptions& o) {
  std::vector<std::pair<std::string, bool>> inputs;  // path, is a directory
  if (!o.rlds_dir.empty()) inputs.emplace_back(o.rlds_dir, true);
  if (!o.lerobot_dir.empty()) inputs.emplace_back(o.lerobot_dir, true);
  for (const auto& f : o.hdf5_files) inputs.emplace_back(f, false);
  for (const auto& [path, directory] : inputs) {
    const bool contains = is_within(path, o.out), inside = is_within(o.out, path);  // a missing input: neither
    if (contains || (directory && inside))
      throw std::invalid_argument("gen-data: --out '" + o.out + "' " +
                                  (contains && inside ? "is"
                                   : contains         ? "contains"
                                                      : "is inside") +
                                  " the input '" + path + "'; write the dataset somewhere else");
  }
}

std::string shard_name(const GenDataOptions& o) {
  return std::to_string(o.shard_index) + "/" + std::to_string(o.shard_count);
}

}  // namespace

nlohmann::json complete_failure_dataset(const GenDataOptions& o) {
  const fs::path out(o.out);
  std::error_code ec;
  if (!fs::is_regular_file(out / kFailureJsonl, ec) || !fs::is_regular_file(out / "stats.json", ec)) return nullptr;
  try {
    const ojson s = ojson::parse(read_file((out / "stats.json").string()));
    if (s.value("shard", "") == shard_name(o) && s.contains("options") && s["options"] == options_json(o))
      return nlohmann::json::parse(s.dump());
  } catch (const std::exception&) {
  }
  return nullptr;
}

nlohmann::json generate_failure_dataset(const GenDataOptions& o) {
  if (o.out.empty()) throw std::invalid_argument("gen-data: --out is required");
  if (!o.rlds_dir.empty() + !o.hdf5_files.empty() + !o.lerobot_dir.empty() != 1)
    throw std::invalid_argument("gen-data: give one of --rlds DIR, --lerobot DIR or --hdf5 FILE...");
  if (!o.episodes.empty() && o.lerobot_dir.empty())
    throw std::invalid_argument("gen-data: --episodes is for --lerobot (RLDS and HDF5: --max-episodes, --shard)");
  if (o.shard_count < 1 || o.shard_index < 0 || o.shard_index >= o.shard_count)
    throw std::invalid_argument("gen-data: bad shard");
  std::string spec_name = o.spec;
  if (spec_name.empty()) {
    if (!o.rlds_dir.empty()) {
      const std::string dataset = read_rlds_info(o.rlds_dir).name;
      spec_name = guess_spec(dataset);
      if (spec_name.empty())
        throw DataError("gen-data: no built-in spec fits dataset '" + dataset + "'; pass --spec NAME|FILE.json");
    } else if (!o.lerobot_dir.empty()) {
      spec_name = guess_spec(fs::path(o.lerobot_dir).lexically_normal().filename().string());
      if (spec_name.empty()) spec_name = "lerobot";
    } else {
      spec_name = "libero";
    }
  }
  check_output_apart(o);
  const DatasetSpec spec = load_dataset_spec(spec_name);
  LanguageConfig lang = spec.language;
  const std::string camera = !o.camera.empty()        ? o.camera
                             : !o.rlds_dir.empty()    ? spec.camera
                             : !o.lerobot_dir.empty() ? spec.lerobot_camera
                                                      : spec.hdf5_camera;
  if (!o.lerobot_dir.empty()) {  // refused before anything is written
    const LeRobotInfo info = read_lerobot_info(o.lerobot_dir);
    if (const std::string why = lerobot_action_problem(info, spec); !why.empty())
      throw DataError("gen-data: '" + info.dir + "/meta/info.json': " + why + " (fpc inspect still describes it)");
    lerobot_camera_feature(info, camera);
  }
  fs::create_directories(o.out);
  fs::remove(fs::path(o.out) / kFailureJsonl);  // a stale complete-looking output must not survive a failed rerun

  FailureWriter writer(o.out, o.format, o.prompt, lang, o.corrections);
  Stats stats;
  ojson inputs = ojson::array();
  if (!o.rlds_dir.empty())
    generate_rlds(o, spec, camera, writer, stats, inputs);
  else if (!o.lerobot_dir.empty())
    generate_lerobot(o, spec, camera, writer, stats, inputs);
  else
    generate_hdf5(o, spec, camera, writer, stats, inputs);

  ojson j;
  j["inputs"] = inputs;
  j["spec"] = spec.name;
  j["camera"] = o.lerobot_dir.empty() ? camera : lerobot_camera_name(camera);
  j["delta"] = to_string(o.labels.delta);
  j["format"] = to_string(o.format);
  j["examples"] = o.prompt.examples;
  j["shard"] = shard_name(o);
  j["options"] = options_json(o);
  j.update(stats.to_json());
  j.update(writer.answer_stats());
  if (stats.episodes_read == 0 && stats.episodes_skipped > 0)  // --skip-corrupt skipped everything
    throw DataError("gen-data: all " + std::to_string(stats.episodes_skipped) +
                    " episodes were skipped as corrupt (first: " + stats.skipped.front().value("reason", "") +
                    "); nothing written");
  writer.finish(j);
  return nlohmann::json::parse(j.dump());
}

namespace {

// Sums two stats objects: numbers add, arrays concatenate, objects merge recursively; other
// values must agree.
void sum_into(ojson& a, const ojson& b, const std::string& path) {
  for (auto it = b.begin(); it != b.end(); ++it) {
    const std::string key = it.key();
    if (!a.contains(key)) {
      a[key] = it.value();
      continue;
    }
    ojson& x = a[key];
    const ojson& y = it.value();
    if (x.is_number_integer() && y.is_number_integer())
      x = x.get<std::int64_t>() + y.get<std::int64_t>();
    else if (x.is_array() && y.is_array())
      for (const auto& v : y) x.push_back(v);
    else if (x.is_object() && y.is_object())
      sum_into(x, y, path + key + "/");
    else if (x != y)
      throw DataError("gen-data merge: stats field '" + path + key + "' differs between inputs (" + x.dump() + " vs " +
                      y.dump() + "): they were not made with the same options");
  }
}

}  // namespace

nlohmann::json merge_failure_datasets(const std::vector<std::string>& inputs, const std::string& out) {
  if (inputs.empty()) throw std::invalid_argument("gen-data merge: no inputs");
  struct Line {
    std::string dataset, split;
    std::int64_t episode, step;
    std::string text;
  };
  std::vector<Line> lines;
  ojson stats, info, agreed = ojson::object();
  std::vector<std::string> shards;
  for (const std::string& in : inputs) {
    const std::string jsonl = (fs::path(in) / kFailureJsonl).string();
    std::error_code exists_ec;
    const fs::file_status st = fs::status(jsonl, exists_ec);  // ENOENT is "not found", not an error here
    if (exists_ec && st.type() != fs::file_type::not_found)
      throw DataError("gen-data merge: '" + jsonl + "' cannot be read (" + exists_ec.message() + ")");
    if (!fs::exists(st))
      throw DataError("gen-data merge: '" + in + "' has no " + std::string(kFailureJsonl) +
                      " (not a finished gen-data output)");
    std::ifstream f(jsonl);
    std::string text;
    std::int64_t n = 0;
    while (std::getline(f, text)) {
      ++n;
      ojson rec;
      try {
        rec = ojson::parse(text);
        const ojson& m = rec.at("meta");
        lines.push_back({m.at("dataset").get<std::string>(), m.at("split").get<std::string>(),
                         m.at("episode").get<std::int64_t>(), m.at("step").get<std::int64_t>(), text});
      } catch (const nlohmann::json::exception& e) {
        throw DataError("gen-data merge: '" + jsonl + "' line " + std::to_string(n) + ": " + e.what());
      }
      // The image: hard-linked (or copied) into the merged tree.
      const ojson& images = rec.contains("images") ? rec["images"] : ojson::array({rec.value("image", "")});
      for (const auto& rel : images) {
        // An image path must stay inside its output directory (no "..", not absolute).
        const fs::path rel_path = fs::path(rel.get<std::string>()).lexically_normal();
        if (rel_path.empty() || rel_path.is_absolute() || *rel_path.begin() == "..")
          throw DataError("gen-data merge: '" + jsonl + "' line " + std::to_string(n) + ": image path '" +
                          rel.get<std::string>() + "' leaves the output directory");
        const fs::path src = fs::path(in) / rel.get<std::string>();
        const fs::path dst = fs::path(out) / rel.get<std::string>();
        try {
          if (fs::exists(out) && fs::equivalent(fs::path(in), fs::path(out))) continue;
          fs::create_directories(dst.parent_path());
          const std::string tmp = dst.string() + ".tmp." + std::to_string(::getpid());
          std::error_code ec;
          fs::remove(tmp, ec);
          fs::create_hard_link(src, tmp, ec);
          if (ec) fs::copy_file(src, tmp, fs::copy_options::overwrite_existing);
          fs::rename(tmp, dst);
        } catch (const fs::filesystem_error& e) {  // a missing image, a symlink loop, a full disk
          throw DataError("gen-data merge: '" + jsonl + "' line " + std::to_string(n) + ": image '" + src.string() +
                          "': " + e.code().message());
        }
      }
    }
    ojson s = ojson::parse(read_file((fs::path(in) / "stats.json").string()));
    shards.push_back(s.value("shard", "?"));
    s.erase("shard");
    // Settings every shard shares (not summed: their arrays would be concatenated).
    for (const char* key : {"options", "language"}) {
      if (!s.contains(key)) continue;
      if (!agreed.contains(key)) agreed[key] = s[key];
      if (s[key] != agreed[key])
        throw DataError("gen-data merge: '" + in + "' was made with other options than '" + inputs.front() +
                        "' (stats.json \"" + key + "\": " + s[key].dump() + " vs " + agreed[key].dump() + ")");
      s.erase(key);
    }
    if (stats.is_null()) {
      stats = s;
      info = ojson::parse(read_file((fs::path(in) / "dataset_info.json").string()));
    } else {
      // inputs repeat per shard: keep one copy.
      s.erase("inputs");
      sum_into(stats, s, "");
    }
  }
  std::stable_sort(lines.begin(), lines.end(), [](const Line& a, const Line& b) {
    return std::tie(a.dataset, a.split, a.episode, a.step) < std::tie(b.dataset, b.split, b.episode, b.step);
  });
  check_shards_complete(shards, "gen-data merge");
  fs::create_directories(out);
  for (auto it = agreed.begin(); it != agreed.end(); ++it) stats[it.key()] = it.value();
  stats["merged_from"] = shards;
  write_file_atomic((fs::path(out) / "dataset_info.json").string(), info.dump(2) + "\n");
  write_file_atomic((fs::path(out) / "stats.json").string(), stats.dump(2) + "\n");
  AtomicFile jsonl((fs::path(out) / kFailureJsonl).string());
  for (const Line& l : lines) {
    jsonl.write(l.text);
    jsonl.write("\n");
  }
  jsonl.commit();
  return nlohmann::json::parse(stats.dump());
}

std::string canonical_camera(const std::string& camera) {
  std::vector<std::string> views = split(camera, '+');  // each view of "A+B" (views side by side)
  for (std::string& v : views)
    if (v == "wrist") v = "image_1";
  return join(views, "+");
}

std::string failure_data_camera(const std::string& dir) {
  const fs::path stats = fs::path(dir) / "stats.json";
  if (fs::exists(stats)) {
    const nlohmann::json j = nlohmann::json::parse(read_file(stats.string()), nullptr, false);
    if (j.is_object() && j.contains("camera") && j["camera"].is_string()) return canonical_camera(j["camera"]);
  }
  std::ifstream in(fs::path(dir) / kFailureJsonl);
  std::string line;
  if (!std::getline(in, line)) return "";
  const nlohmann::json r = nlohmann::json::parse(line, nullptr, false);
  std::string image;
  if (r.contains("images") && r["images"].is_array() && !r["images"].empty() && r["images"][0].is_string())
    image = r["images"][0];
  else if (r.contains("image") && r["image"].is_string())
    image = r["image"];
  const auto us = image.rfind('_'), dot = image.rfind('.');
  if (us == std::string::npos || dot == std::string::npos || dot < us) return "";
  return canonical_camera(image.substr(us + 1, dot - us - 1));
}

std::vector<std::string> failure_data_families(const std::string& dir) {
  std::set<std::string> families;
  const fs::path stats = fs::path(dir) / "stats.json";
  if (fs::exists(stats)) {
    const nlohmann::json j = nlohmann::json::parse(read_file(stats.string()), nullptr, false);
    if (j.is_object() && j.contains("families") && j["families"].is_array()) {
      for (const auto& f : j["families"])
        if (f.is_string()) families.insert(f.get<std::string>());
      return {families.begin(), families.end()};
    }
  }
  const std::string jsonl = (fs::path(dir) / kFailureJsonl).string();
  std::ifstream in(jsonl);
  if (!in) throw DataError("cannot open '" + jsonl + "'");
  std::string line;
  while (std::getline(in, line)) {
    const nlohmann::json r = nlohmann::json::parse(line, nullptr, false);
    if (!r.is_object() || !r.contains("meta") || !r["meta"].contains("file") || !r["meta"]["file"].is_string())
      return {};
    const std::string file = r["meta"]["file"];
    std::string family;
    for (const char* prefix : {"fpc sim ", "fpc rollout "})
      if (file.rfind(prefix, 0) == 0)
        family = file.substr(std::strlen(prefix), file.find(" seed ") - std::strlen(prefix));
    if (family.empty() || file.find(" seed ") == std::string::npos) return {};
    families.insert(family);
  }
  return {families.begin(), families.end()};
}

LanguageConfig failure_data_language(const std::string& dir) {
  const fs::path stats = fs::path(dir) / "stats.json";
  if (!fs::exists(stats)) return {};
  const nlohmann::json j = nlohmann::json::parse(read_file(stats.string()), nullptr, false);
  if (!j.is_object() || !j.contains("language")) return {};
  try {
    return language_from_json(j["language"], "'" + stats.string() + "'");
  } catch (const std::invalid_argument& e) {
    throw DataError(e.what());
  }
}

}  // namespace fpc
