// fpc.RldsWriter: episodes a Python loop made (a harness fpc does not own, SIMPLER's) written as an
// RLDS dataset in the layout of the bundled Bridge shard, through the same RldsWriter as
// `fpc sim record`, so that `fpc gen-data --spec bridge`, `fpc train policy --data` and any RLDS
// reader take them as they take the shard.
#include <google/protobuf/io/coded_stream.h>
#include <google/protobuf/io/zero_copy_stream_impl_lite.h>
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>

#include <cmath>
#include <cstdint>
#include <memory>
#include <stdexcept>
#include <string>

#include "data/jpeg.h"
#include "data/proto/example.pb.h"
#include "data/rlds_writer.h"

namespace py = pybind11;
using namespace py::literals;

namespace fpc {
namespace {

using Bytes = py::array_t<std::uint8_t, py::array::c_style | py::array::forcecast>;
using Floats = py::array_t<float, py::array::c_style | py::array::forcecast>;

class PyRldsWriter {
 public:
  PyRldsWriter(const std::string& out, const std::string& name, std::int64_t total_episodes,
               std::int64_t episodes_per_shard) {
    if (out.empty()) throw py::value_error("out: a folder");
    if (total_episodes < 1) throw py::value_error("total_episodes: at least 1 (the shard names carry it)");
    writer_ = std::make_unique<RldsWriter>(out, name, "train", total_episodes, episodes_per_shard);
    total_ = total_episodes;
  }

  void write(const Bytes& images, const Floats& state, const Floats& action, const std::string& instruction,
             bool success, std::int64_t episode_id, const std::string& file_path) {
    if (!writer_) throw std::runtime_error("RldsWriter: finished");
    if (writer_->written() >= total_) {
      throw py::value_error("RldsWriter: all " + std::to_string(total_) + " episodes are written");
    }
    const std::string where = "episode " + std::to_string(episode_id) + ": ";
    if (images.ndim() != 4 || images.shape(3) != 3 || images.shape(0) < 1) {
      throw py::value_error(where + "images: expected uint8 [T, H, W, 3] with T >= 1");
    }
    const py::ssize_t steps = images.shape(0), height = images.shape(1), width = images.shape(2);
    if (height_ == 0) {
      height_ = static_cast<int>(height);
      width_ = static_cast<int>(width);
    } else if (height != height_ || width != width_) {
      throw py::value_error(where + "images: " + std::to_string(height) + " x " + std::to_string(width) +
                            ", the dataset's are " + std::to_string(height_) + " x " + std::to_string(width_));
    }
    if (state.ndim() != 2 || state.shape(0) != steps || state.shape(1) < 1) {
      throw py::value_error(where + "state: expected float [T, S] with T = " + std::to_string(steps));
    }
    if (state_size_ == 0) state_size_ = static_cast<int>(state.shape(1));
    if (state.shape(1) != state_size_) throw py::value_error(where + "state: its size differs from earlier episodes'");
    if (action.ndim() != 2 || action.shape(0) != steps || action.shape(1) != 7) {
      throw py::value_error(where + "action: expected float [T, 7] with T = " + std::to_string(steps));
    }
    for (const Floats* a : {&state, &action}) {
      const float* p = a->data();
      for (py::ssize_t i = 0; i < a->size(); ++i) {
        if (!std::isfinite(p[i])) {
          throw py::value_error(where + (a == &state ? "state" : "action") + ": a value that is not finite");
        }
      }
    }

    tensorflow::Example ex;
    auto& f = *ex.mutable_features()->mutable_feature();
    auto* image0 = f["steps/observation/image_0"].mutable_bytes_list();
    auto* states = f["steps/observation/state"].mutable_float_list();
    auto* actions = f["steps/action"].mutable_float_list();
    auto* instructions = f["steps/language_instruction"].mutable_bytes_list();
    auto* first = f["steps/is_first"].mutable_int64_list();
    auto* last = f["steps/is_last"].mutable_int64_list();
    auto* terminal = f["steps/is_terminal"].mutable_int64_list();
    auto* reward = f["steps/reward"].mutable_float_list();
    auto* discount = f["steps/discount"].mutable_float_list();
    const std::uint8_t* pixels = images.data();
    const std::size_t frame = static_cast<std::size_t>(height * width * 3);
    {
      py::gil_scoped_release release;  // JPEG encoding is most of a write
      for (py::ssize_t t = 0; t < steps; ++t) {
        image0->add_value(encode_jpeg(pixels + t * frame, static_cast<int>(width), static_cast<int>(height), 95));
      }
    }
    for (py::ssize_t i = 0; i < state.size(); ++i) states->add_value(state.data()[i]);
    for (py::ssize_t i = 0; i < action.size(); ++i) actions->add_value(action.data()[i]);
    for (py::ssize_t t = 0; t < steps; ++t) {
      const bool end = t == steps - 1;
      instructions->add_value(instruction);
      first->add_value(t == 0);
      last->add_value(end);
      terminal->add_value(end && success);
      reward->add_value(end && success ? 1.0f : 0.0f);
      discount->add_value(1.0f);
    }
    f["episode_metadata/success"].mutable_int64_list()->add_value(success);
    f["episode_metadata/episode_id"].mutable_int64_list()->add_value(episode_id);
    f["episode_metadata/file_path"].mutable_bytes_list()->add_value(file_path);
    std::string bytes;
    {
      google::protobuf::io::StringOutputStream stream(&bytes);
      google::protobuf::io::CodedOutputStream coded(&stream);
      coded.SetSerializationDeterministic(true);  // the same episode, the same bytes
      ex.SerializeToCodedStream(&coded);
    }
    writer_->write(bytes);
  }

