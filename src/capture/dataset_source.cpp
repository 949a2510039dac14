#include "capture/dataset_source.hpp"

#include <algorithm>
#include <charconv>
#include <cmath>
#include <fstream>
#include <limits>
#include <opencv2/imgcodecs.hpp>
#include <thread>

namespace vn::capture {
namespace {

namespace fs = std::filesystem;
constexpr int64_t kNever = std::numeric_limits<int64_t>::max();

Status bad_number(const fs::path& path, int line_no, const std::string& cell) {
  return fail(ErrorCode::kParse, "{}:{}: bad number '{}'", path.string(), line_no, cell);
}

void default_sleep(int64_t ns) {
  if (ns > 0) std::this_thread::sleep_for(std::chrono::nanoseconds(ns));
}

}  // namespace

DatasetSource::DatasetSource(DatasetSourceOptions options, const Clock* clock, Sleeper sleeper)
    : options_(std::move(options)),
      clock_(clock != nullptr ? clock : &MonotonicClock::instance()),
      sleeper_(sleeper ? std::move(sleeper) : Sleeper(default_sleep)) {}

std::string DatasetSource::name() const {
  return fmt::format("dataset:{}", options_.dir.string());
}

void DatasetSource::close() {
  open_ = false;
  cam_.clear();
  imu_.clear();
  range_.clear();
  telemetry_.clear();
  truth_.clear();
  i_cam_ = i_imu_ = i_range_ = i_tel_ = 0;
  pace_origin_data_ns_.reset();
}

bool DatasetSource::exhausted() const {
  return open_ && i_cam_ >= cam_.size() && i_imu_ >= imu_.size() && i_range_ >= range_.size() &&
         i_tel_ >= telemetry_.size();
}

Status DatasetSource::open() {
  close();
  if (!(options_.speed > 0.0)) {
    return fail(ErrorCode::kInvalidArgument, "dataset speed must be > 0, got {}", options_.speed);
  }
  const DatasetLayout layout{options_.dir};
  const fs::path cam_dir = layout.cam_dir(options_.camera);
  const fs::path cam_csv = cam_dir / "data.csv";
  if (!fs::exists(cam_csv)) {
    return fail(ErrorCode::kNotFound, "{}: no {} (not an EuRoC/ASL folder?)", options_.dir.string(),
                fs::relative(cam_csv, options_.dir).string());
  }
  info_ = DatasetInfo{};
  stats_ = CaptureStats{};

  // A row whose stamp does not increase is skipped and counted: consumers need strict order.
  auto cam_status =
      for_each_csv_row(cam_csv, 2, [&](const std::vector<std::string>& c, int ln) -> Status {
        int64_t t = 0;
        if (!parse_csv_i64(c[0], t)) return bad_number(cam_csv, ln, c[0]);
        if (!cam_.empty() && t <= cam_.back().t_ns) {
          ++info_.rows_rejected;
          return ok();
        }
        cam_.push_back(CamRow{t, (cam_dir / "data" / c[1]).string(), 0});
        return ok();
      });
  if (!cam_status) return cam_status;

  // Frame counter: the row index plus the frames the gaps imply (recording drops stay visible).
  if (cam_.size() >= 2) {
    std::vector<int64_t> dts;
    for (size_t i = 1; i < cam_.size(); ++i) dts.push_back(cam_[i].t_ns - cam_[i - 1].t_ns);
    std::nth_element(dts.begin(), dts.begin() + static_cast<long>(dts.size() / 2), dts.end());
    info_.frame_period_ns = dts[dts.size() / 2];
    uint64_t seq = 0;
    for (size_t i = 1; i < cam_.size(); ++i) {
      const double periods = static_cast<double>(cam_[i].t_ns - cam_[i - 1].t_ns) /
                             static_cast<double>(info_.frame_period_ns);
      const auto step = std::max<int64_t>(1, std::llround(periods));
      seq += static_cast<uint64_t>(step);
      cam_[i].seq = seq;
    }
  }

  const fs::path imu_csv = layout.imu_csv();
  if (options_.with_imu && fs::exists(imu_csv)) {
    auto s = for_each_csv_row(imu_csv, 7, [&](const std::vector<std::string>& c, int ln) -> Status {
      ImuSample m;
      if (!parse_csv_i64(c[0], m.t_sample_ns)) return bad_number(imu_csv, ln, c[0]);
      double v[6];
      for (size_t i = 0; i < 6; ++i) {
        if (!parse_csv_f64(c[i + 1], v[i])) return bad_number(imu_csv, ln, c[i + 1]);
      }
      if (!imu_.empty() && m.t_sample_ns <= imu_.back().t_sample_ns) {
        ++info_.rows_rejected;
        return ok();
      }
      m.gyro_rad_s = Vec3(v[0], v[1], v[2]);
      m.accel_m_s2 = Vec3(v[3], v[4], v[5]);
      imu_.push_back(m);
      return ok();
    });
    if (!s) return s;
  }

  const fs::path range_csv = layout.range_csv();
  if (options_.with_range && fs::exists(range_csv)) {
    auto s =
        for_each_csv_row(range_csv, 2, [&](const std::vector<std::string>& c, int ln) -> Status {
          RangeReading r;
          if (!parse_csv_i64(c[0], r.t_sample_ns)) return bad_number(range_csv, ln, c[0]);
          if (!parse_csv_f64(c[1], r.range_m)) return bad_number(range_csv, ln, c[1]);
          int64_t valid = 1;
          if (c.size() >= 3 && !parse_csv_i64(c[2], valid)) return bad_number(range_csv, ln, c[2]);
          r.valid = valid != 0 && std::isfinite(r.range_m);
          if (!range_.empty() && r.t_sample_ns <= range_.back().t_sample_ns) {
            ++info_.rows_rejected;
            return ok();
          }
          range_.push_back(r);
          return ok();
        });
    if (!s) return s;
  }

  const fs::path tel_csv = layout.telemetry_csv();
  if (options_.with_telemetry && fs::exists(tel_csv)) {
    auto s = for_each_csv_row(tel_csv, 3, [&](const std::vector<std::string>& c, int ln) -> Status {
      TelemetrySample t;
      if (!parse_csv_i64(c[0], t.t_ns)) return bad_number(tel_csv, ln, c[0]);
      if (!parse_csv_f64(c[2], t.value)) return bad_number(tel_csv, ln, c[2]);
      t.field = c[1];
      // Several fields share a stamp; only going backwards is an error here.
      if (!telemetry_.empty() && t.t_ns < telemetry_.back().t_ns) {
        ++info_.rows_rejected;
        return ok();
      }
      telemetry_.push_back(std::move(t));
      return ok();
    });
    if (!s) return s;
  }

  if (fs::exists(layout.groundtruth_csv())) {
    auto gt = load_groundtruth_csv(layout.groundtruth_csv());
    if (!gt) return tl::unexpected(gt.error());
    truth_ = std::move(*gt);
  }
  if (fs::exists(cam_dir / "sensor.yaml")) {
    auto cal = load_euroc_camera_yaml(cam_dir / "sensor.yaml");
    if (!cal) return tl::unexpected(cal.error());
    calibration_ = *cal;
  }

  info_.frames = cam_.size();
  info_.imu_samples = imu_.size();
  info_.range_readings = range_.size();
  info_.telemetry_samples = telemetry_.size();
  info_.has_groundtruth = !truth_.empty();
  stats_.timestamp_rejects = info_.rows_rejected;
  int64_t first = kNever;
  int64_t last = std::numeric_limits<int64_t>::min();
  auto span = [&](int64_t a, int64_t b) {
    first = std::min(first, a);
    last = std::max(last, b);
  };
  if (!cam_.empty()) span(cam_.front().t_ns, cam_.back().t_ns);
  if (!imu_.empty()) span(imu_.front().t_sample_ns, imu_.back().t_sample_ns);
  if (!range_.empty()) span(range_.front().t_sample_ns, range_.back().t_sample_ns);
  if (!telemetry_.empty()) span(telemetry_.front().t_ns, telemetry_.back().t_ns);
  info_.t_first_ns = first == kNever ? 0 : first;
  info_.t_last_ns = first == kNever ? 0 : last;

  format_ = NegotiatedFormat{};
  format_.pixel_format = PixelFormat::kGrey;
  format_.fourcc = "GREY";
  format_.timestamp_source = TimestampSource::kRecorded;
  format_.fps = info_.frame_period_ns > 0 ? 1e9 / static_cast<double>(info_.frame_period_ns) : 0.0;
  if (calibration_) {
    format_.width = calibration_->width;
    format_.height = calibration_->height;
  }  // else width/height stay 0 until the first frame decodes (next_event sets them)
  format_.description = fmt::format(
      "{}: {} frames ({:.3g} Hz), {} IMU, {} range, {} telemetry{}", options_.dir.string(),
      info_.frames, format_.fps, info_.imu_samples, info_.range_readings, info_.telemetry_samples,
      info_.has_groundtruth ? ", ground truth" : "");
  if (info_.rows_rejected > 0) {
    format_.warning =
        fmt::format("{} rows skipped: timestamps not increasing", info_.rows_rejected);
  }
  open_ = true;
  return ok();
}

int64_t DatasetSource::peek_time() const {
  int64_t t = kNever;
  if (i_imu_ < imu_.size()) t = std::min(t, imu_[i_imu_].t_sample_ns);
  if (i_range_ < range_.size()) t = std::min(t, range_[i_range_].t_sample_ns);
  if (i_tel_ < telemetry_.size()) t = std::min(t, telemetry_[i_tel_].t_ns);
  if (i_cam_ < cam_.size()) t = std::min(t, cam_[i_cam_].t_ns);
  return t;
}

void DatasetSource::pace(int64_t t_ns) {
  if (!options_.realtime) return;
  if (!pace_origin_data_ns_) {
    pace_origin_data_ns_ = t_ns;
    pace_origin_clock_ns_ = clock_->now_ns();
    return;
  }
  const double elapsed = static_cast<double>(t_ns - *pace_origin_data_ns_) / options_.speed;
  const int64_t due = pace_origin_clock_ns_ + static_cast<int64_t>(elapsed);
  const int64_t now = clock_->now_ns();
  if (due > now) sleeper_(due - now);
}

Result<std::optional<DatasetEvent>> DatasetSource::next_event() {
  if (!open_) return fail(ErrorCode::kUnavailable, "{}: next_event() before open()", name());
  for (;;) {
    const int64_t t = peek_time();
    if (t == kNever) return std::optional<DatasetEvent>{};
    pace(t);
    if (i_imu_ < imu_.size() && imu_[i_imu_].t_sample_ns == t) {
      return std::optional<DatasetEvent>(imu_[i_imu_++]);
    }
    if (i_range_ < range_.size() && range_[i_range_].t_sample_ns == t) {
      return std::optional<DatasetEvent>(range_[i_range_++]);
    }
    if (i_tel_ < telemetry_.size() && telemetry_[i_tel_].t_ns == t) {
      return std::optional<DatasetEvent>(telemetry_[i_tel_++]);
    }
    const CamRow& row = cam_[i_cam_];
    // Gaps in the recorded stamps (a drop while recording) count as dropped frames.
    if (i_cam_ > 0) stats_.dropped += row.seq - cam_[i_cam_ - 1].seq - 1;
    ++i_cam_;
    cv::Mat img;
    try {
      std::error_code ec;
      if (fs::path(row.file).extension() == ".pgm") {
        if (auto p = read_pgm(row.file)) img = std::move(*p);
      } else if (fs::is_regular_file(row.file, ec)) {
        img = cv::imread(row.file, cv::IMREAD_GRAYSCALE);
      }
    } catch (const cv::Exception&) {
      img.release();
    }
    if (img.empty() || img.type() != CV_8UC1) {
      ++stats_.decode_errors;
      continue;
    }
    if (format_.width == 0) {
      format_.width = img.cols;
      format_.height = img.rows;
    }
    ++stats_.frames;
    Frame f;
    f.t_exposure_ns = row.t_ns;
    f.seq = row.seq;
    f.camera_id = options_.camera_id;
    f.gray = std::move(img);
    return std::optional<DatasetEvent>(std::move(f));
  }
}

Result<std::optional<Frame>> DatasetSource::next(int /*timeout_ms*/) {
  for (;;) {
    auto e = next_event();
    if (!e) return tl::unexpected(e.error());
    if (!e->has_value()) return std::optional<Frame>{};
    if (auto* f = std::get_if<Frame>(&**e)) return std::optional<Frame>(std::move(*f));
  }
}

}  // namespace vn::capture
