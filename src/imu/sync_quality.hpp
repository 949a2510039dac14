#pragma once
// The real camera-IMU sync quality (DESIGN §4 sync_offset_ms, §11 bands): compares the rotation
// the estimator saw in the images with the gyro's rotation over the same frame intervals and
// finds the extra time shift that best aligns them. With a good calibration that shift is ~0;
// its magnitude is cameraImuSyncOffsetMs (≤10 green, ≤30 yellow, >30 red).

#include <cstddef>
#include <cstdint>
#include <deque>
#include <mutex>
#include <optional>
#include <string_view>

#include "core/geometry.hpp"
#include "imu/time_aligner.hpp"

namespace vn::imu {

/// The dashboard's sync band.
enum class SyncBand { kGreen, kYellow, kRed };
/// "green" | "yellow" | "red".
std::string_view to_string(SyncBand band);
/// Band of an offset magnitude [ms]: ≤10 green, ≤30 yellow, else red.
SyncBand sync_band(double offset_ms);

/// Tuning of the sync-quality measurement.
struct SyncQualityOptions {
  size_t window{120};           ///< image-rotation observations kept (≈4 s at 30 fps)
  size_t min_observations{30};  ///< fewer than this → no estimate
  double search_ms{80.0};       ///< residual shifts searched, ± around the calibrated shift [ms]
  double coarse_step_ms{4.0};   ///< first pass over the whole search range [ms]
  double step_ms{1.0};          ///< second pass around the coarse best, then a parabola [ms]
  double min_rate_std_rad_s{0.05};  ///< rotation-rate variation needed to see timing at all
  /// Least-squares standard deviation of the offset above this → no estimate: the rate varies,
  /// but too slowly against the image noise for the timing to show (a flat cost curve).
  double max_std_ms{3.0};
  /// A best shift on the edge of the search counts only if its residual is below this fraction
  /// of the residual at the calibrated shift (else the curve is just flat).
  double edge_min_improvement{0.5};
};

/// One measurement.
struct SyncQuality {
  double offset_ms{0.0};  ///< extra shift t_imu − t_cam beyond the calibrated one [ms], signed
  double abs_offset_ms{0.0};            ///< |offset_ms|: the cameraImuSyncOffsetMs value
  SyncBand band{SyncBand::kGreen};      ///< band of abs_offset_ms
  double residual_rms_rad_s{0.0};       ///< image vs gyro rate residual at the calibrated shift
  double best_residual_rms_rad_s{0.0};  ///< residual at the best shift
  size_t observations{0};               ///< image intervals used
  double std_ms{0.0};  ///< least-squares standard deviation of offset_ms (0 at the search edge)
  bool at_search_limit{false};  ///< best shift on the edge of the search: true offset may be larger
};

/// Collects image rotations and measures the sync against a TimeAligner's gyro. Thread-safe.
class SyncQualityMeter {
 public:
  explicit SyncQualityMeter(SyncQualityOptions options = {}) : options_(options) {}

  /// The rotation the estimator measured between two frames, in the body frame [rad] (already
  /// rotated from camera to body by the extrinsics), for the interval [t0_cam, t1_cam].
  void add_image_rotation(int64_t t0_cam_ns, int64_t t1_cam_ns, const Vec3& delta_angle_body_rad);
  /// The rotation measured about one body axis only (unit `axis_body`, e.g. a flow camera's
  /// optical axis: its x/y image motion mixes rotation with translation): the gyro is compared
  /// along that axis alone. Do not mix with add_image_rotation in one meter.
  void add_axis_rotation(int64_t t0_cam_ns, int64_t t1_cam_ns, const Vec3& axis_body,
                         double angle_rad);
  /// Measures against `aligner` with the calibrated `timeshift_cam_imu_s`. nullopt when there
  /// are too few observations, the gyro does not cover them, or the motion is too smooth for
  /// timing to be observable (constant rate). Costs ~60 gyro integrations per observation:
  /// call it about once a second off the frame thread, not per frame.
  [[nodiscard]] std::optional<SyncQuality> measure(const TimeAligner& aligner,
                                                   double timeshift_cam_imu_s) const;
  /// Observations held.
  [[nodiscard]] size_t size() const;
  /// Forgets all observations (after a recalibration).
  void clear();

 private:
  struct Obs {
    int64_t t0_ns;
    int64_t t1_ns;
    Vec3 delta_rad;
    Vec3 axis;  // zero: full 3-D comparison; else compare the gyro along this unit axis
  };
  SyncQualityOptions options_;
  mutable std::mutex mutex_;
  std::deque<Obs> obs_;
};

}  // namespace vn::imu
