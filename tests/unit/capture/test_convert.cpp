// Wire-format conversions: GREY and YUYV bit-exact, MJPEG against the decoder's own luma plane
// (bit-exact) and against the source image (bounded JPEG loss).
#include <gtest/gtest.h>
#include <turbojpeg.h>

#include <opencv2/core.hpp>
#include <vector>

#include "capture/convert.hpp"

namespace vn::capture {
namespace {

cv::Mat pattern(int w, int h, int salt) {
  cv::Mat m(h, w, CV_8UC1);
  for (int y = 0; y < h; ++y) {
    for (int x = 0; x < w; ++x) {
      m.at<uint8_t>(y, x) = static_cast<uint8_t>((x * 7 + y * 13 + salt + (x * y) % 11) & 0xFF);
    }
  }
  return m;
}

int max_abs_diff(const cv::Mat& a, const cv::Mat& b) {
  double mx = 0;
  cv::minMaxLoc(cv::abs(cv::Mat_<int>(a) - cv::Mat_<int>(b)), nullptr, &mx);
  return static_cast<int>(mx);
}

TEST(Convert, GreyWithRowPaddingIsBitExact) {
  const int w = 64;
  const int h = 48;
  const int stride = 72;
  const cv::Mat src = pattern(w, h, 3);
  std::vector<uint8_t> buf(static_cast<size_t>(stride * h), 0xEE);  // padding must not leak
  for (int y = 0; y < h; ++y) {
    std::memcpy(buf.data() + y * stride, src.ptr<uint8_t>(y), static_cast<size_t>(w));
  }
  auto out = grey_to_gray(buf, w, h, stride);
  ASSERT_TRUE(out) << out.error().describe();
  ASSERT_EQ(out->type(), CV_8UC1);
  EXPECT_EQ(cv::countNonZero(*out != src), 0);
  // Unpadded path (single memcpy).
  std::vector<uint8_t> tight(src.datastart, src.dataend);
  auto out2 = grey_to_gray(tight, w, h, w);
  ASSERT_TRUE(out2);
  EXPECT_EQ(cv::countNonZero(*out2 != src), 0);
  // The output owns its pixels: changing the driver buffer afterwards does not change it.
  tight[0] = static_cast<uint8_t>(tight[0] + 1);
  EXPECT_EQ(out2->at<uint8_t>(0, 0), src.at<uint8_t>(0, 0));
}

TEST(Convert, GreyRejectsShortBufferAndBadStride) {
  std::vector<uint8_t> buf(100);
  EXPECT_FALSE(grey_to_gray(buf, 16, 16, 16));
  EXPECT_FALSE(grey_to_gray(buf, 10, 10, 9));
  EXPECT_TRUE(grey_to_gray(buf, 10, 10, 10));
}

TEST(Convert, YuyvTakesTheLumaPlaneBitExact) {
  const int w = 32;
  const int h = 20;
  const int stride = 2 * w + 8;
  const cv::Mat y_plane = pattern(w, h, 5);
  const cv::Mat chroma = pattern(w, h, 101);  // U at even x, V at odd x
  std::vector<uint8_t> buf(static_cast<size_t>(stride * h), 0x80);
  for (int y = 0; y < h; ++y) {
    for (int x = 0; x < w; ++x) {
      buf[static_cast<size_t>(y * stride + 2 * x)] = y_plane.at<uint8_t>(y, x);
      buf[static_cast<size_t>(y * stride + 2 * x + 1)] = chroma.at<uint8_t>(y, x);
    }
  }
  auto out = yuyv_to_gray(buf, w, h, stride);
  ASSERT_TRUE(out) << out.error().describe();
  EXPECT_EQ(cv::countNonZero(*out != y_plane), 0);
  EXPECT_FALSE(yuyv_to_gray(buf, w, h, 2 * w - 2));
  EXPECT_FALSE(yuyv_to_gray(std::span<const uint8_t>(buf).first(100), w, h, stride));
}

std::vector<uint8_t> compress(const cv::Mat& img, int pixel_format, int subsamp, int quality) {
  tjhandle h = tjInitCompress();
  unsigned char* jpeg = nullptr;
  unsigned long size = 0;
  const int rc = tjCompress2(h, img.data, img.cols, static_cast<int>(img.step), img.rows,
                             pixel_format, &jpeg, &size, subsamp, quality, 0);
  EXPECT_EQ(rc, 0) << tjGetErrorStr2(h);
  std::vector<uint8_t> out(jpeg, jpeg + size);
  tjFree(jpeg);
  tjDestroy(h);
  return out;
}

// A smooth image (what JPEG keeps well) with some texture.
cv::Mat smooth(int w, int h) {
  cv::Mat m(h, w, CV_8UC1);
  for (int y = 0; y < h; ++y) {
    for (int x = 0; x < w; ++x) {
      const double v = 128.0 + 60.0 * std::sin(x * 0.11) * std::cos(y * 0.07) + 0.5 * (x - y);
      m.at<uint8_t>(y, x) = cv::saturate_cast<uint8_t>(v);
    }
  }
  return m;
}

TEST(Convert, MjpegGrayDecodeWithinJpegLossOfTheSource) {
  const cv::Mat src = smooth(160, 120);
  const auto jpeg = compress(src, TJPF_GRAY, TJSAMP_GRAY, 100);
  JpegGrayDecoder dec;
  auto out = dec.decode(jpeg, 160, 120);
  ASSERT_TRUE(out) << out.error().describe();
  // Quality 100 grayscale: the only loss is 8-bit DCT coefficient rounding, measured at <= 2
  // grey levels for this image (a broken decoder or a wrong plane differs by tens).
  EXPECT_LE(max_abs_diff(*out, src), 2);
}

TEST(Convert, GrayJpegEncodeOfAStridedViewDecodesBackWithinJpegLoss) {
  const cv::Mat big = smooth(200, 150);
  const cv::Mat view = big(cv::Rect(20, 10, 160, 120));  // not continuous: the stride is honoured
  auto jpeg = encode_gray_jpeg(view, 100);
  ASSERT_TRUE(jpeg) << jpeg.error().describe();
  JpegGrayDecoder dec;
  auto out = dec.decode(
      std::span<const uint8_t>(reinterpret_cast<const uint8_t*>(jpeg->data()), jpeg->size()), 160,
      120);
  ASSERT_TRUE(out) << out.error().describe();
  EXPECT_LE(max_abs_diff(*out, view), 3);  // fast DCT at quality 100
  EXPECT_FALSE(encode_gray_jpeg(cv::Mat(), 70));
  EXPECT_FALSE(encode_gray_jpeg(cv::Mat(8, 8, CV_8UC3), 70));
}

TEST(Convert, MjpegColour422DecodesToExactlyTheLumaPlane) {
  // UVC cameras send YCbCr 4:2:2. Decoding to gray must give the JPEG's Y plane, bit for bit,
  // which TurboJPEG's planar decode exposes independently.
  const int w = 96;
  const int h = 64;
  cv::Mat bgr(h, w, CV_8UC3);
  const cv::Mat a = smooth(w, h);
  const cv::Mat b = pattern(w, h, 9);
  for (int y = 0; y < h; ++y) {
    for (int x = 0; x < w; ++x) {
      bgr.at<cv::Vec3b>(y, x) = {a.at<uint8_t>(y, x), b.at<uint8_t>(y, x),
                                 static_cast<uint8_t>(255 - a.at<uint8_t>(y, x))};
    }
  }
  const auto jpeg = compress(bgr, TJPF_BGR, TJSAMP_422, 90);
  JpegGrayDecoder dec;
  auto gray = dec.decode(jpeg, w, h);
  ASSERT_TRUE(gray) << gray.error().describe();

  tjhandle th = tjInitDecompress();
  std::vector<uint8_t> yuv(static_cast<size_t>(tjBufSizeYUV2(w, 1, h, TJSAMP_422)));
  ASSERT_EQ(tjDecompressToYUV2(th, jpeg.data(), jpeg.size(), yuv.data(), w, 1, h, 0), 0);
  tjDestroy(th);
  const cv::Mat y_plane(h, w, CV_8UC1, yuv.data());  // Y plane first, pitch w (pad 1)
  EXPECT_EQ(cv::countNonZero(*gray != y_plane), 0);
}

TEST(Convert, KnownYuyvBytesGiveKnownGray) {
  // A hand-written 4x2 YUYV frame (Y0 U Y1 V per pixel pair, 2 bytes of row padding): the
  // answer is written out, not computed by the same formula as the input.
  const std::vector<uint8_t> buf{
      10, 128, 20, 64, 30, 200, 40, 1, 0xEE, 0xEE,  // row 0 + padding
      50, 7,   60, 9,  70, 255, 80, 0, 0xEE, 0xEE,  // row 1 + padding
  };
  auto out = yuyv_to_gray(buf, 4, 2, 10);
  ASSERT_TRUE(out) << out.error().describe();
  const uint8_t expected[2][4] = {{10, 20, 30, 40}, {50, 60, 70, 80}};
  for (int y = 0; y < 2; ++y) {
    for (int x = 0; x < 4; ++x) EXPECT_EQ(out->at<uint8_t>(y, x), expected[y][x]) << x << "," << y;
  }
}

TEST(Convert, KnownFlatBlockJpegDecodesExactly) {
  // Four flat 8x8 blocks at quality 100 carry only DC terms with a quantiser of 1, so the
  // decoder must give the block values back exactly: a known answer for the MJPEG path.
  const uint8_t levels[2][2] = {{0, 77}, {200, 255}};
  cv::Mat src(16, 16, CV_8UC1);
  for (int y = 0; y < 16; ++y) {
    for (int x = 0; x < 16; ++x) src.at<uint8_t>(y, x) = levels[y / 8][x / 8];
  }
  const auto jpeg = compress(src, TJPF_GRAY, TJSAMP_GRAY, 100);
  JpegGrayDecoder dec;
  auto out = dec.decode(jpeg, 16, 16);
  ASSERT_TRUE(out) << out.error().describe();
  for (int by = 0; by < 2; ++by) {
    for (int bx = 0; bx < 2; ++bx) {
      EXPECT_EQ(out->at<uint8_t>(by * 8, bx * 8), levels[by][bx]);
      EXPECT_EQ(out->at<uint8_t>(by * 8 + 7, bx * 8 + 7), levels[by][bx]);
    }
  }
  EXPECT_EQ(cv::countNonZero(*out != src), 0);
}

TEST(Convert, MjpegRejectsTruncatedWrongSizeAndGarbage) {
  const cv::Mat src = smooth(64, 48);
  const auto jpeg = compress(src, TJPF_GRAY, TJSAMP_GRAY, 90);
  JpegGrayDecoder dec;
  EXPECT_FALSE(dec.decode(jpeg, 640, 480));  // not the negotiated size
  const std::vector<uint8_t> half(jpeg.begin(), jpeg.begin() + static_cast<long>(jpeg.size() / 2));
  auto trunc = dec.decode(half, 64, 48);
  EXPECT_FALSE(trunc);
  const std::vector<uint8_t> garbage(500, 0x42);
  EXPECT_FALSE(dec.decode(garbage));
  // The decoder is still usable after errors.
  EXPECT_TRUE(dec.decode(jpeg, 64, 48));
}

}  // namespace
}  // namespace vn::capture
