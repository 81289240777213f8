// The dataset generator on the real bundled Bridge shard, corrupted copies of it, fpc-written
// TFRecords read back (and by an independent Python parser), and a LIBERO-layout HDF5 file made
// here.
#include <H5Cpp.h>
#include <gtest/gtest.h>

#include <chrono>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <future>
#include <map>
#include <nlohmann/json.hpp>
#include <random>
#include <thread>

#include "core/atomic_file.h"
#include "core/error.h"
#include "core/geometry.h"
#include "core/paths.h"
#include "data/crc32c.h"
#include "data/example.h"
#include "data/failure_dataset.h"
#include "data/jpeg.h"
#include "data/lerobot.h"
#include "data/lerobot_writer.h"
#include "data/png.h"
#include "data/rlds.h"
#include "data/tfrecord.h"

namespace fpc {
namespace {

namespace fs = std::filesystem;
const std::string kBridge = FPC_BRIDGE_DIR;
const std::string kShard = kBridge + "/bridge_dataset-train.tfrecord-00000-of-00001";

fs::path temp_dir(const std::string& name) {
  const fs::path p = fs::temp_directory_path() / ("fpc_data_test_" + std::to_string(::getpid())) / name;
  fs::remove_all(p);
  fs::create_directories(p);
  return p;
}

std::vector<nlohmann::json> read_jsonl(const fs::path& path) {
  std::ifstream in(path);
  std::vector<nlohmann::json> out;
  for (std::string line; std::getline(in, line);) out.push_back(nlohmann::json::parse(line));
  return out;
}

// A copy of the Bridge dataset directory whose shard `edit` may damage.
fs::path bridge_copy(const std::string& name, const std::function<void(std::string&)>& edit) {
  const fs::path dir = temp_dir(name);
  for (const char* f : {"dataset_info.json", "features.json"}) fs::copy_file(fs::path(kBridge) / f, dir / f);
  std::string bytes = read_file(kShard);
  edit(bytes);
  write_file_atomic((dir / fs::path(kShard).filename()).string(), bytes);
  return dir;
}

// Byte offset of record `n` in the bundled shard.
std::uint64_t record_offset(int n) {
  TFRecordReader r(kShard);
  std::string_view rec;
  for (int i = 0; i <= n; ++i) r.next(rec);
  return r.record_offset();
}

GenDataOptions bridge_options(const fs::path& out) {
  GenDataOptions o;
  o.rlds_dir = kBridge;
  o.out = out.string();
  return o;
}

TEST(Crc32c, KnownVectorAndBothPathsAgree) {
  EXPECT_EQ(crc32c("123456789", 9), 0xE3069283u);
  EXPECT_EQ(crc32c_portable("123456789", 9), 0xE3069283u);
  std::mt19937 rng(1);
  std::string buf(200003, '\0');
  for (auto& c : buf) c = static_cast<char>(rng());
  // Sizes on both sides of the 3-stream split (4096) and its remainders.
  for (std::size_t n : {0u, 1u, 7u, 8u, 9u, 63u, 64u, 1000u, 4095u, 4096u, 4099u, 8191u, 100000u, 200003u})
    EXPECT_EQ(crc32c(buf.data(), n), crc32c_portable(buf.data(), n)) << n;
}

// A JPEG cut short or with damaged entropy-coded data decodes without a libjpeg error, only
// warnings: those must make decode_jpeg refuse it (a truncated image once got "No. Move
// forward..." where the whole one gets "Yes.").
TEST(Jpeg, TruncatedAndCorruptDataAreRefused) {
  std::vector<std::uint8_t> rgb(64 * 64 * 3);
  for (std::size_t i = 0; i < rgb.size(); ++i) rgb[i] = static_cast<std::uint8_t>((i * 37) % 251);
  const std::string jpeg = encode_jpeg(rgb.data(), 64, 64, 90);
  EXPECT_EQ(decode_jpeg(jpeg, "whole").width, 64);
  try {
    decode_jpeg(jpeg.substr(0, jpeg.size() / 2), "'half.jpg'");
    FAIL() << "a truncated JPEG decoded";
  } catch (const DataError& e) {
    EXPECT_NE(std::string(e.what()).find("'half.jpg': corrupt or truncated JPEG data"), std::string::npos) << e.what();
  }
  std::string damaged = jpeg;
  for (std::size_t i = damaged.size() / 2; i < damaged.size() / 2 + 64; ++i) damaged[i] = static_cast<char>(0xFF);
  EXPECT_THROW(decode_jpeg(damaged, "damaged"), DataError);
}

TEST(TFRecord, WriterOutputReadsBackIdenticallyAndAppearsOnlyOnCommit) {
  const fs::path dir = temp_dir("roundtrip");
  const std::string path = (dir / "x.tfrecord").string();
  std::vector<std::string> records = {"", "a", std::string(100000, 'z')};
  std::mt19937 rng(2);
  for (int i = 0; i < 50; ++i) {
    std::string r(rng() % 3000, '\0');
    for (auto& c : r) c = static_cast<char>(rng());
    records.push_back(r);
  }
  {
    TFRecordWriter w(path);
    for (const auto& r : records) w.write(r);
    EXPECT_FALSE(fs::exists(path));
    w.commit();
  }
  TFRecordReader reader(path);
  std::string_view rec;
  for (const auto& want : records) {
    ASSERT_TRUE(reader.next(rec));
    EXPECT_EQ(rec, want);
  }
  EXPECT_FALSE(reader.next(rec));
  {
    TFRecordWriter abandoned((dir / "y.tfrecord").string());
    abandoned.write("never committed");
  }
  EXPECT_FALSE(fs::exists(dir / "y.tfrecord"));
  for (const auto& e : fs::directory_iterator(dir))
    EXPECT_EQ(e.path().filename().string().find(".tmp"), std::string::npos);
}

TEST(TFRecord, IndependentPythonParserReadsWhatFpcWrites) {
  const fs::path dir = temp_dir("python");
  const std::string path = (dir / "x.tfrecord").string();
  tensorflow::Example ex;
  auto& f = *ex.mutable_features()->mutable_feature();
  f["steps/action"].mutable_float_list()->add_value(0.25f);
  f["steps/action"].mutable_float_list()->add_value(-1.5f);
  f["steps/is_first"].mutable_int64_list()->add_value(1);
  f["steps/language_instruction"].mutable_bytes_list()->add_value("put the spoon on the towel");
  TFRecordWriter w(path);
  w.write(ex.SerializeAsString());
  w.write("raw bytes \x01\x02");
  w.commit();
  const std::string cmd = std::string(FPC_PYTHON) + " " + FPC_SOURCE_DIR + "/tests/tfrecord_read.py " + path + " " +
                          FPC_SOURCE_DIR + "/src/data/proto/example.proto > " + (dir / "out.json").string();
  ASSERT_EQ(std::system(cmd.c_str()), 0) << cmd;
  const auto j = nlohmann::json::parse(read_file((dir / "out.json").string()));
  ASSERT_EQ(j["records"].size(), 2u);
  EXPECT_EQ(j["records"][0]["features"]["steps/action"], nlohmann::json({0.25, -1.5}));
  EXPECT_EQ(j["records"][0]["features"]["steps/is_first"], nlohmann::json({1}));
  EXPECT_EQ(j["records"][0]["features"]["steps/language_instruction"], nlohmann::json({"put the spoon on the towel"}));
  EXPECT_EQ(j["records"][1]["length"], 12);
}

TEST(Rlds, BundledBridgeShardLayout) {
  const RldsInfo info = read_rlds_info(kBridge);
  EXPECT_EQ(info.name, "bridge_dataset");
  const RldsSplit& train = info.split("train");
  EXPECT_EQ(train.episodes(), 25);
  ASSERT_EQ(train.files.size(), 1u);
  EXPECT_EQ(fs::path(train.files[0]).filename(), "bridge_dataset-train.tfrecord-00000-of-00001");
  const RldsFeature* image = info.feature("steps/observation/image_0");
  ASSERT_NE(image, nullptr);
  EXPECT_EQ(image->kind, "image");
  EXPECT_EQ(image->encoding, "jpeg");
  EXPECT_EQ(image->shape, (std::vector<std::int64_t>{64, 64, 3}));
  EXPECT_EQ(info.feature("steps/action")->shape, std::vector<std::int64_t>{7});
  EXPECT_THROW(info.split("test"), DataError);

  TFRecordReader reader(train.files[0]);
  ExampleRecord ex;
  std::string_view rec;
  const DatasetSpec spec = load_dataset_spec("bridge");
  int episodes = 0, steps = 0;
  while (reader.next(rec)) {
    ex.parse(rec, "record");
    Episode ep;
    decode_rlds_episode(ex, spec, "image_0", true, ep);
    ++episodes;
    steps += ep.steps();
    EXPECT_EQ(ep.states.size(), 10u);
  }
  EXPECT_EQ(episodes, 25);
  EXPECT_EQ(steps, 250);
}

// Frames checked by hand from the shard's numbers (tests/README: episodes 5 and 12).
// Episode 5: action[6] = 1 x7, 0.16044, 0, 0 -> g = 0 x7, 0.83956, 1, 1: keyframe 7 (close);
// retained 4..7. Episode 12: action[6] = 1 x5, 0.99365, 0 x4: keyframe 6; retained 3..6.
std::map<std::pair<int, int>, std::string> answers_by_frame(const fs::path& out) {
  std::map<std::pair<int, int>, std::string> m;
  for (const auto& r : read_jsonl(out / "fpc_failure.jsonl"))
    m[{r["meta"]["episode"].get<int>(), r["meta"]["step"].get<int>()}] = r["messages"][1]["content"];
  return m;
}

TEST(GenData, HandCheckedFramesInEachDeltaMode) {
  const fs::path out = temp_dir("modes");
  GenDataOptions o = bridge_options(out / "action");
  generate_failure_dataset(o);
  auto a = answers_by_frame(out / "action");
  // a_7 - a_4 = (-0.00675, -0.00324, -0.00021, drz -0.00184): all within 0.01.
  EXPECT_EQ(a[std::make_pair(5, 4)], "Yes.");
  EXPECT_EQ(a[std::make_pair(5, 7)], "Yes.");  // the keyframe itself: a_c - a_c = 0
  // a_6 - a_3 in episode 12: dx -0.00155, dy 0.00821, dz -0.00232, drz 0.01007 + 0.02218 = 0.03225.
  EXPECT_EQ(a[std::make_pair(12, 3)], "No. Rotate counterclockwise. Small.");
  EXPECT_EQ(a.count(std::make_pair(5, 3)), 0u);  // outside the window

  o.out = (out / "state").string();
  o.labels.delta = DeltaMode::kState;
  generate_failure_dataset(o);
  auto s = answers_by_frame(out / "state");
  // state_7 - state_4: dx 0.01631, dy 0.01070, dz -0.02374, dyaw 0.02431.
  EXPECT_EQ(s[std::make_pair(5, 4)],
            "No. Move forward. Small. Move left. Small. Move down. Small. Rotate counterclockwise. Small.");
  // state_6 - state_3 in episode 12: dx 0.00731, dy -0.00406, dz -0.03490, dyaw -0.04158.
  EXPECT_EQ(s[std::make_pair(12, 3)], "No. Move down. Small. Rotate clockwise. Small.");

  o.out = (out / "cumulative").string();
  o.labels.delta = DeltaMode::kCumulative;
  generate_failure_dataset(o);
  auto c = answers_by_frame(out / "cumulative");
  // a_4 + a_5 + a_6: dx 0.01378, dy 0.00965, dz -0.02366, drz 0.01955.
  EXPECT_EQ(c[std::make_pair(5, 4)], "No. Move forward. Small. Move down. Small. Rotate counterclockwise. Small.");
  EXPECT_EQ(c[std::make_pair(5, 6)], "No. Move down. Small.");  // a_6 alone: dz -0.01066
}

TEST(GenData, BridgeShardRecordsImagesAndStats) {
  const fs::path out = temp_dir("bridge");
  const auto stats = generate_failure_dataset(bridge_options(out));
  EXPECT_EQ(stats["episodes_read"], 25);
  EXPECT_EQ(stats["episodes_labelled"], 19);
  EXPECT_EQ(stats["keyframes"], 19);
  EXPECT_EQ(stats["retained_frames"], 76);
  EXPECT_EQ(stats["pre_keyframe_frames"], 57);
  EXPECT_EQ(stats["pre_keyframe_yes"], 24);  // action mode: consecutive Bridge deltas differ by < 0.01
  EXPECT_EQ(stats["answers_yes"].get<int>() + stats["answers_no"].get<int>(), 76);

  // Every image is the source JPEG, byte for byte, and decodes as a 64x64 JPEG.
  std::vector<std::vector<std::string>> source;
  TFRecordReader reader(kShard);
  ExampleRecord ex;
  std::string_view rec;
  while (reader.next(rec)) {
    ex.parse(rec, "record");
    const auto& imgs = ex.bytes("steps/observation/image_0");
    source.emplace_back(imgs.begin(), imgs.end());
  }
  const auto records = read_jsonl(out / "fpc_failure.jsonl");
  ASSERT_EQ(records.size(), 76u);
  for (const auto& r : records) {
    const std::string rel = r["images"][0];
    const int ep = r["meta"]["episode"], step = r["meta"]["step"];
    char want[64];
    std::snprintf(want, sizeof want, "images/bridge_dataset/train/ep%06d_t%04d_image_0.jpg", ep, step);
    EXPECT_EQ(rel, want);
    const std::string bytes = read_file((out / rel).string());
    EXPECT_EQ(bytes, source[ep][step]) << rel;
    const RgbImage img = decode_jpeg(bytes, rel);
    EXPECT_EQ(img.width, 64);
    EXPECT_EQ(img.height, 64);
    EXPECT_EQ(r["messages"][0]["role"], "user");
    EXPECT_EQ(r["messages"][0]["content"].get<std::string>().rfind("<image>My task is to ", 0), 0u);
    EXPECT_EQ(r["meta"]["dataset"], "bridge_dataset");
    EXPECT_EQ(r["meta"]["file"], "bridge_dataset-train.tfrecord-00000-of-00001");
    EXPECT_LE(step, r["meta"]["keyframe"].get<int>());
    EXPECT_GE(step, r["meta"]["keyframe"].get<int>() - 3);
  }
  const auto info = nlohmann::json::parse(read_file((out / "dataset_info.json").string()));
  EXPECT_EQ(info["fpc_failure"]["file_name"], "fpc_failure.jsonl");
  EXPECT_EQ(info["fpc_failure"]["formatting"], "sharegpt");
}

TEST(GenData, QwenFormatAndNoExamples) {
  const fs::path out = temp_dir("qwen");
  GenDataOptions o = bridge_options(out);
  o.format = OutputFormat::kQwen;
  o.prompt.examples = false;
  o.max_episodes = 6;
  generate_failure_dataset(o);
  const auto records = read_jsonl(out / "fpc_failure.jsonl");
  ASSERT_FALSE(records.empty());
  for (const auto& r : records) {
    EXPECT_LT(r["meta"]["episode"].get<int>(), 6);
    EXPECT_EQ(r["conversations"][0]["from"], "human");
    EXPECT_EQ(r["conversations"][1]["from"], "gpt");
    const std::string prompt = r["conversations"][0]["value"];
    EXPECT_EQ(prompt.rfind("<image>\nMy task is to", 0), 0u);
    EXPECT_EQ(prompt.find("Example"), std::string::npos);
    EXPECT_TRUE(fs::exists(out / r["image"].get<std::string>()));
  }
}

TEST(GenData, ShardsMergeIntoTheSingleRunOutput) {
  const fs::path out = temp_dir("shards");
  generate_failure_dataset(bridge_options(out / "all"));
  for (int i = 0; i < 3; ++i) {
    GenDataOptions o = bridge_options(out / ("s" + std::to_string(i)));
    o.shard_index = i;
    o.shard_count = 3;
    generate_failure_dataset(o);
    for (const auto& r : read_jsonl(out / ("s" + std::to_string(i)) / "fpc_failure.jsonl"))
      EXPECT_EQ(r["meta"]["episode"].get<int>() % 3, i);
  }
  const auto stats = merge_failure_datasets({(out / "s0").string(), (out / "s1").string(), (out / "s2").string()},
                                            (out / "m").string());
  EXPECT_EQ(read_file((out / "m" / "fpc_failure.jsonl").string()),
            read_file((out / "all" / "fpc_failure.jsonl").string()));
  EXPECT_EQ(stats["retained_frames"], 76);
  EXPECT_EQ(stats["episodes_read"], 25);
  for (const auto& r : read_jsonl(out / "m" / "fpc_failure.jsonl"))
    EXPECT_EQ(read_file((out / "m" / r["images"][0].get<std::string>()).string()),
              read_file((out / "all" / r["images"][0].get<std::string>()).string()));
}

TEST(GenData, FlippedByteNamesFileRecordAndOffsetAndLeavesNothingComplete) {
  const std::uint64_t at = record_offset(7);
  const fs::path dir = bridge_copy("flipped", [&](std::string& b) { b[at + 5000] ^= 0x40; });
  GenDataOptions o = bridge_options(temp_dir("flipped_out"));
  o.rlds_dir = dir.string();
  try {
    generate_failure_dataset(o);
    FAIL() << "no error";
  } catch (const DataError& e) {
    const std::string m = e.what();
    EXPECT_NE(m.find("bridge_dataset-train.tfrecord-00000-of-00001' record 7 at byte " + std::to_string(at)),
              std::string::npos)
        << m;
    EXPECT_NE(m.find("data CRC mismatch"), std::string::npos) << m;
  }
  EXPECT_FALSE(fs::exists(fs::path(o.out) / "fpc_failure.jsonl"));
  EXPECT_FALSE(fs::exists(fs::path(o.out) / "stats.json"));

  o.skip_corrupt = true;
  const auto stats = generate_failure_dataset(o);
  EXPECT_EQ(stats["episodes_skipped"], 1);
  EXPECT_EQ(stats["skipped"][0]["record"], 7);
  EXPECT_EQ(stats["episodes_read"], 24);
  for (const auto& r : read_jsonl(fs::path(o.out) / "fpc_failure.jsonl")) EXPECT_NE(r["meta"]["episode"], 7);
}

TEST(GenData, TruncatedShardIsReported) {
  const std::uint64_t at = record_offset(20);
  const fs::path dir = bridge_copy("truncated", [&](std::string& b) { b.resize(at + 100); });
  GenDataOptions o = bridge_options(temp_dir("truncated_out"));
  o.rlds_dir = dir.string();
  try {
    generate_failure_dataset(o);
    FAIL() << "no error";
  } catch (const DataError& e) {
    const std::string m = e.what();
    EXPECT_NE(m.find("record 20 at byte " + std::to_string(at) + ": truncated record"), std::string::npos) << m;
  }
  EXPECT_FALSE(fs::exists(fs::path(o.out) / "fpc_failure.jsonl"));
  o.skip_corrupt = true;
  const auto stats = generate_failure_dataset(o);
  EXPECT_EQ(stats["episodes_skipped"], 5);  // records 20..24
  EXPECT_EQ(stats["episodes_read"], 20);
}

TEST(GenData, CorruptLengthHeader) {
  const std::uint64_t at = record_offset(3);
  const fs::path dir = bridge_copy("header", [&](std::string& b) { b[at + 2] ^= 0x01; });
  GenDataOptions o = bridge_options(temp_dir("header_out"));
  o.rlds_dir = dir.string();
  EXPECT_THROW(
      {
        try {
          generate_failure_dataset(o);
        } catch (const DataError& e) {
          EXPECT_NE(std::string(e.what()).find("record 3 at byte " + std::to_string(at) + ": length CRC mismatch"),
                    std::string::npos)
              << e.what();
          throw;
        }
      },
      DataError);
}

TEST(GenData, MissingFeatureWrongShapeAndNotAnImage) {
  GenDataOptions o = bridge_options(temp_dir("missing"));
  o.camera = "image_9";
  try {
    generate_failure_dataset(o);
    FAIL();
  } catch (const DataError& e) {
    EXPECT_NE(std::string(e.what()).find("record 0: missing feature 'steps/observation/image_9'"), std::string::npos)
        << e.what();
  }
  // A spec whose state has the wrong size per step.
  const fs::path spec = temp_dir("spec") / "bad.json";
  write_file_atomic(spec.string(), R"({"name": "bad", "action": [{"key": "steps/action", "size": 7}],
    "gripper": "open_is_one", "state": {"key": "steps/observation/state", "size": 8, "pose": "euler"}})");
  o = bridge_options(temp_dir("shape"));
  o.spec = spec.string();
  o.labels.delta = DeltaMode::kState;
  try {
    generate_failure_dataset(o);
    FAIL();
  } catch (const DataError& e) {
    EXPECT_NE(std::string(e.what()).find("feature 'steps/observation/state' has 70 values, expected 10 steps x 8"),
              std::string::npos)
        << e.what();
  }
  // Record 2 with a camera image that is not a JPEG/PNG.
  const fs::path dir = temp_dir("notimage");
  for (const char* f : {"dataset_info.json", "features.json"}) fs::copy_file(fs::path(kBridge) / f, dir / f);
  {
    TFRecordReader r(kShard);
    TFRecordWriter w((dir / fs::path(kShard).filename()).string());
    std::string_view rec;
    while (r.next(rec)) {
      if (r.record_index() != 2) {
        w.write(rec);
        continue;
      }
      tensorflow::Example ex;
      ASSERT_TRUE(ex.ParseFromArray(rec.data(), static_cast<int>(rec.size())));
      (*ex.mutable_features()->mutable_feature())["steps/observation/image_0"].mutable_bytes_list()->set_value(
          4, "GIF89a not a jpeg");
      w.write(ex.SerializeAsString());
    }
    w.commit();
  }
  o = bridge_options(temp_dir("notimage_out"));
  o.rlds_dir = dir.string();
  try {
    generate_failure_dataset(o);
    FAIL();
  } catch (const DataError& e) {
    EXPECT_NE(std::string(e.what()).find("record 2: feature 'steps/observation/image_0' step 4 is not a JPEG or PNG"),
              std::string::npos)
        << e.what();
  }
  EXPECT_FALSE(fs::exists(fs::path(o.out) / "fpc_failure.jsonl"));
}

// A LIBERO-layout HDF5 file: 3 demos of 12 steps, gripper -1 (open) -> +1 (closed) at step 8,
// 32x24 images with a red block at the stored top-left (the renders are upside down, as LIBERO's).
void write_libero_file(const std::string& path) {
  H5::H5File file(path, H5F_ACC_TRUNC);
  H5::Group data = file.createGroup("data");
  const std::string info = R"({"problem_name": "libero_test", "language_instruction": "put the bowl on the plate"})";
  H5::StrType str(H5::PredType::C_S1, info.size());
  data.createAttribute("problem_info", str, H5::DataSpace(H5S_SCALAR)).write(str, info);
  for (int d = 0; d < 3; ++d) {
    H5::Group demo = data.createGroup("demo_" + std::to_string(d));
    H5::Group obs = demo.createGroup("obs");
    const int T = 12, H = 24, W = 32;
    std::vector<double> actions(T * 7, 0.0), ee(T * 6, 0.0);
    for (int t = 0; t < T; ++t) {
      actions[t * 7 + 2] = -0.02;  // descending
      actions[t * 7 + 6] = t < 8 ? -1.0 : 1.0;
      ee[t * 6 + 0] = 0.5;
      ee[t * 6 + 2] = 0.3 - 0.02 * t;  // z
    }
    hsize_t adims[2] = {T, 7}, edims[2] = {T, 6}, idims[4] = {T, H, W, 3};
    demo.createDataSet("actions", H5::PredType::NATIVE_DOUBLE, H5::DataSpace(2, adims))
        .write(actions.data(), H5::PredType::NATIVE_DOUBLE);
    obs.createDataSet("ee_states", H5::PredType::NATIVE_DOUBLE, H5::DataSpace(2, edims))
        .write(ee.data(), H5::PredType::NATIVE_DOUBLE);
    std::vector<std::uint8_t> img(static_cast<std::size_t>(T) * H * W * 3, 40);
    for (int t = 0; t < T; ++t) {
      std::uint8_t* px = img.data() + static_cast<std::size_t>(t) * H * W * 3;
      // A red 12x6 block in the stored top-left corner: after the 180-degree turn, bottom-right.
      for (int y = 0; y < 6; ++y)
        for (int x = 0; x < 12; ++x) {
          std::uint8_t* p = px + (static_cast<std::size_t>(y) * W + x) * 3;
          p[0] = 250;
          p[1] = p[2] = 0;
        }
    }
    obs.createDataSet("agentview_rgb", H5::PredType::NATIVE_UINT8, H5::DataSpace(4, idims))
        .write(img.data(), H5::PredType::NATIVE_UINT8);
  }
}

TEST(GenData, LiberoHdf5GoesThrough) {
  const fs::path dir = temp_dir("hdf5");
  const std::string path = (dir / "libero_test_demo.hdf5").string();
  write_libero_file(path);
  GenDataOptions o;
  o.hdf5_files = {path};
  o.spec = "libero";
  o.out = (dir / "out").string();
  o.labels.delta = DeltaMode::kState;
  const auto stats = generate_failure_dataset(o);
  EXPECT_EQ(stats["episodes_read"], 3);
  EXPECT_EQ(stats["keyframes"], 3);
  EXPECT_EQ(stats["retained_frames"], 12);
  const auto records = read_jsonl(fs::path(o.out) / "fpc_failure.jsonl");
  ASSERT_EQ(records.size(), 12u);
  for (const auto& r : records) {
    EXPECT_EQ(r["meta"]["dataset"], "libero_test_demo");
    EXPECT_EQ(r["meta"]["keyframe"], 8);
    EXPECT_EQ(r["meta"]["event"], "close");
    EXPECT_NE(r["messages"][0]["content"].get<std::string>().find("put the bowl on the plate"), std::string::npos);
    const int step = r["meta"]["step"];
    // state z falls 0.02 per step: at t = 5 the keyframe is 3 steps (0.06 m) lower: "Move down. Small."
    EXPECT_EQ(r["messages"][1]["content"], step == 8 ? "Yes." : "No. Move down. Small.") << step;
    const std::string rel = r["images"][0];
    EXPECT_NE(rel.find("_agentview_rgb.jpg"), std::string::npos);
    const RgbImage img = decode_jpeg(read_file((fs::path(o.out) / rel).string()), rel);
    ASSERT_EQ(img.width, 32);
    ASSERT_EQ(img.height, 24);
    const std::uint8_t* bottom_right = img.pixels.data() + (static_cast<std::size_t>(21) * 32 + 28) * 3;
    EXPECT_GT(bottom_right[0], 200);  // red, turned upright
    EXPECT_LT(bottom_right[1], 60);
    EXPECT_LT(img.pixels[(2 * 32 + 3) * 3], 80);  // top-left is background
  }
  // Episode indices continue across files; a missing camera names the file, demo and dataset.
  o.hdf5_files = {path, path};
  o.labels.delta = DeltaMode::kAction;
  o.out = (dir / "two").string();
  EXPECT_EQ(generate_failure_dataset(o)["episodes_read"], 6);
  o.camera = "eye_in_hand_rgb";
  try {
    generate_failure_dataset(o);
    FAIL();
  } catch (const DataError& e) {
    EXPECT_NE(std::string(e.what()).find("group data/demo_0: missing dataset 'obs/eye_in_hand_rgb'"), std::string::npos)
        << e.what();
  }
}

TEST(GenData, RejectsBadOptions) {
  GenDataOptions o;
  o.out = temp_dir("opts").string();
  EXPECT_THROW(generate_failure_dataset(o), std::invalid_argument);  // no input
  EXPECT_THROW(parse_shard("2/2"), std::invalid_argument);
  EXPECT_THROW(parse_shard("a/2"), std::invalid_argument);
  EXPECT_EQ(parse_shard("1/4"), std::make_pair(1, 4));
  o.rlds_dir = kBridge;
  o.spec = "nonexistent_spec";
  EXPECT_THROW(generate_failure_dataset(o), DataError);
}

}  // namespace
}  // namespace fpc

