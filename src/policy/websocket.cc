// Compiled as C++17 (websocketpp 0.8); see websocket.h.
#include "policy/websocket.h"

#define ASIO_STANDALONE
#include <algorithm>
#include <cctype>
#include <condition_variable>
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
struct WsClient::Impl {
  using Client = websocketpp::client<websocketpp::config::asio_client>;
  enum class State { kConnecting, kOpen, kClosed };

  std::string uri;
  std::vector<std::pair<std::string, std::string>> headers;
  Client client;
  std::thread io;
  Client::connection_ptr con;
  std::mutex m;
  std::condition_variable cv;
  State state = State::kClosed;
  int generation = 0;
  std::deque<std::pair<bool, std::string>> inbox;
  std::string failure;

  void event(int gen, State s, const std::string& why) {
    std::lock_guard<std::mutex> lock(m);
    if (gen != generation) return;
    state = s;
    if (!why.empty()) failure = why;
    cv.notify_all();
  }

  void close() {
    Client::connection_ptr c = std::move(con);
    {
      std::lock_guard<std::mutex> lock(m);
      ++generation;  // events of the old connection are ignored from now on
      state = State::kClosed;
      inbox.clear();
    }
    if (!c) return;
    asio::post(client.get_io_service(), [c] {
      websocketpp::lib::error_code ec;
      if (c->get_state() == websocketpp::session::state::open)
        c->close(websocketpp::close::status::going_away, "", ec);
      else
        c->terminate(ec);
    });
  }

  std::pair<bool, std::string> receive(Clock::time_point deadline, const std::string& what) {
    std::unique_lock<std::mutex> lock(m);
    cv.wait_until(lock, deadline, [&] { return !inbox.empty() || state == State::kClosed; });
    if (!inbox.empty()) {
      auto msg = std::move(inbox.front());
      inbox.pop_front();
      return msg;
    }
    const std::string why = state == State::kClosed ? (failure.empty() ? "connection closed" : failure)
                                                    : "no " + what + " within the deadline";
    lock.unlock();
    close();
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
  c.start_perpetual();
  c.set_max_message_size(max_message_bytes);
  impl_->io = std::thread([this] { impl_->client.run(); });
}

WsClient::~WsClient() {
  impl_->close();
  impl_->client.stop_perpetual();
  impl_->client.stop();
  impl_->io.join();
}

bool WsClient::is_open() const {
  std::lock_guard<std::mutex> lock(impl_->m);
  return impl_->state == Impl::State::kOpen;
}

void WsClient::close() { impl_->close(); }

std::string WsClient::open(Clock::time_point deadline) {
  Impl& d = *impl_;
  d.close();
  websocketpp::lib::error_code ec;
  Impl::Client::connection_ptr con = d.client.get_connection(d.uri, ec);
  if (ec) throw std::invalid_argument("'" + d.uri + "': " + ec.message());
  for (const auto& [k, v] : d.headers) con->append_header(k, v);
  const auto ms = std::chrono::duration_cast<std::chrono::milliseconds>(deadline - Clock::now()).count();
  con->set_open_handshake_timeout(std::max<long>(1, static_cast<long>(ms)));
  int gen;
  {
    std::lock_guard<std::mutex> lock(d.m);
    gen = ++d.generation;
    d.state = Impl::State::kConnecting;
    d.inbox.clear();
    d.failure.clear();
  }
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
    std::lock_guard<std::mutex> lock(d.m);
    if (gen != d.generation) return;
    d.inbox.push_back({msg->get_opcode() == websocketpp::frame::opcode::text, msg->get_payload()});
    d.cv.notify_all();
  });
  d.con = con;
  asio::post(d.client.get_io_service(), [&d, con] { d.client.connect(con); });
  std::unique_lock<std::mutex> lock(d.m);
  d.cv.wait_until(lock, deadline, [&] { return d.state != Impl::State::kConnecting; });
  if (d.state != Impl::State::kOpen) {
    const std::string why = d.state == Impl::State::kConnecting ? "no connection within the deadline"
                            : d.failure.empty()                 ? "connection failed"
                                                                : d.failure;
    lock.unlock();
    d.close();
    throw WsUnavailable(why);
  }
  lock.unlock();
  auto [text, bytes] = d.receive(deadline, "metadata frame");
  if (text) throw std::runtime_error("the server sent text instead of its metadata: " + truncate(bytes, 2000));
  return bytes;
}

std::pair<bool, std::string> WsClient::request(const std::string& bytes, Clock::time_point deadline) {
  Impl& d = *impl_;
  Impl::Client::connection_ptr con = d.con;
  if (!con || !is_open()) throw WsUnavailable("not connected");
  const websocketpp::lib::error_code ec = con->send(bytes.data(), bytes.size(), websocketpp::frame::opcode::binary);
  if (ec) {
    d.close();
    throw WsUnavailable("send: " + ec.message());
  }
  return d.receive(deadline, "answer");
}

// ---------------------------------------------------------------------------------------------
const char* const kFullBody = R"({"error":{"message":"connection limit reached","type":"server_error","code":503}})";

struct WsServer::Impl {
  using Server = websocketpp::server<websocketpp::config::asio>;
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
