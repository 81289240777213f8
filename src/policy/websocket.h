// The websocket transport (websocketpp over standalone asio) under openpi's protocol, client and
// server, with deadlines. Protocol-free: bytes in, bytes out. websocketpp 0.8 does not compile as
// C++20, so this header and websocket.cc use only C++17 and the standard library.
#pragma once

#include <chrono>
#include <cstddef>
#include <functional>
#include <memory>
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
  bool is_open() const;
  // Connects and returns the first message (openpi's metadata frame). Throws WsUnavailable.
  std::string open(Clock::time_point deadline);
  // Sends one binary message and waits for the reply: (true, text) when the peer answered with
  // a text frame (openpi's error message). A timeout drops the connection (no late answer is
  // ever taken for the next request's). Throws WsUnavailable.
  std::pair<bool, std::string> request(const std::string& bytes, Clock::time_point deadline);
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

struct WsServerOptions {
  std::string host = "127.0.0.1";
  int port = 8000;      // 0: any free port
  std::string api_key;  // non-empty: the upgrade needs "Authorization: Api-Key KEY"
  int threads = 2;      // connections served at once
  int max_connections = 64;
  std::size_t max_message_bytes = 64u << 20;
  // Extra plain-HTTP GET routes besides /healthz: path -> (status, JSON body).
  std::function<std::pair<int, std::string>(const std::string& path)> http;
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