namespace fpc {
namespace {

TEST(DatasetSpec, GripperConventionsMapToOneIsClosed) {
  DatasetSpec spec = load_dataset_spec("bridge");
  EXPECT_EQ(spec.convert_gripper({1.0, 0.56, 0.0}), (std::vector<double>{0.0, 1.0 - 0.56, 1.0}));
  spec = load_dataset_spec("libero");
  EXPECT_EQ(spec.convert_gripper({-1.0, 0.0, 1.0}), (std::vector<double>{0.0, 0.5, 1.0}));
  spec = load_dataset_spec("fractal");
  // Relative commands: 0 keeps the state, +1 closes, -1 opens; before the first command the
  // gripper is in the opposite state of it.
  EXPECT_EQ(spec.convert_gripper({0, 0, 1, 0, 0, -1, 0}), (std::vector<double>{0, 0, 1, 1, 1, 0, 0}));
  EXPECT_EQ(spec.convert_gripper({0, -1, 0, 1}), (std::vector<double>{1, 0, 0, 1}));
  EXPECT_EQ(spec.convert_gripper({0.05, -0.05}), (std::vector<double>{0, 0}));  // below the command threshold
  EXPECT_EQ(spec.action.size(), 3u);
  EXPECT_EQ(spec.camera, "image");
}

TEST(DatasetSpec, NumbersOutsideIntAreErrorsNotUndefinedBehaviour) {
  // fuzz/dataset_meta.cc found get<int>() of 3e83 (undefined behaviour under UBSan).
  for (const char* text : {R"({"name": "x", "action": [{"key": "a", "size": 3e83}]})",
                           R"({"name": "x", "action": [{"key": "a", "size": 7}], "state": {"key": "s", "size": 1e40}})",
                           R"({"name": "x", "action": [{"key": "a", "size": 99999999999999999999}]})"}) {
    try {
      parse_dataset_spec(text, "spec");
      FAIL() << text;
    } catch (const DataError& e) {
      EXPECT_NE(std::string(e.what()).find("expected an integer"), std::string::npos) << e.what();
    }
  }
}

TEST(DatasetSpec, SpecFileErrorsNameTheField) {
  const fs::path spec = temp_dir("specfile") / "s.json";
  write_file_atomic(spec.string(), R"({"name": "x", "action": [{"key": "a", "size": 6}]})");
  try {
    load_dataset_spec(spec.string());
    FAIL();
  } catch (const DataError& e) {
    EXPECT_NE(std::string(e.what()).find("field 'action': parts add up to 6, not 7"), std::string::npos) << e.what();
  }
  write_file_atomic(spec.string(), R"({"name": "x", "action": [{"key": "a", "size": 7}], "gripper": "sticky"})");
  EXPECT_THROW(load_dataset_spec(spec.string()), DataError);
  write_file_atomic(spec.string(), R"({"name": "x", "action": [{"key": "a", "size": 7}], "directions": {"+y": "right",
    "-y": "left"}})");
  const DatasetSpec s = load_dataset_spec(spec.string());
  EXPECT_EQ(s.language.directions.word({Axis::kY, +1}), "right");
}

