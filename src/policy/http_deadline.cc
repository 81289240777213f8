#include "policy/http_deadline.h"

#include <condition_variable>
#include <cstdlib>
#include <mutex>
#include <stdexcept>
#include <thread>

namespace fpc::policy {

HttpResult send_with_deadline(httplib::Client& client, httplib::Request req,
                              std::chrono::steady_clock::time_point deadline, std::size_t max_bytes) {
  HttpResult out;
  const double left = std::chrono::duration<double>(deadline - std::chrono::steady_clock::now()).count();
  if (left <= 0) {
    out.expired = true;
    out.error = "no answer within the deadline";
    return out;
  }
  const auto sec = static_cast<time_t>(left), usec = static_cast<time_t>((left - static_cast<double>(sec)) * 1e6);
  client.set_connection_timeout(sec, usec);
  client.set_read_timeout(sec, usec);
  client.set_write_timeout(sec, usec);
  req.content_receiver = [&](const char* data, size_t n, uint64_t, uint64_t) {
    if (out.body.size() + n > max_bytes) {
      out.too_big = true;
      return false;
    }
    out.body.append(data, n);
    return true;
  };
  std::mutex m;
  std::condition_variable cv;
  bool done = false;
  std::thread watchdog([&] {
    std::unique_lock<std::mutex> lock(m);
    if (!cv.wait_until(lock, deadline, [&] { return done; })) {
      out.expired = true;
      client.stop();
    }
  });
  httplib::Response res;
  httplib::Error err = httplib::Error::Success;
  const bool sent = client.send(req, res, err);
  {
    std::lock_guard<std::mutex> lock(m);
    done = true;
  }
  cv.notify_all();
  watchdog.join();
  if (out.too_big) {
    out.error = "the answer is larger than " + std::to_string(max_bytes) + " bytes";
  } else if (out.expired) {
    out.error = "no answer within the deadline";
  } else if (!sent) {
    out.error = httplib::to_string(err);
  } else {
    out.ok = true;
    out.status = res.status;
    out.headers = res.headers;
  }
  return out;
}

UrlParts split_url(const std::string& url) {
  const auto scheme = url.find("://");
  if (scheme == std::string::npos) throw std::invalid_argument("URL '" + url + "': expected http://HOST:PORT/PATH");
  const auto slash = url.find('/', scheme + 3);
  if (slash == std::string::npos) return {url, ""};
  std::string path = url.substr(slash);
  while (!path.empty() && path.back() == '/') path.pop_back();
  return {url.substr(0, slash), path};
}

std::string env_value(const std::string& name) {
  if (name.empty()) return "";
  const char* v = std::getenv(name.c_str());
  return v ? v : "";
}

}  // namespace fpc::policy
