// PolicySpecs and msgpack-numpy against numbers worked out by hand: rotation forms, gripper
// conventions, state layouts, action scales, image padding, spec errors; and the server's shutdown
// under its own threads. The wire protocols themselves are tested against the real peers in
// policy_protocol_test.py.
#include <arpa/inet.h>
#include <gtest/gtest.h>
#include <netinet/in.h>
#include <sys/socket.h>
#include <unistd.h>

#include <cmath>
#include <fstream>
#include <thread>
#include <vector>

#include "policy/msgpack_numpy.h"
#include "policy/policy_spec.h"
#include "policy/remote_policy.h"
#include "policy/rest_answer.h"
#include "policy/websocket.h"

namespace fpc::policy {
namespace {

TEST(MsgpackNumpy, RoundTripsArraysWithBinKeys) {
  Value v = Value::object();
  v.set("actions", Value::ndarray(NdArray::from_doubles({1, 2, 3, 4, 5, 6}, {2, 3}, "<f4")));
  v.set("prompt", Value::string("pick up the red block"));
  v.set("n", Value::integer(-7));
  const std::string bytes = pack(v);
  // msgpack: a fixmap of 3; the array is a fixmap of 4 whose first key is bin8 "__ndarray__"
  EXPECT_EQ(static_cast<unsigned char>(bytes[0]), 0x83);
  EXPECT_NE(bytes.find(std::string("\xc4\x0b__ndarray__", 13)), std::string::npos);
  const Value back = unpack(bytes, "test");
  const Value* a = back.find("actions");
  ASSERT_NE(a, nullptr);
  ASSERT_EQ(a->kind, Value::Kind::kNdArray);
  EXPECT_EQ(a->array.shape, (std::vector<std::int64_t>{2, 3}));
  EXPECT_EQ(a->array.to_doubles("a"), (std::vector<double>{1, 2, 3, 4, 5, 6}));
  EXPECT_EQ(back.find("prompt")->s, "pick up the red block");
  EXPECT_EQ(back.find("n")->i, -7);
}

TEST(MsgpackNumpy, RejectsTruncatedAndInconsistentMessages) {
  Value v = Value::object();
  v.set("actions", Value::ndarray(NdArray::from_doubles({1, 2}, {2}, "<f8")));
  std::string bytes = pack(v);
  EXPECT_THROW(unpack(bytes.substr(0, bytes.size() - 3), "answer"), std::runtime_error);
  try {
    unpack(bytes + "x", "answer");
    FAIL();
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("answer"), std::string::npos);
  }
  NdArray bad;
  bad.dtype = "<c8";
  bad.shape = {1};
  bad.data = std::string(8, '\0');
  EXPECT_THROW(bad.to_doubles("x"), std::runtime_error);
}

// A header that claims more elements than the frame has bytes is refused before anything is
// allocated for it (5 bytes claiming 2^31 entries took the fuzzer's process out of memory).
TEST(MsgpackNumpy, RefusesLengthsTheFrameCannotHold) {
  for (const std::string& frame : {std::string("\xdd\x7f\xff\xff\xff", 5), std::string("\xdf\x7f\xff\xff\xff", 5)}) {
    try {
      unpack(frame, "frame");
      FAIL() << "accepted";
    } catch (const std::runtime_error& e) {
      EXPECT_NE(std::string(e.what()).find("size overflow"), std::string::npos) << e.what();
    }
  }
}

// An __ndarray__ map as openpi's packer writes it, with any shape and dtype.
std::string ndarray_frame(const std::string& dtype, const std::vector<std::int64_t>& shape, const std::string& data) {
  Value v = Value::object();
  Value a = Value::object();
  a.set("__ndarray__", Value::boolean(true));
  Value bytes;
  bytes.kind = Value::Kind::kBinary;
  bytes.s = data;
  a.set("data", bytes);
  a.set("dtype", Value::string(dtype));
  Value sh;
  sh.kind = Value::Kind::kArray;
  for (auto d : shape) sh.items.push_back(Value::integer(d));
  a.set("shape", sh);
  v.set("image", a);
  return pack(v);
}

TEST(MsgpackNumpy, AShapeWhoseProductWrapsIsRefused) {
  // 6740668386130740806 x 3003 x 3 = 1,382 modulo 2^64: once read as a 4.29 GB image.
  try {
    unpack(ndarray_frame("|u1", {6740668386130740806, 3003, 3}, std::string(1382, '\0')), "observation");
    FAIL() << "accepted";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("does not fit in 64 bits"), std::string::npos) << e.what();
  }
  NdArray a;
  a.shape = {1ll << 40, 1ll << 40};
  EXPECT_THROW(a.size(), std::length_error);
  a.shape = {1ll << 31, 1ll << 31, 4};  // 2^64 exactly
  EXPECT_THROW(a.size(), std::length_error);
  a.shape = {1ll << 31, 1ll << 31, 3};
  EXPECT_EQ(a.size(), 3ull << 62);
  // "<U1" is 4 bytes an element, as numpy writes it; unknown kinds are refused.
  EXPECT_EQ(dtype_width("<U1"), 4u);
  EXPECT_EQ(dtype_width("|S3"), 3u);
  EXPECT_EQ(dtype_width("<f8"), 8u);
  EXPECT_EQ(dtype_width("<q8"), 0u);
  EXPECT_EQ(dtype_width("f8"), 0u);
  EXPECT_NO_THROW(unpack(ndarray_frame("<U1", {2, 3}, std::string(24, 'a')), "x"));
  try {
    unpack(ndarray_frame("<U1", {2, 3}, std::string(6, 'a')), "x");
    FAIL() << "accepted";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("4 bytes an element"), std::string::npos) << e.what();
  }
}

