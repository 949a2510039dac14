#include "app/record.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <mutex>
#include <nlohmann/json.hpp>
#include <thread>

#include "core/fs.hpp"
#include "hal/fc_clock.hpp"
#include "imu/mavlink_imu.hpp"
#include "mavlink/link.hpp"
#include "mavlink/link_url.hpp"
#include "rangefinder/base.hpp"

namespace vn::app {
namespace {

constexpr uint8_t kAutopilotComponent = 1;  // MAV_COMP_ID_AUTOPILOT1

std::optional<int64_t> fc_ms(uint32_t ms) {
  if (ms == 0) return std::nullopt;  // "not set": arrival stamp
  return int64_t{ms} * kNsPerMs;
}

// time_usec is FC boot time unless it is UNIX time (GPS_RAW_INT may carry either).
std::optional<int64_t> fc_us(uint64_t us) {
  constexpr uint64_t kUnixThresholdUs = 1'000'000'000'000'000ULL;  // ~31 years of uptime
  if (us == 0 || us >= kUnixThresholdUs) return std::nullopt;
  return static_cast<int64_t>(us) * kNsPerUs;
}

struct RowSink {
  std::vector<TelemetryRow>& rows;
  std::optional<int64_t> t_fc;
  int64_t t_rx;
  void operator()(const char* field, double value) const {
    rows.push_back(TelemetryRow{t_fc, t_rx, field, value});
  }
};

}  // namespace

std::vector<TelemetryRow> telemetry_rows(const mavlink::Message& msg, int64_t t_rx_ns) {
  std::vector<TelemetryRow> rows;
  std::visit(
      [&](const auto& m) {
        using M = std::decay_t<decltype(m)>;
        if constexpr (std::is_same_v<M, mavlink::Attitude>) {
          const RowSink add{rows, fc_ms(m.time_boot_ms), t_rx_ns};
          add("attitude.roll_rad", m.roll_rad);
          add("attitude.pitch_rad", m.pitch_rad);
          add("attitude.yaw_rad", m.yaw_rad);
          add("attitude.rollspeed_rad_s", m.rollspeed_rad_s);
          add("attitude.pitchspeed_rad_s", m.pitchspeed_rad_s);
          add("attitude.yawspeed_rad_s", m.yawspeed_rad_s);
        } else if constexpr (std::is_same_v<M, mavlink::GlobalPositionInt>) {
          const RowSink add{rows, fc_ms(m.time_boot_ms), t_rx_ns};
          add("global_position_int.lat_deg", m.lat_degE7 * 1e-7);
          add("global_position_int.lon_deg", m.lon_degE7 * 1e-7);
          add("global_position_int.alt_msl_m", m.alt_mm / 1000.0);
          add("global_position_int.relative_alt_m", m.relative_alt_mm / 1000.0);
          add("global_position_int.vn_m_s", m.vx_cm_s / 100.0);
          add("global_position_int.ve_m_s", m.vy_cm_s / 100.0);
          add("global_position_int.vd_m_s", m.vz_cm_s / 100.0);
          if (m.hdg_cdeg != UINT16_MAX) add("global_position_int.hdg_deg", m.hdg_cdeg / 100.0);
        } else if constexpr (std::is_same_v<M, mavlink::LocalPositionNed>) {
          const RowSink add{rows, fc_ms(m.time_boot_ms), t_rx_ns};
          add("local_position_ned.x_m", m.x_m);
          add("local_position_ned.y_m", m.y_m);
          add("local_position_ned.z_m", m.z_m);
          add("local_position_ned.vx_m_s", m.vx_m_s);
          add("local_position_ned.vy_m_s", m.vy_m_s);
          add("local_position_ned.vz_m_s", m.vz_m_s);
        } else if constexpr (std::is_same_v<M, mavlink::VfrHud>) {
          const RowSink add{rows, std::nullopt, t_rx_ns};  // VFR_HUD carries no time
          add("vfr_hud.airspeed_m_s", m.airspeed_m_s);
          add("vfr_hud.groundspeed_m_s", m.groundspeed_m_s);
          add("vfr_hud.heading_deg", m.heading_deg);
          add("vfr_hud.throttle_pct", m.throttle_pct);
          add("vfr_hud.alt_msl_m", m.alt_m);
          add("vfr_hud.climb_m_s", m.climb_m_s);
        } else if constexpr (std::is_same_v<M, mavlink::DistanceSensor>) {
          const RowSink add{rows, fc_ms(m.time_boot_ms), t_rx_ns};
          add("distance_sensor.current_distance_m", m.current_distance_cm / 100.0);
          add("distance_sensor.min_distance_m", m.min_distance_cm / 100.0);
          add("distance_sensor.max_distance_m", m.max_distance_cm / 100.0);
          add("distance_sensor.orientation", m.orientation);
          add("distance_sensor.id", m.id);
          if (m.signal_quality_pct != 0) {  // 0 = unknown
            add("distance_sensor.signal_quality_pct", m.signal_quality_pct);
          }
        } else if constexpr (std::is_same_v<M, mavlink::GpsRawInt>) {
          const RowSink add{rows, fc_us(m.time_usec), t_rx_ns};
          add("gps_raw_int.fix_type", m.fix_type);
          add("gps_raw_int.lat_deg", m.lat_degE7 * 1e-7);
          add("gps_raw_int.lon_deg", m.lon_degE7 * 1e-7);
          add("gps_raw_int.alt_msl_m", m.alt_mm / 1000.0);
          if (m.eph != UINT16_MAX) add("gps_raw_int.hdop", m.eph / 100.0);
          if (m.satellites_visible != UINT8_MAX) {
            add("gps_raw_int.satellites_visible", m.satellites_visible);
          }
        } else if constexpr (std::is_same_v<M, mavlink::EkfStatusReport>) {
          const RowSink add{rows, std::nullopt, t_rx_ns};  // no time field
          add("ekf_status_report.flags", m.flags);
          add("ekf_status_report.velocity_variance", m.velocity_variance);
          add("ekf_status_report.pos_horiz_variance", m.pos_horiz_variance);
          add("ekf_status_report.pos_vert_variance", m.pos_vert_variance);
          add("ekf_status_report.compass_variance", m.compass_variance);
          add("ekf_status_report.terrain_alt_variance", m.terrain_alt_variance);
        } else if constexpr (std::is_same_v<M, mavlink::Heartbeat>) {
          const RowSink add{rows, std::nullopt, t_rx_ns};
          add("heartbeat.base_mode", m.base_mode);
          add("heartbeat.custom_mode", m.custom_mode);
          add("heartbeat.system_status", m.system_status);
        }
      },
      msg);
  return rows;
}

std::vector<capture::TelemetrySample> TelemetryStamper::release(
    int64_t now_ns, std::optional<int64_t> fc_minus_local_ns, bool final) {
  std::vector<capture::TelemetrySample> out;
  if (held_.empty()) return out;
  const bool give_up = !fc_minus_local_ns && (final || held_.size() > options_.max_held);
  if (!fc_minus_local_ns && !give_up) return out;  // wait for TIMESYNC
  struct Stamped {
    int64_t t_ns;
    size_t index;  // arrival order breaks ties
  };
  std::vector<Stamped> order;
  order.reserve(held_.size());
  for (size_t i = 0; i < held_.size(); ++i) {
    const TelemetryRow& r = held_[i];
    int64_t t = r.t_rx_ns;
    if (r.t_fc_ns) {
      if (fc_minus_local_ns) {
        t = *r.t_fc_ns - *fc_minus_local_ns;
      } else {
        ++stats_.rx_stamped;
      }
    }
    order.push_back({t, i});
  }
  std::stable_sort(order.begin(), order.end(),
                   [](const Stamped& a, const Stamped& b) { return a.t_ns < b.t_ns; });
  const int64_t cutoff = now_ns - options_.reorder_ns;
  std::vector<TelemetryRow> keep;
  for (const Stamped& s : order) {
    TelemetryRow& r = held_[s.index];
    if (!final && !give_up && s.t_ns > cutoff) {
      keep.push_back(std::move(r));
      continue;
    }
    if (last_t_ns_ && s.t_ns < *last_t_ns_) {
      ++stats_.out_of_order;  // arrived after its window closed: would break time order
      continue;
    }
    last_t_ns_ = s.t_ns;
    out.push_back(capture::TelemetrySample{s.t_ns, std::move(r.field), r.value});
  }
  // Kept rows stay in time order; a later release sorts them with newer arrivals again.
  held_ = std::move(keep);
  stats_.released += out.size();
  return out;
}

namespace {

std::string json_text(const RecordSummary& s) {
  const RecordStats& st = s.stats;
  nlohmann::json j;
  j["dir"] = s.dir;
  j["camera"] = s.camera;
  j["format"] = {{"width", s.format.width},
                 {"height", s.format.height},
                 {"fps", s.format.fps},
                 {"pixelFormat", std::string(capture::to_string(s.format.pixel_format))},
                 {"timestampSource", std::string(capture::to_string(s.format.timestamp_source))}};
  j["stopReason"] = s.stop_reason;
  j["durationS"] = st.t_s;
  j["framesCaptured"] = st.frames_captured;
  j["framesWritten"] = st.recorder.frames_written;
  j["framesDroppedQueue"] = st.recorder.frames_dropped;
  j["framesDroppedCamera"] = st.camera_dropped;
  j["imuSamples"] = st.imu_samples;
  j["rangeReadings"] = st.range_readings;
  j["rangeMissed"] = st.range_missed;
  j["telemetryRows"] = st.telemetry_rows;
  j["telemetryRxStamped"] = st.telemetry.rx_stamped;
  j["telemetryOutOfOrder"] = st.telemetry.out_of_order;
  j["truthSamples"] = st.truth_samples;
  j["skippedBeforeStart"] = st.skipped_before_start;
  j["samplesWritten"] = st.recorder.samples_written;
  j["samplesDropped"] = st.recorder.samples_dropped;
  j["writeErrors"] = st.recorder.write_errors;
  j["fcMessages"] = st.fc_messages;
  j["fcTimeSynced"] = st.fc_time_synced;
  j["warnings"] = s.warnings;
  return j.dump(2, ' ', false, nlohmann::json::error_handler_t::replace);  // paths may not be UTF-8
}

}  // namespace

Result<RecordSummary> run_record(RecordOptions options, RecordInputs inputs,
                                 const std::function<bool()>& stop_requested,
                                 const std::function<void(const RecordStats&)>& on_progress,
                                 const Clock& clock) {
  if (!inputs.sources.camera) return fail(ErrorCode::kInvalidArgument, "record: no camera");
  if (options.duration_s < 0.0 || !std::isfinite(options.duration_s)) {
    return fail(ErrorCode::kInvalidArgument, "record: duration must be >= 0 s, got {}",
                options.duration_s);
  }
  if (!(options.progress_interval_s > 0.0) || options.poll_period_ns <= 0) {
    return fail(ErrorCode::kInvalidArgument,
                "record: progress interval and poll period must be > 0");
  }
  capture::CameraSource& camera = *inputs.sources.camera;
  RecordSummary summary;
  summary.dir = options.recorder.dir.string();
  summary.camera = camera.name();

  if (inputs.calibration) {
    options.recorder.camera = inputs.calibration;
  } else {
    summary.warnings.push_back(
        "no camera calibration: no mav0/cam0/sensor.yaml, replay will use placeholder intrinsics");
  }
  if (auto s = camera.open(); !s) return tl::unexpected(s.error());
  summary.format = camera.format();
  if (!summary.format.warning.empty()) summary.warnings.push_back(summary.format.warning);
  if (options.recorder.camera && summary.format.fps > 0.0) {
    options.recorder.camera_rate_hz = summary.format.fps;
  }
  auto started = capture::DatasetRecorder::start(options.recorder);
  if (!started) {
    camera.close();
    return tl::unexpected(started.error());
  }
  capture::DatasetRecorder& rec = **started;

  // ---- FC link: telemetry, and the FC's IMU when no other IMU is given ----
  std::mutex tel_mutex;
  TelemetryStamper stamper(options.telemetry);
  std::atomic<uint64_t> fc_messages{0};
  std::atomic<uint64_t> imu_samples{0};
  std::atomic<uint64_t> telemetry_rows_out{0};
  hal::FixedFcClockMap fc_clock;
  std::unique_ptr<imu::ImuSource> fc_imu;
  std::unique_ptr<mavlink::Link> link;
  std::unique_ptr<mavlink::Router> router;
  if (!inputs.mavlink_url.empty()) {
    auto url = mavlink::parse_link_url(inputs.mavlink_url);
    if (!url) return tl::unexpected(url.error());
    auto l = mavlink::make_link(*url, mavlink::LinkOptions{}, clock);
    if (!l) return tl::unexpected(l.error());
    link = std::move(*l);
    mavlink::RouterOptions ro = inputs.router;
    // TIMESYNC needs one of our components alive; it reports STANDBY (no estimator runs).
    ro.flow_component = true;
    ro.vio_component = false;
    ro.timesync_interval_ns = options.timesync_interval_ns;
    router = std::make_unique<mavlink::Router>(
        ro, [&link](std::span<const uint8_t> b) { return link->send(b); });
    auto on_msg = [&](const mavlink::Message& msg, const mavlink::RxMeta& meta) {
      ++fc_messages;
      auto rows = telemetry_rows(msg, meta.t_rx_ns);
      if (rows.empty()) return;
      std::lock_guard lock(tel_mutex);
      for (auto& r : rows) stamper.add(std::move(r));
    };
    auto subscribe = [&](auto tag) {
      using M = decltype(tag);
      router->subscribe<M>([on_msg](const M& m, const mavlink::RxMeta& meta) {
        if constexpr (std::is_same_v<M, mavlink::Heartbeat>) {
          if (meta.compid != kAutopilotComponent) return;  // gimbals, cameras, ourselves
        }
        on_msg(mavlink::Message{m}, meta);
      });
    };
    subscribe(mavlink::Attitude{});
    subscribe(mavlink::GlobalPositionInt{});
    subscribe(mavlink::LocalPositionNed{});
    subscribe(mavlink::VfrHud{});
    subscribe(mavlink::DistanceSensor{});
    subscribe(mavlink::GpsRawInt{});
    subscribe(mavlink::EkfStatusReport{});
    subscribe(mavlink::Heartbeat{});
    if (!inputs.sources.imu_pull && !inputs.sources.imu) {
      // The FC's IMU, stamped with its own clock (samples wait for TIMESYNC).
      auto sink = [&](const ImuSample& s) {
        if (rec.add_imu(s)) ++imu_samples;
      };
      if (inputs.sources.fc_imu_message == ImuSourceKind::kMavlinkScaledImu2) {
        auto src = std::make_unique<imu::MavlinkScaledImu2Source>(fc_clock);
        src->set_sink(sink);
        router->subscribe<mavlink::ScaledImu2>(
            [&fc_messages, p = src.get()](const mavlink::ScaledImu2& m, const mavlink::RxMeta&) {
              ++fc_messages;
              p->on_message(m);
            });
        fc_imu = std::move(src);
      } else {
        auto src = std::make_unique<imu::MavlinkRawImuSource>(fc_clock);
        src->set_sink(sink);
        router->subscribe<mavlink::RawImu>(
            [&fc_messages, p = src.get()](const mavlink::RawImu& m, const mavlink::RxMeta&) {
              ++fc_messages;
              p->on_message(m);
            });
        fc_imu = std::move(src);
      }
    }
    link->set_receive_handler(
        [&](std::span<const uint8_t> b) { router->on_bytes(b, clock.now_ns()); });
    link->start();
  } else if (!inputs.sources.imu_pull && !inputs.sources.imu) {
    summary.warnings.push_back("no FC link and no IMU: imu0 is empty");
  }
  // A companion-side IMU (BMI088) with its own thread.
  imu::ImuSource* own_imu = inputs.sources.imu.get();
  if (own_imu != nullptr) {
    own_imu->set_sink([&](const ImuSample& s) {
      if (rec.add_imu(s)) ++imu_samples;
    });
    own_imu->start();
  }
  for (const auto& p : inputs.sources.problems) summary.warnings.push_back(p);
  rangefinder::RangeSensor* range = inputs.sources.rangefinder.get();
  if (range != nullptr) range->start();

  // ---- capture thread: camera → recorder, simulator IMU + truth after each frame ----
  std::atomic<bool> stop_capture{false};
  std::atomic<bool> camera_done{false};
  std::atomic<uint64_t> frames_captured{0};
  std::atomic<uint64_t> truth_samples{0};
  std::atomic<uint64_t> camera_dropped{0};  // copied on the capture thread (sources are not
                                            // thread-safe)
  std::optional<Error> capture_error;       // written by the capture thread before camera_done
  // Data stamped before this instant is not part of the recording (a paced simulator delivers
  // its backlog at once; a driver queue may hold frames from before we asked).
  const int64_t t_start = clock.now_ns();
  const int64_t keep_from_ns = options.skip_before_start ? t_start : INT64_MIN;
  std::atomic<uint64_t> skipped{0};
  auto pull_imu = [&](int64_t t_ns) {
    if (!inputs.sources.imu_pull) return;
    for (const ImuSample& s : inputs.sources.imu_pull(t_ns)) {
      if (s.t_sample_ns < keep_from_ns) {
        ++skipped;
        continue;
      }
      if (rec.add_imu(s)) ++imu_samples;
      if (inputs.truth) {
        if (auto g = inputs.truth(s.t_sample_ns); g && rec.add_groundtruth(*g)) ++truth_samples;
      }
    }
  };
  std::thread capture_thread([&] {
    while (!stop_capture) {
      auto f = camera.next(options.camera_timeout_ms);
      if (!f) {
        capture_error = f.error();
        break;
      }
      if (f->has_value() && (*f)->t_exposure_ns < keep_from_ns) {
        ++skipped;
      } else if (f->has_value()) {
        ++frames_captured;
        (void)rec.add_frame(**f);  // refused = counted by the recorder; capture goes on
        camera_dropped = camera.stats().dropped;
      }
      pull_imu(clock.now_ns());
      if (camera.exhausted()) break;
    }
    pull_imu(clock.now_ns());
    camera_done = true;
  });

  // ---- main loop: rangefinder poll, router tick, telemetry release, progress, stop ----
  const int64_t progress_ns = s_to_ns(options.progress_interval_s);
  int64_t next_progress = t_start + progress_ns;
  int64_t last_range_t = -1;
  uint64_t last_range_count = 0;
  uint64_t range_readings = 0;
  uint64_t range_missed = 0;
  auto fc_offset = [&]() -> std::optional<int64_t> {
    if (!router) return std::nullopt;
    const auto tm = router->time_map();
    if (!tm.valid) return std::nullopt;
    return tm.offset_ns;
  };
  auto flush_telemetry = [&](int64_t now, bool final) {
    std::vector<capture::TelemetrySample> out;
    {
      std::lock_guard lock(tel_mutex);
      out = stamper.release(now, fc_offset(), final);
    }
    for (const auto& t : out) {
      if (t.t_ns < keep_from_ns) {
        ++skipped;
      } else if (rec.add_telemetry(t)) {
        ++telemetry_rows_out;
      }
    }
  };
  auto snapshot = [&](int64_t now) {
    RecordStats s;
    s.t_s = ns_to_s(now - t_start);
    s.frames_captured = frames_captured;
    s.camera_dropped = camera_dropped;
    s.imu_samples = imu_samples;
    s.range_readings = range_readings;
    s.range_missed = range_missed;
    s.telemetry_rows = telemetry_rows_out;
    s.truth_samples = truth_samples;
    s.skipped_before_start = skipped;
    s.fc_messages = fc_messages;
    s.fc_time_synced = fc_offset().has_value();
    {
      std::lock_guard lock(tel_mutex);
      s.telemetry = stamper.stats();
      s.telemetry_held = stamper.held();
    }
    s.recorder = rec.stats();
    return s;
  };
  const int64_t end_ns =
      options.duration_s > 0.0 ? t_start + s_to_ns(options.duration_s) : INT64_MAX;
  for (;;) {
    const int64_t now = clock.now_ns();
    if (now >= end_ns) {
      summary.stop_reason = "duration";
      break;
    }
    if (stop_requested && stop_requested()) {
      summary.stop_reason = "signal";
      break;
    }
    if (camera_done) {
      summary.stop_reason = capture_error ? "camera error" : "camera exhausted";
      break;
    }
    if (range != nullptr) {
      const auto st = range->latest(now);
      if (st.reading && st.reading->t_sample_ns != last_range_t) {
        if (st.reading->t_sample_ns < keep_from_ns) {
          ++skipped;
        } else if (rec.add_range(*st.reading)) {
          ++range_readings;
        }
        if (last_range_t >= 0 && st.reading_count > last_range_count + 1) {
          range_missed += st.reading_count - last_range_count - 1;
        }
        last_range_t = st.reading->t_sample_ns;
        last_range_count = st.reading_count;
      }
    }
    if (router) {
      router->tick(now);
      if (auto off = fc_offset()) fc_clock.set_offset_ns(-*off);
      flush_telemetry(now, false);
    }
    if (now >= next_progress) {
      if (on_progress) on_progress(snapshot(now));
      while (next_progress <= now) next_progress += progress_ns;
    }
    std::this_thread::sleep_for(std::chrono::nanoseconds(options.poll_period_ns));
  }

  // ---- stop: capture first (no new frames), then the FC link, then drain the recorder ----
  stop_capture = true;
  capture_thread.join();
  if (range != nullptr) range->stop();
  if (own_imu != nullptr) own_imu->stop();
  if (link) link->stop();
  const int64_t t_end = clock.now_ns();
  if (router) flush_telemetry(t_end, true);
  const capture::CaptureStats cam_stats = camera.stats();
  camera.close();
  const Status stopped = rec.stop();
  summary.stats = snapshot(t_end);
  summary.stats.camera_dropped = cam_stats.dropped;
  const RecordStats& st = summary.stats;
  if (st.recorder.frames_dropped > 0) {
    summary.warnings.push_back(
        fmt::format("{} frames dropped because the disk did not keep up (try --format raw)",
                    st.recorder.frames_dropped));
  }
  if (st.recorder.samples_dropped > 0) {
    summary.warnings.push_back(fmt::format("{} IMU/range/telemetry rows dropped (queue full)",
                                           st.recorder.samples_dropped));
  }
  if (router && !st.fc_time_synced) {
    summary.warnings.push_back(fmt::format(
        "TIMESYNC with the FC never converged: {} telemetry rows are stamped on arrival{}",
        st.telemetry.rx_stamped, st.fc_messages == 0 ? " (no message from the FC at all)" : ""));
  }
  if (capture_error) summary.warnings.push_back("camera: " + capture_error->message);
  if (auto s = write_file_atomic(options.recorder.dir / "record.json", json_text(summary) + "\n");
      !s) {
    summary.warnings.push_back(s.error().message);
  }
  if (!stopped) return tl::unexpected(stopped.error());
  if (capture_error) return tl::unexpected(*capture_error);
  return summary;
}

std::string format_record_progress(const RecordStats& s) {
  return fmt::format(
      "record {:6.1f} s  frames {} (written {}, dropped {} queue / {} camera, queued {})  imu {}  "
      "range {}  telemetry {}{}",
      s.t_s, s.frames_captured, s.recorder.frames_written, s.recorder.frames_dropped,
      s.camera_dropped, s.recorder.frames_queued, s.imu_samples, s.range_readings, s.telemetry_rows,
      s.fc_messages > 0 && !s.fc_time_synced ? " (waiting for TIMESYNC)" : "");
}

std::string format_record_summary(const RecordSummary& r) {
  const RecordStats& s = r.stats;
  std::string out = fmt::format(
      "recorded {:.1f} s into {} ({})\n"
      "  camera:    {} {}x{} @ {:.3g} Hz {}, stamps {}\n"
      "  frames:    {} captured, {} written, {} dropped (queue full), {} missed by the camera\n"
      "  imu:       {} samples   range: {} readings ({} missed)   truth: {} states\n"
      "  telemetry: {} rows from {} FC messages ({} stamped on arrival, {} out of order), "
      "TIMESYNC {}\n"
      "  rows:      {} written, {} dropped, {} write errors",
      s.t_s, r.dir, r.stop_reason, r.camera, r.format.width, r.format.height, r.format.fps,
      capture::to_string(r.format.pixel_format), capture::to_string(r.format.timestamp_source),
      s.frames_captured, s.recorder.frames_written, s.recorder.frames_dropped, s.camera_dropped,
      s.imu_samples, s.range_readings, s.range_missed, s.truth_samples, s.telemetry_rows,
      s.fc_messages, s.telemetry.rx_stamped, s.telemetry.out_of_order,
      s.fc_time_synced ? "converged" : "not converged", s.recorder.samples_written,
      s.recorder.samples_dropped, s.recorder.write_errors);
  if (s.skipped_before_start > 0) {
    out += fmt::format("\n  left out:  {} items stamped before the recording started",
                       s.skipped_before_start);
  }
  for (const auto& w : r.warnings) out += "\n  warning:   " + w;
  return out;
}

std::string record_json(const RecordSummary& summary) {
  return json_text(summary);
}

}  // namespace vn::app
