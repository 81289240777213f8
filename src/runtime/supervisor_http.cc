// The supervisor over HTTP: an OpenAI-compatible chat-completions client (cpp-httplib; vLLM,
// SGLang, llama.cpp, Ollama, fpc serve-supervisor), and the embedded backend. Images travel as
// base64 JPEG data URLs. Every call: a deadline on the whole exchange, a size cap, kept-alive
// connections, backoff with jitter on 429 / 5xx honouring Retry-After.
#include <httplib.h>

#include <atomic>
#include <chrono>
#include <cstdlib>
#include <ctime>
#include <mutex>
#include <nlohmann/json.hpp>
#include <random>
#include <stdexcept>
#include <thread>

#include "core/json_limits.h"
#include "core/strings.h"
#include "data/base64.h"
#include "data/jpeg.h"
#include "learn/learn_api.h"
#include "policy/http_deadline.h"
#include "runtime/supervisor_client.h"

namespace fpc::runtime {

namespace {

std::string api_key_of(const OpenAiOptions& o) { return policy::env_value(o.api_key_env); }

using Clock = std::chrono::steady_clock;
Clock::time_point after(double seconds) {
  return Clock::now() + std::chrono::duration_cast<Clock::duration>(std::chrono::duration<double>(seconds));
}

// Keep-alive connections, one per concurrent caller (httplib's Client serves one request at a time).
class ClientPool {
 public:
  ClientPool(std::string host, bool keep_alive) : host_(std::move(host)), keep_alive_(keep_alive) {}
  std::unique_ptr<httplib::Client> take() {
    std::lock_guard<std::mutex> lock(m_);
    if (free_.empty()) {
      auto c = std::make_unique<httplib::Client>(host_);
      c->set_keep_alive(keep_alive_);
      c->set_tcp_nodelay(true);  // headers and body go out as two writes: Nagle would hold the second
      return c;
    }
    auto c = std::move(free_.back());
    free_.pop_back();
    return c;
  }
  void give(std::unique_ptr<httplib::Client> c) {
    if (!keep_alive_) return;
    std::lock_guard<std::mutex> lock(m_);
    free_.push_back(std::move(c));
  }

 private:
  std::string host_;
  bool keep_alive_;
  std::mutex m_;
  std::vector<std::unique_ptr<httplib::Client>> free_;
};

policy::HttpResult exchange(ClientPool& pool, httplib::Request req, Clock::time_point deadline, std::size_t max_bytes) {
  auto client = pool.take();
  policy::HttpResult r = policy::send_with_deadline(*client, std::move(req), deadline, max_bytes);
  if (r.ok) pool.give(std::move(client));  // a stopped or broken connection is not kept
  return r;
}

httplib::Request request(const std::string& method, const std::string& path, const std::string& key) {
  httplib::Request req;
  req.method = method;
  req.path = path;
  if (!key.empty()) req.headers.emplace("Authorization", "Bearer " + key);
  return req;
}

std::vector<std::string> models_of(ClientPool& pool, const OpenAiOptions& o, const std::string& prefix,
                                   const std::string& key) {
  const std::string url = o.base_url + "/models";
  const policy::HttpResult r =
      exchange(pool, request("GET", prefix + "/models", key), after(o.timeout_s), o.max_response_bytes);
  if (!r.ok) throw std::runtime_error("GET " + url + ": " + r.error);
  if (r.status != 200)
    throw std::runtime_error("GET " + url + ": HTTP " + std::to_string(r.status) + " " + truncate(r.body, 200));
  std::vector<std::string> ids;
  try {
    const nlohmann::json list = parse_json_bounded(r.body, "the answer");
    for (const auto& m : list.at("data")) ids.push_back(m.at("id").get<std::string>());
  } catch (const std::exception& e) {
    throw std::runtime_error("GET " + url + ": not an OpenAI model list (" + e.what() + ")");
  }
  return ids;
}

class OpenAiSupervisor final : public Supervisor {
 public:
  explicit OpenAiSupervisor(const OpenAiOptions& o) : options_(o) {
    if (!(o.timeout_s > 0)) throw std::invalid_argument("openai supervisor: timeout must be > 0");
    if (o.retries < 0) throw std::invalid_argument("openai supervisor: retries must be >= 0");
    if (o.backoff_s < 0) throw std::invalid_argument("openai supervisor: backoff must be >= 0");
    const policy::UrlParts url = policy::split_url(o.base_url);
    host_ = url.host;
    prefix_ = url.path;
    pool_ = std::make_unique<ClientPool>(host_, o.keep_alive);
    api_key_ = api_key_of(o);
  }

