// `fpc serve-supervisor`: the embedded supervisor behind the OpenAI chat-completions API, as
// the official SDKs and llama.cpp's server clients expect it: strict response types (ids,
// created, usage), server-sent-event streaming, the model name checked, errors with type,
// param and code, any image format Debian's libraries decode, an optional API key, and limits
// on bodies, pixels, connections and slow clients (policy::WsServer's asynchronous HTTP: a
// client that trickles its request holds a connection slot until its deadline, never a thread).
#include <httplib.h>

#include <atomic>
#include <chrono>
#include <cstdio>
#include <ctime>
#include <memory>
#include <mutex>
#include <nlohmann/json.hpp>
#include <optional>
#include <random>
#include <sstream>
#include <stdexcept>

#include "data/base64.h"
#include "data/jpeg.h"
#include "learn/learn_api.h"
#include "policy/websocket.h"
#include "runtime/chat_wire.h"
#include "runtime/supervisor_client.h"

namespace fpc::runtime {

namespace {

std::atomic<policy::WsServer*> g_server{nullptr};

int count_words(const std::string& s) {
  std::istringstream in(s);
  int n = 0;
  for (std::string w; in >> w;) ++n;
  return n;
}

// The first `n` words of an answer (max_tokens counts the supervisor's tokens, its words).
std::string first_words(const std::string& s, int n) {
  std::istringstream in(s);
  std::string out;
  int k = 0;
  for (std::string w; k < n && in >> w; ++k) out += (out.empty() ? "" : " ") + w;
  return out;
}

RgbImage fetch_image(const ServeOptions& o, const std::string& url) {
  if (url.rfind("data:", 0) == 0) {
    const std::string marker = ";base64,";
    const auto at = url.find(marker);
    if (at == std::string::npos) throw bad_request("a data URL must be base64 (data:image/...;base64,...)", "messages");
    try {
      return decode_image(base64_decode(url.substr(at + marker.size()), "base64 image"), "the image", o.max_pixels);
    } catch (const std::exception& e) {
      throw bad_request(e.what(), "messages", "invalid_image");
    }
  }
  if (url.rfind("http://", 0) == 0 || url.rfind("https://", 0) == 0) {
    if (!o.allow_remote_images)
      throw bad_request(
          "remote image URLs are not fetched (start fpc serve-supervisor with --allow-remote-images); send a "
          "data:image/...;base64 URL",
          "messages", "remote_image_disabled");
    const auto slash = url.find('/', url.find("://") + 3);
    httplib::Client client(url.substr(0, slash));
    client.set_connection_timeout(5);
    client.set_read_timeout(10);
    std::string body;
    auto res = client.Get(slash == std::string::npos ? "/" : url.substr(slash).c_str(), [&](const char* d, size_t n) {
      body.append(d, n);
      return body.size() <= o.max_body_bytes;
    });
    if (!res || res->status != 200)
      throw bad_request("cannot fetch the image " + url + (res ? ": HTTP " + std::to_string(res->status) : ""),
                        "messages", "invalid_image");
    try {
      return decode_image(body, url, o.max_pixels);
    } catch (const std::exception& e) {
      throw bad_request(e.what(), "messages", "invalid_image");
    }
  }
  throw bad_request("image URLs must be data: URLs (or http(s):// with --allow-remote-images)", "messages",
                    "invalid_image");
}

std::string completion_id() {
  static std::mt19937_64 rng(std::random_device{}());
  static std::mutex m;
  std::lock_guard<std::mutex> lock(m);
  char buf[40];
  std::snprintf(buf, sizeof buf, "chatcmpl-%016llx%08llx", static_cast<unsigned long long>(rng()),
                static_cast<unsigned long long>(rng() & 0xffffffffu));
  return buf;
}

policy::HttpResponse json_response(const nlohmann::json& j, int status = 200) {
  return {status, "application/json", j.dump(-1, ' ', false, nlohmann::json::error_handler_t::replace), {}};
}

policy::HttpResponse error_response(const ApiError& e) {
  nlohmann::json err = {{"message", e.message},
                        {"type", e.type},
                        {"param", e.param.empty() ? nlohmann::json(nullptr) : nlohmann::json(e.param)},
                        {"code", e.code.empty() ? nlohmann::json(nullptr) : nlohmann::json(e.code)}};
  return json_response({{"error", err}}, e.status);
}

// Compares the client's Authorization header with the expected one in time independent of where
// they differ.
bool same_secret(const std::string& got, const std::string& want) {
  if (got.size() != want.size()) return false;
  unsigned char diff = 0;
  for (std::size_t i = 0; i < got.size(); ++i) diff |= static_cast<unsigned char>(got[i] ^ want[i]);
  return diff == 0;
}

}  // namespace

void serve_supervisor(const ServeOptions& o, const std::function<void(int)>& on_ready) {
  auto backend = learn::learn_api().load_supervisor(o.model_dir, o.threads);
  std::mutex mutex;  // one answer at a time: the model runs on all cores
  const std::int64_t started = static_cast<std::int64_t>(std::time(nullptr));
  const nlohmann::json model_entry = {
      {"id", o.model_name}, {"object", "model"}, {"created", started}, {"owned_by", "fpc"}};

  auto chat = [&](const policy::HttpRequest& req) -> policy::HttpResponse {
    ChatRequest r;
    RgbImage img;
    try {
      r = parse_chat_request(req.body, o.model_name);
      img = fetch_image(o, r.image_url);
    } catch (const ApiError& e) {
      return error_response(e);
    }
    std::string answer;
    {
      std::lock_guard<std::mutex> lock(mutex);
      answer = backend->answer(img.pixels.data(), img.width, img.height, r.prompt);
    }
    std::string finish = "stop";
    if (r.max_tokens > 0 && count_words(answer) > r.max_tokens) {
      answer = first_words(answer, r.max_tokens);
      finish = "length";
    }
    const std::string id = completion_id();
    const auto created = static_cast<std::int64_t>(std::time(nullptr));
    const int prompt_tokens = count_words(r.prompt) + 1, completion_tokens = count_words(answer) * r.n;
    const nlohmann::json usage = {{"prompt_tokens", prompt_tokens},
                                  {"completion_tokens", completion_tokens},
                                  {"total_tokens", prompt_tokens + completion_tokens}};
    if (!r.stream) {
      nlohmann::json choices = nlohmann::json::array();
      for (int i = 0; i < r.n; ++i)
        choices.push_back({{"index", i},
                           {"message", {{"role", "assistant"}, {"content", answer}}},
                           {"logprobs", nullptr},
                           {"finish_reason", finish}});
      return json_response({{"id", id},
                            {"object", "chat.completion"},
                            {"created", created},
                            {"model", o.model_name},
                            {"choices", choices},
                            {"usage", usage},
                            {"system_fingerprint", nullptr}});
    }
    // Server-sent events: the role, the content, the finish reason, (usage), [DONE].
    std::string sse;
    auto event = [&](const nlohmann::json& choices, const nlohmann::json& extra = nullptr) {
      nlohmann::json c = {{"id", id},
                          {"object", "chat.completion.chunk"},
                          {"created", created},
                          {"model", o.model_name},
                          {"system_fingerprint", nullptr},
                          {"choices", choices}};
      if (!extra.is_null()) c.update(extra);
      sse += "data: " + c.dump() + "\n\n";
    };
    for (int i = 0; i < r.n; ++i) {
      event({{{"index", i},
              {"delta", {{"role", "assistant"}, {"content", ""}}},
              {"logprobs", nullptr},
              {"finish_reason", nullptr}}});
      event({{{"index", i}, {"delta", {{"content", answer}}}, {"logprobs", nullptr}, {"finish_reason", nullptr}}});
      event({{{"index", i}, {"delta", nlohmann::json::object()}, {"logprobs", nullptr}, {"finish_reason", finish}}});
    }
    if (r.include_usage) event(nlohmann::json::array(), {{"usage", usage}});
    sse += "data: [DONE]\n\n";
    return {200, "text/event-stream", sse, {{"Cache-Control", "no-cache"}}};
  };

  policy::WsServerOptions w;
  w.host = o.host;
  w.port = o.port;
  w.threads = std::max(1, o.http_threads);
  w.max_connections = std::max(1, o.max_connections);
  w.websocket = false;
  w.request_timeout_s = o.request_timeout_s;
  w.max_body_bytes = o.max_body_bytes;
  w.http = [&](const policy::HttpRequest& req) -> std::optional<policy::HttpResponse> {
    std::string path = req.target.substr(0, req.target.find('?'));
    if (req.method == "OPTIONS")
      return policy::HttpResponse{204,
                                  "text/plain",
                                  "",
                                  {{"Allow", "GET, POST, OPTIONS"},
                                   {"Access-Control-Allow-Origin", "*"},
                                   {"Access-Control-Allow-Methods", "GET, POST, OPTIONS"},
                                   {"Access-Control-Allow-Headers", "Authorization, Content-Type"}}};
    if (req.method == "GET" && path == "/health") return json_response({{"status", "ok"}});
    if (path.rfind("/v1/", 0) == 0 && !o.api_key.empty() &&
        !same_secret(req.header("Authorization"), "Bearer " + o.api_key))
      return error_response({401, "missing or wrong API key (send Authorization: Bearer KEY)", "invalid_request_error",
                             "", "invalid_api_key"});
    if (req.method == "GET" && path == "/v1/models")
      return json_response({{"object", "list"}, {"data", nlohmann::json::array({model_entry})}});
    if (req.method == "GET" && path.rfind("/v1/models/", 0) == 0) {
      const std::string name = path.substr(11);
      if (name != o.model_name)
        return error_response(
            {404, "The model '" + name + "' does not exist", "invalid_request_error", "model", "model_not_found"});
      return json_response(model_entry);
    }
    if (req.method == "POST" && path == "/v1/chat/completions") return chat(req);
    return error_response(
        {404, "no route " + req.method + " " + path + " (POST /v1/chat/completions, GET /v1/models, GET /health)",
         "invalid_request_error", "", "not_found"});
  };
  std::unique_ptr<policy::WsServer> server;
  try {
    server = std::make_unique<policy::WsServer>(w, nullptr);
  } catch (const std::exception& e) {
    std::string what = e.what();
    if (what.rfind("serve: ", 0) == 0) what = what.substr(7);
    throw std::runtime_error("serve-supervisor: " + what);
  }
  g_server = server.get();
  if (on_ready) on_ready(server->port());
  server->run();
  g_server = nullptr;
}

void stop_server() {
  if (policy::WsServer* s = g_server.load()) s->stop();
}

}  // namespace fpc::runtime
