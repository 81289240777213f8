#include "policy/policy_spec.h"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <filesystem>
#include <fstream>
#include <map>
#include <sstream>
#include <stdexcept>

#include "core/geometry.h"
#include "core/strings.h"

namespace fpc::policy {

namespace {

// The presets, written as the JSON a user writes for their own model and robot.
// fpc: fpc's own conventions, for fpc on both ends of the socket (fpc serve <-> fpc eval).
const char* kFpc = R"json({
  "name": "fpc",
  "description": "fpc's own conventions: the sim's cameras as rendered, its 7-D state, 7-D delta actions with g = 1 closed",
  "protocol": "openpi",
  "images": [{"key": "observation/image", "camera": "image_0"},
             {"key": "observation/wrist_image", "camera": "image_1"}],
  "state": {"key": "observation/state", "layout": ["x", "y", "z", "roll", "pitch", "yaw", "gripper"], "dtype": "float64"},
  "prompt": "prompt",
  "fpc_keys": true,
  "action": {"key": "actions", "dim": 7, "gripper_convention": "closed_is_one", "dtype": "float64"}
})json";

// openpi's LIBERO example (examples/libero/main.py) and pi0 / pi0-FAST LIBERO checkpoints:
// 224 x 224 images padded, state = eef position, orientation as a rotation vector, the two
// finger joints; actions in robosuite's OSC_POSE units (0.05 m, 0.5 rad per unit), gripper -1
// open / +1 closed.
const char* kOpenpiLibero = R"json({
  "name": "openpi-libero",
  "description": "openpi pi0 / pi0-FAST on LIBERO (openpi examples/libero)",
  "protocol": "openpi",
  "images": [{"key": "observation/image", "camera": "image_0", "width": 224, "height": 224, "resize": "pad"},
             {"key": "observation/wrist_image", "camera": "image_1", "width": 224, "height": 224, "resize": "pad"}],
  "state": {"key": "observation/state",
            "layout": ["x", "y", "z", "axis_angle_x", "axis_angle_y", "axis_angle_z", "finger", "-finger"],
            "finger_open": 0.04},
  "prompt": "prompt",
  "action": {"key": "actions", "dim": 7, "translation_scale": 0.05, "rotation_scale": 0.5, "rotation": "axis_angle",
             "gripper_convention": "minus_one_open"}
})json";

// DROID's Cartesian action space (DROID RLDS action_dict: cartesian_velocity x 6 + gripper
// position, scaled by DROID's max_lin_delta 0.075 m and max_rot_delta 0.15 rad per step) with
// openpi's DROID observation keys. openpi's pi0-FAST-DROID checkpoint itself reads joint
// positions and answers joint velocities, which fpc's end-effector corrections cannot act on.
const char* kOpenpiDroid = R"json({
  "name": "openpi-droid",
  "description": "a DROID policy with Cartesian velocity actions, openpi's DROID observation keys",
  "protocol": "openpi",
  "images": [{"key": "observation/exterior_image_1_left", "camera": "image_0", "width": 224, "height": 224, "resize": "pad"},
             {"key": "observation/wrist_image_left", "camera": "image_1", "width": 224, "height": 224, "resize": "pad"}],
  "state": {"key": "observation/cartesian_position", "layout": ["x", "y", "z", "roll", "pitch", "yaw"]},
  "extra_state": [{"key": "observation/gripper_position", "layout": ["gripper"]}],
  "prompt": "prompt",
  "action": {"key": "actions", "dim": 7, "translation_scale": 0.075, "rotation_scale": 0.15,
             "gripper_convention": "closed_is_one"}
})json";

// OpenVLA's REST server (vla-scripts/deploy.py) with the Bridge statistics.
const char* kOpenvlaBridge = R"json({
  "name": "openvla-bridge",
  "description": "OpenVLA (7B) behind vla-scripts/deploy.py, Bridge V2 (WidowX) action statistics",
  "protocol": "openvla",
  "images": [{"key": "image", "camera": "image_0", "width": 256, "height": 256, "resize": "resize"}],
  "prompt": "instruction",
  "extra": {"unnorm_key": "bridge_orig"},
  "action": {"dim": 7, "gripper_convention": "open_is_one"}
})json";

