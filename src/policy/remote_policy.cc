#include "policy/remote_policy.h"

#include <httplib.h>

#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <stdexcept>
#include <thread>

#include "core/strings.h"
#include "data/base64.h"
#include "data/png.h"
#include "policy/http_deadline.h"
#include "policy/rest_answer.h"
#include "policy/websocket.h"

namespace fpc::policy {

namespace {

using Clock = std::chrono::steady_clock;

std::string api_key(const RemoteOptions& o) { return env_value(o.api_key_env); }

void check_image_count(const PolicySpec& spec, const learn::PolicyObservation& po) {
  if (po.images.size() < spec.images.size())
    throw std::invalid_argument("policy spec '" + spec.name + "': " + std::to_string(spec.images.size()) +
                                " images, the observation has " + std::to_string(po.images.size()));
}

// The camera images of one observation, resized as the spec says.
std::vector<Image> spec_images(const PolicySpec& spec, const learn::PolicyObservation& po) {
  check_image_count(spec, po);
  std::vector<Image> out;
  for (std::size_t i = 0; i < spec.images.size(); ++i) {
    Image im;
    im.width = po.width;
    im.height = po.height;
    im.rgb.assign(po.images[i], po.images[i] + static_cast<std::size_t>(po.width) * po.height * 3);
    out.push_back(resize_image(im, spec.images[i]));
  }
  return out;
}

// Retries `attempt` (given its deadline) with backoff; PolicyUnavailable after the last.
template <typename F>
auto with_retries(const RemoteOptions& o, const std::string& url, F attempt) {
  std::string last;
  double wait = o.backoff_s;
  for (int k = 0; k <= o.retries; ++k) {
    if (k > 0) {
      std::this_thread::sleep_for(std::chrono::duration<double>(wait));
      wait *= 2;
    }
    const auto deadline =
        Clock::now() + std::chrono::duration_cast<Clock::duration>(std::chrono::duration<double>(o.timeout_s));
    try {
      return attempt(deadline);
    } catch (const learn::PolicyUnavailable& e) {
      last = e.what();
    }
  }
  char tail[96];
  std::snprintf(tail, sizeof tail, " (%d attempt%s, %g s each)", o.retries + 1, o.retries ? "s" : "", o.timeout_s);
  throw learn::PolicyUnavailable("policy " + url + ": " + last + tail);
}

class OpenpiPolicy final : public learn::PolicyBackend {
 public:
  OpenpiPolicy(const std::string& url, const RemoteOptions& o)
      : url_(url), options_(o), ws_(url, headers(o), o.max_response_bytes) {
    const std::string meta = with_retries(o, url_, [&](Clock::time_point d) { return open(d); });
    metadata_ = unpack(meta, "policy " + url_ + " metadata");
    if (o.spec == "auto") {
      const Value* s = metadata_.find("policy_spec");
      if (!s || s->kind != Value::Kind::kMap) {
        throw std::invalid_argument("policy " + url_ +
                                    ": the server's metadata names no policy spec (it is not fpc serve); pass "
                                    "--policy-spec with a preset (" +
                                    join(policy_preset_names()) + ") or a JSON file");
      }
      spec_ = parse_policy_spec(to_json(*s), "policy " + url_ + " metadata 'policy_spec'");
    } else {
      spec_ = load_policy_spec(o.spec);
    }
    if (spec_.protocol != Protocol::kOpenpi)
      throw std::invalid_argument("policy " + url_ + ": spec '" + spec_.name + "' is not for the openpi protocol");
  }

