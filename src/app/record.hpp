#pragma once
// `vision-nav record DIR` (issue 6 item 3): the live camera, IMU, rangefinder and the flight
// controller's telemetry into an EuRoC/ASL folder (capture/dataset.hpp, docs/datasets.md)
// through capture::DatasetRecorder. Capture never waits for the disk: the recorder's queues are
// bounded and refuse (and count) what does not fit. Telemetry is stamped with the FC's own
// measurement time mapped through TIMESYNC, held back briefly so it is written in time order.

#include <cstdint>
#include <functional>
#include <optional>
#include <string>
#include <vector>

#include "app/service.hpp"
#include "capture/base.hpp"
#include "capture/dataset.hpp"
#include "capture/dataset_recorder.hpp"
#include "core/camera.hpp"
#include "core/result.hpp"
#include "core/time.hpp"
#include "mavlink/generated/messages.hpp"
#include "mavlink/router.hpp"

namespace vn::app {

// ---- telemetry (pure) ----------------------------------------------------------------------

/// One FC telemetry value before it is placed on the local clock.
struct TelemetryRow {
  std::optional<int64_t> t_fc_ns;  ///< FC boot time of the measurement [ns], if the message has one
  int64_t t_rx_ns{0};              ///< local arrival time [ns]
  std::string field;               ///< "<message>.<field>_<unit>", e.g. "attitude.roll_rad"
  double value{0.0};               ///< in the unit the field name says
};

/// The rows a recorded FC message gives (ATTITUDE, GLOBAL_POSITION_INT, LOCAL_POSITION_NED,
/// VFR_HUD, DISTANCE_SENSOR, GPS_RAW_INT, EKF_STATUS_REPORT, HEARTBEAT); empty for any other
/// message. Unknown-value sentinels (e.g. hdg 65535) give no row.
std::vector<TelemetryRow> telemetry_rows(const mavlink::Message& msg, int64_t t_rx_ns);

/// Options of the TelemetryStamper.
struct TelemetryStamperOptions {
  int64_t reorder_ns{300 * kNsPerMs};  ///< rows are held this long so late arrivals sort in
  size_t max_held{100'000};  ///< held rows before giving up on TIMESYNC (then arrival stamps)
};

/// Counters of a TelemetryStamper.
struct TelemetryStamperStats {
  uint64_t released{0};      ///< rows handed out
  uint64_t rx_stamped{0};    ///< rows with an FC time that had to be stamped on arrival (no sync)
  uint64_t out_of_order{0};  ///< rows older than one already handed out (dropped)
};

/// Holds telemetry rows until the FC clock offset is known, maps FC times to local time and
/// hands rows out in non-decreasing time order. Pure (time is passed in), not thread-safe.
class TelemetryStamper {
 public:
  explicit TelemetryStamper(TelemetryStamperOptions options = {}) : options_(options) {}
  /// Holds one row.
  void add(TelemetryRow row) { held_.push_back(std::move(row)); }
  /// Rows older than now − reorder_ns (all of them when `final`), in time order.
  /// `fc_minus_local_ns` is the TIMESYNC offset once converged. Without it rows are kept, unless
  /// `final` or more than max_held are waiting: then FC times are given up (arrival stamps).
  std::vector<capture::TelemetrySample> release(int64_t now_ns,
                                                std::optional<int64_t> fc_minus_local_ns,
                                                bool final);
  /// Rows waiting.
  [[nodiscard]] size_t held() const { return held_.size(); }
  /// Counters so far.
  [[nodiscard]] const TelemetryStamperStats& stats() const { return stats_; }