TEST(RestAnswer, BoundsDepthRowsAndWhatItQuotes) {
  const std::string what = "policy http://127.0.0.1:1/act";
  const ActionValues one = rest_actions("[0.1, 0.2, 0.3, 0, 0, 0, null]", 256, what);
  EXPECT_EQ(one.rows, 1u);
  EXPECT_EQ(one.cols, 7u);
  EXPECT_TRUE(std::isnan(one.values[6]));
  const ActionValues chunk = rest_actions("[[1,2,3,4,5,6,7],[1,2,3,4,5,6,7]]", 256, what);
  EXPECT_EQ(chunk.rows, 2u);
  auto error = [&](const std::string& body, std::size_t rows = 256) {
    try {
      rest_actions(body, rows, what);
    } catch (const std::runtime_error& e) {
      return std::string(e.what());
    }
    return std::string("accepted");
  };
  // 1,000,000 deep crashed nlohmann's dump while the message was built.
  const std::string deep = error(std::string(1000000, '[') + std::string(1000000, ']'));
  EXPECT_NE(deep.find("nested deeper than 64"), std::string::npos) << deep.substr(0, 300);
  EXPECT_LT(deep.size(), 600u);
  EXPECT_EQ(deep.rfind(what, 0), 0u);
  EXPECT_NE(error(std::string(64, '[') + "1" + std::string(64, ']')).find("action value"), std::string::npos);
  std::string rows = "[";
  for (int i = 0; i < 300; ++i) rows += std::string(i ? "," : "") + "[1,2,3,4,5,6,7]";
  EXPECT_NE(error(rows + "]").find("300 rows, more than the 256"), std::string::npos);
  EXPECT_NE(error("[[1,2,3,4,5,6,7]]", 0).find("1 rows"), std::string::npos);
  // json_numpy: a wrapping or non-numeric shape, a dtype that is not a number.
  EXPECT_NE(error(R"({"__numpy__": "AAAA", "dtype": "<f8", "shape": ["a"]})").find("shape entry \"a\""),
            std::string::npos);
  EXPECT_NE(error(R"({"__numpy__": "AAAA", "dtype": "<f8", "shape": [6740668386130740806, 7]})").find("rows"),
            std::string::npos);
  EXPECT_NE(error(R"({"__numpy__": "AAAA", "dtype": "<U1", "shape": [1]})").find("not a number type"),
            std::string::npos);
  const std::string big = error("{\"a\": \"" + std::string(100000, 'x') + "\"}");
  EXPECT_LT(big.size(), 600u) << "an error quotes the answer in brief";
  EXPECT_NE(error("\"error\"").find("OpenVLA's server answers"), std::string::npos);
}

