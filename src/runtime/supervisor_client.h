// Supervisor backends as the runtime sees them: (image, prompt) in, answer text or an error out.
// Every answer, local or remote, goes through the same parser (supervisor/answer.h).
//   embedded  the models issue's small supervisor (libfpc_learn.so)
//   openai    an OpenAI-compatible chat-completions server (vLLM, SGLang, llama.cpp, Ollama, or
//             `fpc serve-supervisor`): the image as a base64 JPEG data URL plus the prompt text
//   oracle    the sim's privileged ideal correction (runtime/sim_env.h)
#pragma once

#include <cstdint>
#include <functional>
#include <limits>
#include <memory>
#include <string>
#include <vector>

#include "runtime/chat_wire.h"
#include "runtime/env.h"
#include "supervisor/prompt.h"

namespace fpc::runtime {

struct SupervisorQuery {
  const Frame* image = nullptr;  // the keyframe image from the supervisor's camera
  // The image as it is stored (a dataset record's JPEG): remote backends send these bytes
  // unchanged instead of encoding `image` again, so every backend sees the same pixels.
  const std::string* encoded = nullptr;
  std::string prompt;
  std::string instruction;
  GripperEvent event = GripperEvent::kClose;
  // Which trigger asked (supervisor/trigger.h: gripper, the paper's, or fpc's hesitation and
  // after-grasp); the question is the same, but a labeller records it (sim failures --policy).
  std::string trigger = "gripper";
};

struct SupervisorReply {
  bool ok = false;    // transport worked and text came back
  std::string text;   // the answer text (parsed by the caller)
  std::string error;  // why not, when !ok (timeout, connection refused, HTTP status, ...)
  // The supervisor's probability that the answer is No, where its backend gives one (the embedded
  // supervisor's Yes/No head); NaN otherwise. eval-supervisor ranks records by it (ROC-AUC).
  double p_no = std::numeric_limits<double>::quiet_NaN();
};

class Supervisor {
 public:
  virtual ~Supervisor() = default;
  // Never throws for transport failures; bounded by the backend's timeout.
  virtual SupervisorReply ask(const SupervisorQuery& query) = 0;
};

struct OpenAiOptions {
  std::string base_url = "http://127.0.0.1:8000/v1";  // .../v1; POST {base_url}/chat/completions
  std::string model;  // empty: the server's own, from GET {base_url}/models (the first it lists)
  std::string api_key_env = "OPENAI_API_KEY";  // read at construction; empty or unset: no header
  double timeout_s = 10.0;                     // per attempt: connect, send and the whole answer
  int retries = 1;                             // further attempts after a failed one (429, 5xx, transport)
  double backoff_s = 0.5;                      // before the first retry, doubled after each, with jitter
  int max_tokens = 64;                         // sent as max_tokens and max_completion_tokens
  int jpeg_quality = 90;
  std::size_t max_response_bytes = 1u << 20;
  bool keep_alive = true;  // reuse connections between calls (off: a new one per call)
};

std::unique_ptr<Supervisor> make_openai_supervisor(const OpenAiOptions& options);
// The embedded supervisor in the model directory (loads libfpc_learn.so).
std::unique_ptr<Supervisor> make_embedded_supervisor(const std::string& model_dir, int threads);

// The JSON body of a chat-completions request for (image, prompt), and the answer text of a
// response body (throws std::runtime_error naming what is missing).
std::string chat_request_body(const OpenAiOptions& options, const Frame& image, const std::string& prompt);
std::string chat_request_body(const OpenAiOptions& options, const std::string& jpeg, const std::string& prompt);
// The answer: chat_response_text (runtime/chat_wire.h).
// The model ids a server lists at GET {base_url}/models (throws naming the URL when it cannot).
std::vector<std::string> list_models(const OpenAiOptions& options);

struct ServeOptions {
  std::string model_dir;
  std::string host = "127.0.0.1";
  int port = 8000;
  int threads = 0;
  std::string model_name = "fpc-supervisor";
  std::int64_t max_pixels = 4096ll * 4096;  // images whose header claims more are refused before decoding
  std::size_t max_body_bytes = 16u << 20;   // request bodies; larger ones get 413 before they are read
  double request_timeout_s = 10;            // a request's headers and body must arrive within this
  int max_connections = 32;                 // open connections; one more gets 503
  int http_threads = 4;                     // requests handled at once (answers still take turns on the model)
  std::string api_key;                      // non-empty: /v1/* needs "Authorization: Bearer KEY"
  bool allow_remote_images = false;         // fetch http:// image URLs (data URLs always work)
};
// `fpc serve-supervisor`: the embedded supervisor behind an OpenAI-compatible API: POST
// /v1/chat/completions (streaming too), GET /v1/models, GET /health. Blocks until stop_server()
// or a signal; `on_ready` gets the bound port.
void serve_supervisor(const ServeOptions& options, const std::function<void(int)>& on_ready = {});
void stop_server();

}  // namespace fpc::runtime
