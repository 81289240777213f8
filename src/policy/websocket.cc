// Compiled as C++17 (websocketpp 0.8); see websocket.h.
#include "policy/websocket.h"

#define ASIO_STANDALONE
#include <algorithm>
#include <cctype>
#include <cstdint>
#include <cstring>
#include <deque>
#include <map>
#include <mutex>
#include <nlohmann/json.hpp>
#include <thread>
#include <websocketpp/client.hpp>
#include <websocketpp/config/asio_no_tls.hpp>
#include <websocketpp/config/asio_no_tls_client.hpp>
#include <websocketpp/server.hpp>

#include "core/strings.h"

namespace fpc::policy {

// ---------------------------------------------------------------------------------------------
// The client's own websocketpp configuration: asio_client's, as a type of its own, so that the
// masking of what it sends can be fpc's (below).
struct ClientConfig : websocketpp::config::asio_client {
  typedef ClientConfig type;
};

}  // namespace fpc::policy

// A client masks every byte it sends (RFC 6455 5.3), and websocketpp 0.8 does it a byte at a time
// with a modulo ("TODO: SIMD masking" in hybi13.hpp): 15% of the client's time on a 98 KB
// observation. This specialises that member for fpc's client configuration alone, eight bytes at a
// time; the bytes on the wire are the same.
template <>
void websocketpp::processor::hybi13<fpc::policy::ClientConfig>::masked_copy(std::string const& in, std::string& out,
                                                                            frame::masking_key_type key) const {
  std::uint64_t word;
  for (int k = 0; k < 8; ++k) reinterpret_cast<unsigned char*>(&word)[k] = key.c[k % 4];
  const std::size_t n = in.size();
  const char* src = in.data();
  char* dst = &out[0];
  std::size_t i = 0;
  for (; i + 8 <= n; i += 8) {
    std::uint64_t w;
    std::memcpy(&w, src + i, 8);
    w ^= word;
    std::memcpy(dst + i, &w, 8);
  }
  for (; i < n; ++i) dst[i] = static_cast<char>(src[i] ^ key.c[i % 4]);
}

namespace fpc::policy {

// The client runs its I/O on the caller's thread, inside open() and request(): no I/O thread, so
// a request costs no hand-over between threads (one to send, one to wake the caller on the answer
// cost more than the server's whole reply on a busy 2-core machine). While no call is in
// progress nothing reads the socket: a server's ping is answered at the next call, and a
// connection the server closed meanwhile is seen then (poll()).
struct WsClient::Impl {
  using Client = websocketpp::client<ClientConfig>;
  enum class State { kConnecting, kOpen, kClosed };

  std::string uri;
  std::vector<std::pair<std::string, std::string>> headers;
  Client client;
  Client::connection_ptr con;
  State state = State::kClosed;
  int generation = 0;
  std::deque<std::pair<bool, std::string>> inbox;
  std::string failure;

  void event(int gen, State s, const std::string& why) {
    if (gen != generation) return;
    state = s;
    if (!why.empty()) failure = why;
  }

  // Runs the I/O until `done` holds or the deadline passes; false when it passed (or nothing is
  // left to run).
  template <typename Done>
  bool run_until(Clock::time_point deadline, Done done) {
    asio::io_context& io = client.get_io_service();
    while (!done()) {
      if (Clock::now() >= deadline) return false;
      io.restart();
      if (io.run_one_until(deadline) == 0 && io.stopped() && !done()) return false;
    }
    return true;
  }

  // Handlers that are ready (a ping to answer, a close frame), without waiting.
  void poll() {
    asio::io_context& io = client.get_io_service();
    io.restart();
    io.poll();
  }

  // Drops the connection: at once when `graceful` is false (a timed-out request: no late answer
  // is ever taken for the next request's), else after a close handshake of at most 100 ms.
  void close(bool graceful) {
    Client::connection_ptr c = std::move(con);
    ++generation;  // events of the old connection are ignored from now on
    state = State::kClosed;
    inbox.clear();
    if (!c) return;
    websocketpp::lib::error_code ec;
    if (graceful && c->get_state() == websocketpp::session::state::open) {
      c->close(websocketpp::close::status::going_away, "", ec);
      run_until(Clock::now() + std::chrono::milliseconds(100),
                [&] { return c->get_state() == websocketpp::session::state::closed; });
    }
    if (c->get_state() != websocketpp::session::state::closed) c->terminate(ec);
    poll();  // the terminated connection's handlers
  }

