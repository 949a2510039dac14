// Video file source: frames come back in order with synthetic stamps from the file's rate, and
// the source says loudly that they are synthetic.
#include <gtest/gtest.h>
#include <unistd.h>

#include <filesystem>
#include <opencv2/imgproc.hpp>
#include <opencv2/videoio.hpp>

#include "capture/video_source.hpp"
#include "core/time.hpp"

namespace vn::capture {
namespace {

TEST(VideoFileSource, SyntheticStampsFromTheFileRateAndALoudWarning) {
  const auto path =
      std::filesystem::temp_directory_path() / fmt::format("vn_capture_video_{}.avi", ::getpid());
  std::vector<cv::Mat> written;
  {
    cv::VideoWriter w(path.string(), cv::CAP_OPENCV_MJPEG,
                      cv::VideoWriter::fourcc('M', 'J', 'P', 'G'), 25.0, cv::Size(64, 48), true);
    ASSERT_TRUE(w.isOpened());
    for (int i = 0; i < 10; ++i) {
      cv::Mat bgr(48, 64, CV_8UC3, cv::Scalar(20 + 20 * i, 20 + 20 * i, 20 + 20 * i));
      for (int x = 0; x < 64; ++x) bgr.col(x) += cv::Scalar(x / 2, x / 2, x / 2);  // smooth ramp
      cv::Mat g;
      cv::cvtColor(bgr, g, cv::COLOR_BGR2GRAY);
      written.push_back(g);
      w.write(bgr);
    }
  }
  VideoFileOptions o;
  o.path = path.string();
  o.start_ns = 5 * kNsPerSec;
  VideoFileSource src(o);
  ASSERT_TRUE(src.open());
  const NegotiatedFormat f = src.format();
  EXPECT_EQ(f.timestamp_source, TimestampSource::kSynthetic);
  EXPECT_NE(f.warning.find("SYNTHETIC"), std::string::npos);
  EXPECT_DOUBLE_EQ(f.fps, 25.0);
  EXPECT_EQ(f.width, 64);
  int n = 0;
  while (true) {
    auto r = src.next(0);
    ASSERT_TRUE(r);
    if (!r->has_value()) break;
    const Frame& fr = **r;
    EXPECT_EQ(fr.seq, static_cast<uint64_t>(n));
    EXPECT_EQ(fr.t_exposure_ns, 5 * kNsPerSec + n * 40 * kNsPerMs);
    ASSERT_EQ(fr.gray.type(), CV_8UC1);
    // MJPEG at OpenCV's default quality: mean error of a few grey levels, far below the 20-level
    // step between frames, so a reordered or repeated frame would fail.
    const double mean_err = cv::mean(
        cv::abs(cv::Mat_<int>(fr.gray) - cv::Mat_<int>(written[static_cast<size_t>(n)])))[0];
    EXPECT_LT(mean_err, 4.0) << "frame " << n;
    ++n;
  }
  EXPECT_EQ(n, 10);
  EXPECT_TRUE(src.exhausted());
  EXPECT_EQ(src.stats().frames, 10u);
  std::filesystem::remove(path);
}

TEST(VideoFileSource, MissingFileIsAnError) {
  VideoFileSource src(VideoFileOptions{"/nonexistent/clip.avi"});
  EXPECT_FALSE(src.open());
  EXPECT_FALSE(src.next(0));
}

}  // namespace
}  // namespace vn::capture