TEST(Geometry, YawFromQuaternionAndAxisAngle) {
  const double a = 0.7;
  EXPECT_NEAR(yaw_from_quaternion(0, 0, std::sin(a / 2), std::cos(a / 2)), a, 1e-12);
  EXPECT_NEAR(yaw_from_axis_angle(0, 0, a), a, 1e-12);
  EXPECT_NEAR(yaw_from_axis_angle(0, 0, 0), 0, 1e-12);
  EXPECT_NEAR(wrap_angle(3 * M_PI / 2), -M_PI / 2, 1e-12);
}

TEST(Paths, NamesFromDataAreSingleComponentsAndTemplatesStayInside) {
  for (const char* ok : {"observation.images.cam_high", "image_0", "a b", "x..y", "..."})
    EXPECT_TRUE(is_path_component(ok)) << ok;
  for (const std::string bad :
       {std::string(""), std::string("."), std::string(".."), std::string("a/b"), std::string("/abs"),
        std::string("a\\b"), std::string("a\nb"), std::string(1, '\0'), std::string(256, 'x')})
    EXPECT_FALSE(is_path_component(bad)) << bad;
  EXPECT_TRUE(stays_inside("data/chunk-000/episode_000000.parquet"));
  for (const char* bad : {"", "/etc/passwd", "../x", "data/../../x", "data/.."}) EXPECT_FALSE(stays_inside(bad)) << bad;
  const fs::path dir = temp_dir("paths");
  EXPECT_TRUE(is_within(dir / "a" / "b", dir));
  EXPECT_TRUE(is_within(dir, dir));
  EXPECT_FALSE(is_within(dir.parent_path(), dir));
  EXPECT_FALSE(is_within(dir.string() + "x", dir));  // a sibling with the same prefix
  fs::create_symlink(dir.parent_path(), dir / "up");
  EXPECT_FALSE(is_within(dir / "up" / "elsewhere", dir));  // through a symlink out
  EXPECT_FALSE(path_taken(dir / "none"));
  fs::create_symlink(dir / "nowhere", dir / "dangling");
  EXPECT_TRUE(path_taken(dir / "dangling"));
}

