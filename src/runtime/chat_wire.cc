#include "runtime/chat_wire.h"

#include <algorithm>
#include <cstdint>
#include <nlohmann/json.hpp>

#include "core/json_limits.h"

namespace fpc::runtime {

namespace {

ChatRequest parse_request(const nlohmann::json& j, const std::string& served) {
  if (!j.is_object()) throw bad_request("the body must be a JSON object", "");
  if (!j.contains("model") || !j["model"].is_string())
    throw bad_request("'model' is required (a string)", "model", "missing");
  if (j["model"] != served)
    throw ApiError{404,
                   "The model '" + j["model"].get<std::string>() + "' does not exist; this server serves '" + served +
                       "' (GET /v1/models)",
                   "invalid_request_error", "model", "model_not_found"};
  if (!j.contains("messages") || !j["messages"].is_array() || j["messages"].empty())
    throw bad_request("'messages' must be a non-empty array", "messages");
  ChatRequest r;
  const nlohmann::json* user = nullptr;
  for (const auto& m : j["messages"]) {
    if (!m.is_object() || !m.contains("role") || !m["role"].is_string())
      throw bad_request("every message needs a 'role'", "messages");
    if (m["role"] == "user") user = &m;
  }
  if (!user) throw bad_request("no message with role 'user'", "messages");
  const nlohmann::json content = user->value("content", nlohmann::json());
  if (content.is_string()) {
    r.prompt = content.get<std::string>();
  } else if (content.is_array()) {
    for (const auto& part : content) {  // text parts joined in order
      const std::string type = part.is_object() ? part.value("type", "") : "";
      if (type == "text") {
        if (!part.contains("text") || !part["text"].is_string())
          throw bad_request("a text part without 'text'", "messages");
        r.prompt += part["text"].get<std::string>();
      } else if (type == "image_url") {
        const nlohmann::json& u = part.value("image_url", nlohmann::json());
        const nlohmann::json url = u.is_string() ? u : u.value("url", nlohmann::json());
        if (!url.is_string()) throw bad_request("an image_url part without 'url'", "messages");
        r.image_url = url.get<std::string>();
        ++r.images;
      } else {
        throw bad_request("content part type '" + type + "' (text or image_url)", "messages");
      }
    }
  } else {
    throw bad_request("the user message's 'content' must be a string or an array of parts", "messages");
  }
  if (r.images == 0)
    throw bad_request("the supervisor answers about an image: the user message needs an image_url part", "messages",
                      "image_required");
  if (r.images > 1) throw bad_request("one image per request (the keyframe image)", "messages");
  if (r.prompt.empty())
    throw bad_request("the user message needs a text part (the prompt)", "messages", "prompt_required");
  r.stream = j.value("stream", false);
  if (j.contains("stream_options") && j["stream_options"].is_object())
    r.include_usage = j["stream_options"].value("include_usage", false);
  if (j.contains("n") && !j["n"].is_null()) {
    if (!j["n"].is_number_integer() || j["n"].get<std::int64_t>() < 1 || j["n"].get<std::int64_t>() > 16)
      throw bad_request("'n' must be an integer in [1, 16]", "n");
    r.n = j["n"].get<int>();
  }
  for (const char* key : {"max_tokens", "max_completion_tokens"}) {
    if (!j.contains(key) || j[key].is_null()) continue;
    if (!j[key].is_number_integer() || j[key].get<std::int64_t>() < 1)
      throw bad_request(std::string("'") + key + "' must be a positive integer", key);
    const int v = static_cast<int>(std::min<std::int64_t>(j[key].get<std::int64_t>(), 1 << 30));
    r.max_tokens = r.max_tokens ? std::min(r.max_tokens, v) : v;
  }
  if (j.contains("temperature") && !j["temperature"].is_null()) {
    if (!j["temperature"].is_number() || j["temperature"].get<double>() < 0 || j["temperature"].get<double>() > 2)
      throw bad_request("'temperature' must be a number in [0, 2]", "temperature");
  }
  return r;
}

}  // namespace

ApiError bad_request(const std::string& message, const std::string& param, const std::string& code) {
  return {400, message, "invalid_request_error", param, code};
}

ChatRequest parse_chat_request(const std::string& body, const std::string& served) {
  nlohmann::json j;
  try {
    j = parse_json_bounded(body, "the body");
  } catch (const std::exception& e) {
    throw bad_request(e.what(), "", "invalid_json");
  }
  try {
    return parse_request(j, served);
  } catch (const nlohmann::json::exception& e) {  // a field of the wrong JSON type
    throw bad_request(std::string("a field has the wrong type: ") + e.what(), "", "invalid_type");
  }
}

std::string chat_response_text(const std::string& body) {
  const nlohmann::json j = parse_json_bounded(body, "chat completion response");
  if (!j.is_object() || !j.contains("choices") || !j["choices"].is_array() || j["choices"].empty() ||
      !j["choices"][0].is_object())
    throw std::runtime_error("chat completion response: no 'choices'");
  const nlohmann::json& choice = j["choices"][0];
  const nlohmann::json message = choice.contains("message") ? choice["message"] : nlohmann::json::object();
  if (message.is_object()) {
    if (message.contains("content") && message["content"].is_string()) return message["content"].get<std::string>();
    if (message.contains("reasoning_content") && message["reasoning_content"].is_string())
      return message["reasoning_content"].get<std::string>();  // a reasoning model left content null
  }
  throw std::runtime_error("chat completion response: 'choices[0].message.content' is not text");
}

}  // namespace fpc::runtime
