#include "capture_sim/sim_source.hpp"

#include <fmt/format.h>

#include "sim/calibration.hpp"

namespace vn::capture {

SimSource::SimSource(SimSourceOptions options) : options_(std::move(options)) {}

SimSource::~SimSource() = default;

std::string SimSource::name() const {
  return fmt::format("sim:{}:seed{}", options_.sim.trajectory, options_.sim.seed);
}

Status SimSource::open() {
  close();
  auto made = sim::Simulator::create(options_.sim);
  if (!made) return tl::unexpected(made.error());
  sim_.emplace(std::move(*made));
  exhausted_ = false;
  stats_ = CaptureStats{};
  NegotiatedFormat f;
  f.width = options_.sim.camera.width;
  f.height = options_.sim.camera.height;
  f.fps = options_.sim.camera_fps;
  f.pixel_format = PixelFormat::kGrey;
  f.fourcc = "GREY";
  f.timestamp_source = TimestampSource::kSimulated;
  f.description =
      fmt::format("simulator: {} for {:.3g} s, seed {}, {}x{} @ {:.3g} Hz", options_.sim.trajectory,
                  options_.sim.duration_s, options_.sim.seed, f.width, f.height, f.fps);
  format_ = f;
  return ok();
}

void SimSource::close() {
  sim_.reset();
  last_truth_.reset();
}

Result<std::optional<Frame>> SimSource::next(int /*timeout_ms*/) {
  if (!sim_) return fail(ErrorCode::kUnavailable, "{}: next() before open()", name());
  if (exhausted_) return std::optional<Frame>{};
  auto f = sim_->next_frame();
  if (!f) {
    exhausted_ = true;
    return std::optional<Frame>{};
  }
  last_truth_ = f->truth;
  f->frame.camera_id = options_.camera_id;
  ++stats_.frames;
  return std::optional<Frame>(std::move(f->frame));
}

std::vector<ImuSample> SimSource::imu_until(int64_t t_ns) {
  return sim_ ? sim_->imu_until(t_ns) : std::vector<ImuSample>{};
}

std::vector<RangeReading> SimSource::range_until(int64_t t_ns) {
  return sim_ ? sim_->range_until(t_ns) : std::vector<RangeReading>{};
}

CameraCalibration SimSource::calibration() const {
  return sim::calibration_of(options_.sim);
}

}  // namespace vn::capture