 private:
  TelemetryStamperOptions options_;
  std::vector<TelemetryRow> held_;
  std::optional<int64_t> last_t_ns_;
  TelemetryStamperStats stats_;
};

// ---- recording ------------------------------------------------------------------------------

/// Options of a recording.
struct RecordOptions {
  capture::RecorderOptions recorder;  ///< folder, PNG or raw PGM, queue bounds, writer hook (tests)
  double duration_s{0.0};             ///< stop after this long [s]; 0 = until asked or exhausted
  double progress_interval_s{1.0};    ///< how often on_progress runs [s]
  int camera_timeout_ms{50};          ///< one next() wait: bounds how fast a stop is noticed
  int64_t poll_period_ns{2 * kNsPerMs};          ///< rangefinder poll and router tick period
  TelemetryStamperOptions telemetry;             ///< reorder window
  int64_t timesync_interval_ns{200 * kNsPerMs};  ///< TIMESYNC rate: converged within ~1 s
  /// Leave out anything stamped before the recording started (live sources on the local clock;
  /// off for sources with another time base, e.g. a dataset being re-recorded).
  bool skip_before_start{false};
};

/// What runs into the recorder.
struct RecordInputs {
  ServiceSources sources;  ///< camera (required), IMU pull (simulator) or none, rangefinder
  std::optional<CameraCalibration> calibration;  ///< written as cam0/sensor.yaml when given
  std::string mavlink_url;                       ///< FC link ("" = none: no FC IMU, no telemetry)
  mavlink::RouterOptions router;  ///< system/component ids; components are forced to STANDBY
  /// Simulator truth at an IMU stamp (state_groundtruth_estimate0); empty = none.
  std::function<std::optional<capture::GroundTruthSample>(int64_t t_ns)> truth;
};

/// Counters of a recording; also the progress report.
struct RecordStats {
  double t_s{0.0};                   ///< recording time so far [s]
  uint64_t frames_captured{0};       ///< frames the camera delivered to us
  uint64_t camera_dropped{0};        ///< frames the camera missed (driver sequence gaps)
  uint64_t imu_samples{0};           ///< IMU samples handed to the recorder
  uint64_t range_readings{0};        ///< rangefinder readings handed to the recorder
  uint64_t range_missed{0};          ///< readings the sensor made that the poll never saw
  uint64_t telemetry_rows{0};        ///< telemetry rows handed to the recorder
  uint64_t telemetry_held{0};        ///< rows waiting for TIMESYNC or the reorder window
  uint64_t truth_samples{0};         ///< ground-truth states handed to the recorder
  uint64_t skipped_before_start{0};  ///< items stamped before the start (skip_before_start)
  uint64_t fc_messages{0};           ///< messages from the FC's system
  bool fc_time_synced{false};        ///< TIMESYNC converged
  TelemetryStamperStats telemetry;   ///< stamping counters
  capture::RecorderStats recorder;   ///< written / dropped (queue full) / queued / write errors
};

/// The outcome of a recording.
struct RecordSummary {
  std::string dir;                    ///< where it was written
  std::string camera;                 ///< camera source name
  capture::NegotiatedFormat format;   ///< what the camera delivered
  std::string stop_reason;            ///< "duration", "signal", "camera exhausted"
  RecordStats stats;                  ///< final counters
  std::vector<std::string> warnings;  ///< things the user must know
};

/// Records until `duration_s`, until `stop_requested` returns true (polled every
/// poll_period_ns; e.g. a signal), or until a finite camera is exhausted. Writes
/// DIR/record.json (the summary) at the end. A camera error ends the recording with that error
/// after the data so far is flushed.
Result<RecordSummary> run_record(RecordOptions options, RecordInputs inputs,
                                 const std::function<bool()>& stop_requested,
                                 const std::function<void(const RecordStats&)>& on_progress,
                                 const Clock& clock = MonotonicClock::instance());

/// One-line progress ("record 3.0 s  frames 45 (0 dropped)  imu 600  ...").
std::string format_record_progress(const RecordStats& stats);
/// Multi-line human summary.
std::string format_record_summary(const RecordSummary& summary);
/// The summary as JSON (camelCase), as written to DIR/record.json.
std::string record_json(const RecordSummary& summary);

}  // namespace vn::app