// CogACT's REST server (scripts/deploy.py): it crops the centre square of a wider image, so a
// square camera is padded to be wider than tall.
const char* kCogactBridge = R"json({
  "name": "cogact-bridge",
  "description": "CogACT behind scripts/deploy.py, Bridge V2 (WidowX) statistics",
  "protocol": "cogact",
  "images": [{"key": "images", "camera": "image_0", "resize": "pad_width"}],
  "prompt": "task_description",
  "action": {"dim": 7, "gripper_convention": "open_is_one"}
})json";

const char* kCogactFractal = R"json({
  "name": "cogact-fractal",
  "description": "CogACT behind scripts/deploy.py, Fractal (Google Robot) statistics (--unnorm_key fractal20220817_data)",
  "protocol": "cogact",
  "images": [{"key": "images", "camera": "image_0", "resize": "pad_width"}],
  "prompt": "task_description",
  "action": {"dim": 7, "gripper_convention": "open_is_one"}
})json";

const std::map<std::string, const char*>& presets() {
  static const std::map<std::string, const char*> m = {
      {"fpc", kFpc},
      {"openpi-libero", kOpenpiLibero},
      {"openpi-droid", kOpenpiDroid},
      {"openvla-bridge", kOpenvlaBridge},
      {"cogact-bridge", kCogactBridge},
      {"cogact-fractal", kCogactFractal},
  };
  return m;
}

[[noreturn]] void fail(const std::string& where, const std::string& field, const std::string& why) {
  throw std::invalid_argument(where + ": field '" + field + "': " + why);
}

// An integer in [lo, hi]. nlohmann's get<int>() of 3e83 is undefined behaviour, so the type and
// range come first.
int int_value(const nlohmann::json& v, int lo, int hi, const std::string& where, const std::string& field) {
  if (!v.is_number_integer() || v.get<std::int64_t>() < lo || v.get<std::int64_t>() > hi ||
      (v.is_number_unsigned() && v.get<std::uint64_t>() > static_cast<std::uint64_t>(hi)))
    fail(where, field, "expected an integer in [" + std::to_string(lo) + ", " + std::to_string(hi) + "]");
  return static_cast<int>(v.get<std::int64_t>());
}

// The same for field `key` of an object, `fallback` when absent.
int int_field(const nlohmann::json& parent, const std::string& key, int fallback, int lo, int hi,
              const std::string& where, const std::string& field) {
  return parent.contains(key) ? int_value(parent[key], lo, hi, where, field) : fallback;
}

std::string dtype_code(const std::string& s, const std::string& where, const std::string& field) {
  if (s == "float32" || s == "<f4") return "<f4";
  if (s == "float64" || s == "<f8") return "<f8";
  fail(where, field, "'" + s + "' (expected float32 or float64)");
}

const std::vector<std::string>& state_fields() {
  static const std::vector<std::string> f = {"x",
                                             "y",
                                             "z",
                                             "roll",
                                             "pitch",
                                             "yaw",
                                             "axis_angle_x",
                                             "axis_angle_y",
                                             "axis_angle_z",
                                             "gripper",
                                             "gripper_open",
                                             "finger",
                                             "-finger",
                                             "zero"};
  return f;
}

StateSpec parse_state(const nlohmann::json& s, const std::string& where, const std::string& field) {
  StateSpec st;
  if (!s.is_object()) fail(where, field, "expected an object with 'key' and 'layout'");
  st.key = s.value("key", "");
  if (st.key.empty()) fail(where, field + ".key", "missing");
  if (!s.contains("layout") || !s["layout"].is_array() || s["layout"].empty())
    fail(where, field + ".layout", "expected a non-empty list of state fields");
  for (const auto& f : s["layout"]) {
    const std::string name = f.is_string() ? f.get<std::string>() : "";
    if (std::find(state_fields().begin(), state_fields().end(), name) == state_fields().end())
      fail(where, field + ".layout",
           "unknown entry " + f.dump() +
               " (x, y, z, roll, pitch, yaw, axis_angle_x/y/z, "
               "gripper, gripper_open, finger, -finger, zero)");
    st.layout.push_back(name);
  }
  st.finger_open = s.value("finger_open", st.finger_open);
  if (!(st.finger_open > 0)) fail(where, field + ".finger_open", "must be > 0");
  st.dtype = dtype_code(s.value("dtype", "float32"), where, field + ".dtype");
  return st;
}

