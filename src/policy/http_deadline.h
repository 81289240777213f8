// What every REST client fpc has (OpenVLA, CogACT, OpenAI-compatible supervisors) shares: one
// HTTP exchange (cpp-httplib) with a deadline on the whole of it, connect to last byte (a
// watchdog stops the client at the deadline, so a server that trickles bytes cannot hold the
// caller) and a cap on the response body; the URL split; the API key from the environment.
#pragma once

#include <httplib.h>

#include <chrono>
#include <cstddef>
#include <string>

namespace fpc::policy {

struct HttpResult {
  bool ok = false;       // a complete response came back (any status)
  bool expired = false;  // the deadline passed first
  bool too_big = false;  // the body passed max_bytes
  int status = 0;
  std::string body, error;  // error: what went wrong when !ok
  httplib::Headers headers;
};

// `client` may be kept between calls (keep-alive); it is stopped, not destroyed, at the deadline.
HttpResult send_with_deadline(httplib::Client& client, httplib::Request request,
                              std::chrono::steady_clock::time_point deadline, std::size_t max_bytes);

// "http://host:port/v1/" -> {"http://host:port", "/v1"} (no trailing slash; "" without a path).
struct UrlParts {
  std::string host, path;
};
UrlParts split_url(const std::string& url);

// The value of environment variable `name` ("" when `name` is empty or it is unset).
std::string env_value(const std::string& name);

}  // namespace fpc::policy