  std::pair<bool, std::string> receive(Clock::time_point deadline, const std::string& what) {
    run_until(deadline, [&] { return !inbox.empty() || state == State::kClosed; });
    if (!inbox.empty()) {
      auto msg = std::move(inbox.front());
      inbox.pop_front();
      return msg;
    }
    const std::string why = state == State::kClosed ? (failure.empty() ? "connection closed" : failure)
                                                    : "no " + what + " within the deadline";
    close(false);
    throw WsUnavailable(why);
  }
};

WsClient::WsClient(std::string uri, std::vector<std::pair<std::string, std::string>> headers,
                   std::size_t max_message_bytes)
    : impl_(std::make_unique<Impl>()) {
  impl_->uri = std::move(uri);
  impl_->headers = std::move(headers);
  Impl::Client& c = impl_->client;
  c.clear_access_channels(websocketpp::log::alevel::all);
  c.clear_error_channels(websocketpp::log::elevel::all);
  c.init_asio();
  c.set_max_message_size(max_message_bytes);
  c.set_tcp_pre_init_handler([this](websocketpp::connection_hdl h) {
    asio::error_code ec;  // the observation goes out whole, no Nagle wait for the server's ACK
    impl_->client.get_con_from_hdl(h)->get_raw_socket().set_option(asio::ip::tcp::no_delay(true), ec);
  });
}

WsClient::~WsClient() { impl_->close(true); }

bool WsClient::is_open() const { return impl_->state == Impl::State::kOpen; }

void WsClient::poll() { impl_->poll(); }

void WsClient::close() { impl_->close(true); }

std::string WsClient::open(Clock::time_point deadline) {
  Impl& d = *impl_;
  d.close(false);
  websocketpp::lib::error_code ec;
  Impl::Client::connection_ptr con = d.client.get_connection(d.uri, ec);
  if (ec) throw std::invalid_argument("'" + d.uri + "': " + ec.message());
  for (const auto& [k, v] : d.headers) con->append_header(k, v);
  const auto ms = std::chrono::duration_cast<std::chrono::milliseconds>(deadline - Clock::now()).count();
  con->set_open_handshake_timeout(std::max<long>(1, static_cast<long>(ms)));
  const int gen = ++d.generation;
  d.state = Impl::State::kConnecting;
  d.inbox.clear();
  d.failure.clear();
  con->set_open_handler([&d, gen](websocketpp::connection_hdl) { d.event(gen, Impl::State::kOpen, ""); });
  con->set_fail_handler([&d, gen](websocketpp::connection_hdl h) {
    auto c = d.client.get_con_from_hdl(h);
    std::string why = c->get_ec().message();
    if (c->get_response_code() != websocketpp::http::status_code::uninitialized)
      why = "HTTP " + std::to_string(static_cast<int>(c->get_response_code())) + " " + c->get_response_msg() +
            (c->get_response().get_body().empty() ? "" : ": " + truncate(c->get_response().get_body(), 200));
    d.event(gen, Impl::State::kClosed, why);
  });
  con->set_close_handler([&d, gen](websocketpp::connection_hdl h) {
    auto c = d.client.get_con_from_hdl(h);
    std::string why = "the server closed the connection (code " + std::to_string(c->get_remote_close_code());
    if (!c->get_remote_close_reason().empty()) why += ", " + c->get_remote_close_reason();
    d.event(gen, Impl::State::kClosed, why + ")");
  });
  con->set_message_handler([&d, gen](websocketpp::connection_hdl, Impl::Client::message_ptr msg) {
    if (gen != d.generation) return;
    d.inbox.push_back({msg->get_opcode() == websocketpp::frame::opcode::text, std::move(msg->get_raw_payload())});
  });
  d.con = con;
  d.client.connect(con);
  d.run_until(deadline, [&] { return d.state != Impl::State::kConnecting; });
  if (d.state != Impl::State::kOpen) {
    const std::string why = d.state == Impl::State::kConnecting ? "no connection within the deadline"
                            : d.failure.empty()                 ? "connection failed"
                                                                : d.failure;
    d.close(false);
    throw WsUnavailable(why);
  }
  auto [text, bytes] = d.receive(deadline, "metadata frame");
  if (text) throw std::runtime_error("the server sent text instead of its metadata: " + truncate(bytes, 2000));
  return bytes;
}

std::pair<bool, std::string> WsClient::request(std::string& bytes, Clock::time_point deadline) {
  Impl& d = *impl_;
  Impl::Client::connection_ptr con = d.con;
  if (!con || !is_open()) throw WsUnavailable("not connected");
  // send(msg) masks the payload into a frame of its own before it returns, so the bytes are
  // lent to the message and taken back at once (con->send(data, size) would copy them first).
  Impl::Client::message_ptr msg = con->get_message(websocketpp::frame::opcode::binary, 0);
  msg->get_raw_payload().swap(bytes);
  const websocketpp::lib::error_code ec = con->send(msg);
  msg->get_raw_payload().swap(bytes);
  if (ec) {
    d.close(false);
    throw WsUnavailable("send: " + ec.message());
  }
  return d.receive(deadline, "answer");
}

// ---------------------------------------------------------------------------------------------
const char* const kFullBody = R"({"error":{"message":"connection limit reached","type":"server_error","code":503}})";

// The server's: asio's, reading up to 256 KB a time (asio's 16 KB took an observation of two
// 128 x 128 images in seven reads).
struct ServerConfig : websocketpp::config::asio {
  typedef ServerConfig type;
  static const std::size_t connection_read_buffer_size = 256 * 1024;
};

struct WsServer::Impl {
  using Server = websocketpp::server<ServerConfig>;
  WsServerOptions options;
  std::function<std::unique_ptr<WsSession>()> factory;
  Server server;
  int port = 0;
  std::mutex m;
  std::map<websocketpp::connection_hdl, std::shared_ptr<WsSession>, std::owner_less<websocketpp::connection_hdl>>
      sessions;
  // Every open TCP connection (a connection object lives until its last I/O handler is done, so
  // counting the live ones cannot drift the way a counter decremented on every exit path can).
  std::vector<websocketpp::connection_hdl> connections;
  // Past the limit, a few more connections are let in for health probes only (GET /healthz or
  // /health): a load balancer's probe still answers while the table is full of real clients.
  static constexpr int kProbeSlots = 4;
  std::vector<websocketpp::connection_hdl> probes;