std::array<double, 3> matmul_rpy(const double R[3][3]) {
  const double pitch = std::asin(std::clamp(-R[2][0], -1.0, 1.0));
  const double roll = std::atan2(R[2][1], R[2][2]);
  const double yaw = std::atan2(R[1][0], R[0][0]);
  return {roll, pitch, yaw};
}

double binarize_gripper(GripperConvention c, double v) {
  if (!std::isfinite(v)) return v;
  switch (c) {
    case GripperConvention::kClosedIsOne:
      return v > 0.5 ? 1.0 : 0.0;
    case GripperConvention::kOpenIsOne:
      return v > 0.5 ? 0.0 : 1.0;
    case GripperConvention::kMinusOneOpen:
      return v > 0.0 ? 1.0 : 0.0;
    case GripperConvention::kRelative:
      break;
  }
  throw std::logic_error("relative gripper convention in a policy spec");
}

double encode_gripper(GripperConvention c, double g) {
  switch (c) {
    case GripperConvention::kClosedIsOne:
      return g;
    case GripperConvention::kOpenIsOne:
      return 1.0 - g;
    case GripperConvention::kMinusOneOpen:
      return 2.0 * g - 1.0;
    case GripperConvention::kRelative:
      break;
  }
  throw std::logic_error("relative gripper convention in a policy spec");
}

}  // namespace

std::vector<std::string> policy_preset_names() {
  std::vector<std::string> out;
  for (const auto& [name, text] : presets()) out.push_back(name);
  return out;
}

std::vector<std::string> PolicySpec::cameras() const {
  std::vector<std::string> out;
  for (const auto& i : images) out.push_back(i.camera);
  return out;
}

