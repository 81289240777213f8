// The supervisor over HTTP: an OpenAI-compatible chat-completions client (cpp-httplib) and
// `fpc serve-supervisor`, the embedded supervisor behind the same route. Also the embedded
// backend itself. Images travel as base64 JPEG data URLs (OpenSSL's base64).
#include <httplib.h>

#include <atomic>
#include <chrono>
#include <cstdlib>
#include <ctime>
#include <mutex>
#include <nlohmann/json.hpp>
#include <stdexcept>

#include "data/base64.h"
#include "data/jpeg.h"
#include "learn/learn_api.h"
#include "runtime/supervisor_client.h"

namespace fpc::runtime {

namespace {

// "http://host:port/v1" -> ("http://host:port", "/v1")
std::pair<std::string, std::string> split_url(const std::string& url) {
  const auto scheme = url.find("://");
  if (scheme == std::string::npos)
    throw std::invalid_argument("supervisor URL '" + url + "': expected http://HOST:PORT/v1");
  const auto path = url.find('/', scheme + 3);
  if (path == std::string::npos) return {url, ""};
  std::string p = url.substr(path);
  while (!p.empty() && p.back() == '/') p.pop_back();
  return {url.substr(0, path), p};
}

class OpenAiSupervisor final : public Supervisor {
 public:
  explicit OpenAiSupervisor(const OpenAiOptions& o) : options_(o) {
    if (!(o.timeout_s > 0)) throw std::invalid_argument("openai supervisor: timeout must be > 0");
    if (o.retries < 0) throw std::invalid_argument("openai supervisor: retries must be >= 0");
    std::tie(host_, prefix_) = split_url(o.base_url);
    if (!o.api_key_env.empty()) {
      if (const char* key = std::getenv(o.api_key_env.c_str())) api_key_ = key;
    }
  }
  SupervisorReply ask(const SupervisorQuery& q) override {
    SupervisorReply r;
    if (!q.image) {
      r.error = "no image";
      return r;
    }
    const std::string body = chat_request_body(options_, *q.image, q.prompt);
    for (int attempt = 0; attempt <= options_.retries; ++attempt) {
      httplib::Client client(host_);
      const auto sec = static_cast<time_t>(options_.timeout_s);
      const auto usec = static_cast<time_t>((options_.timeout_s - static_cast<double>(sec)) * 1e6);
      client.set_connection_timeout(sec, usec);
      client.set_read_timeout(sec, usec);
      client.set_write_timeout(sec, usec);
      httplib::Headers headers;
      if (!api_key_.empty()) headers.emplace("Authorization", "Bearer " + api_key_);
      auto res = client.Post(prefix_ + "/chat/completions", headers, body, "application/json");
      if (!res) {
        r.error = "POST " + options_.base_url + "/chat/completions: " + httplib::to_string(res.error());
        continue;
      }
      if (res->status != 200) {
        r.error = "POST " + options_.base_url + "/chat/completions: HTTP " + std::to_string(res->status) + " " +
                  res->body.substr(0, 200);
        if (res->status < 500 && res->status != 429) break;  // a client error does not get better
        continue;
      }
      try {
        r.text = chat_response_text(res->body);
        r.ok = true;
        r.error.clear();
        return r;
      } catch (const std::exception& e) {
        r.error = e.what();
        break;
      }
    }
    return r;
  }

 private:
  OpenAiOptions options_;
  std::string host_, prefix_, api_key_;
};

class EmbeddedSupervisor final : public Supervisor {
 public:
  EmbeddedSupervisor(const std::string& dir, int threads)
      : backend_(learn::learn_api().load_supervisor(dir, threads)) {}
  SupervisorReply ask(const SupervisorQuery& q) override {
    SupervisorReply r;
    if (!q.image) {
      r.error = "no image";
      return r;
    }
    r.text = backend_->answer(q.image->rgb.data(), q.image->width, q.image->height, q.prompt);
    r.ok = true;
    return r;
  }