TEST(PolicySpec, MaxRowsIsReadAndBounded) {
  EXPECT_EQ(load_policy_spec("fpc").action.max_rows, 256);
  nlohmann::json j = nlohmann::json::parse(R"({"name": "x", "images": [{"key": "image", "camera": "image_0"}],
      "action": {"dim": 7, "max_rows": 16}})");
  EXPECT_EQ(parse_policy_spec(j, "test").action.max_rows, 16);
  j["action"]["max_rows"] = 100000;
  EXPECT_THROW(parse_policy_spec(j, "test"), std::invalid_argument);
}

TEST(PolicySpec, RotationVectorsAndEulerAngles) {
  auto near = [](std::array<double, 3> a, std::array<double, 3> b) {
    for (int i = 0; i < 3; ++i) EXPECT_NEAR(a[i], b[i], 1e-12) << i;
  };
  near(rpy_from_rotvec({0, 0, 0.3}), {0, 0, 0.3});
  near(rpy_from_rotvec({0.3, 0, 0}), {0.3, 0, 0});
  near(rpy_from_rotvec({0, -0.2, 0}), {0, -0.2, 0});
  // Rz(pi/2) Rx(pi/2): the rotation vector 2pi/3 / sqrt(3) x (1, 1, 1)
  const double k = 2 * M_PI / 3 / std::sqrt(3.0);
  near(rpy_from_rotvec({k, k, k}), {M_PI / 2, 0, M_PI / 2});
  near(rotvec_from_rpy({M_PI / 2, 0, M_PI / 2}), {k, k, k});
  for (const std::array<double, 3>& rpy : {std::array<double, 3>{0.1, -0.2, 0.3}, {3.0, 0.05, -0.02}, {0, 0, -2.5}})
    near(rpy_from_rotvec(rotvec_from_rpy(rpy)), rpy);
}

TEST(PolicySpec, LiberoActionsAndState) {
  const PolicySpec s = load_policy_spec("openpi-libero");
  const std::array<double, 7> state{0.5, 0.1, 0.3, 0, 0, 0.4, 0.25};
  // one OSC unit = 0.05 m, 0.5 rad; rotation as a rotation vector; gripper -1 open, +1 closed
  Action a = decode_action(s.action, {1, -0.5, 0, 0, 0, 0.2, 1}, state, "row");
  EXPECT_NEAR(a[0], 0.05, 1e-12);
  EXPECT_NEAR(a[1], -0.025, 1e-12);
  EXPECT_NEAR(a[5], 0.1, 1e-12);
  EXPECT_EQ(a.gripper(), 1.0);
  EXPECT_EQ(decode_action(s.action, {0, 0, 0, 0, 0, 0, -1}, state, "row").gripper(), 0.0);
  const std::vector<double> row = encode_action(s.action, a, state);
  EXPECT_NEAR(row[0], 1, 1e-12);
  EXPECT_NEAR(row[5], 0.2, 1e-12);
  EXPECT_EQ(row[6], 1.0);
  // state: position, orientation as a rotation vector, the two fingers (0.04 m open)
  const std::vector<double> v = encode_state(s.state, state);
  ASSERT_EQ(v.size(), 8u);
  EXPECT_NEAR(v[5], 0.4, 1e-12);
  EXPECT_NEAR(v[6], 0.03, 1e-12);
  EXPECT_NEAR(v[7], -0.03, 1e-12);
  const auto back = decode_state(s.state, v, "state");
  for (int i = 0; i < 7; ++i) EXPECT_NEAR(back[i], state[i], 1e-12) << i;
  EXPECT_THROW(decode_state(s.state, {1, 2, 3}, "state"), std::invalid_argument);
}

