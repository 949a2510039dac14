#pragma once
// The operator HTTP API (DESIGN §11) on cpp-httplib: health, event stream (SSE), mode switch,
// calibration upload and start, config, and the dashboard's static files.

#include <atomic>
#include <condition_variable>
#include <cstddef>
#include <deque>
#include <memory>
#include <mutex>
#include <nlohmann/json.hpp>
#include <string>
#include <thread>

#include "app/event_bus.hpp"
#include "core/result.hpp"

namespace httplib {
class Server;
}

namespace vn::app {

/// What the API asks of the service. Implementations must not block for long (the calibration
/// start returns once the job is queued; progress flows on the event bus).
class ApiBackend {
 public:
  virtual ~ApiBackend() = default;
  /// The latest health snapshot (DESIGN §4 JSON).
  virtual nlohmann::json health() = 0;
  /// The effective config as YAML.
  virtual std::string config_yaml() = 0;
  /// Switches mode live; an invalid or impossible mode is refused with the reason.
  virtual Status set_mode(const std::string& mode) = 0;
  /// Validates, persists (atomically) and applies a Kalibr camchain.
  virtual Status upload_camchain(const std::string& yaml) = 0;
  /// Queues a calibration run on a bundle (JSON text); returns a job description.
  virtual Result<nlohmann::json> start_calibration(const std::string& bundle_json) = 0;
};

/// Options of the HTTP API.
struct HttpApiOptions {
  std::string bind{"127.0.0.1"};     ///< listen address; loopback unless the operator opts in
  int port{8080};                    ///< TCP port; 0 picks a free one (tests)
  std::string token;                 ///< bearer token for mutating calls; empty = mutations refused
  std::string web_root;              ///< dashboard files served at /; empty = none
  std::size_t max_small_body{16 * 1024};          ///< cap for /mode [bytes]
  std::size_t max_camchain_body{256 * 1024};      ///< cap for the camchain upload [bytes]
  std::size_t max_bundle_body{64 * 1024 * 1024};  ///< cap for a calibration bundle [bytes]
  std::size_t sse_queue_max{256};    ///< per-client event queue; oldest dropped when full
  int sse_keepalive_ms{1000};        ///< comment line interval on an idle stream
};

/// The server; start() binds and serves on its own threads, stop() joins them.
class HttpApi {
 public:
  HttpApi(HttpApiOptions options, ApiBackend& backend, EventBus& bus);
  ~HttpApi();
  HttpApi(const HttpApi&) = delete;
  HttpApi& operator=(const HttpApi&) = delete;

  /// Binds and starts serving; an address in use or a bad bind address is an error.
  Status start();
  /// Stops serving and closes every event stream.
  void stop();
  /// The bound port (after start()).
  [[nodiscard]] int port() const { return port_; }
  /// Event-stream events dropped because a client was too slow.
  [[nodiscard]] int64_t sse_dropped() const { return sse_dropped_.load(); }

 private:
  struct SseClient {
    std::mutex mutex;
    std::condition_variable cv;
    std::deque<std::string> queue;
    bool closed{false};
  };
  void install_routes();

  HttpApiOptions options_;
  ApiBackend& backend_;
  EventBus& bus_;
  std::unique_ptr<httplib::Server> server_;
  std::thread thread_;
  int port_{0};
  std::atomic<int64_t> sse_dropped_{0};
  std::mutex clients_mutex_;
  std::vector<std::shared_ptr<SseClient>> clients_;
  int bus_subscription_{0};
};

/// Reads a bearer token file (first line, trimmed). Refuses files others can read or write.
Result<std::string> load_token_file(const std::string& path);

}  // namespace vn::app