PolicySpec parse_policy_spec(const nlohmann::json& j, const std::string& where) {
  if (!j.is_object()) throw std::invalid_argument(where + ": a policy spec is a JSON object");
  PolicySpec p;
  p.name = j.value("name", "");
  p.description = j.value("description", "");
  const std::string protocol = j.value("protocol", "openpi");
  if (protocol == "openpi") {
    p.protocol = Protocol::kOpenpi;
  } else if (protocol == "openvla") {
    p.protocol = Protocol::kOpenvla;
  } else if (protocol == "cogact") {
    p.protocol = Protocol::kCogact;
  } else {
    fail(where, "protocol", "'" + protocol + "' (expected openpi, openvla or cogact)");
  }
  if (!j.contains("images") || !j["images"].is_array() || j["images"].empty())
    fail(where, "images", "expected a non-empty list of {key, camera, width, height, resize}");
  for (std::size_t k = 0; k < j["images"].size(); ++k) {
    const auto& im = j["images"][k];
    const std::string f = "images[" + std::to_string(k) + "]";
    ImageSpec s;
    s.key = im.value("key", "");
    s.camera = im.value("camera", "");
    if (s.key.empty()) fail(where, f + ".key", "missing");
    if (s.camera != "image_0" && s.camera != "image_1") fail(where, f + ".camera", "expected image_0 or image_1");
    s.width = int_field(im, "width", 0, 0, 1 << 16, where, f + ".width");
    s.height = int_field(im, "height", 0, 0, 1 << 16, where, f + ".height");
    const std::string r = im.value("resize", s.width > 0 ? "resize" : "none");
    if (r == "none") {
      s.resize = ImageResize::kNone;
    } else if (r == "resize") {
      s.resize = ImageResize::kResize;
    } else if (r == "pad") {
      s.resize = ImageResize::kPad;
    } else if (r == "pad_width") {
      s.resize = ImageResize::kPadWidth;
    } else {
      fail(where, f + ".resize", "'" + r + "' (expected none, resize, pad or pad_width)");
    }
    if ((s.resize == ImageResize::kResize || s.resize == ImageResize::kPad) && (s.width < 1 || s.height < 1))
      fail(where, f, "resize '" + r + "' needs width and height >= 1");
    p.images.push_back(s);
  }
  if (p.protocol != Protocol::kOpenpi && p.images.size() != 1)
    fail(where, "images", "the " + protocol + " protocol takes exactly one image");
  if (j.contains("state")) p.state = parse_state(j["state"], where, "state");
  if (j.contains("extra_state")) {
    if (!j["extra_state"].is_array()) fail(where, "extra_state", "expected a list of {key, layout}");
    for (std::size_t k = 0; k < j["extra_state"].size(); ++k)
      p.extra_states.push_back(parse_state(j["extra_state"][k], where, "extra_state[" + std::to_string(k) + "]"));
  }
  p.prompt_key = j.value("prompt", p.prompt_key);
  if (p.prompt_key.empty()) fail(where, "prompt", "missing (the key of the instruction)");
  p.fpc_keys = j.value("fpc_keys", false);
  if (j.contains("extra")) {
    if (!j["extra"].is_object()) fail(where, "extra", "expected an object of constant keys");
    p.extra = j["extra"];
  }
  const nlohmann::json a = j.value("action", nlohmann::json::object());
  ActionSpec& s = p.action;
  s.key = a.value("key", s.key);
  s.dim = int_field(a, "dim", s.dim, -1000000, 1000000, where, "action.dim");
  if (s.dim < 1 || s.dim > 64) fail(where, "action.dim", "must be in [1, 64]");
  s.max_rows = int_field(a, "max_rows", s.max_rows, 1, kMaxChunkRows, where, "action.max_rows");
  auto indices = [&](const char* name, std::array<int, 3>& out) {
    if (!a.contains(name)) return;
    if (a[name].is_null()) {
      out = {-1, -1, -1};
      return;
    }
    if (!a[name].is_array() || a[name].size() != 3) fail(where, std::string("action.") + name, "expected 3 indices");
    for (int k = 0; k < 3; ++k)
      out[static_cast<std::size_t>(k)] =
          int_value(a[name][static_cast<std::size_t>(k)], -1000000, 1000000, where, std::string("action.") + name);
  };
  indices("translation", s.translation);
  indices("rotation_indices", s.rotation);
  s.gripper = a.value("gripper", s.gripper);
  for (int idx :
       {s.translation[0], s.translation[1], s.translation[2], s.rotation[0], s.rotation[1], s.rotation[2], s.gripper})
    if (idx >= s.dim)
      fail(where, "action", "index " + std::to_string(idx) + " is outside dim " + std::to_string(s.dim));
  s.translation_scale = a.value("translation_scale", s.translation_scale);
  s.rotation_scale = a.value("rotation_scale", s.rotation_scale);
  if (!(s.translation_scale > 0) || !(s.rotation_scale > 0)) fail(where, "action", "scales must be > 0");
  const std::string rot = a.value("rotation", "euler");
  if (rot != "euler" && rot != "axis_angle") fail(where, "action.rotation", "'" + rot + "' (euler or axis_angle)");
  s.axis_angle = rot == "axis_angle";
  const std::string mode = a.value("mode", "delta");
  if (mode != "delta" && mode != "absolute") fail(where, "action.mode", "'" + mode + "' (delta or absolute)");
  s.absolute = mode == "absolute";
  const std::string g = a.value("gripper_convention", "closed_is_one");
  if (g == "closed_is_one") {
    s.gripper_convention = GripperConvention::kClosedIsOne;
  } else if (g == "open_is_one") {
    s.gripper_convention = GripperConvention::kOpenIsOne;
  } else if (g == "minus_one_open") {
    s.gripper_convention = GripperConvention::kMinusOneOpen;
  } else {
    fail(where, "action.gripper_convention", "'" + g + "' (closed_is_one, open_is_one or minus_one_open)");
  }
  s.dtype = dtype_code(a.value("dtype", "float32"), where, "action.dtype");
  p.source = j;
  return p;
}