 private:
  std::unique_ptr<learn::SupervisorBackend> backend_;
};

std::atomic<httplib::Server*> g_server{nullptr};

}  // namespace

std::string chat_request_body(const OpenAiOptions& o, const Frame& image, const std::string& prompt) {
  const std::string jpeg = encode_jpeg(image.rgb.data(), image.width, image.height, o.jpeg_quality);
  nlohmann::json content = nlohmann::json::array();
  content.push_back({{"type", "image_url"}, {"image_url", {{"url", "data:image/jpeg;base64," + base64_encode(jpeg)}}}});
  content.push_back({{"type", "text"}, {"text", prompt}});
  const nlohmann::json body = {{"model", o.model},
                               {"temperature", 0},
                               {"max_tokens", o.max_tokens},
                               {"messages", {{{"role", "user"}, {"content", content}}}}};
  return body.dump();
}

std::string chat_response_text(const std::string& body) {
  nlohmann::json j;
  try {
    j = nlohmann::json::parse(body);
  } catch (const std::exception& e) {
    throw std::runtime_error(std::string("chat completion response: not JSON (") + e.what() + ")");
  }
  if (!j.contains("choices") || !j["choices"].is_array() || j["choices"].empty())
    throw std::runtime_error("chat completion response: no 'choices'");
  const auto& message = j["choices"][0].value("message", nlohmann::json::object());
  if (!message.contains("content") || !message["content"].is_string())
    throw std::runtime_error("chat completion response: 'choices[0].message.content' is not text");
  return message["content"].get<std::string>();
}

std::unique_ptr<Supervisor> make_openai_supervisor(const OpenAiOptions& options) {
  return std::make_unique<OpenAiSupervisor>(options);
}

std::unique_ptr<Supervisor> make_embedded_supervisor(const std::string& model_dir, int threads) {
  return std::make_unique<EmbeddedSupervisor>(model_dir, threads);
}

void serve_supervisor(const ServeOptions& o, const std::function<void(int)>& on_ready) {
  auto backend = learn::learn_api().load_supervisor(o.model_dir, o.threads);
  std::mutex mutex;  // one answer at a time: the model runs on all cores
  httplib::Server server;
  auto error = [](httplib::Response& res, int status, const std::string& message) {
    res.status = status;
    res.set_content(nlohmann::json{{"error", {{"message", message}, {"type", "invalid_request_error"}}}}.dump(),
                    "application/json");
  };
  server.Get("/health", [](const httplib::Request&, httplib::Response& res) {
    res.set_content("{\"status\":\"ok\"}", "application/json");
  });
  server.Get("/v1/models", [&](const httplib::Request&, httplib::Response& res) {
    res.set_content(
        nlohmann::json{{"object", "list"}, {"data", {{{"id", o.model_name}, {"object", "model"}, {"owned_by", "fpc"}}}}}
            .dump(),
        "application/json");
  });
  server.Post("/v1/chat/completions", [&](const httplib::Request& req, httplib::Response& res) {
    nlohmann::json j;
    try {
      j = nlohmann::json::parse(req.body);
    } catch (const std::exception& e) {
      return error(res, 400, std::string("body is not JSON: ") + e.what());
    }
    if (!j.contains("messages") || !j["messages"].is_array() || j["messages"].empty())
      return error(res, 400, "'messages' must be a non-empty array");
    std::string prompt, image_url;
    for (const auto& m : j["messages"]) {
      if (m.value("role", "") != "user") continue;
      const auto& content = m.contains("content") ? m["content"] : nlohmann::json();
      if (content.is_string()) prompt = content.get<std::string>();
      if (!content.is_array()) continue;
      for (const auto& part : content) {
        const std::string type = part.value("type", "");
        if (type == "text") prompt = part.value("text", "");
        if (type == "image_url" && part.contains("image_url")) image_url = part["image_url"].value("url", "");
      }
    }
    const std::string marker = ";base64,";
    const auto at = image_url.find(marker);
    if (image_url.rfind("data:image/", 0) != 0 || at == std::string::npos)
      return error(res, 400, "the user message needs an image_url part with a data:image/...;base64 URL");
    if (prompt.empty()) return error(res, 400, "the user message needs a text part (the prompt)");
    std::string answer;
    try {
      const RgbImage img =
          decode_jpeg(base64_decode(image_url.substr(at + marker.size()), "base64 image"), "request image");
      std::lock_guard<std::mutex> lock(mutex);
      answer = backend->answer(img.pixels.data(), img.width, img.height, prompt);
    } catch (const std::exception& e) {
      return error(res, 400, e.what());
    }
    const nlohmann::json out = {
        {"id", "chatcmpl-fpc"},
        {"object", "chat.completion"},
        {"created", static_cast<std::int64_t>(std::time(nullptr))},
        {"model", o.model_name},
        {"choices",
         {{{"index", 0}, {"message", {{"role", "assistant"}, {"content", answer}}}, {"finish_reason", "stop"}}}},
        {"usage", {{"prompt_tokens", 0}, {"completion_tokens", 0}, {"total_tokens", 0}}}};
    res.set_content(out.dump(), "application/json");
  });
  int port = o.port;
  if (port == 0) {
    port = server.bind_to_any_port(o.host);
  } else if (!server.bind_to_port(o.host, port)) {
    throw std::runtime_error("serve-supervisor: cannot listen on " + o.host + ":" + std::to_string(port));
  }
  if (port < 0) throw std::runtime_error("serve-supervisor: cannot listen on " + o.host);
  g_server = &server;
  if (on_ready) on_ready(port);
  server.listen_after_bind();
  g_server = nullptr;
}

void stop_server() {
  if (httplib::Server* s = g_server.load()) s->stop();
}

}  // namespace fpc::runtime
