#include "app/http_api.hpp"

#include <httplib.h>
#include <sys/stat.h>

#include <algorithm>
#include <charconv>
#include <chrono>
#include <thread>

#include "core/fs.hpp"

namespace vn::app {
namespace {

// Reasons echo client input (paths, mode names, YAML text) that need not be UTF-8; a strict
// dump() would throw on a server thread and terminate the service, so bad bytes become U+FFFD.
std::string dump_lenient(const nlohmann::json& j) {
  return j.dump(-1, ' ', false, nlohmann::json::error_handler_t::replace);
}

void json_error(httplib::Response& res, int status, const std::string& reason) {
  res.status = status;
  res.set_content(dump_lenient(nlohmann::json{{"error", true}, {"reason", reason}}),
                  "application/json");
}

void json_ok(httplib::Response& res, const nlohmann::json& body) {
  res.status = 200;
  res.set_content(dump_lenient(body), "application/json");
}

int status_for(const Error& e) {
  switch (e.code) {
    case ErrorCode::kInvalidArgument:
    case ErrorCode::kParse:
    case ErrorCode::kOutOfRange:
      return 400;
    case ErrorCode::kNotFound:
      return 404;
    case ErrorCode::kUnavailable:
      return 409;
    case ErrorCode::kTimeout:
      return 504;
    case ErrorCode::kIo:
    case ErrorCode::kInternal:
      return 500;
  }
  return 500;
}

// Constant-time comparison so the token cannot be guessed byte by byte from response times.
bool token_equal(const std::string& a, const std::string& b) {
  if (a.size() != b.size()) return false;
  unsigned char diff = 0;
  for (std::size_t i = 0; i < a.size(); ++i) diff |= static_cast<unsigned char>(a[i] ^ b[i]);
  return diff == 0;
}

tl::unexpected<Error> no_sessions() {
  return fail(ErrorCode::kNotFound, "calibration sessions are not available on this service");
}

}  // namespace

Result<LiveFrame> ApiBackend::live_frame(std::optional<int64_t> /*t_ns*/) {
  return fail(ErrorCode::kNotFound, "this service has no live camera view");
}
Result<nlohmann::json> ApiBackend::calibration_session_start(const std::string& /*body*/) {
  return no_sessions();
}
Result<nlohmann::json> ApiBackend::calibration_session_capture() {
  return no_sessions();
}
Result<nlohmann::json> ApiBackend::calibration_session_state() {
  return no_sessions();
}
Result<nlohmann::json> ApiBackend::calibration_session_solve() {
  return no_sessions();
}
Result<nlohmann::json> ApiBackend::calibration_session_apply() {
  return no_sessions();
}
Status ApiBackend::calibration_session_cancel() {
  return no_sessions();
}

HttpApi::HttpApi(HttpApiOptions options, ApiBackend& backend, EventBus& bus)
    : options_(std::move(options)),
      backend_(backend),
      bus_(bus),
      server_(std::make_unique<httplib::Server>()) {}

HttpApi::~HttpApi() {
  stop();
}

void HttpApi::install_routes() {
  auto& s = *server_;
  // The biggest body any route accepts; each route checks its own smaller cap.
  s.set_payload_max_length(
      std::max({options_.max_small_body, options_.max_camchain_body, options_.max_bundle_body}));
  s.set_read_timeout(5, 0);
  s.set_write_timeout(5, 0);

  const auto authorised = [this](const httplib::Request& req, httplib::Response& res) {
    if (options_.token.empty()) {
      json_error(res, 403,
                 "mutating calls are disabled: no API token configured (http.token_file)");
      return false;
    }
    const auto header = req.get_header_value("Authorization");
    const std::string prefix = "Bearer ";
    if (header.rfind(prefix, 0) != 0 ||
        !token_equal(header.substr(prefix.size()), options_.token)) {
      res.set_header("WWW-Authenticate", "Bearer");
      json_error(res, 401, "missing or wrong bearer token");
      return false;
    }
    return true;
  };
  const auto within = [](const httplib::Request& req, httplib::Response& res, std::size_t cap) {
    if (req.body.size() > cap) {
      json_error(
          res, 413,
          fmt::format("request body of {} bytes exceeds the {} byte limit", req.body.size(), cap));
      return false;
    }
    return true;
  };

  s.Get("/api/v1/health", [this](const httplib::Request&, httplib::Response& res) {
    json_ok(res, backend_.health());
  });

  s.Get("/api/v1/config", [this](const httplib::Request&, httplib::Response& res) {
    res.set_content(backend_.config_yaml(), "application/yaml");
  });

  s.Post("/api/v1/mode", [=, this](const httplib::Request& req, httplib::Response& res) {
    if (!authorised(req, res) || !within(req, res, options_.max_small_body)) return;
    const auto body = nlohmann::json::parse(req.body, nullptr, false);
    if (body.is_discarded() || !body.is_object() || !body.contains("mode") ||
        !body["mode"].is_string()) {
      json_error(res, 400, "body must be JSON {\"mode\": \"<mode name>\"}");
      return;
    }
    const auto mode = body["mode"].get<std::string>();
    if (auto st = backend_.set_mode(mode); !st) {
      json_error(res, status_for(st.error()), st.error().message);
      return;
    }
    json_ok(res, {{"ok", true}, {"mode", mode}});
  });

  s.Put("/api/v1/calibration/camchain",
        [=, this](const httplib::Request& req, httplib::Response& res) {
          if (!authorised(req, res) || !within(req, res, options_.max_camchain_body)) return;
          if (auto st = backend_.upload_camchain(req.body); !st) {
            json_error(res, status_for(st.error()), st.error().message);
            return;
          }
          json_ok(res, {{"ok", true}});
        });

  s.Post("/api/v1/calibration", [=, this](const httplib::Request& req, httplib::Response& res) {
    if (!authorised(req, res) || !within(req, res, options_.max_bundle_body)) return;
    auto job = backend_.start_calibration(req.body);
    if (!job) {
      json_error(res, status_for(job.error()), job.error().message);
      return;
    }
    res.status = 202;
    res.set_content(dump_lenient(*job), "application/json");
  });

  // Live view: GETs need no token (like health); ?t_ns= picks one of the last frames kept so
  // the page can draw the image its /features answer belongs to.
  const auto live_frame = [this](const httplib::Request& req,
                                 httplib::Response& res) -> std::optional<LiveFrame> {
    std::optional<int64_t> t_ns;
    if (req.has_param("t_ns")) {
      const auto v = req.get_param_value("t_ns");
      int64_t t = 0;
      const auto* end = v.data() + v.size();
      const auto r = std::from_chars(v.data(), end, t);
      if (v.empty() || r.ec != std::errc() || r.ptr != end) {
        json_error(res, 400, "t_ns must be an integer (ns)");
        return std::nullopt;
      }
      t_ns = t;
    }
    auto f = backend_.live_frame(t_ns);
    if (!f) {
      json_error(res, status_for(f.error()), f.error().message);
      return std::nullopt;
    }
    res.set_header("Cache-Control", "no-store");
    return std::move(*f);
  };
  s.Get("/api/v1/frame", [=](const httplib::Request& req, httplib::Response& res) {
    const auto f = live_frame(req, res);
    if (!f) return;
    res.set_header("X-Frame-T-Ns", std::to_string(f->t_ns));
    res.set_content(f->jpeg, "image/jpeg");
  });
  s.Get("/api/v1/features", [=](const httplib::Request& req, httplib::Response& res) {
    const auto f = live_frame(req, res);
    if (!f) return;
    // Element by element: GCC 12 -O2 sees a null dereference in nlohmann's std::array path.
    nlohmann::json points = nlohmann::json::array();
    for (const auto& p : f->points) points.push_back(nlohmann::json::array({p[0], p[1]}));
    json_ok(res, {{"t_ns", f->t_ns},
                  {"width", f->width},
                  {"height", f->height},
                  {"sourceWidth", f->source_width},
                  {"sourceHeight", f->source_height},
                  {"featuresAvailable", f->features_available},
                  {"points", std::move(points)}});
  });

  // The calibration wizard: every call but the state GET changes the service, so token first.
  const auto reply = [](httplib::Response& res, const Result<nlohmann::json>& r, int status) {
    if (!r) {
      json_error(res, status_for(r.error()), r.error().message);
      return;
    }
    res.status = status;
    res.set_content(dump_lenient(*r), "application/json");
  };
  const auto session_call = [&](const char* path, int status, auto call) {
    s.Post(path, [=, this](const httplib::Request& req, httplib::Response& res) {
      if (!authorised(req, res) || !within(req, res, options_.max_small_body)) return;
      reply(res, call(req), status);
    });
  };
  session_call("/api/v1/calibration/session", 200, [this](const httplib::Request& req) {
    return backend_.calibration_session_start(req.body);
  });
  s.Get("/api/v1/calibration/session", [=, this](const httplib::Request&, httplib::Response& res) {
    reply(res, backend_.calibration_session_state(), 200);
  });
  session_call("/api/v1/calibration/session/capture", 200,
               [this](const httplib::Request&) { return backend_.calibration_session_capture(); });
  session_call("/api/v1/calibration/session/solve", 202,
               [this](const httplib::Request&) { return backend_.calibration_session_solve(); });
  session_call("/api/v1/calibration/session/apply", 200,
               [this](const httplib::Request&) { return backend_.calibration_session_apply(); });
  s.Delete("/api/v1/calibration/session",
           [=, this](const httplib::Request& req, httplib::Response& res) {
             if (!authorised(req, res) || !within(req, res, options_.max_small_body)) return;
             if (auto st = backend_.calibration_session_cancel(); !st) {
               json_error(res, status_for(st.error()), st.error().message);
               return;
             }
             json_ok(res, {{"ok", true}, {"state", "idle"}});
           });

  s.Get("/api/v1/events", [this](const httplib::Request&, httplib::Response& res) {
    auto client = std::make_shared<SseClient>();
    {
      std::lock_guard lock(clients_mutex_);
      clients_.push_back(client);
    }
    res.set_header("Cache-Control", "no-cache");
    res.set_chunked_content_provider(
        "text/event-stream",
        [this, client](size_t /*offset*/, httplib::DataSink& sink) {
          std::unique_lock lock(client->mutex);
          client->cv.wait_for(lock, std::chrono::milliseconds(options_.sse_keepalive_ms),
                              [&] { return client->closed || !client->queue.empty(); });
          if (client->closed) return false;
          if (client->queue.empty()) {
            lock.unlock();
            const std::string ping = ": keepalive\n\n";
            return sink.write(ping.data(), ping.size());
          }
          std::deque<std::string> batch;
          batch.swap(client->queue);
          lock.unlock();
          for (const auto& msg : batch) {
            if (!sink.write(msg.data(), msg.size())) return false;
          }
          return true;
        },
        [this, client](bool /*success*/) {
          std::lock_guard lock(clients_mutex_);
          clients_.erase(std::remove(clients_.begin(), clients_.end(), client), clients_.end());
        });
  });

  if (!options_.web_root.empty()) s.set_mount_point("/", options_.web_root);

  // Only for errors httplib raises itself (no route, body over the global cap): ours have bodies.
  s.set_error_handler([](const httplib::Request& req, httplib::Response& res) {
    if (!res.body.empty()) return;
    if (res.status == 404 && req.path.rfind("/api/", 0) == 0)
      json_error(res, 404, "no such endpoint: " + req.path);
    if (res.status == 413) json_error(res, 413, "request body too large");
  });
}

Status HttpApi::start() {
  install_routes();
  bus_subscription_ = bus_.subscribe(std::nullopt, [this](const Event& e) {
    const std::string msg =
        fmt::format("event: {}\ndata: {}\n\n", to_string(e.topic), dump_lenient(e.payload));
    std::lock_guard lock(clients_mutex_);
    for (const auto& c : clients_) {
      std::lock_guard client_lock(c->mutex);
      if (c->queue.size() >= options_.sse_queue_max) {
        c->queue.pop_front();
        sse_dropped_.fetch_add(1);
      }
      c->queue.push_back(msg);
      c->cv.notify_one();
    }
  });
  if (options_.port == 0) {
    port_ = server_->bind_to_any_port(options_.bind);
    if (port_ <= 0) return fail(ErrorCode::kIo, "http: cannot bind {} on any port", options_.bind);
  } else {
    if (!server_->bind_to_port(options_.bind, options_.port)) {
      return fail(ErrorCode::kIo, "http: cannot listen on {}:{} (address in use or not local)",
                  options_.bind, options_.port);
    }
    port_ = options_.port;
  }
  thread_ = std::thread([this] { server_->listen_after_bind(); });
  // httplib's stop() is a no-op until the listen loop has started; wait for it so an early
  // stop() cannot leave the thread in accept() forever.
  for (int i = 0; i < 5000 && !server_->is_running(); ++i)
    std::this_thread::sleep_for(std::chrono::milliseconds(1));
  if (!server_->is_running()) {
    server_->stop();
    return fail(ErrorCode::kInternal, "http: server on {}:{} did not start", options_.bind, port_);
  }
  return ok();
}

void HttpApi::stop() {
  if (bus_subscription_ != 0) {
    bus_.unsubscribe(bus_subscription_);
    bus_subscription_ = 0;
  }
  {
    std::lock_guard lock(clients_mutex_);
    for (const auto& c : clients_) {
      std::lock_guard client_lock(c->mutex);
      c->closed = true;
      c->cv.notify_all();
    }
  }
  if (server_) server_->stop();
  if (thread_.joinable()) thread_.join();
}

Result<std::string> load_token_file(const std::string& path) {
  struct stat st {};
  if (::stat(path.c_str(), &st) != 0)
    return fail(ErrorCode::kNotFound, "token file '{}' does not exist", path);
  if ((st.st_mode & 0077) != 0) {
    return fail(ErrorCode::kInvalidArgument,
                "token file '{}' is readable or writable by others (mode {:o}); chmod 600 it", path,
                st.st_mode & 0777);
  }
  auto text = read_file(path);
  if (!text) return tl::unexpected(text.error());
  std::string token = text->substr(0, text->find('\n'));
  while (!token.empty() && (token.back() == '\r' || token.back() == ' ')) token.pop_back();
  if (token.size() < 16)
    return fail(ErrorCode::kInvalidArgument, "token in '{}' is shorter than 16 characters", path);
  return token;
}

}  // namespace vn::app