  std::vector<Action> predict(const learn::PolicyObservation& po, std::uint64_t seed) override {
    pack(encode_openpi_observation(spec_, po, seed), request_);
    const std::string what = "policy " + url_;
    auto [text, reply] = with_retries(options_, url_, [&](Clock::time_point d) {
      ws_.poll();                   // a connection the server closed while we were away
      if (!ws_.is_open()) open(d);  // reconnect (the metadata frame comes again)
      try {
        return ws_.request(request_, d);
      } catch (const WsUnavailable& e) {
        throw learn::PolicyUnavailable(e.what());
      }
    });
    if (text) throw std::runtime_error(what + ": the server answered with an error:\n" + truncate(reply, 2000));
    const Value v = unpack(reply, what + " answer");
    const Value* a = v.find(spec_.action.key);
    if (!a) throw std::runtime_error(what + ": the answer has no '" + spec_.action.key + "'");
    if (a->kind != Value::Kind::kNdArray)
      throw std::runtime_error(what + ": '" + spec_.action.key + "' is " + a->kind_name() + ", expected an array");
    const NdArray& arr = a->array;
    std::size_t rows = 1, cols = 0;
    if (arr.shape.size() == 2) {
      rows = static_cast<std::size_t>(arr.shape[0]);
      cols = static_cast<std::size_t>(arr.shape[1]);
    } else if (arr.shape.size() == 1) {
      cols = static_cast<std::size_t>(arr.shape[0]);
    } else {
      throw std::runtime_error(what + ": '" + spec_.action.key + "' has " + std::to_string(arr.shape.size()) +
                               " dimensions, expected [H, D]");
    }
    check_chunk_shape(rows, cols, static_cast<std::size_t>(spec_.action.max_rows),
                      what + " '" + spec_.action.key + "'");
    chunk_ = decode_actions(spec_, arr.to_doubles(what + " '" + spec_.action.key + "'"), rows, cols, po.state,
                            what + " '" + spec_.action.key + "'");
    return chunk_;
  }
  int horizon() const override { return static_cast<int>(chunk_.size()); }
  std::vector<std::string> cameras() const override { return spec_.cameras(); }
  const Value& metadata() const { return metadata_; }

 private:
  static std::vector<std::pair<std::string, std::string>> headers(const RemoteOptions& o) {
    const std::string key = api_key(o);
    if (key.empty()) return {};
    return {{"Authorization", "Api-Key " + key}};
  }
  std::string open(Clock::time_point deadline) {
    try {
      return ws_.open(deadline);
    } catch (const WsUnavailable& e) {
      throw learn::PolicyUnavailable(e.what());
    }
  }

  std::string url_;
  RemoteOptions options_;
  WsClient ws_;
  // The packed request, one buffer for every step: a fresh ~100 KB a step was given back to the
  // system and faulted in again each time (a third of the client's time).
  std::string request_;
  Value metadata_;
  PolicySpec spec_;
  std::vector<Action> chunk_;
};

// ---------------------------------------------------------------------------------------------
// REST (OpenVLA, CogACT): one POST per step with a total deadline and a size cap.

// POST with a deadline and a size cap on `client` (kept between steps: keep-alive; made afresh
// after an exchange that failed). Returns (status, body); PolicyUnavailable on transport failures
// and on 429 / 5xx (worth retrying).
std::pair<int, std::string> post(const UrlParts& u, std::unique_ptr<httplib::Client>& client, httplib::Request req,
                                 Clock::time_point deadline, std::size_t max_bytes) {
  if (!client) {
    client = std::make_unique<httplib::Client>(u.host);
    client->set_tcp_nodelay(true);  // headers and body go out as two writes: Nagle would hold the second
    client->set_keep_alive(true);
  }
  req.method = "POST";
  req.path = u.path;
  const HttpResult r = send_with_deadline(*client, std::move(req), deadline, max_bytes);
  if (!r.ok) client.reset();  // a stopped or broken connection is not kept
  if (r.too_big) throw std::runtime_error("policy " + u.host + u.path + ": " + r.error);
  if (!r.ok) throw learn::PolicyUnavailable(r.error);
  if (r.status >= 500 || r.status == 429)
    throw learn::PolicyUnavailable("HTTP " + std::to_string(r.status) + " " + truncate(r.body, 200));
  return {r.status, r.body};
}

class RestPolicy final : public learn::PolicyBackend {
 public:
  RestPolicy(const std::string& url, const RemoteOptions& o, Protocol protocol)
      : url_(url), split_(split_url(url)), options_(o), key_(api_key(o)) {
    std::string spec = o.spec;
    if (spec == "auto") spec = protocol == Protocol::kOpenvla ? "openvla-bridge" : "cogact-bridge";
    spec_ = load_policy_spec(spec);
    if (spec_.protocol != protocol)
      throw std::invalid_argument("policy " + url_ + ": spec '" + spec_.name + "' is for another protocol than " +
                                  (protocol == Protocol::kOpenvla ? "OpenVLA's /act" : "CogACT's /api/inference"));
  }