  std::shared_ptr<WsSession> session(websocketpp::connection_hdl h) {
    std::lock_guard<std::mutex> lock(m);
    auto it = sessions.find(h);
    return it == sessions.end() ? nullptr : it->second;
  }

  // Counts `h` in: kAdmitted, kProbe (the table is full: a health probe's slot), or kFull.
  enum class Admission { kAdmitted, kProbe, kFull };
  Admission admit(websocketpp::connection_hdl h) {
    std::lock_guard<std::mutex> lock(m);
    for (auto* list : {&connections, &probes})
      list->erase(std::remove_if(list->begin(), list->end(), [](const auto& c) { return c.expired(); }), list->end());
    if (static_cast<int>(connections.size()) < options.max_connections) {
      connections.push_back(h);
      return Admission::kAdmitted;
    }
    if (static_cast<int>(probes.size()) < kProbeSlots) {
      probes.push_back(h);
      return Admission::kProbe;
    }
    return Admission::kFull;
  }
  bool probe_only(websocketpp::connection_hdl h) {
    std::lock_guard<std::mutex> lock(m);
    for (const auto& p : probes)
      if (!p.owner_before(h) && !h.owner_before(p)) return true;
    return false;
  }
  static bool health_probe(const HttpRequest& req) {
    return req.method == "GET" && (req.target == "/healthz" || req.target == "/health");
  }

  HttpResponse answer(const HttpRequest& req) {
    if (req.method == "GET" && req.target == "/healthz") return {200, "text/plain", "OK\n", {}};
    if (req.header("Transfer-Encoding").find("chunked") != std::string::npos)
      return error(411, "send the body with a Content-Length (chunked request bodies are not read)");
    if (options.http) {
      try {
        if (auto r = options.http(req)) return *r;
      } catch (const std::exception& e) {
        return error(500, std::string("internal error: ") + e.what());
      }
    }
    if (!options.websocket) return error(404, "no route " + req.method + " " + req.target);
    return {404, "text/plain", "not found: GET /healthz, or open a websocket\n", {}};
  }

