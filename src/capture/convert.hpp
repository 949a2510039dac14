#pragma once
// Wire-format → 8-bit gray conversions for camera buffers. Each makes exactly one copy (the
// driver buffer is handed back to the device right after), no intermediate colour image.

#include <cstddef>
#include <cstdint>
#include <memory>
#include <opencv2/core/mat.hpp>
#include <span>
#include <string>

#include "core/result.hpp"

namespace vn::capture {

/// GREY (Y8): copies `height` rows of `width` bytes spaced `stride` bytes apart.
Result<cv::Mat> grey_to_gray(std::span<const uint8_t> data, int width, int height, int stride);

/// YUYV 4:2:2 (Y0 U Y1 V): takes the luma plane, bit-exact. `stride` is bytes per row (>= 2·width).
Result<cv::Mat> yuyv_to_gray(std::span<const uint8_t> data, int width, int height, int stride);

/// MJPEG decoder (libjpeg-turbo TurboJPEG) that decodes straight to 8-bit gray (the Y channel,
/// no colour conversion). Holds the decoder handle; not thread-safe, one per source.
class JpegGrayDecoder {
 public:
  JpegGrayDecoder();
  ~JpegGrayDecoder();
  JpegGrayDecoder(const JpegGrayDecoder&) = delete;
  JpegGrayDecoder& operator=(const JpegGrayDecoder&) = delete;
  JpegGrayDecoder(JpegGrayDecoder&&) noexcept;
  JpegGrayDecoder& operator=(JpegGrayDecoder&&) noexcept;

  /// Decodes one JPEG. A frame whose size differs from expected_width × expected_height (when
  /// those are > 0), a corrupt stream, or one the decoder only warns about (truncated data) is
  /// an error: a half-decoded image would feed false motion to the estimator.
  Result<cv::Mat> decode(std::span<const uint8_t> jpeg, int expected_width = 0,
                         int expected_height = 0);

 private:
  void* handle_{nullptr};  // tjhandle
};

/// Encodes an 8-bit gray image (CV_8UC1, any stride) as a grayscale JPEG of `quality` 1–100
/// (libjpeg-turbo, fast DCT). The dashboard's live view uses it; cv::imencode is avoided because
/// its codec registry initialises GDAL, whose internal locks ThreadSanitizer reports.
Result<std::string> encode_gray_jpeg(const cv::Mat& gray, int quality);

}  // namespace vn::capture
