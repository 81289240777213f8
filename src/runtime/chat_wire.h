// The OpenAI chat-completions wire format, both ends, without any transport: the request fpc
// serve-supervisor accepts (parsed into what the supervisor needs, or an OpenAI-style error), and
// the text of a response fpc's client receives. Any bytes in, an error of these types out, never
// another exception (fuzz/chat_wire.cc).
#pragma once

#include <stdexcept>
#include <string>

namespace fpc::runtime {

// An OpenAI error: {"error": {"message", "type", "param", "code"}}.
struct ApiError {
  int status;
  std::string message, type, param, code;
};

// A 400 invalid_request_error about `param`.
ApiError bad_request(const std::string& message, const std::string& param, const std::string& code = "invalid_value");

// What the supervisor needs of a request.
struct ChatRequest {
  std::string prompt;
  std::string image_url;
  int images = 0;
  bool stream = false, include_usage = false;
  int n = 1;
  int max_tokens = 0;  // 0: no limit
};

// The body of POST /v1/chat/completions for a server serving model `served`. Throws ApiError
// (400 for malformed or mistyped input, 404 for another model).
ChatRequest parse_chat_request(const std::string& body, const std::string& served);

// The assistant's text of a chat-completion response body ('content', or 'reasoning_content'
// where a reasoning model left content null). Throws std::runtime_error.
std::string chat_response_text(const std::string& body);

}  // namespace fpc::runtime