  static HttpResponse error(int status, const std::string& message) {
    nlohmann::json e = {{"error", {{"message", message}, {"type", "server_error"}, {"code", status}}}};
    return {status, "application/json", e.dump(-1, ' ', false, nlohmann::json::error_handler_t::replace), {}};
  }
};

std::string HttpRequest::header(const std::string& name) const {
  for (const auto& [k, v] : headers)
    if (k.size() == name.size() && std::equal(k.begin(), k.end(), name.begin(), [](char a, char b) {
          return std::tolower(static_cast<unsigned char>(a)) == std::tolower(static_cast<unsigned char>(b));
        }))
      return v;
  return "";
}

WsServer::WsServer(const WsServerOptions& o, std::function<std::unique_ptr<WsSession>()> factory)
    : impl_(std::make_unique<Impl>()) {
  Impl& d = *impl_;
  d.options = o;
  d.factory = std::move(factory);
  Impl::Server& s = d.server;
  s.clear_access_channels(websocketpp::log::alevel::all);
  s.clear_error_channels(websocketpp::log::elevel::all);
  s.init_asio();
  s.set_reuse_addr(true);
  s.set_listen_backlog(std::max(1, o.listen_backlog));
  s.set_max_message_size(o.max_message_bytes);
  s.set_max_http_body_size(o.max_body_bytes);
  // The whole request (websocket upgrade, or HTTP headers and body) must arrive in time.
  s.set_open_handshake_timeout(std::max(1L, static_cast<long>(o.request_timeout_s * 1000)));
  s.set_tcp_pre_init_handler([&d](websocketpp::connection_hdl h) {
    auto con = d.server.get_con_from_hdl(h);
    asio::ip::tcp::socket& sock = con->get_raw_socket();
    asio::error_code ec;
    sock.set_option(asio::ip::tcp::no_delay(true), ec);  // no Nagle stall on small replies
    if (d.admit(h) != Impl::Admission::kFull) return;
    // Full, probe slots too: a 503 before anything is read, and the connection closes.
    const std::string body = kFullBody;
    const std::string reply =
        "HTTP/1.1 503 Service Unavailable\r\nContent-Type: application/json\r\nRetry-After: 1\r\n"
        "Connection: close\r\nContent-Length: " +
        std::to_string(body.size()) + "\r\n\r\n" + body;
    asio::write(sock, asio::buffer(reply), ec);
    sock.shutdown(asio::ip::tcp::socket::shutdown_both, ec);
  });
  s.set_http_handler([&d](websocketpp::connection_hdl h) {
    auto con = d.server.get_con_from_hdl(h);
    HttpRequest req;
    req.method = con->get_request().get_method();
    req.target = con->get_resource();
    req.body = con->get_request_body();
    for (const auto& [k, v] : con->get_request().get_headers()) req.headers.emplace_back(k, v);
    const HttpResponse res = d.probe_only(h) && !Impl::health_probe(req)
                                 ? HttpResponse{503, "application/json", kFullBody, {{"Retry-After", "1"}}}
                                 : d.answer(req);
    con->set_status(static_cast<websocketpp::http::status_code::value>(res.status));
    con->append_header("Content-Type", res.content_type);
    for (const auto& [k, v] : res.headers) con->append_header(k, v);
    con->append_header("Connection", "close");  // one request per connection
    con->set_body(res.body);
  });
  s.set_validate_handler([&d](websocketpp::connection_hdl h) {
    auto con = d.server.get_con_from_hdl(h);
    if (!d.options.websocket) {
      con->set_status(websocketpp::http::status_code::bad_request, "this server speaks plain HTTP, not websockets");
      return false;
    }
    if (d.probe_only(h)) {  // a health probe's slot: the table is full
      con->set_status(websocketpp::http::status_code::service_unavailable, "connection limit reached");
      con->append_header("Retry-After", "1");
      return false;
    }
    if (!d.options.api_key.empty() && con->get_request_header("Authorization") != "Api-Key " + d.options.api_key) {
      con->set_status(websocketpp::http::status_code::unauthorized, "missing or wrong Authorization: Api-Key");
      return false;
    }
    return true;  // the connection limit was applied at accept (tcp_pre_init)
  });
  s.set_open_handler([&d](websocketpp::connection_hdl h) {
    std::shared_ptr<WsSession> session;
    std::string meta, error;
    try {
      session = d.factory();
      meta = session->metadata();
    } catch (const std::exception& e) {
      error = e.what();
    }
    if (session && error.empty()) {
      std::lock_guard<std::mutex> lock(d.m);
      d.sessions[h] = session;
    }
    websocketpp::lib::error_code ec;
    if (!error.empty()) {
      d.server.send(h, error, websocketpp::frame::opcode::text, ec);
      d.server.close(h, websocketpp::close::status::internal_endpoint_error, "session setup failed", ec);
      return;
    }
    d.server.send(h, meta, websocketpp::frame::opcode::binary, ec);
  });
  auto forget = [&d](websocketpp::connection_hdl h) {
    std::lock_guard<std::mutex> lock(d.m);
    d.sessions.erase(h);
  };
  s.set_close_handler(forget);
  s.set_fail_handler(forget);
  s.set_message_handler([&d](websocketpp::connection_hdl h, Impl::Server::message_ptr msg) {
    std::shared_ptr<WsSession> session = d.session(h);
    if (!session) return;
    websocketpp::lib::error_code ec;
    if (msg->get_opcode() != websocketpp::frame::opcode::binary) {
      d.server.send(h, "fpc serve: expected a binary msgpack-numpy frame, got text", websocketpp::frame::opcode::text,
                    ec);
      d.server.close(h, websocketpp::close::status::unsupported_data, "expected binary frames", ec);
      return;
    }
    std::string reply, error;
    try {
      reply = session->on_message(msg->get_payload());
    } catch (const std::exception& e) {
      error = e.what();
    }
    if (error.empty()) {
      d.server.send(h, reply, websocketpp::frame::opcode::binary, ec);
    } else {
      d.server.send(h, error, websocketpp::frame::opcode::text, ec);
      d.server.close(h, websocketpp::close::status::internal_endpoint_error,
                     "Internal server error. Error message included in previous frame.", ec);
    }
  });
  websocketpp::lib::error_code ec;
  asio::ip::tcp::endpoint ep(asio::ip::make_address(o.host, ec), static_cast<unsigned short>(o.port));
  if (ec) throw std::invalid_argument("serve: host '" + o.host + "': " + ec.message());
  s.listen(ep, ec);
  if (ec)
    throw std::runtime_error("serve: cannot listen on " + o.host + ":" + std::to_string(o.port) + ": " + ec.message());
  d.port = s.get_local_endpoint(ec).port();
  s.start_accept(ec);
  if (ec) throw std::runtime_error("serve: accept: " + ec.message());
}

WsServer::~WsServer() = default;

int WsServer::port() const { return impl_->port; }

void WsServer::run() {
  std::vector<std::thread> extra;
  for (int i = 1; i < std::max(1, impl_->options.threads); ++i) extra.emplace_back([this] { impl_->server.run(); });
  impl_->server.run();
  for (auto& t : extra) t.join();
  // Every server thread has returned, so no accept handler runs: only now is the acceptor closed.
  // websocketpp's acceptor is not safe for concurrent use, and the aborted accept's handler (on
  // any idle thread) starts the next accept at once; closing it from stop()'s handler raced that
  // accept, which met a descriptor state nulled under it (asio's epoll_reactor::start_op: a crash
  // at shutdown; WsServer.StopsCleanlyWhileIdleThreadsWait in the sanitizer suite).
  websocketpp::lib::error_code ec;
  impl_->server.stop_listening(ec);
}

void WsServer::stop() {
  Impl& d = *impl_;
  asio::post(d.server.get_io_service(), [&d] {
    websocketpp::lib::error_code ec;
    std::vector<websocketpp::connection_hdl> open;
    {
      std::lock_guard<std::mutex> lock(d.m);
      for (const auto& [h, s] : d.sessions) open.push_back(h);
    }
    for (auto& h : open) d.server.close(h, websocketpp::close::status::going_away, "server stopping", ec);
    d.server.stop();
  });
}

}  // namespace fpc::policy
