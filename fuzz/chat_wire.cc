// libFuzzer: the chat-completions wire format on any bytes, both ends: serve-supervisor's request
// parser (only an ApiError may come out: a 400/404 for the client, never a 500) and the client's
// response reader (only std::runtime_error). Any other exception aborts the fuzzer.
#include "runtime/chat_wire.h"

#include <cstdint>
#include <stdexcept>
#include <string>

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string bytes(reinterpret_cast<const char*>(data), size);
  try {
    const fpc::runtime::ChatRequest r = fpc::runtime::parse_chat_request(bytes, "fpc-supervisor");
    if (r.images != 1 || r.prompt.empty() || r.n < 1 || r.n > 16 || r.max_tokens < 0) __builtin_trap();
  } catch (const fpc::runtime::ApiError& e) {
    if (e.status != 400 && e.status != 404) __builtin_trap();
  }
  try {
    (void)fpc::runtime::chat_response_text(bytes);
  } catch (const std::runtime_error&) {
  }
  return 0;
}
