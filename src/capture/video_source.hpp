#pragma once
// Video file source (OpenCV VideoCapture) for quick experiments. Its timestamps are SYNTHETIC:
// frame k is stamped start_ns + k / fps from the container's nominal rate, not when the camera
// exposed it, so they must not be fused with a real IMU or used to judge latency. format()
// carries that warning and open() logs it.

#include <memory>

#include "capture/base.hpp"

namespace cv {
class VideoCapture;
}

namespace vn::capture {

/// Options of a video file source.
struct VideoFileOptions {
  std::string path;                 ///< any file OpenCV can open (MJPEG .avi always works)
  int camera_id{0};                 ///< copied into every Frame
  int64_t start_ns{1'000'000'000};  ///< stamp of frame 0 (nonzero so "0" bugs show)
  double fallback_fps{30.0};        ///< used when the file declares no rate (warned about)
};

/// A video file behind the CameraSource interface.
class VideoFileSource final : public CameraSource {
 public:
  explicit VideoFileSource(VideoFileOptions options);
  ~VideoFileSource() override;

  [[nodiscard]] std::string name() const override { return "video:" + options_.path; }
  Status open() override;
  Result<std::optional<Frame>> next(int timeout_ms) override;
  void close() override;
  [[nodiscard]] bool exhausted() const override { return exhausted_; }
  [[nodiscard]] NegotiatedFormat format() const override { return format_; }
  [[nodiscard]] CaptureStats stats() const override { return stats_; }

 private:
  VideoFileOptions options_;
  std::unique_ptr<cv::VideoCapture> capture_;
  double fps_{0.0};
  uint64_t index_{0};
  bool exhausted_{false};
  NegotiatedFormat format_;
  CaptureStats stats_;
};

}  // namespace vn::capture