  std::vector<Action> predict(const learn::PolicyObservation& po, std::uint64_t) override {
    const std::vector<Image> images = spec_images(spec_, po);
    const Image& im = images.at(0);
    httplib::Request req;
    if (!key_.empty()) req.headers.emplace("Authorization", "Bearer " + key_);
    if (spec_.protocol == Protocol::kOpenvla) {
      nlohmann::json body = spec_.extra;
      body.erase(spec_.images[0].key);
      body[spec_.prompt_key] = po.instruction;
      if (!options_.unnorm_key.empty()) body["unnorm_key"] = options_.unnorm_key;
      // json_numpy's array, written around its base64 text: base64 needs no JSON escaping, and
      // nlohmann's escaping of a 350 KB string was a third of the client's time.
      const std::string rest = body.dump();
      std::string& out = req.body;
      out.reserve(rest.size() + 4 * (im.rgb.size() + 2) / 3 + 256);
      out += "{" + nlohmann::json(spec_.images[0].key).dump() + R"(:{"__numpy__":")";
      base64_append(im.rgb.data(), im.rgb.size(), out);
      out += R"(","dtype":"|u1","shape":[)" + std::to_string(im.height) + "," + std::to_string(im.width) + ",3]}";
      out += rest == "{}" ? "}" : "," + rest.substr(1);
      req.headers.emplace("Content-Type", "application/json");
    } else {
      nlohmann::json query = spec_.extra;
      query[spec_.prompt_key] = po.instruction;
      const std::string boundary = "fpc-" + std::to_string(reinterpret_cast<std::uintptr_t>(this)) + "-boundary";
      // zlib's fastest level: the same pixels (PNG is lossless) in a fraction of level 6's time
      // (at level 6, 256 x 258 random pixels took 11 ms of CPU a step on the development VM).
      const std::string png = encode_png(im.rgb.data(), im.width, im.height, 1);
      const std::string json = query.dump();
      req.body.reserve(png.size() + json.size() + 512);
      auto part = [&](const std::string& name, const std::string& file, const std::string& type,
                      const std::string& content) {
        req.body += "--" + boundary + "\r\nContent-Disposition: form-data; name=\"" + name + "\"; filename=\"" + file +
                    "\"\r\nContent-Type: " + type + "\r\n\r\n";
        req.body += content;
        req.body += "\r\n";
      };
      part(spec_.images[0].key, "image.png", "image/png", png);
      part("json", "data.json", "application/json", json);
      req.body += "--" + boundary + "--\r\n";
      req.headers.emplace("Content-Type", "multipart/form-data; boundary=" + boundary);
    }
    const std::string what = "policy " + url_;
    auto [status, body] = with_retries(options_, url_, [&](Clock::time_point d) {
      return post(split_, client_, req, d, options_.max_response_bytes);
    });
    if (status != 200) throw std::runtime_error(what + ": HTTP " + std::to_string(status) + " " + truncate(body, 500));
    const ActionValues a = rest_actions(body, static_cast<std::size_t>(spec_.action.max_rows), what);
    chunk_ = decode_actions(spec_, a.values, a.rows, a.cols, po.state, what);
    return chunk_;
  }
  int horizon() const override { return static_cast<int>(chunk_.size()); }
  std::vector<std::string> cameras() const override { return spec_.cameras(); }

 private:
  std::string url_;
  UrlParts split_;
  RemoteOptions options_;
  std::string key_;
  PolicySpec spec_;
  std::vector<Action> chunk_;
  std::unique_ptr<httplib::Client> client_;
};

}  // namespace

bool is_remote_policy(const std::string& p) {
  for (const char* scheme : {"ws://", "wss://", "http://", "https://"})
    if (p.rfind(scheme, 0) == 0) return true;
  return false;
}

std::unique_ptr<learn::PolicyBackend> make_remote_policy(const std::string& url, const RemoteOptions& o) {
  if (!(o.timeout_s > 0)) throw std::invalid_argument("remote policy: timeout must be > 0");
  if (o.retries < 0) throw std::invalid_argument("remote policy: retries must be >= 0");
  if (o.backoff_s < 0) throw std::invalid_argument("remote policy: backoff must be >= 0");
  if (url.rfind("wss://", 0) == 0 || url.rfind("https://", 0) == 0)
    throw std::invalid_argument("policy '" + url +
                                "': TLS is not built in; reach the server over an SSH tunnel "
                                "(ssh -L 8000:localhost:8000 HOST) and use ws:// or http://localhost:8000");
  if (url.rfind("ws://", 0) == 0) return std::make_unique<OpenpiPolicy>(url, o);
  const UrlParts u = split_url(url);
  if (u.path == "/act") return std::make_unique<RestPolicy>(url, o, Protocol::kOpenvla);
  if (u.path == "/api/inference") return std::make_unique<RestPolicy>(url, o, Protocol::kCogact);
  throw std::invalid_argument("policy '" + url +
                              "': expected ws://HOST:PORT (openpi), http://HOST:PORT/act (OpenVLA) or "
                              "http://HOST:PORT/api/inference (CogACT)");
}

