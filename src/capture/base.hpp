#pragma once
// Camera source interface (DESIGN §2, §3): every camera (V4L2, dataset, video file, simulator)
// produces Frame records with honest monotonic timestamps behind this one interface.

#include <cstdint>
#include <optional>
#include <string>
#include <string_view>

#include "core/records.hpp"
#include "core/result.hpp"

namespace vn::capture {

/// Pixel layout a camera delivers (before our gray conversion).
enum class PixelFormat { kGrey, kYuyv, kMjpeg, kUnknown };

/// Lower-case name ("grey", "yuyv", "mjpeg", "unknown").
std::string_view to_string(PixelFormat format);

/// Where frame timestamps come from, so consumers know how far to trust them.
enum class TimestampSource {
  kStartOfExposure,      ///< driver stamp taken at start of exposure (V4L2 SOE, sensor metadata)
  kEndOfFrameCorrected,  ///< driver end-of-frame stamp minus the known exposure/readout time
  kEndOfFrame,           ///< driver end-of-frame stamp, no exposure correction known
  kDequeueTime,          ///< driver gave no monotonic stamp: our clock at dequeue (late by latency)
  kRecorded,             ///< copied from a recorded dataset
  kSynthetic,            ///< made up from a frame rate (video files): do not fuse with an IMU
  kSimulated,            ///< the simulator's exact stamps (truth by construction)
};

/// Lower-case name ("start_of_exposure", "end_of_frame", "synthetic", ...).
std::string_view to_string(TimestampSource source);

/// What the source actually delivers after negotiation (may differ from what was asked).
struct NegotiatedFormat {
  int width{0};     ///< image width [px]
  int height{0};    ///< image height [px]
  double fps{0.0};  ///< frame rate the device reports [Hz] (0 = unknown)
  PixelFormat pixel_format{PixelFormat::kUnknown};  ///< wire format before gray conversion
  std::string fourcc;  ///< the device's four-character code ("GREY", "YUYV", "MJPG")
  TimestampSource timestamp_source{TimestampSource::kDequeueTime};  ///< stamp provenance
  std::string description;  ///< human text: device, driver, any downgrade from the request
  std::string warning;      ///< non-empty when something the user must know is off
};

/// Counters a source keeps; all monotonic over the source's life.
struct CaptureStats {
  uint64_t frames{0};             ///< frames delivered to the caller
  uint64_t dropped{0};            ///< frames missed, from sequence-number gaps (incl. reopen gaps)
  uint64_t reopen_count{0};       ///< successful reopens after the device was lost
  uint64_t timestamp_rejects{0};  ///< frames discarded because their stamp did not advance
  uint64_t decode_errors{0};      ///< frames discarded because they did not decode
};

/// Base of every camera source. Not thread-safe: one consumer thread calls next().
class CameraSource {
 public:
  virtual ~CameraSource() = default;
  CameraSource() = default;
  CameraSource(const CameraSource&) = delete;
  CameraSource& operator=(const CameraSource&) = delete;

  /// Short name for logs ("v4l2:/dev/video0", "dataset:/data/run1", ...).
  [[nodiscard]] virtual std::string name() const = 0;
  /// Opens the device/file and negotiates the format; safe to call again after close().
  virtual Status open() = 0;
  /// Waits up to timeout_ms for the next frame; nullopt when none arrived in time (or while a
  /// lost device is being reopened). Errors are fatal for this source (bad config, bad file).
  virtual Result<std::optional<Frame>> next(int timeout_ms) = 0;
  /// Releases the device; idempotent.
  virtual void close() = 0;
  /// True when a finite source (file, dataset, simulator) has no more frames.
  [[nodiscard]] virtual bool exhausted() const { return false; }
  /// What the source delivers; valid after open().
  [[nodiscard]] virtual NegotiatedFormat format() const = 0;
  /// Counters so far.
  [[nodiscard]] virtual CaptureStats stats() const = 0;
};

/// Options of the FrameSequencer.
struct FrameSequencerOptions {
  double nominal_fps{0.0};  ///< expected rate [Hz], used to size gaps across reopens (0 = unknown)
};

/// Turns a driver's (sequence, timestamp) pairs into the source's continuous frame counter:
/// counts drops from sequence gaps, carries the counter across device reopens (where the driver
/// counter restarts) and rejects stamps that do not strictly increase. Pure, no I/O.
class FrameSequencer {
 public:
  /// Verdict on one driver frame.
  struct Verdict {
    bool accept{false};   ///< false: timestamp did not advance, discard the frame
    uint64_t seq{0};      ///< our counter for this frame (gaps = drops); meaningful if accepted
    uint64_t dropped{0};  ///< frames missed just before this one
  };

  explicit FrameSequencer(FrameSequencerOptions options = {}) : options_(options) {}
  /// Judges a frame with driver sequence `driver_seq` stamped `t_ns`.
  Verdict observe(uint64_t driver_seq, int64_t t_ns);
  /// The driver counter restarts (device reopened); the next frame's gap is sized from time.
  void on_reopen() { reopened_ = true; }
  /// Counters so far (frames accepted, dropped, rejected).
  [[nodiscard]] uint64_t accepted() const { return accepted_; }
  [[nodiscard]] uint64_t dropped() const { return dropped_; }
  [[nodiscard]] uint64_t rejected() const { return rejected_; }

 private:
  FrameSequencerOptions options_;
  bool have_last_{false};
  bool reopened_{false};
  uint64_t last_driver_seq_{0};
  uint64_t last_seq_{0};
  int64_t last_t_ns_{0};
  uint64_t accepted_{0};
  uint64_t dropped_{0};
  uint64_t rejected_{0};
};

}  // namespace vn::capture
