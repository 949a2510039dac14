#include "capture/video_source.hpp"

#include <spdlog/spdlog.h>

#include <cmath>
#include <filesystem>
#include <opencv2/imgproc.hpp>
#include <opencv2/videoio.hpp>

namespace vn::capture {

VideoFileSource::VideoFileSource(VideoFileOptions options) : options_(std::move(options)) {}

VideoFileSource::~VideoFileSource() = default;

void VideoFileSource::close() {
  if (capture_) capture_->release();
  capture_.reset();
}

Status VideoFileSource::open() {
  close();
  index_ = 0;
  exhausted_ = false;
  stats_ = CaptureStats{};
  // Checked first: VideoCapture would otherwise try the name as an image pattern or a device.
  std::error_code ec;
  if (!std::filesystem::is_regular_file(options_.path, ec)) {
    return fail(ErrorCode::kNotFound, "{}: no such video file", options_.path);
  }
  auto cap = std::make_unique<cv::VideoCapture>();
  bool opened = false;
  try {
    opened = cap->open(options_.path);
  } catch (const cv::Exception& e) {
    return fail(ErrorCode::kIo, "{}: cannot open video: {}", options_.path, e.what());
  }
  if (!opened) return fail(ErrorCode::kNotFound, "{}: cannot open video", options_.path);
  fps_ = cap->get(cv::CAP_PROP_FPS);
  NegotiatedFormat f;
  f.width = static_cast<int>(cap->get(cv::CAP_PROP_FRAME_WIDTH));
  f.height = static_cast<int>(cap->get(cv::CAP_PROP_FRAME_HEIGHT));
  f.timestamp_source = TimestampSource::kSynthetic;
  f.fourcc = "FILE";
  f.pixel_format = PixelFormat::kUnknown;
  std::string rate_note;
  if (!(fps_ > 0.0) || !std::isfinite(fps_) || fps_ > 1000.0) {
    rate_note =
        fmt::format(" (file declares no frame rate, assuming {:.3g} Hz)", options_.fallback_fps);
    fps_ = options_.fallback_fps;
  }
  if (!(fps_ > 0.0)) {
    return fail(ErrorCode::kInvalidArgument, "{}: fallback_fps must be > 0", options_.path);
  }
  f.fps = fps_;
  f.description = fmt::format("{}: {}x{} @ {:.3g} Hz via {}", options_.path, f.width, f.height,
                              fps_, cap->getBackendName());
  f.warning = fmt::format(
      "SYNTHETIC timestamps: frame k is stamped k / {:.6g} Hz from the file's nominal rate{}; do "
      "not fuse with an IMU or judge latency from them",
      fps_, rate_note);
  spdlog::warn("{}: {}", options_.path, f.warning);
  format_ = f;
  capture_ = std::move(cap);
  return ok();
}

Result<std::optional<Frame>> VideoFileSource::next(int /*timeout_ms*/) {
  if (!capture_) return fail(ErrorCode::kUnavailable, "{}: next() before open()", options_.path);
  if (exhausted_) return std::optional<Frame>{};
  cv::Mat img;
  bool got = false;
  try {
    got = capture_->read(img);
  } catch (const cv::Exception& e) {
    return fail(ErrorCode::kIo, "{}: read failed: {}", options_.path, e.what());
  }
  if (!got || img.empty()) {
    exhausted_ = true;
    return std::optional<Frame>{};
  }
  Frame f;
  f.camera_id = options_.camera_id;
  f.seq = index_;
  f.t_exposure_ns = options_.start_ns +
                    static_cast<int64_t>(std::llround(static_cast<double>(index_) * 1e9 / fps_));
  ++index_;
  if (img.type() == CV_8UC1) {
    f.gray = img;
  } else if (img.type() == CV_8UC3) {
    cv::cvtColor(img, f.gray, cv::COLOR_BGR2GRAY);
  } else if (img.type() == CV_8UC4) {
    cv::cvtColor(img, f.gray, cv::COLOR_BGRA2GRAY);
  } else {
    ++stats_.decode_errors;
    return std::optional<Frame>{};
  }
  ++stats_.frames;
  return std::optional<Frame>(std::move(f));
}

}  // namespace vn::capture