PolicySpec load_policy_spec(const std::string& name_or_path) {
  const auto it = presets().find(name_or_path);
  std::string text, where;
  if (it != presets().end()) {
    text = it->second;
    where = "policy spec '" + name_or_path + "'";
  } else {
    if (!std::filesystem::is_regular_file(name_or_path)) {
      throw std::invalid_argument("policy spec '" + name_or_path + "': neither a preset (" +
                                  join(policy_preset_names()) + ") nor a JSON file");
    }
    std::ifstream in(name_or_path);
    std::stringstream ss;
    ss << in.rdbuf();
    text = ss.str();
    where = name_or_path;
  }
  nlohmann::json j;
  try {
    j = nlohmann::json::parse(text);
  } catch (const nlohmann::json::exception& e) {
    throw std::invalid_argument(where + ": not valid JSON (" + e.what() + ")");
  }
  try {
    return parse_policy_spec(j, where);
  } catch (const nlohmann::json::exception& e) {
    throw std::invalid_argument(where + ": " + e.what());
  }
}

nlohmann::json PolicySpec::to_json() const { return source; }

Image resize_image(const Image& in, const ImageSpec& spec) {
  if (in.width < 1 || in.height < 1) throw std::invalid_argument("image '" + spec.key + "': empty");
  auto bilinear = [](const Image& src, int w, int h) {
    Image out;
    out.width = w;
    out.height = h;
    out.rgb.resize(static_cast<std::size_t>(w) * h * 3);
    const double sx = static_cast<double>(src.width) / w, sy = static_cast<double>(src.height) / h;
    for (int y = 0; y < h; ++y) {
      const double fy = std::clamp((y + 0.5) * sy - 0.5, 0.0, src.height - 1.0);
      const int y0 = static_cast<int>(fy), y1 = std::min(y0 + 1, src.height - 1);
      const double wy = fy - y0;
      for (int x = 0; x < w; ++x) {
        const double fx = std::clamp((x + 0.5) * sx - 0.5, 0.0, src.width - 1.0);
        const int x0 = static_cast<int>(fx), x1 = std::min(x0 + 1, src.width - 1);
        const double wx = fx - x0;
        for (int c = 0; c < 3; ++c) {
          auto at = [&](int yy, int xx) {
            return static_cast<double>(src.rgb[(static_cast<std::size_t>(yy) * src.width + xx) * 3 + c]);
          };
          const double v =
              (1 - wy) * ((1 - wx) * at(y0, x0) + wx * at(y0, x1)) + wy * ((1 - wx) * at(y1, x0) + wx * at(y1, x1));
          out.rgb[(static_cast<std::size_t>(y) * w + x) * 3 + c] = static_cast<std::uint8_t>(std::lround(v));
        }
      }
    }
    return out;
  };
  auto paste = [](const Image& src, int w, int h) {  // centred on black
    Image out;
    out.width = w;
    out.height = h;
    out.rgb.assign(static_cast<std::size_t>(w) * h * 3, 0);
    const int ox = (w - src.width) / 2, oy = (h - src.height) / 2;
    for (int y = 0; y < src.height; ++y)
      std::copy_n(src.rgb.data() + static_cast<std::size_t>(y) * src.width * 3, static_cast<std::size_t>(src.width) * 3,
                  out.rgb.data() + (static_cast<std::size_t>(y + oy) * w + ox) * 3);
    return out;
  };
  if (keeps_size(spec, in.width, in.height)) return in;
  switch (spec.resize) {
    case ImageResize::kNone:
      return in;
    case ImageResize::kResize:
      return bilinear(in, spec.width, spec.height);
    case ImageResize::kPad: {
      const double ratio =
          std::max(static_cast<double>(in.width) / spec.width, static_cast<double>(in.height) / spec.height);
      const int w = std::max(1, static_cast<int>(in.width / ratio)),
                h = std::max(1, static_cast<int>(in.height / ratio));
      return paste(bilinear(in, w, h), spec.width, spec.height);
    }
    case ImageResize::kPadWidth:
      return paste(in, in.height + 2, in.height);  // the centre square is the image itself
  }
  return in;
}

bool keeps_size(const ImageSpec& spec, int width, int height) {
  switch (spec.resize) {
    case ImageResize::kNone:
      return true;
    case ImageResize::kResize:
    case ImageResize::kPad:
      return width == spec.width && height == spec.height;
    case ImageResize::kPadWidth:
      return width > height;
  }
  return true;
}