TEST(LeRobot, EpisodeListsEndAtTheirLastIndex) {
  EXPECT_EQ(parse_episode_list("9223372036854775807"), std::vector<std::int64_t>{INT64_MAX});
  EXPECT_EQ(parse_episode_list("9223372036854775806-9223372036854775807"),
            (std::vector<std::int64_t>{INT64_MAX - 1, INT64_MAX}));
  EXPECT_EQ(parse_episode_list("3,0-2,2"), (std::vector<std::int64_t>{0, 1, 2, 3}));
  EXPECT_THROW(parse_episode_list("9223372036854775808"), std::invalid_argument);
  EXPECT_THROW(parse_episode_list("0-99999999"), std::invalid_argument);
}

TEST(LeRobot, MetaIsBoundedByWhatInfoJsonDeclares) {
  const std::string info = R"({"codebase_version": "v2.1", "fps": 10, "total_episodes": 2, "total_tasks": 1,
    "total_frames": 20, "data_path": "data/chunk-{episode_chunk:03d}/episode_{episode_index:06d}.parquet",
    "video_path": "videos/chunk-{episode_chunk:03d}/{video_key}/episode_{episode_index:06d}.mp4",
    "features": {"observation.images.top": {"dtype": "video", "shape": [48, 64, 3],
                 "names": ["height", "width", "channels"]}, "action": {"dtype": "float32", "shape": [7]}}})";
  const std::string tasks = R"({"task_index": 0, "task": "pick"})"
                            "\n";
  const std::string episodes = R"({"episode_index": 0, "tasks": ["pick"], "length": 10})"
                               "\n"
                               R"({"episode_index": 1, "tasks": ["pick"], "length": 10})"
                               "\n";
  const LeRobotInfo ok = parse_lerobot_meta("/d", info, tasks, episodes);
  ASSERT_EQ(ok.episodes.size(), 2u);
  EXPECT_EQ(ok.data_file(ok.episodes[1]), "/d/data/chunk-000/episode_000001.parquet");
  EXPECT_EQ(ok.features[0].width, 64);
  EXPECT_EQ(ok.features[0].height, 48);
  auto refused = [&](const std::string& i, const std::string& t, const std::string& e, const std::string& says) {
    try {
      parse_lerobot_meta("/d", i, t, e);
      ADD_FAILURE() << "accepted; expected: " << says;
    } catch (const DataError& err) {
      EXPECT_NE(std::string(err.what()).find(says), std::string::npos) << err.what();
    }
  };
  auto with = [&](const std::string& from, const std::string& to) {
    std::string i = info;
    i.replace(i.find(from), from.size(), to);
    return i;
  };
  refused(with("\"fps\": 10", "\"fps\": 10, \"x\": " + std::string(100000, '[') + std::string(100000, ']')), tasks,
          episodes, "nested deeper than 64");
  refused(info, tasks,
          episodes + R"({"episode_index": 2, "length": 1})"
                     "\n",
          "more episodes than meta/info.json's total_episodes declares (2)");
  refused(info,
          tasks + R"({"task_index": 1, "task": "place"})"
                  "\n",
          episodes, "more tasks than meta/info.json's total_tasks declares (1)");
  refused(with("\"total_frames\": 20", "\"total_frames\": 19"), tasks, episodes, "add up to 20 frames");
  refused(with("\"total_tasks\": 1", "\"total_tasks\": -1"), tasks, episodes, "negative");
  refused(with("{episode_index:06d}.parquet", "{episode_index:0100000000d}.parquet"), tasks, episodes, "at most 32");
  refused(with("data/chunk", "/etc/chunk"), tasks, episodes, "not a path inside the dataset");
  refused(with("observation.images.top", "observation.images.top/../../x"), tasks, episodes, "single file name");
  refused(info, tasks,
          R"({"episode_index": 18446744073709551615, "length": 1})"
          "\n",
          "not an integer");
}

