// Calibration output stays inside the data dir: the runner refuses any camchain file name with a
// directory part before it does any work, and nothing appears outside the data dir. A bundle's
// PNGs are size-checked from their header before any pixel buffer is allocated.
#include <gtest/gtest.h>
#include <unistd.h>

#include <filesystem>
#include <opencv2/imgcodecs.hpp>
#include <string>
#include <vector>

#include "calibration/runner.hpp"

namespace vn::calibration {
namespace {

namespace fs = std::filesystem;

TEST(CalibrationPaths, FileNamesWithADirectoryPartAreRefused) {
  const fs::path root = fs::temp_directory_path() / ("vn-sec-calib-" + std::to_string(::getpid()));
  fs::remove_all(root);
  const fs::path data = root / "data";
  CalibrationInput input;  // never reached: the name is checked first
  for (const std::string name : {"../escape.yaml", "sub/camchain.yaml", "/tmp/vn-sec-abs.yaml",
                                 "..", ".", "", "./camchain.yaml"}) {
    RunnerOptions o;
    o.data_dir = data;
    o.camchain_filename = name;
    auto r = run_calibration(input, o, nullptr);
    ASSERT_FALSE(r) << name;
    EXPECT_EQ(r.error().code, ErrorCode::kInvalidArgument) << name;
    EXPECT_NE(r.error().message.find("camchain_filename"), std::string::npos) << r.error().message;
  }
  EXPECT_FALSE(fs::exists(root / "escape.yaml"));
  EXPECT_FALSE(fs::exists("/tmp/vn-sec-abs.yaml"));
  EXPECT_FALSE(fs::exists(data)) << "a refused run must not even create the data dir";
  fs::remove_all(root);
}

TEST(CalibrationPaths, PlainNamesPassTheCheck) {
  // With a plain name the runner gets past the path check to the input checks.
  RunnerOptions o;
  o.data_dir = fs::temp_directory_path() / "vn-sec-unused";
  for (const std::string name : {"camchain.yaml", "camchain-2.yaml", "...yaml"}) {
    o.camchain_filename = name;
    auto r = run_calibration(CalibrationInput{}, o, nullptr);
    ASSERT_FALSE(r);
    EXPECT_EQ(r.error().message, "bundle.frames: no frames") << name;
  }
}

TEST(CalibrationPaths, TheBundleCarriesNoPath) {
  // Keys naming a file are ignored: the bundle format has no way to choose where output goes.
  auto b = parse_bundle_json(R"({"frames": [], "camchain_path": "/etc/passwd", "data_dir": "/"})");
  ASSERT_TRUE(b) << b.error().message;
  EXPECT_TRUE(b->frames.empty());
}

// A PNG whose IHDR claims w x h (the rest of the file is a valid small image's).
std::string png_claiming(uint32_t w, uint32_t h) {
  std::vector<uint8_t> buf;
  cv::imencode(".png", cv::Mat(24, 32, CV_8UC1, cv::Scalar(128)), buf);
  std::string s(buf.begin(), buf.end());
  for (int k = 0; k < 4; ++k) {
    s[static_cast<size_t>(16 + k)] = static_cast<char>((w >> (24 - 8 * k)) & 0xFF);
    s[static_cast<size_t>(20 + k)] = static_cast<char>((h >> (24 - 8 * k)) & 0xFF);
  }
  return s;
}

TEST(CalibrationInputLimits, HugeOrNonPngImagesAreRefusedBeforeDecoding) {
  RunnerOptions o;
  o.estimate_timeshift = false;
  struct Case {
    std::string png;
    std::string expect;
  };
  const std::vector<Case> cases = {
      {png_claiming(20000, 20000), "20000x20000 px is outside 1..4096"},
      {png_claiming(4097, 10), "4097x10 px"},
      {png_claiming(0, 10), "0x10 px"},
      {"GIF89a not a png at all, long enough to have a header", "no PNG header"},
  };
  for (const auto& c : cases) {
    CalibrationInput in;
    in.frames.push_back({1000, c.png, cv::Mat()});
    auto r = run_calibration(in, o, nullptr);
    ASSERT_FALSE(r) << c.expect;
    EXPECT_NE(r.error().message.find("bundle.frames[0].png"), std::string::npos)
        << r.error().message;
    EXPECT_NE(r.error().message.find(c.expect), std::string::npos) << r.error().message;
  }
  // The unmodified image passes the header check and is decoded (the run then fails later, on the
  // board, which proves decoding happened).
  CalibrationInput in;
  in.frames.push_back({1000, png_claiming(32, 24), cv::Mat()});
  auto r = run_calibration(in, o, nullptr);
  ASSERT_FALSE(r);
  EXPECT_EQ(r.error().message.find("png"), std::string::npos) << r.error().message;
}

}  // namespace
}  // namespace vn::calibration