  SupervisorReply ask(const SupervisorQuery& q) override {
    SupervisorReply r;
    if (!q.image && !q.encoded) {
      r.error = "no image";
      return r;
    }
    if (!resolve_model(r)) return r;
    const std::string body =
        q.encoded ? chat_request_body(options_, *q.encoded, q.prompt) : chat_request_body(options_, *q.image, q.prompt);
    const std::string url = options_.base_url + "/chat/completions";
    std::uniform_real_distribution<double> jitter(0.5, 1.5);
    double wait = options_.backoff_s;
    for (int attempt = 0; attempt <= options_.retries; ++attempt) {
      httplib::Request req = request("POST", prefix_ + "/chat/completions", api_key_);
      req.body = body;
      req.headers.emplace("Content-Type", "application/json");
      const policy::HttpResult res =
          exchange(*pool_, std::move(req), after(options_.timeout_s), options_.max_response_bytes);
      double retry_after = -1;
      if (!res.ok) {
        r.error = "POST " + url + ": " + res.error;
      } else if (res.status == 200) {
        try {
          r.text = chat_response_text(res.body);
          r.ok = true;
          r.error.clear();
          return r;
        } catch (const std::exception& e) {
          r.error = e.what();
          break;
        }
      } else {
        r.error = "POST " + url + ": HTTP " + std::to_string(res.status) + " " + truncate(res.body, 200);
        if (res.status == 404 && res.body.find("model") != std::string::npos) {
          std::string served;
          try {
            const std::vector<std::string> ids = models_of(*pool_, options_, prefix_, api_key_);
            served = ids.empty() ? "none" : join(ids);
          } catch (const std::exception& e) {
            served = std::string("unknown (") + e.what() + ")";
          }
          throw std::runtime_error("supervisor " + options_.base_url + ": the server does not serve model '" +
                                   options_.model + "' (it serves: " + served +
                                   "); pass --model NAME, or leave "
                                   "--model out to use the server's own");
        }
        if (res.status < 500 && res.status != 429) break;  // a client error does not get better
        for (const auto& [k, v] : res.headers)
          if (k == "Retry-After" || k == "retry-after") {
            try {
              retry_after = std::stod(v);
            } catch (const std::exception&) {
            }
          }
      }
      if (attempt == options_.retries) break;
      thread_local std::mt19937 rng{std::random_device{}()};  // one supervisor may serve several threads
      double pause = wait * jitter(rng);
      if (retry_after >= 0) pause = std::max(pause, retry_after);
      pause = std::min(pause, options_.timeout_s);  // Retry-After never holds a keyframe longer than an attempt
      std::this_thread::sleep_for(std::chrono::duration<double>(pause));
      wait *= 2;
    }
    return r;
  }

 private:
  // Without --model: the server's own, as a user of its SDK would look it up (once; a server
  // that cannot be reached is a failed call, retried at the next keyframe).
  bool resolve_model(SupervisorReply& r) {
    std::lock_guard<std::mutex> lock(model_mutex_);
    if (!options_.model.empty()) return true;
    std::vector<std::string> ids;
    try {
      ids = models_of(*pool_, options_, prefix_, api_key_);
    } catch (const std::exception& e) {
      r.error = e.what();
      return false;
    }
    if (ids.empty()) throw std::runtime_error("GET " + options_.base_url + "/models lists no model; pass --model");
    options_.model = ids.front();
    return true;
  }

  OpenAiOptions options_;
  std::mutex model_mutex_;
  std::string host_, prefix_, api_key_;
  std::unique_ptr<ClientPool> pool_;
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
    learn::ScoredAnswer a = backend_->scored_answer(q.image->rgb.data(), q.image->width, q.image->height, q.prompt);
    r.text = std::move(a.text);
    r.p_no = a.p_no;
    r.ok = true;
    return r;
  }

 private:
  std::unique_ptr<learn::SupervisorBackend> backend_;
};

}  // namespace

std::string chat_request_body(const OpenAiOptions& o, const std::string& jpeg, const std::string& prompt) {
  nlohmann::json content = nlohmann::json::array();
  content.push_back({{"type", "image_url"}, {"image_url", {{"url", "data:image/jpeg;base64," + base64_encode(jpeg)}}}});
  content.push_back({{"type", "text"}, {"text", prompt}});
  const nlohmann::json body = {{"model", o.model},
                               {"temperature", 0},
                               {"max_tokens", o.max_tokens},
                               {"max_completion_tokens", o.max_tokens},
                               {"messages", {{{"role", "user"}, {"content", content}}}}};
  return body.dump(-1, ' ', false, nlohmann::json::error_handler_t::replace);
}

std::string chat_request_body(const OpenAiOptions& o, const Frame& image, const std::string& prompt) {
  return chat_request_body(o, encode_jpeg(image.rgb.data(), image.width, image.height, o.jpeg_quality), prompt);
}

std::vector<std::string> list_models(const OpenAiOptions& o) {
  const policy::UrlParts url = policy::split_url(o.base_url);
  ClientPool pool(url.host, false);
  return models_of(pool, o, url.path, api_key_of(o));
}

std::unique_ptr<Supervisor> make_openai_supervisor(const OpenAiOptions& options) {
  return std::make_unique<OpenAiSupervisor>(options);
}

std::unique_ptr<Supervisor> make_embedded_supervisor(const std::string& model_dir, int threads) {
  return std::make_unique<EmbeddedSupervisor>(model_dir, threads);
}

}  // namespace fpc::runtime
