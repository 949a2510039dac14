#pragma once
// The deterministic simulator (sim/simulator.hpp) behind the CameraSource interface, with its
// IMU, rangefinder and ground truth reachable for pipelines that need them.

#include <optional>
#include <vector>

#include "capture/base.hpp"
#include "core/camera.hpp"
#include "sim/simulator.hpp"

namespace vn::capture {

/// Options of a simulator source.
struct SimSourceOptions {
  sim::SimOptions sim;  ///< world, trajectory, sensors, seed
  int camera_id{0};     ///< copied into every Frame
};

/// Simulated camera: frames in stamp order until the run ends (then exhausted()).
class SimSource final : public CameraSource {
 public:
  explicit SimSource(SimSourceOptions options);
  ~SimSource() override;

  [[nodiscard]] std::string name() const override;
  /// Validates the options and builds the simulator (errors name the bad field).
  Status open() override;
  /// Renders the next frame (never waits; timeout ignored).
  Result<std::optional<Frame>> next(int timeout_ms) override;
  void close() override;
  [[nodiscard]] bool exhausted() const override { return exhausted_; }
  [[nodiscard]] NegotiatedFormat format() const override { return format_; }
  [[nodiscard]] CaptureStats stats() const override { return stats_; }

  /// IMU samples with t <= t_ns not yet returned (empty before open()).
  std::vector<ImuSample> imu_until(int64_t t_ns);
  /// Rangefinder readings with t <= t_ns not yet returned.
  std::vector<RangeReading> range_until(int64_t t_ns);
  /// Truth at the instant the last returned frame shows.
  [[nodiscard]] const std::optional<sim::GroundTruth>& last_truth() const { return last_truth_; }
  /// The simulated camera as a calibration record (exact intrinsics, mount and time shift).
  [[nodiscard]] CameraCalibration calibration() const;

 private:
  SimSourceOptions options_;
  std::optional<sim::Simulator> sim_;
  std::optional<sim::GroundTruth> last_truth_;
  bool exhausted_{false};
  NegotiatedFormat format_;
  CaptureStats stats_;
};

}  // namespace vn::capture
