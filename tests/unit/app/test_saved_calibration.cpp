// load_saved_calibration: the one reader of the data dir's camchain.yaml (service and record).
#include <gtest/gtest.h>

#include <filesystem>
#include <string>

#include "app/saved_calibration.hpp"
#include "calibration/camchain.hpp"
#include "core/fs.hpp"

namespace vn::app {
namespace {

namespace fs = std::filesystem;

class SavedCalibration : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = fs::temp_directory_path() /
           (std::string("vn_savedcal_") +
            ::testing::UnitTest::GetInstance()->current_test_info()->name());
    fs::remove_all(dir_);
    fs::create_directories(dir_);
  }
  void TearDown() override { fs::remove_all(dir_); }
  fs::path dir_;
};

TEST_F(SavedCalibration, NoFileIsNoCalibrationNotAnError) {
  auto r = load_saved_calibration(dir_);
  ASSERT_TRUE(r) << r.error().message;
  EXPECT_FALSE(r->has_value());
}

TEST_F(SavedCalibration, BothCamerasComeBackAsRealCalibrations) {
  calibration::Camchain chain;
  for (int i = 0; i < 2; ++i) {
    calibration::CamchainCamera cam;
    cam.calibration.fx = 300.0 + i;
    cam.calibration.fy = 301.0 + i;
    cam.calibration.timeshift_cam_imu_s = 0.004;
    cam.calibration.placeholder = true;  // the file itself is the real thing
    chain.cameras.push_back(cam);
  }
  auto text = calibration::write_camchain(chain);
  ASSERT_TRUE(text) << text.error().message;
  ASSERT_TRUE(write_file_atomic(dir_ / "camchain.yaml", *text));
  auto r = load_saved_calibration(dir_);
  ASSERT_TRUE(r) << r.error().message;
  ASSERT_TRUE(r->has_value());
  ASSERT_EQ((*r)->size(), 2u);
  EXPECT_DOUBLE_EQ((**r)[0].fx, 300.0);
  EXPECT_DOUBLE_EQ((**r)[1].fx, 301.0);
  EXPECT_DOUBLE_EQ((**r)[0].timeshift_cam_imu_s, 0.004);
  EXPECT_FALSE((**r)[0].placeholder);
  EXPECT_FALSE((**r)[1].placeholder);
}

TEST_F(SavedCalibration, ABadFileIsAnErrorNamingIt) {
  ASSERT_TRUE(write_file_atomic(dir_ / "camchain.yaml", "cam0: {intrinsics: [1, 2]}\n"));
  auto r = load_saved_calibration(dir_);
  ASSERT_FALSE(r);
  EXPECT_NE(r.error().message.find("camchain.yaml"), std::string::npos) << r.error().message;
}

}  // namespace
}  // namespace vn::app