Value encode_openpi_observation(const PolicySpec& spec, const learn::PolicyObservation& po, std::uint64_t seed) {
  Value v = from_json(spec.extra);
  check_image_count(spec, po);
  for (std::size_t i = 0; i < spec.images.size(); ++i) {
    const auto* rgb = reinterpret_cast<const char*>(po.images[i]);
    if (keeps_size(spec.images[i], po.width, po.height)) {  // the camera's bytes, one copy
      const std::size_t n = static_cast<std::size_t>(po.width) * po.height * 3;
      v.set(spec.images[i].key, Value::ndarray(NdArray::from_bytes(std::string(rgb, n), {po.height, po.width, 3})));
      continue;
    }
    Image im;
    im.width = po.width;
    im.height = po.height;
    im.rgb.assign(po.images[i], po.images[i] + static_cast<std::size_t>(po.width) * po.height * 3);
    im = resize_image(im, spec.images[i]);
    v.set(spec.images[i].key,
          Value::ndarray(NdArray::from_bytes(std::string(im.rgb.begin(), im.rgb.end()), {im.height, im.width, 3})));
  }
  auto add_state = [&](const StateSpec& s) {
    const std::vector<double> values = encode_state(s, po.state);
    v.set(s.key, Value::ndarray(NdArray::from_doubles(values, {static_cast<std::int64_t>(values.size())}, s.dtype)));
  };
  if (!spec.state.key.empty()) add_state(spec.state);
  for (const auto& s : spec.extra_states) add_state(s);
  v.set(spec.prompt_key, Value::string(po.instruction));
  if (spec.fpc_keys) {
    v.set("fpc/noise_seed", Value::integer(static_cast<std::int64_t>(seed)));
    v.set("fpc/gripper_command", Value::number(po.gripper));
  }
  return v;
}

std::vector<Action> decode_actions(const PolicySpec& spec, const std::vector<double>& values, std::size_t rows,
                                   std::size_t cols, const std::array<double, 7>& state, const std::string& what) {
  if (rows == 0) throw std::runtime_error(what + ": an empty chunk (0 rows)");
  if (cols < static_cast<std::size_t>(spec.action.dim))
    throw std::runtime_error(what + ": shape [" + std::to_string(rows) + ", " + std::to_string(cols) + "], the spec '" +
                             spec.name + "' expects [H, " + std::to_string(spec.action.dim) + "]");
  if (values.size() != rows * cols) throw std::runtime_error(what + ": the values do not fill the shape");
  std::vector<Action> chunk;
  chunk.reserve(rows);
  for (std::size_t r = 0; r < rows; ++r) {
    std::vector<double> row(values.begin() + static_cast<std::ptrdiff_t>(r * cols),
                            values.begin() + static_cast<std::ptrdiff_t>((r + 1) * cols));
    chunk.push_back(decode_action(spec.action, row, state, what));
  }
  return chunk;
}

nlohmann::json to_json(const Value& v) {
  switch (v.kind) {
    case Value::Kind::kNil:
      return nullptr;
    case Value::Kind::kBool:
      return v.b;
    case Value::Kind::kInt:
      return v.i;
    case Value::Kind::kFloat:
      return v.f;
    case Value::Kind::kString:
      return v.s;
    case Value::Kind::kBinary:
      return {{"bytes", v.s.size()}};
    case Value::Kind::kArray: {
      nlohmann::json a = nlohmann::json::array();
      for (const auto& x : v.items) a.push_back(to_json(x));
      return a;
    }
    case Value::Kind::kMap: {
      nlohmann::json o = nlohmann::json::object();
      for (const auto& [k, x] : v.map) o[k] = to_json(x);
      return o;
    }
    case Value::Kind::kNdArray:
      return {{"dtype", v.array.dtype}, {"shape", v.array.shape}};
  }
  return nullptr;
}

Value from_json(const nlohmann::json& j) {
  if (j.is_null()) return Value::nil();
  if (j.is_boolean()) return Value::boolean(j.get<bool>());
  if (j.is_number_integer()) return Value::integer(j.get<std::int64_t>());
  if (j.is_number()) return Value::number(j.get<double>());
  if (j.is_string()) return Value::string(j.get<std::string>());
  if (j.is_array()) {
    Value v;
    v.kind = Value::Kind::kArray;
    for (const auto& x : j) v.items.push_back(from_json(x));
    return v;
  }
  Value v = Value::object();
  for (const auto& [k, x] : j.items()) v.set(k, from_json(x));
  return v;
}

}  // namespace fpc::policy