TEST(PolicySpec, BridgeGripperAndAbsoluteTargets) {
  const PolicySpec s = load_policy_spec("openvla-bridge");
  const std::array<double, 7> state{};
  EXPECT_EQ(decode_action(s.action, {0, 0, 0, 0, 0, 0, 0.9}, state, "r").gripper(), 0.0);  // 1 = open
  EXPECT_EQ(decode_action(s.action, {0, 0, 0, 0, 0, 0, 0.1}, state, "r").gripper(), 1.0);
  EXPECT_THROW(decode_action(s.action, {0, 0, 0}, state, "r"), std::runtime_error);
  nlohmann::json j = {{"name", "abs"},
                      {"images", {{{"key", "image"}, {"camera", "image_0"}}}},
                      {"action", {{"mode", "absolute"}, {"gripper_convention", "closed_is_one"}}}};
  const PolicySpec abs = parse_policy_spec(j, "abs.json");
  const std::array<double, 7> at{0.5, 0.0, 0.3, 0, 0, 3.1, 0};
  const Action d = decode_action(abs.action, {0.6, 0.0, 0.25, 0, 0, -3.1, 1}, at, "r");
  EXPECT_NEAR(d[0], 0.1, 1e-12);
  EXPECT_NEAR(d[2], -0.05, 1e-12);
  EXPECT_NEAR(d[5], 2 * M_PI - 6.2, 1e-12);  // the short way round
}

TEST(PolicySpec, ErrorsNameTheFileAndField) {
  const std::string path = testing::TempDir() + "/bad_spec.json";
  std::ofstream(path) << R"({"name": "x", "images": [{"key": "im", "camera": "image_7"}]})";
  try {
    load_policy_spec(path);
    FAIL();
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find(path), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("images[0].camera"), std::string::npos) << e.what();
  }
  EXPECT_THROW(load_policy_spec("no-such-preset"), std::invalid_argument);
  std::ofstream(path)
      << R"({"images": [{"key": "im", "camera": "image_0"}], "action": {"gripper_convention": "relative"}})";
  EXPECT_THROW(load_policy_spec(path), std::invalid_argument);
  // Numbers no int holds are errors, not undefined behaviour in the conversion.
  std::ofstream(path) << R"({"name": "x", "images": [{"key": "im", "camera": "image_0", "width": 3e83}]})";
  try {
    load_policy_spec(path);
    FAIL();
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("images[0].width"), std::string::npos) << e.what();
  }
}

TEST(PolicySpec, ImagesArePaddedAsTheServersNeed) {
  Image in;
  in.width = 4;
  in.height = 2;
  in.rgb.assign(4 * 2 * 3, 200);
  ImageSpec pad;
  pad.resize = ImageResize::kPad;
  pad.width = pad.height = 8;
  const Image p = resize_image(in, pad);  // 4x2 -> 8x4 centred in 8x8: rows 2..5
  ASSERT_EQ(p.width, 8);
  ASSERT_EQ(p.height, 8);
  EXPECT_EQ(p.rgb[(1 * 8 + 3) * 3], 0);
  EXPECT_EQ(p.rgb[(2 * 8 + 3) * 3], 200);
  EXPECT_EQ(p.rgb[(5 * 8 + 7) * 3], 200);
  EXPECT_EQ(p.rgb[(6 * 8 + 3) * 3], 0);
  Image square;
  square.width = square.height = 3;
  square.rgb.assign(27, 9);
  ImageSpec wide;
  wide.resize = ImageResize::kPadWidth;
  const Image w = resize_image(square, wide);  // CogACT crops the centre h x h of a wider image
  ASSERT_EQ(w.width, 5);
  ASSERT_EQ(w.height, 3);
  EXPECT_EQ(w.rgb[0], 0);
  EXPECT_EQ(w.rgb[3], 9);
  EXPECT_EQ(w.rgb[3 * 3], 9);
  EXPECT_EQ(w.rgb[4 * 3], 0);
}

