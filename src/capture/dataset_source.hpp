#pragma once
// Plays an EuRoC/ASL folder (capture/dataset.hpp) back: frames, IMU, range and telemetry merged
// in time order, as fast as possible or at recorded speed. Images load lazily, one per frame.

#include <functional>
#include <optional>
#include <vector>

#include "capture/base.hpp"
#include "capture/dataset.hpp"
#include "core/time.hpp"

namespace vn::capture {

/// Options of a dataset source.
struct DatasetSourceOptions {
  std::filesystem::path dir;  ///< folder holding mav0/
  int camera{0};              ///< which mav0/camN to play
  int camera_id{0};           ///< copied into every Frame
  bool realtime{false};       ///< pace events at their recorded spacing (false = flat out)
  double speed{1.0};          ///< realtime speed multiplier (2 = twice as fast), > 0
  bool with_imu{true};        ///< play imu0 when present
  bool with_range{true};      ///< play range0 when present
  bool with_telemetry{true};  ///< play telemetry0 when present
};

/// What open() found in the folder.
struct DatasetInfo {
  size_t frames{0};             ///< rows in camN/data.csv that were kept
  size_t imu_samples{0};        ///< rows in imu0/data.csv kept
  size_t range_readings{0};     ///< rows in range0/data.csv kept
  size_t telemetry_samples{0};  ///< rows in telemetry0/data.csv kept
  size_t rows_rejected{0};      ///< rows skipped because their stamp did not increase
  int64_t t_first_ns{0};        ///< earliest event
  int64_t t_last_ns{0};         ///< latest event
  int64_t frame_period_ns{0};   ///< median frame spacing [ns]
  bool has_groundtruth{false};  ///< state_groundtruth_estimate0 present and parsed
};

/// A recorded EuRoC/ASL dataset behind the CameraSource interface, plus its other streams.
class DatasetSource final : public CameraSource {
 public:
  /// Sleeps for the given ns (realtime pacing); injected so tests do not wait.
  using Sleeper = std::function<void(int64_t)>;

  explicit DatasetSource(DatasetSourceOptions options, const Clock* clock = nullptr,
                         Sleeper sleeper = {});

  [[nodiscard]] std::string name() const override;
  /// Reads every CSV (and sensor.yaml / ground truth when present); images are not read yet.
  Status open() override;
  /// The next frame; other streams' events in between are discarded (use next_event for them).
  Result<std::optional<Frame>> next(int timeout_ms) override;
  void close() override;
  [[nodiscard]] bool exhausted() const override;
  [[nodiscard]] NegotiatedFormat format() const override { return format_; }
  [[nodiscard]] CaptureStats stats() const override { return stats_; }

  /// The next event of any stream in time order (ties: IMU, range, telemetry, then the frame,
  /// so the IMU up to a frame's stamp is delivered before it); nullopt at the end. A frame
  /// whose image is missing or unreadable is skipped and counted in stats().decode_errors.
  Result<std::optional<DatasetEvent>> next_event();
  /// Folder summary; valid after open().
  [[nodiscard]] const DatasetInfo& info() const { return info_; }
  /// camN/sensor.yaml when present.
  [[nodiscard]] const std::optional<CameraCalibration>& camera_calibration() const {
    return calibration_;
  }
  /// Ground truth when present (empty otherwise).
  [[nodiscard]] const std::vector<GroundTruthSample>& ground_truth() const { return truth_; }

 private:
  struct CamRow {
    int64_t t_ns;
    std::string file;
    uint64_t seq;
  };
  int64_t peek_time() const;
  void pace(int64_t t_ns);

  DatasetSourceOptions options_;
  const Clock* clock_;
  Sleeper sleeper_;
  bool open_{false};
  std::vector<CamRow> cam_;
  std::vector<ImuSample> imu_;
  std::vector<RangeReading> range_;
  std::vector<TelemetrySample> telemetry_;
  std::vector<GroundTruthSample> truth_;
  std::optional<CameraCalibration> calibration_;
  size_t i_cam_{0}, i_imu_{0}, i_range_{0}, i_tel_{0};
  std::optional<int64_t> pace_origin_data_ns_;
  int64_t pace_origin_clock_ns_{0};
  DatasetInfo info_;
  NegotiatedFormat format_;
  CaptureStats stats_;
};

}  // namespace vn::capture
