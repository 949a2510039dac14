#include "capture/convert.hpp"

#include <turbojpeg.h>

#include <cstring>
#include <opencv2/core.hpp>

namespace vn::capture {
namespace {

Status check_buffer(std::span<const uint8_t> data, int width, int height, int stride,
                    int bytes_per_px, const char* what) {
  if (width <= 0 || height <= 0) {
    return fail(ErrorCode::kInvalidArgument, "{}: bad size {}x{}", what, width, height);
  }
  if (stride < width * bytes_per_px) {
    return fail(ErrorCode::kInvalidArgument, "{}: stride {} below row size {}", what, stride,
                width * bytes_per_px);
  }
  // The last row only needs its pixels, not the full stride.
  const size_t need = static_cast<size_t>(stride) * static_cast<size_t>(height - 1) +
                      static_cast<size_t>(width * bytes_per_px);
  if (data.size() < need) {
    return fail(ErrorCode::kInvalidArgument, "{}: buffer holds {} bytes, {}x{} needs {}", what,
                data.size(), width, height, need);
  }
  return ok();
}

}  // namespace

Result<cv::Mat> grey_to_gray(std::span<const uint8_t> data, int width, int height, int stride) {
  if (auto s = check_buffer(data, width, height, stride, 1, "GREY"); !s) {
    return tl::unexpected(s.error());
  }
  cv::Mat out(height, width, CV_8UC1);
  if (stride == width) {
    std::memcpy(out.data, data.data(), static_cast<size_t>(width) * static_cast<size_t>(height));
  } else {
    for (int y = 0; y < height; ++y) {
      std::memcpy(out.ptr<uint8_t>(y),
                  data.data() + static_cast<size_t>(y) * static_cast<size_t>(stride),
                  static_cast<size_t>(width));
    }
  }
  return out;
}

Result<cv::Mat> yuyv_to_gray(std::span<const uint8_t> data, int width, int height, int stride) {
  if (auto s = check_buffer(data, width, height, stride, 2, "YUYV"); !s) {
    return tl::unexpected(s.error());
  }
  // View the buffer as 2-channel pixels (Y, U/V) without copying; channel 0 is luma.
  // NOLINTNEXTLINE(cppcoreguidelines-pro-type-const-cast): OpenCV wants void*, we only read.
  const cv::Mat packed(height, width, CV_8UC2, const_cast<uint8_t*>(data.data()),
                       static_cast<size_t>(stride));
  cv::Mat out(height, width, CV_8UC1);
  cv::extractChannel(packed, out, 0);
  return out;
}

JpegGrayDecoder::JpegGrayDecoder() : handle_(tjInitDecompress()) {}

JpegGrayDecoder::~JpegGrayDecoder() {
  if (handle_ != nullptr) tjDestroy(static_cast<tjhandle>(handle_));
}

JpegGrayDecoder::JpegGrayDecoder(JpegGrayDecoder&& other) noexcept : handle_(other.handle_) {
  other.handle_ = nullptr;
}

JpegGrayDecoder& JpegGrayDecoder::operator=(JpegGrayDecoder&& other) noexcept {
  if (this != &other) {
    if (handle_ != nullptr) tjDestroy(static_cast<tjhandle>(handle_));
    handle_ = other.handle_;
    other.handle_ = nullptr;
  }
  return *this;
}

Result<cv::Mat> JpegGrayDecoder::decode(std::span<const uint8_t> jpeg, int expected_width,
                                        int expected_height) {
  if (handle_ == nullptr) return fail(ErrorCode::kInternal, "MJPEG: TurboJPEG decoder not created");
  if (jpeg.size() < 4) return fail(ErrorCode::kParse, "MJPEG: frame of {} bytes", jpeg.size());
  auto* h = static_cast<tjhandle>(handle_);
  int w = 0;
  int hgt = 0;
  int subsamp = 0;
  int colorspace = 0;
  if (tjDecompressHeader3(h, jpeg.data(), static_cast<unsigned long>(jpeg.size()), &w, &hgt,
                          &subsamp, &colorspace) != 0) {
    return fail(ErrorCode::kParse, "MJPEG: bad header: {}", tjGetErrorStr2(h));
  }
  if ((expected_width > 0 && w != expected_width) ||
      (expected_height > 0 && hgt != expected_height)) {
    return fail(ErrorCode::kParse, "MJPEG: frame is {}x{}, negotiated {}x{}", w, hgt,
                expected_width, expected_height);
  }
  cv::Mat out(hgt, w, CV_8UC1);
  if (tjDecompress2(h, jpeg.data(), static_cast<unsigned long>(jpeg.size()), out.data, w, w, hgt,
                    TJPF_GRAY, 0) != 0) {
    return fail(ErrorCode::kParse, "MJPEG: decode failed ({}): {}",
                tjGetErrorCode(h) == TJERR_WARNING ? "warning" : "error", tjGetErrorStr2(h));
  }
  return out;
}

Result<std::string> encode_gray_jpeg(const cv::Mat& gray, int quality) {
  if (gray.empty() || gray.type() != CV_8UC1) {
    return fail(ErrorCode::kInvalidArgument, "jpeg encode: need a non-empty CV_8UC1 image");
  }
  tjhandle tj = tjInitCompress();
  if (tj == nullptr) return fail(ErrorCode::kInternal, "jpeg encode: no TurboJPEG compressor");
  unsigned char* jpeg = nullptr;
  unsigned long jpeg_size = 0;  // NOLINT(google-runtime-int): libturbojpeg's type
  const int rc = tjCompress2(tj, gray.data, gray.cols, static_cast<int>(gray.step), gray.rows,
                             TJPF_GRAY, &jpeg, &jpeg_size, TJSAMP_GRAY, quality, TJFLAG_FASTDCT);
  tjDestroy(tj);
  if (rc != 0 || jpeg == nullptr) {
    tjFree(jpeg);
    return fail(ErrorCode::kInternal, "jpeg encode failed");
  }
  std::string out(reinterpret_cast<const char*>(jpeg), jpeg_size);
  tjFree(jpeg);
  return out;
}

}  // namespace vn::capture
