// V4L2 source through the fake device (hal/fake_v4l2.hpp): negotiation, mmap
// streaming, conversions, timestamp rules, drops, controls, unplug and recovery. No real camera
// is involved anywhere in this file.
#include <gtest/gtest.h>
#include <turbojpeg.h>

#include <opencv2/core.hpp>

#include "capture/v4l2_source.hpp"
#include "hal/fake_v4l2.hpp"

namespace vn::capture {
namespace {

using hal::FakeCamera;
using hal::FakeFormat;
using hal::FakeV4l2Device;

constexpr int64_t kT0 = 1000 * kNsPerSec;
constexpr int64_t kPeriod = kNsPerSec / 30;

struct Rig {
  std::shared_ptr<FakeCamera> cam = std::make_shared<FakeCamera>();
  FakeClock clock{kT0};
  std::unique_ptr<V4l2Source> src;

  void make(V4l2Options o = {}) {
    src = std::make_unique<V4l2Source>(std::move(o), std::make_unique<FakeV4l2Device>(cam), &clock,
                                       [this](int64_t ns) { clock.advance_ns(ns); });
  }
};

cv::Mat pattern(int w, int h, int salt) {
  cv::Mat m(h, w, CV_8UC1);
  for (int y = 0; y < h; ++y) {
    for (int x = 0; x < w; ++x) {
      m.at<uint8_t>(y, x) = static_cast<uint8_t>((x * 3 + y * 5 + salt) & 0xFF);
    }
  }
  return m;
}

std::vector<uint8_t> yuyv_payload(const cv::Mat& y_plane, int padding) {
  const int stride = 2 * y_plane.cols + padding;
  std::vector<uint8_t> buf(static_cast<size_t>(stride * y_plane.rows), 0x80);
  for (int y = 0; y < y_plane.rows; ++y) {
    for (int x = 0; x < y_plane.cols; ++x) {
      buf[static_cast<size_t>(y * stride + 2 * x)] = y_plane.at<uint8_t>(y, x);
      buf[static_cast<size_t>(y * stride + 2 * x + 1)] = static_cast<uint8_t>(x + y);
    }
  }
  return buf;
}

Frame expect_frame(V4l2Source& src) {
  auto r = src.next(10);
  EXPECT_TRUE(r) << (r ? "" : r.error().describe());
  if (!r || !r->has_value()) {
    ADD_FAILURE() << "no frame";
    return {};
  }
  return std::move(**r);
}

TEST(V4l2Probe, ReportsCapabilitiesAndFormats) {
  auto cam = std::make_shared<FakeCamera>();
  cam->formats = {FakeFormat{V4L2_PIX_FMT_MJPEG, {{640, 480}}},
                  FakeFormat{V4L2_PIX_FMT_YUYV, {{640, 480}}}};
  FakeV4l2Device dev(cam);
  auto p = probe_v4l2(dev, "/dev/video0");
  ASSERT_TRUE(p) << p.error().describe();
  EXPECT_EQ(p->driver, "fakecam");
  EXPECT_EQ(p->card, "Fake Camera");
  EXPECT_TRUE(p->video_capture);
  EXPECT_TRUE(p->streaming);
  EXPECT_EQ(p->fourccs, (std::vector<std::string>{"MJPG", "YUYV"}));
  EXPECT_EQ(cam->open_fds, 0);
  auto missing = probe_v4l2(dev, "/dev/video7");
  ASSERT_FALSE(missing);
  EXPECT_EQ(missing.error().code, ErrorCode::kNotFound);
}

TEST(V4l2Source, PrefersCheapestFormatAndReportsWhatTheCameraGave) {
  Rig rig;
  rig.cam->formats = {FakeFormat{V4L2_PIX_FMT_MJPEG, {{1280, 720}, {640, 480}}},
                      FakeFormat{V4L2_PIX_FMT_YUYV, {{640, 480}, {320, 240}}}};
  rig.cam->rates = {30.0, 15.0};
  V4l2Options o;
  o.width = 800;
  o.height = 600;
  o.fps = 25.0;
  rig.make(o);
  ASSERT_TRUE(rig.src->open());
  const NegotiatedFormat f = rig.src->format();
  EXPECT_EQ(f.pixel_format, PixelFormat::kYuyv);  // GREY absent, YUYV before MJPEG
  EXPECT_EQ(f.fourcc, "YUYV");
  EXPECT_EQ(f.width, 640);
  EXPECT_EQ(f.height, 480);
  EXPECT_DOUBLE_EQ(f.fps, 30.0);
  EXPECT_NE(f.warning.find("asked 800x600, camera gives 640x480"), std::string::npos) << f.warning;
  EXPECT_NE(f.warning.find("asked 25 Hz, camera gives 30 Hz"), std::string::npos) << f.warning;
  EXPECT_TRUE(rig.cam->streaming);
  EXPECT_EQ(rig.cam->bufs.size(), 4u);
  EXPECT_EQ(rig.cam->queued.size(), 4u);
  EXPECT_EQ(rig.cam->mapped, 4);
}

TEST(V4l2Source, RefusesACameraWithNoUsableFormat) {
  Rig rig;
  rig.cam->formats = {FakeFormat{V4L2_PIX_FMT_RGB24, {{640, 480}}}};
  rig.make();
  auto s = rig.src->open();
  ASSERT_FALSE(s);
  EXPECT_NE(s.error().message.find("RGB3"), std::string::npos) << s.error().message;
  EXPECT_EQ(rig.cam->open_fds, 0);  // nothing leaked on the failed open
  EXPECT_EQ(rig.cam->mapped, 0);
}

TEST(V4l2Source, MissingDeviceIsNotFound) {
  Rig rig;
  V4l2Options o;
  o.device = "/dev/video3";
  rig.make(o);
  auto s = rig.src->open();
  ASSERT_FALSE(s);
  EXPECT_EQ(s.error().code, ErrorCode::kNotFound);
}

TEST(V4l2Source, YuyvWithPaddedRowsStreamsBitExactLumaAndRequeues) {
  Rig rig;
  rig.cam->formats = {FakeFormat{V4L2_PIX_FMT_YUYV, {{64, 48}}}};
  rig.cam->row_padding = 16;
  V4l2Options o;
  o.width = 64;
  o.height = 48;
  o.camera_id = 1;
  rig.make(o);
  ASSERT_TRUE(rig.src->open());
  for (int i = 0; i < 10; ++i) {  // more frames than buffers: each must come back to the queue
    const cv::Mat y = pattern(64, 48, i);
    ASSERT_TRUE(rig.cam->produce(yuyv_payload(y, 16), kT0 + i * kPeriod));
    const Frame f = expect_frame(*rig.src);
    EXPECT_EQ(f.t_exposure_ns, kT0 + i * kPeriod - (kT0 + i * kPeriod) % 1000);  // µs timeval
    EXPECT_EQ(f.seq, static_cast<uint64_t>(i));
    EXPECT_EQ(f.camera_id, 1);
    ASSERT_EQ(f.gray.type(), CV_8UC1);
    EXPECT_EQ(cv::countNonZero(f.gray != y), 0) << "frame " << i;
    EXPECT_EQ(rig.cam->queued.size(), 4u);
  }
  EXPECT_EQ(rig.src->format().timestamp_source, TimestampSource::kStartOfExposure);
  EXPECT_EQ(rig.src->stats().frames, 10u);
  EXPECT_EQ(rig.src->stats().dropped, 0u);
  // Nothing ready: a timeout, not an error.
  auto none = rig.src->next(5);
  ASSERT_TRUE(none);
  EXPECT_FALSE(none->has_value());
}

TEST(V4l2Source, GreyStreamsBitExact) {
  Rig rig;
  rig.cam->formats = {FakeFormat{V4L2_PIX_FMT_YUYV, {{32, 24}}},
                      FakeFormat{V4L2_PIX_FMT_GREY, {{32, 24}}}};
  V4l2Options o;
  o.width = 32;
  o.height = 24;
  rig.make(o);
  ASSERT_TRUE(rig.src->open());
  EXPECT_EQ(rig.src->format().pixel_format, PixelFormat::kGrey);
  const cv::Mat img = pattern(32, 24, 77);
  rig.cam->produce(std::vector<uint8_t>(img.datastart, img.dataend), kT0);
  const Frame f = expect_frame(*rig.src);
  EXPECT_EQ(cv::countNonZero(f.gray != img), 0);
}

TEST(V4l2Source, MjpegFramesDecodeToGray) {
  Rig rig;
  rig.cam->formats = {FakeFormat{V4L2_PIX_FMT_MJPEG, {{64, 48}}}};
  V4l2Options o;
  o.width = 64;
  o.height = 48;
  rig.make(o);
  ASSERT_TRUE(rig.src->open());
  cv::Mat img(48, 64, CV_8UC1);
  for (int y = 0; y < 48; ++y) {
    for (int x = 0; x < 64; ++x) img.at<uint8_t>(y, x) = static_cast<uint8_t>(60 + x + y);
  }
  tjhandle h = tjInitCompress();
  unsigned char* jpeg = nullptr;
  unsigned long size = 0;
  ASSERT_EQ(tjCompress2(h, img.data, 64, 64, 48, TJPF_GRAY, &jpeg, &size, TJSAMP_GRAY, 100, 0), 0);
  std::vector<uint8_t> payload(jpeg, jpeg + size);
  tjFree(jpeg);
  tjDestroy(h);
  rig.cam->produce(payload, kT0);
  const Frame f = expect_frame(*rig.src);
  ASSERT_EQ(f.gray.cols, 64);
  double mx = 0;
  cv::minMaxLoc(cv::abs(cv::Mat_<int>(f.gray) - cv::Mat_<int>(img)), nullptr, &mx);
  EXPECT_LE(mx, 2.0);  // quality-100 grayscale JPEG of a ramp: rounding only
  // A corrupt (truncated) frame is discarded and counted, the buffer still goes back.
  payload.resize(payload.size() / 3);
  rig.cam->produce(payload, kT0 + kPeriod);
  auto r = rig.src->next(5);
  ASSERT_TRUE(r);
  EXPECT_FALSE(r->has_value());
  EXPECT_EQ(rig.src->stats().decode_errors, 1u);
  EXPECT_EQ(rig.cam->queued.size(), 4u);
}

TEST(V4l2Source, EndOfFrameStampsAreCorrectedByTheManualExposure) {
  Rig rig;
  rig.cam->formats = {FakeFormat{V4L2_PIX_FMT_GREY, {{8, 8}}}};
  rig.cam->timestamp_flags = V4L2_BUF_FLAG_TIMESTAMP_MONOTONIC | V4L2_BUF_FLAG_TSTAMP_SRC_EOF;
  V4l2Options o;
  o.width = 8;
  o.height = 8;
  o.exposure_100us = 50;            // 5 ms
  o.eof_readout_ns = 2 * kNsPerMs;  // plus 2 ms readout
  rig.make(o);
  ASSERT_TRUE(rig.src->open());
  EXPECT_EQ(rig.cam->controls[V4L2_CID_EXPOSURE_AUTO].value, V4L2_EXPOSURE_MANUAL);
  EXPECT_EQ(rig.cam->controls[V4L2_CID_EXPOSURE_ABSOLUTE].value, 50);
  rig.cam->produce(std::vector<uint8_t>(64, 1), kT0);
  const Frame f = expect_frame(*rig.src);
  EXPECT_EQ(f.t_exposure_ns, kT0 - 7 * kNsPerMs);
  EXPECT_EQ(rig.src->format().timestamp_source, TimestampSource::kEndOfFrameCorrected);
}

TEST(V4l2Source, EndOfFrameWithoutKnownExposureIsReportedUncorrected) {
  Rig rig;
  rig.cam->formats = {FakeFormat{V4L2_PIX_FMT_GREY, {{8, 8}}}};
  rig.cam->timestamp_flags = V4L2_BUF_FLAG_TIMESTAMP_MONOTONIC | V4L2_BUF_FLAG_TSTAMP_SRC_EOF;
  V4l2Options o;
  o.width = 8;
  o.height = 8;
  rig.make(o);
  ASSERT_TRUE(rig.src->open());
  rig.cam->produce(std::vector<uint8_t>(64, 1), kT0);
  EXPECT_EQ(expect_frame(*rig.src).t_exposure_ns, kT0);
  EXPECT_EQ(rig.src->format().timestamp_source, TimestampSource::kEndOfFrame);
}

TEST(V4l2Source, NonMonotonicDriverStampsFallBackToDequeueTimeWithAWarning) {
  Rig rig;
  rig.cam->formats = {FakeFormat{V4L2_PIX_FMT_GREY, {{8, 8}}}};
  rig.cam->timestamp_flags = V4L2_BUF_FLAG_TIMESTAMP_COPY;
  V4l2Options o;
  o.width = 8;
  o.height = 8;
  rig.make(o);
  ASSERT_TRUE(rig.src->open());
  rig.clock.set_ns(kT0 + 123 * kNsPerMs);
  rig.cam->produce(std::vector<uint8_t>(64, 1), 42);  // a stamp on some other clock
  EXPECT_EQ(expect_frame(*rig.src).t_exposure_ns, kT0 + 123 * kNsPerMs);
  EXPECT_EQ(rig.src->format().timestamp_source, TimestampSource::kDequeueTime);
  EXPECT_NE(rig.src->format().warning.find("no monotonic"), std::string::npos);
}

TEST(V4l2Source, FramesWithNoFreeBufferAreCountedAsDrops) {
  Rig rig;
  rig.cam->formats = {FakeFormat{V4L2_PIX_FMT_GREY, {{8, 8}}}};
  V4l2Options o;
  o.width = 8;
  o.height = 8;
  o.buffer_count = 2;
  rig.make(o);
  ASSERT_TRUE(rig.src->open());
  // The consumer stalls while the camera captures 6 frames: only 2 buffers were queued.
  int captured = 0;
  for (int i = 0; i < 6; ++i) {
    captured +=
        rig.cam->produce(std::vector<uint8_t>(64, static_cast<uint8_t>(i)), kT0 + i * kPeriod);
  }
  EXPECT_EQ(captured, 2);
  EXPECT_EQ(expect_frame(*rig.src).seq, 0u);
  EXPECT_EQ(expect_frame(*rig.src).seq, 1u);
  rig.cam->produce(std::vector<uint8_t>(64, 9), kT0 + 6 * kPeriod);  // driver seq 6
  const Frame f = expect_frame(*rig.src);
  EXPECT_EQ(f.seq, 6u);
  EXPECT_EQ(f.gray.at<uint8_t>(0, 0), 9);
  EXPECT_EQ(rig.src->stats().dropped, 4u);
}

TEST(V4l2Source, BackwardsDriverStampIsRejectedNotDelivered) {
  Rig rig;
  rig.cam->formats = {FakeFormat{V4L2_PIX_FMT_GREY, {{8, 8}}}};
  V4l2Options o;
  o.width = 8;
  o.height = 8;
  rig.make(o);
  ASSERT_TRUE(rig.src->open());
  rig.cam->produce(std::vector<uint8_t>(64, 1), kT0 + kPeriod);
  expect_frame(*rig.src);
  rig.cam->produce(std::vector<uint8_t>(64, 2), kT0);  // earlier than the last one
  auto r = rig.src->next(5);
  ASSERT_TRUE(r);
  EXPECT_FALSE(r->has_value());
  EXPECT_EQ(rig.src->stats().timestamp_rejects, 1u);
  rig.cam->produce(std::vector<uint8_t>(64, 3), kT0 + 2 * kPeriod);
  const Frame f = expect_frame(*rig.src);
  EXPECT_EQ(f.gray.at<uint8_t>(0, 0), 3);
  EXPECT_EQ(f.seq, 2u);  // the hole stays visible
}

TEST(V4l2Source, ControlsAreRangeCheckedAndApplied) {
  Rig rig;
  rig.cam->formats = {FakeFormat{V4L2_PIX_FMT_GREY, {{8, 8}}}};
  V4l2Options o;
  o.width = 8;
  o.height = 8;
  o.gain = 40;
  rig.make(o);
  ASSERT_TRUE(rig.src->open());
  EXPECT_EQ(rig.cam->controls[V4L2_CID_GAIN].value, 40);
  auto bad = rig.src->set_gain(300);
  ASSERT_FALSE(bad);
  EXPECT_EQ(bad.error().code, ErrorCode::kOutOfRange);
  EXPECT_EQ(rig.cam->controls[V4L2_CID_GAIN].value, 40);
  ASSERT_TRUE(rig.src->set_gain(100));
  EXPECT_EQ(rig.cam->controls[V4L2_CID_GAIN].value, 100);
  auto g = rig.src->get_control(V4L2_CID_GAIN);
  ASSERT_TRUE(g);
  EXPECT_EQ(*g, 100);
  auto unknown = rig.src->set_control(V4L2_CID_HUE, 1);
  ASSERT_FALSE(unknown);
  EXPECT_EQ(unknown.error().code, ErrorCode::kNotFound);
  rig.cam->controls[V4L2_CID_GAIN].flags = V4L2_CTRL_FLAG_DISABLED;
  EXPECT_FALSE(rig.src->set_gain(50));
}

TEST(V4l2Source, UnplugIsAGapNotACrashAndTheCameraIsReopenedWithBackoff) {
  Rig rig;
  rig.cam->formats = {FakeFormat{V4L2_PIX_FMT_GREY, {{8, 8}}}};
  V4l2Options o;
  o.width = 8;
  o.height = 8;
  o.gain = 77;
  o.reopen_backoff_initial_ms = 100;
  o.reopen_backoff_max_ms = 400;
  rig.make(o);
  ASSERT_TRUE(rig.src->open());
  for (int i = 0; i < 3; ++i) {
    rig.cam->produce(std::vector<uint8_t>(64, 1), kT0 + i * kPeriod);
    expect_frame(*rig.src);
  }
  rig.clock.set_ns(kT0 + 3 * kPeriod);
  rig.cam->unplug();
  auto r = rig.src->next(10);
  ASSERT_TRUE(r) << r.error().describe();
  EXPECT_FALSE(r->has_value());
  EXPECT_FALSE(rig.src->streaming());
  EXPECT_EQ(rig.cam->mapped, 0);    // every buffer unmapped
  EXPECT_EQ(rig.cam->open_fds, 0);  // and the fd closed

  // While unplugged: attempts are paced (the sleeper advances the fake clock), never errors.
  const int opens_before = rig.cam->opens;
  for (int i = 0; i < 40; ++i) {
    auto w = rig.src->next(50);
    ASSERT_TRUE(w);
    EXPECT_FALSE(w->has_value());
  }
  EXPECT_EQ(rig.cam->opens, opens_before);  // open() of a missing node fails before counting
  // 40 × 50 ms = 2 s of waiting with a backoff 100, 200, 400, 400, ... ms: few attempts.
  EXPECT_GE(rig.clock.now_ns(), kT0 + 3 * kPeriod + 2 * kNsPerSec - kNsPerMs);

  rig.cam->replug();
  rig.cam->controls[V4L2_CID_GAIN].value = 0;  // a fresh device forgets its settings
  bool reopened = false;
  for (int i = 0; i < 20 && !reopened; ++i) {
    ASSERT_TRUE(rig.src->next(100));
    reopened = rig.src->streaming();
  }
  ASSERT_TRUE(reopened);
  EXPECT_EQ(rig.src->stats().reopen_count, 1u);
  EXPECT_EQ(rig.cam->controls[V4L2_CID_GAIN].value, 77);  // settings re-applied
  const int64_t t_back = rig.clock.now_ns();
  rig.cam->produce(std::vector<uint8_t>(64, 5), t_back);  // driver seq restarts at 0
  const Frame f = expect_frame(*rig.src);
  EXPECT_EQ(f.t_exposure_ns, t_back - t_back % 1000);
  // The consumer sees a gap sized from the outage (~2.4 s at 30 Hz ≈ 70 frames).
  const auto gap = static_cast<int64_t>(f.seq) - 2;
  const int64_t expect = (t_back - (kT0 + 2 * kPeriod)) * 30 / kNsPerSec;
  EXPECT_NEAR(static_cast<double>(gap), static_cast<double>(expect), 1.0);
  EXPECT_GE(rig.src->stats().dropped, static_cast<uint64_t>(expect - 2));
}

TEST(V4l2Source, CloseReleasesEverythingAndCanReopen) {
  Rig rig;
  rig.cam->formats = {FakeFormat{V4L2_PIX_FMT_GREY, {{8, 8}}}};
  V4l2Options o;
  o.width = 8;
  o.height = 8;
  rig.make(o);
  ASSERT_TRUE(rig.src->open());
  rig.src->close();
  EXPECT_EQ(rig.cam->mapped, 0);
  EXPECT_EQ(rig.cam->open_fds, 0);
  EXPECT_FALSE(rig.cam->streaming);
  EXPECT_TRUE(rig.cam->bufs.empty());
  auto r = rig.src->next(1);
  EXPECT_FALSE(r);  // closed by the caller: an error, not a silent reopen
  ASSERT_TRUE(rig.src->open());
  EXPECT_TRUE(rig.cam->streaming);
}

}  // namespace
}  // namespace vn::capture