std::array<double, 3> rpy_from_rotvec(const std::array<double, 3>& r) {
  const double angle = std::sqrt(r[0] * r[0] + r[1] * r[1] + r[2] * r[2]);
  if (angle < 1e-15) return {r[0], r[1], r[2]};
  const double x = r[0] / angle, y = r[1] / angle, z = r[2] / angle, c = std::cos(angle), s = std::sin(angle),
               C = 1 - c;
  const double R[3][3] = {{c + x * x * C, x * y * C - z * s, x * z * C + y * s},
                          {y * x * C + z * s, c + y * y * C, y * z * C - x * s},
                          {z * x * C - y * s, z * y * C + x * s, c + z * z * C}};
  return matmul_rpy(R);
}

std::array<double, 3> rotvec_from_rpy(const std::array<double, 3>& rpy) {
  const double cr = std::cos(rpy[0]), sr = std::sin(rpy[0]), cp = std::cos(rpy[1]), sp = std::sin(rpy[1]),
               cy = std::cos(rpy[2]), sy = std::sin(rpy[2]);
  const double R[3][3] = {{cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr},
                          {sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr},
                          {-sp, cp * sr, cp * cr}};
  const double cos_angle = std::clamp((R[0][0] + R[1][1] + R[2][2] - 1) / 2, -1.0, 1.0);
  const double angle = std::acos(cos_angle);
  if (angle < 1e-12) return {rpy[0], rpy[1], rpy[2]};
  if (M_PI - angle < 1e-6) {  // near pi: the axis from the diagonal
    const double x = std::sqrt(std::max(0.0, (R[0][0] + 1) / 2)),
                 y = std::copysign(std::sqrt(std::max(0.0, (R[1][1] + 1) / 2)), R[0][1]),
                 z = std::copysign(std::sqrt(std::max(0.0, (R[2][2] + 1) / 2)), R[0][2]);
    return {x * angle, y * angle, z * angle};
  }
  const double k = angle / (2 * std::sin(angle));
  return {k * (R[2][1] - R[1][2]), k * (R[0][2] - R[2][0]), k * (R[1][0] - R[0][1])};
}

std::vector<double> encode_state(const StateSpec& spec, const std::array<double, 7>& s) {
  std::vector<double> out;
  out.reserve(spec.layout.size());
  std::array<double, 3> rv{};
  bool have_rv = false;
  for (const std::string& f : spec.layout) {
    if (f.rfind("axis_angle_", 0) == 0 && !have_rv) {
      rv = rotvec_from_rpy({s[3], s[4], s[5]});
      have_rv = true;
    }
    const double closure = s[6];
    if (f == "x")
      out.push_back(s[0]);
    else if (f == "y")
      out.push_back(s[1]);
    else if (f == "z")
      out.push_back(s[2]);
    else if (f == "roll")
      out.push_back(s[3]);
    else if (f == "pitch")
      out.push_back(s[4]);
    else if (f == "yaw")
      out.push_back(s[5]);
    else if (f == "axis_angle_x")
      out.push_back(rv[0]);
    else if (f == "axis_angle_y")
      out.push_back(rv[1]);
    else if (f == "axis_angle_z")
      out.push_back(rv[2]);
    else if (f == "gripper")
      out.push_back(closure);
    else if (f == "gripper_open")
      out.push_back(1.0 - closure);
    else if (f == "finger")
      out.push_back(spec.finger_open * (1.0 - closure));
    else if (f == "-finger")
      out.push_back(-spec.finger_open * (1.0 - closure));
    else
      out.push_back(0.0);
  }
  return out;
}