  void finish(const std::string& description) {
    if (!writer_) throw std::runtime_error("RldsWriter: finished");
    if (writer_->written() != total_) {
      throw py::value_error("RldsWriter: " + std::to_string(writer_->written()) + " of " + std::to_string(total_) +
                            " episodes written: the shard names promise " + std::to_string(total_));
    }
    const nlohmann::json obs = {{"image_0", tfds_image(height_, width_, "Third-person camera RGB observation.")},
                                {"state", tfds_tensor({state_size_}, "float32",
                                                      "Robot state: the tool point [x, y, z, roll, pitch, yaw] "
                                                      "in the base frame and the gripper's closure.")}};
    const nlohmann::json steps = {
        {"observation", tfds_dict(obs)},
        {"action", tfds_tensor({7}, "float32",
                               "Robot action: [dx, dy, dz, droll, dpitch, dyaw] in the base frame, gripper 1 open.")},
        {"language_instruction", tfds_text("Language instruction.")},
        {"is_first", tfds_scalar("bool", "True on first step of the episode.")},
        {"is_last", tfds_scalar("bool", "True on last step of the episode.")},
        {"is_terminal", tfds_scalar("bool", "True on the last step if the task succeeded.")},
        {"reward", tfds_scalar("float32", "1 on the last step if the task succeeded, else 0.")},
        {"discount", tfds_scalar("float32", "Discount, always 1.")}};
    const nlohmann::json meta = {{"success", tfds_scalar("bool", "Task success.")},
                                 {"episode_id", tfds_scalar("int64", "Episode index.")},
                                 {"file_path", tfds_text("Where the episode came from.")}};
    writer_->finish(tfds_episode(steps, meta), description);
    writer_.reset();
  }

  std::int64_t written() const { return writer_ ? writer_->written() : total_; }

 private:
  std::unique_ptr<RldsWriter> writer_;
  std::int64_t total_ = 0;
  int height_ = 0, width_ = 0, state_size_ = 0;
};

}  // namespace

void bind_rlds(py::module_& m) {
  py::class_<PyRldsWriter>(m, "RldsWriter",
                           "Episodes written as an RLDS dataset in the Bridge shard's layout (fpc gen-data --spec "
                           "bridge and fpc train policy --data read it); dataset_info.json last, so its presence "
                           "means the dataset is complete.")
      .def(py::init<const std::string&, const std::string&, std::int64_t, std::int64_t>(), "out"_a, "name"_a,
           "total_episodes"_a, "episodes_per_shard"_a = 100)
      .def("write", &PyRldsWriter::write, "images"_a, "state"_a, "action"_a, "instruction"_a, "success"_a,
           "episode_id"_a, "file_path"_a = "",
           "One episode: images uint8 [T, H, W, 3] (JPEG-encoded here), state float [T, S], action float [T, 7] "
           "(Bridge's: [dx, dy, dz, droll, dpitch, dyaw, gripper], gripper 1 open).")
      .def("finish", &PyRldsWriter::finish, "description"_a = "",
           "Writes features.json and dataset_info.json; every promised episode must be written.")
      .def_property_readonly("written", &PyRldsWriter::written);
}

}  // namespace fpc
