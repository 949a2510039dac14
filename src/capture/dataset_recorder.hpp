#pragma once
// Records live frames, IMU, rangefinder, FC telemetry (and simulator ground truth) into an
// EuRoC/ASL folder (capture/dataset.hpp) on a writer thread. The add_* calls never block on I/O:
// they push into bounded queues and return false (counting a drop) when a queue is full.

#include <atomic>
#include <condition_variable>
#include <cstdint>
#include <deque>
#include <filesystem>
#include <functional>
#include <memory>
#include <mutex>
#include <optional>
#include <thread>
#include <variant>

#include "capture/dataset.hpp"

namespace vn::capture {

/// How frames are stored.
enum class RecordImageFormat {
  kPng,  ///< lossless, compressed (EuRoC's choice; costs CPU on the writer thread)
  kPgm,  ///< raw binary PGM: no compression, lowest CPU, ~w·h bytes per frame
};

/// Options of a recorder.
struct RecorderOptions {
  std::filesystem::path dir;  ///< output folder (mav0/ is created inside)
  RecordImageFormat image_format{RecordImageFormat::kPng};  ///< PNG or raw PGM
  int png_compression{1};                   ///< zlib level 0–9: 1 keeps up at 30 Hz VGA
  size_t frame_queue{32};                   ///< frames waiting for the disk before drops
  size_t sample_queue{8192};                ///< IMU/range/telemetry items waiting before drops
  std::optional<CameraCalibration> camera;  ///< written as cam0/sensor.yaml when known
  double camera_rate_hz{30.0};              ///< rate_hz in cam0/sensor.yaml
  /// Called on the writer thread before each frame is written; instrumentation hook (tests use
  /// it to hold the writer and fill the queue deterministically). Empty = none.
  std::function<void()> before_frame_write;
};

/// Counters of a recording.
struct RecorderStats {
  uint64_t frames_written{0};   ///< images on disk and listed in cam0/data.csv
  uint64_t frames_dropped{0};   ///< frames refused because the queue was full
  uint64_t samples_written{0};  ///< IMU + range + telemetry rows written
  uint64_t samples_dropped{0};  ///< rows refused because the queue was full
  uint64_t write_errors{0};     ///< images or rows the disk refused
  size_t frames_queued{0};      ///< frames waiting for the writer right now
  size_t samples_queued{0};     ///< rows waiting for the writer right now
};

/// One recording session; stop() (or the destructor) drains the queues and closes the files.
class DatasetRecorder {
 public:
  /// Creates the folder layout, writes the CSV headers and starts the writer thread.
  static Result<std::unique_ptr<DatasetRecorder>> start(RecorderOptions options);
  ~DatasetRecorder();
  DatasetRecorder(const DatasetRecorder&) = delete;
  DatasetRecorder& operator=(const DatasetRecorder&) = delete;

  /// Queues a frame. Keeps a reference to frame.gray (no copy): the producer must not write
  /// into that image afterwards (every source here hands out a fresh image per frame).
  bool add_frame(const Frame& frame);
  /// Queues an IMU sample.
  bool add_imu(const ImuSample& sample);
  /// Queues a rangefinder reading.
  bool add_range(const RangeReading& reading);
  /// Queues a telemetry value.
  bool add_telemetry(const TelemetrySample& sample);
  /// Queues a ground-truth state (simulator recordings: state_groundtruth_estimate0).
  bool add_groundtruth(const GroundTruthSample& sample);
  /// Writes everything still queued, stops the thread, closes the files. The error, if any,
  /// names the first write that failed. Idempotent.
  Status stop();
  /// Counters so far (thread-safe).
  [[nodiscard]] RecorderStats stats() const;

 private:
  using Sample = std::variant<ImuSample, RangeReading, TelemetrySample, GroundTruthSample>;
  explicit DatasetRecorder(RecorderOptions options);
  bool add_sample(Sample s);
  void run();
  void write_frame(const Frame& f);
  void write_sample(const Sample& s);
  void note_error(std::string message);

  RecorderOptions options_;
  DatasetLayout layout_;
  struct Files;
  std::unique_ptr<Files> files_;  // touched only by the writer thread after start
  mutable std::mutex mutex_;
  std::condition_variable wake_;
  std::deque<Frame> frames_;
  std::deque<Sample> samples_;
  bool stopping_{false};
  bool stopped_{false};
  RecorderStats stats_;
  std::optional<Error> first_error_;
  std::thread thread_;
};

}  // namespace vn::capture