// The LeRobot writer's AV1 encoder (SVT-AV1) waits forever in its deinit for an end of stream it
// never got: every way out of encode_video after the encoder started must send one.
void expect_returns(const std::string& what, const std::function<void()>& run) {
  auto done = std::make_shared<std::promise<std::string>>();
  std::future<std::string> result = done->get_future();
  std::thread([run, done] {
    try {
      run();
      done->set_value("returned");
    } catch (const std::exception& e) {
      done->set_value(std::string("threw: ") + e.what());
    }
  }).detach();
  if (result.wait_for(std::chrono::seconds(120)) != std::future_status::ready) {
    ADD_FAILURE() << what << ": still running after 120 s (the encoder hangs)";
    std::fflush(nullptr);
    std::_Exit(1);  // a hung thread cannot be joined
  }
  const std::string how = result.get();
  EXPECT_EQ(how.rfind("threw: ", 0), 0u) << what << ": " << how;
  std::cout << what << ": " << how << "\n";
}

TEST(LeRobotWriter, AnEncoderStoppedMidwayReturnsWithAnError) {
  const fs::path dir = temp_dir("lerobot_writer");
  std::vector<std::uint8_t> small(32 * 32 * 3, 128), right(64 * 64 * 3, 100);
  const std::string wrong_size = encode_png(small.data(), 32, 32, 1), good = encode_png(right.data(), 64, 64, 1);
  auto options = [&](const std::string& name) {
    LeRobotWriteOptions o;
    o.dir = (dir / name).string();
    o.state_names = {"x"};
    o.action_names = {"dx"};
    o.cameras.push_back({"observation.images.image_0", 64, 64});
    return o;
  };
  // A frame of the wrong size, after two good ones went into the encoder.
  expect_returns("a frame of the wrong size", [&] {
    LeRobotWriter w(options("wrong_size"));
    w.add_episode("pick", {{0}, {0}, {0}}, {{0}, {0}, {0}}, {{good, good, wrong_size}});
    w.finish();
  });
  EXPECT_FALSE(fs::exists(dir / "wrong_size"));
  EXPECT_FALSE(fs::exists(dir / "wrong_size.partial"));
  // The temporary video file cannot be opened (a directory stands where it goes).
  expect_returns("an unopenable temporary video file", [&] {
    LeRobotWriter w(options("unopenable"));
    const fs::path video = fs::path(w.partial_dir()) / "videos/observation.images.image_0/chunk-000/file-000.mp4";
    fs::create_directories(video.string() + ".tmp." + std::to_string(::getpid()) + ".mp4");
    w.add_episode("pick", {{0}, {0}}, {{0}, {0}}, {{good, good}});
    w.finish();
  });
  EXPECT_FALSE(fs::exists(dir / "unopenable"));
}

}  // namespace
}  // namespace fpc