TEST(PolicySpec, OpenpiObservationUnderTheFpcSpec) {
  const PolicySpec s = load_policy_spec("fpc");
  std::vector<std::uint8_t> a(2 * 2 * 3, 1), b(2 * 2 * 3, 2);
  learn::PolicyObservation po;
  po.images = {a.data(), b.data()};
  po.width = po.height = 2;
  po.state = {0.5, 0, 0.2, 0, 0, 0.1, 1};
  po.gripper = 1;
  po.instruction = "open the drawer";
  const Value v = encode_openpi_observation(s, po, 42);
  EXPECT_EQ(v.find("observation/wrist_image")->array.data, std::string(12, '\2'));
  EXPECT_EQ(v.find("observation/state")->array.to_doubles("s"), (std::vector<double>{0.5, 0, 0.2, 0, 0, 0.1, 1}));
  EXPECT_EQ(v.find("fpc/noise_seed")->i, 42);
  EXPECT_EQ(v.find("prompt")->s, "open the drawer");
  const std::vector<Action> chunk =
      decode_actions(s, {0.01, 0, 0, 0, 0, 0, 0.8, 0.02, 0, 0, 0, 0, 0, 0.2}, 2, 7, po.state, "actions");
  ASSERT_EQ(chunk.size(), 2u);
  EXPECT_DOUBLE_EQ(chunk[1][0], 0.02);
  EXPECT_EQ(chunk[0].gripper(), 1.0);
  EXPECT_EQ(chunk[1].gripper(), 0.0);
  EXPECT_THROW(decode_actions(s, {0, 0, 0, 0, 0, 0}, 2, 3, po.state, "actions"), std::runtime_error);
}

// One GET /healthz on a fresh connection; the reply's first line, or "" when none came.
std::string healthz(int port) {
  const int fd = ::socket(AF_INET, SOCK_STREAM, 0);
  sockaddr_in a{};
  a.sin_family = AF_INET;
  a.sin_port = htons(static_cast<std::uint16_t>(port));
  a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  std::string reply;
  if (::connect(fd, reinterpret_cast<sockaddr*>(&a), sizeof a) == 0) {
    const std::string req = "GET /healthz HTTP/1.1\r\nHost: x\r\n\r\n";
    if (::send(fd, req.data(), req.size(), 0) == static_cast<ssize_t>(req.size())) {
      char buf[256];
      for (ssize_t n; (n = ::recv(fd, buf, sizeof buf, 0)) > 0;) reply.append(buf, static_cast<std::size_t>(n));
    }
  }
  ::close(fd);
  return reply.substr(0, reply.find("\r\n"));
}

// stop() while the other server threads wait for work: the acceptor is closed only after they have
// all returned. Closing it from stop()'s own handler let an idle thread run the aborted accept's
// handler, which starts the next accept on the acceptor being closed (a null descriptor state in
// asio's epoll_reactor::start_op: a crash at shutdown, seen once under the sanitizer suite). Many
// short lives make the race likely there; here each must answer and then stop.
TEST(WsServer, StopsCleanlyWhileIdleThreadsWait) {
  for (int life = 0; life < 2000; ++life) {
    WsServerOptions o;
    o.port = 0;
    o.threads = 4;
    o.websocket = false;
    WsServer server(o, nullptr);
    std::thread serving([&] { server.run(); });
    if (life % 20 == 0) {
      EXPECT_EQ(healthz(server.port()), "HTTP/1.1 200 OK") << "life " << life;
    }
    server.stop();
    serving.join();
  }
}

}  // namespace
}  // namespace fpc::policy
