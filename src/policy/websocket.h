// The websocket transport (websocketpp over standalone asio) under openpi's protocol, client and
// server, with deadlines. Protocol-free: bytes in, bytes out. websocketpp 0.8 does not compile as
// C++20, so this header and websocket.cc use only C++17 and the standard library.
#pragma once

#include <chrono>
#include <cstddef>
#include <functional>
#include <memory>
#include <optional>
#include <stdexcept>
#include <string>
#include <utility>
#include <vector>

namespace fpc::policy {

// The peer cannot be reached or did not answer in time (the caller may retry).
class WsUnavailable : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

class WsClient {
 public:
  using Clock = std::chrono::steady_clock;
  WsClient(std::string uri, std::vector<std::pair<std::string, std::string>> headers, std::size_t max_message_bytes);
  ~WsClient();
  // The I/O runs on the caller's thread, inside open() and request() (one thread calls them):
  // between calls nothing reads the socket, so poll() first handles what came meanwhile (a ping
  // is answered; a connection the server closed is no longer open).
  bool is_open() const;
  void poll();
  // Connects and returns the first message (openpi's metadata frame). Throws WsUnavailable.
  std::string open(Clock::time_point deadline);
  // Sends one binary message and waits for the reply: (true, text) when the peer answered with
  // a text frame (openpi's error message). A timeout drops the connection (no late answer is
  // ever taken for the next request's). Throws WsUnavailable.
  // `bytes` is lent, not copied (websocketpp masks it into its own frame), and holds the same
  // bytes again on return, for a retry.
  std::pair<bool, std::string> request(std::string& bytes, Clock::time_point deadline);
  void close();

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

// One connection's state on the server: the first frame, then one reply per message.
class WsSession {
 public:
  virtual ~WsSession() = default;
  virtual std::string metadata() = 0;
  // The binary reply to one binary message; an exception's text goes back as a text frame and
  // the connection closes with 1011 (internal error), as openpi's server does.
  virtual std::string on_message(const std::string& bytes) = 0;
};

// One plain-HTTP request, read whole (headers and a Content-Length body) before the handler runs.
struct HttpRequest {
  std::string method, target, body;  // target: the path with any query
  std::vector<std::pair<std::string, std::string>> headers;
  std::string header(const std::string& name) const;  // case-insensitive; "" when absent
};

struct HttpResponse {
  int status = 200;
  std::string content_type = "application/json";
  std::string body;
  std::vector<std::pair<std::string, std::string>> headers;
};

// Limits hold for every connection, websocket or HTTP: the I/O is asynchronous, so a slow client
// holds a connection slot until its deadline, never a thread.
struct WsServerOptions {
  std::string host = "127.0.0.1";
  int port = 8000;      // 0: any free port
  std::string api_key;  // non-empty: the upgrade needs "Authorization: Api-Key KEY"
  int threads = 2;      // connections served at once
  // Open TCP connections; past them 4 more may ask GET /healthz or /health (a probe still answers
  // while the table is full), anything else on those is answered 503, and beyond them 503 at once.
  int max_connections = 64;
  std::size_t max_message_bytes = 64u << 20;
  bool websocket = true;                   // false: a plain HTTP server (upgrades are refused)
  double request_timeout_s = 10;           // a request's headers and body must arrive within this
  std::size_t max_body_bytes = 16u << 20;  // HTTP request bodies; larger ones get 413 unread
  int listen_backlog = 128;
  // Plain-HTTP requests besides GET /healthz: a response, or nullopt for 404. An exception
  // becomes a 500 with its text; the handler runs on a server thread.
  std::function<std::optional<HttpResponse>(const HttpRequest&)> http;
};

class WsServer {
 public:
  // `session` makes the state of one new connection (it runs on a server thread).
  WsServer(const WsServerOptions& options, std::function<std::unique_ptr<WsSession>()> session);
  ~WsServer();
  int port() const;  // the bound port
  void run();        // serves until stop()
  void stop();       // from any thread or a signal handler's thread

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace fpc::policy