std::array<double, 7> decode_state(const StateSpec& spec, const std::vector<double>& v, const std::string& what) {
  if (v.size() != spec.layout.size())
    throw std::invalid_argument(what + ": " + std::to_string(v.size()) + " values, the spec's layout has " +
                                std::to_string(spec.layout.size()));
  std::array<double, 7> s{};
  std::array<double, 3> rv{};
  bool have_rv = false;
  for (std::size_t i = 0; i < v.size(); ++i) {
    const std::string& f = spec.layout[i];
    if (f == "x")
      s[0] = v[i];
    else if (f == "y")
      s[1] = v[i];
    else if (f == "z")
      s[2] = v[i];
    else if (f == "roll")
      s[3] = v[i];
    else if (f == "pitch")
      s[4] = v[i];
    else if (f == "yaw")
      s[5] = v[i];
    else if (f == "axis_angle_x")
      rv[0] = v[i], have_rv = true;
    else if (f == "axis_angle_y")
      rv[1] = v[i], have_rv = true;
    else if (f == "axis_angle_z")
      rv[2] = v[i], have_rv = true;
    else if (f == "gripper")
      s[6] = v[i];
    else if (f == "gripper_open")
      s[6] = 1.0 - v[i];
    else if (f == "finger")
      s[6] = 1.0 - v[i] / spec.finger_open;
    else if (f == "-finger")
      s[6] = 1.0 + v[i] / spec.finger_open;
  }
  if (have_rv) {
    const auto rpy = rpy_from_rotvec(rv);
    s[3] = rpy[0];
    s[4] = rpy[1];
    s[5] = rpy[2];
  }
  s[6] = std::clamp(s[6], 0.0, 1.0);
  return s;
}

Action decode_action(const ActionSpec& spec, const std::vector<double>& row, const std::array<double, 7>& state,
                     const std::string& what) {
  if (static_cast<int>(row.size()) < spec.dim)
    throw std::runtime_error(what + ": an action row of " + std::to_string(row.size()) + " values, the spec says " +
                             std::to_string(spec.dim));
  Action a;
  for (int k = 0; k < 3; ++k) {
    const int t = spec.translation[static_cast<std::size_t>(k)];
    a[k] = t >= 0 ? row[static_cast<std::size_t>(t)] * spec.translation_scale : 0.0;
  }
  std::array<double, 3> r{};
  for (int k = 0; k < 3; ++k) {
    const int i = spec.rotation[static_cast<std::size_t>(k)];
    r[static_cast<std::size_t>(k)] = i >= 0 ? row[static_cast<std::size_t>(i)] * spec.rotation_scale : 0.0;
  }
  if (spec.axis_angle) r = rpy_from_rotvec(r);
  for (int k = 0; k < 3; ++k) a[3 + k] = r[static_cast<std::size_t>(k)];
  if (spec.absolute) {
    for (int k = 0; k < 3; ++k) a[k] -= state[static_cast<std::size_t>(k)];
    for (int k = 3; k < 6; ++k) a[k] = wrap_angle(a[k] - state[static_cast<std::size_t>(k)]);
  }
  a.gripper() = spec.gripper >= 0
                    ? binarize_gripper(spec.gripper_convention, row[static_cast<std::size_t>(spec.gripper)])
                    : state[6];
  return a;
}

std::vector<double> encode_action(const ActionSpec& spec, const Action& action, const std::array<double, 7>& state) {
  std::vector<double> row(static_cast<std::size_t>(spec.dim), 0.0);
  Action a = action;
  if (spec.absolute) {
    for (int k = 0; k < 3; ++k) a[k] += state[static_cast<std::size_t>(k)];
    for (int k = 3; k < 6; ++k) a[k] = wrap_angle(a[k] + state[static_cast<std::size_t>(k)]);
  }
  std::array<double, 3> r{a[3], a[4], a[5]};
  if (spec.axis_angle) r = rotvec_from_rpy(r);
  for (int k = 0; k < 3; ++k) {
    const int t = spec.translation[static_cast<std::size_t>(k)], i = spec.rotation[static_cast<std::size_t>(k)];
    if (t >= 0) row[static_cast<std::size_t>(t)] = a[k] / spec.translation_scale;
    if (i >= 0) row[static_cast<std::size_t>(i)] = r[static_cast<std::size_t>(k)] / spec.rotation_scale;
  }
  if (spec.gripper >= 0)
    row[static_cast<std::size_t>(spec.gripper)] = encode_gripper(spec.gripper_convention, a.gripper());
  return row;
}

}  // namespace fpc::policy
