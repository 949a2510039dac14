#pragma once
// Byte transports to the flight controller (serial through hal::TermiosSerialPort). Each link owns
// an I/O thread: send() only queues (the estimator thread never blocks), the thread writes, reads,
// and reopens a dropped link with backoff.

#include <atomic>
#include <condition_variable>
#include <cstdint>
#include <deque>
#include <functional>
#include <memory>
#include <mutex>
#include <span>
#include <string>
#include <thread>
#include <vector>

#include "core/result.hpp"
#include "core/time.hpp"
#include "mavlink/link_url.hpp"

namespace vn::mavlink {

/// Options shared by every link.
struct LinkOptions {
  size_t send_queue_frames{256};  ///< bounded queue; the oldest frame is dropped when full
  int64_t max_queue_age_ns{
      200 * kNsPerMs};  ///< frames waiting longer are stale and dropped, never sent late
  int64_t reconnect_min_ns{100 * kNsPerMs};  ///< first reopen delay after a failure
  int64_t reconnect_max_ns{5 * kNsPerSec};   ///< backoff cap
  int64_t write_stall_ns{200 * kNsPerMs};    ///< a write blocked this long counts as a dropped link
  int poll_interval_ms{20};                  ///< I/O thread wakes at least this often
  size_t unix_max_frame_bytes{4096};         ///< unix: a larger length prefix is a protocol error
};

/// Counters of one link (a snapshot).
struct LinkStats {
  uint64_t frames_sent{0};      ///< frames written to the OS
  uint64_t bytes_sent{0};       ///< bytes written
  uint64_t bytes_received{0};   ///< bytes read
  uint64_t queue_dropped{0};    ///< frames dropped because the queue was full
  uint64_t stale_dropped{0};    ///< frames dropped because they waited longer than max_queue_age_ns
  uint64_t no_peer_dropped{0};  ///< udpin: frames dropped before any peer was heard
  uint64_t opens{0};            ///< successful opens (1 + reconnects)
  uint64_t open_failures{0};    ///< failed open attempts
  uint64_t link_drops{0};       ///< read/write errors or EOF that closed the link
  bool connected{false};        ///< open right now
  std::string last_error;       ///< most recent error message, empty if none
};

/// A transport carrying MAVLink (or MSP) bytes.
class Link {
 public:
  /// Receives bytes (unix links: one frame per call); runs on the link's I/O thread.
  using ReceiveHandler = std::function<void(std::span<const uint8_t>)>;

  Link(std::string name, const LinkOptions& options, const Clock& clock);
  virtual ~Link();
  Link(const Link&) = delete;
  Link& operator=(const Link&) = delete;

  /// Sets the receive handler; call before start().
  void set_receive_handler(ReceiveHandler handler) { on_receive_ = std::move(handler); }
  /// Starts the I/O thread (which opens the transport and keeps it open).
  void start();
  /// Stops and joins the I/O thread and closes the transport; idempotent.
  void stop();
  /// Queues one frame for sending; never blocks. False if it displaced an older frame.
  bool send(std::span<const uint8_t> frame);
  /// Counter snapshot.
  [[nodiscard]] LinkStats stats() const;
  /// Human name (the URL).
  [[nodiscard]] const std::string& name() const { return name_; }

 protected:
  // Transport hooks, called only on the I/O thread.
  /// Opens the transport; returns the fd to poll for input.
  virtual Result<int> open_transport() = 0;
  /// Closes the transport (fd no longer valid).
  virtual void close_transport() = 0;
  /// Reads what is available into buf; 0 bytes means nothing now. An error drops the link.
  virtual Result<size_t> read_some(std::span<uint8_t> buf) = 0;
  /// Writes one whole frame. An error drops the link.
  virtual Status write_frame(std::span<const uint8_t> frame) = 0;
  /// Delivers received bytes (transports that re-frame, e.g. unix, override); an error drops the
  /// link.
  virtual Status deliver(std::span<const uint8_t> bytes);
  /// Writes all bytes to a non-blocking fd, waiting for POLLOUT up to write_stall_ns.
  Status write_all(int fd, std::span<const uint8_t> bytes);
  /// Counts a frame dropped for want of a peer (udpin).
  void count_no_peer_drop();
  /// Called by deliver() implementations.
  void emit(std::span<const uint8_t> bytes);

  const LinkOptions options_;

 private:
  struct Queued {
    std::vector<uint8_t> bytes;
    int64_t t_queued_ns{0};
  };
  void run();
  void note_error(const std::string& message);
  bool wait_or_stop(int64_t duration_ns);

  std::string name_;
  const Clock& clock_;
  ReceiveHandler on_receive_;
  std::thread thread_;
  std::atomic<bool> stop_{false};
  int wake_fd_{-1};  // eventfd: send() and stop() wake the I/O thread
  mutable std::mutex mutex_;
  std::condition_variable stop_cv_;
  std::deque<Queued> queue_;
  LinkStats stats_;
};

/// Creates the link a URL names (not started).
Result<std::unique_ptr<Link>> make_link(const LinkUrl& url, const LinkOptions& options = {},
                                        const Clock& clock = MonotonicClock::instance());

}  // namespace vn::mavlink
