#pragma once
// The operator HTTP API (DESIGN §11) on cpp-httplib: health, event stream (SSE), mode switch,
// calibration upload and start, config, and the dashboard's static files.

#include <array>
#include <atomic>
#include <condition_variable>
#include <cstddef>
#include <deque>
#include <memory>
#include <mutex>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <thread>
#include <vector>

#include "app/event_bus.hpp"
#include "core/result.hpp"

namespace httplib {
class Server;
}

namespace vn::app {

/// The newest downscaled camera frame and the features the estimator tracked in it.
struct LiveFrame {
  int64_t t_ns{0};                            ///< exposure stamp of the frame (monotonic)
  int width{0};                               ///< JPEG width [px]
  int height{0};                              ///< JPEG height [px]
  int source_width{0};                        ///< the camera frame's width [px]
  int source_height{0};                       ///< the camera frame's height [px]
  std::string jpeg;                           ///< encoded image
  std::vector<std::array<double, 2>> points;  ///< tracked features in JPEG pixels (u, v)
  bool features_available{false};             ///< false: the estimator tracks no points
};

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
  /// The newest live frame (t_ns: that one, if still kept); asking keeps the encoder running
  /// for a while, so nobody watching costs the pipeline nothing. kNotFound before a frame.
  virtual Result<LiveFrame> live_frame(std::optional<int64_t> t_ns);

  // The calibration wizard (CalibrationSession): each returns the session state JSON.
  /// Opens a session; body {} or {"target": {tagCols, tagRows, tagSize, tagSpacing}}.
  virtual Result<nlohmann::json> calibration_session_start(const std::string& body);
  /// Grabs the camera's current frame into the session; its detections and the coverage.
  virtual Result<nlohmann::json> calibration_session_capture();
  /// The session's frames, coverage, guidance, progress and result.
  virtual Result<nlohmann::json> calibration_session_state();
  /// Starts the solve in the background (progress on the event stream and in the state).
  virtual Result<nlohmann::json> calibration_session_solve();
  /// Persists and applies the solved calibration (as a camchain upload would).
  virtual Result<nlohmann::json> calibration_session_apply();
  /// Cancels the session.
  virtual Status calibration_session_cancel();
};

/// Options of the HTTP API.
struct HttpApiOptions {
  std::string bind{"127.0.0.1"};  ///< listen address; loopback unless the operator opts in
  int port{8080};                 ///< TCP port; 0 picks a free one (tests)
  std::string token;              ///< bearer token for mutating calls; empty = mutations refused
  std::string web_root;           ///< dashboard files served at /; empty = none
  std::size_t max_small_body{16UL * 1024};  ///< cap for /mode and the calibration session [bytes]
  std::size_t max_camchain_body{256UL * 1024};      ///< cap for the camchain upload [bytes]
  std::size_t max_bundle_body{64UL * 1024 * 1024};  ///< cap for a calibration bundle [bytes]
  std::size_t sse_queue_max{256};  ///< per-client event queue; oldest dropped when full
  int sse_keepalive_ms{1000};      ///< comment line interval on an idle stream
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
