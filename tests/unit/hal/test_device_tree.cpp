#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>

#include "hal/device_tree.hpp"
#include "hal/v4l2.hpp"

namespace vn::hal {
namespace {

namespace fs = std::filesystem;

class DeviceTreeTest : public ::testing::Test {
 protected:
  void SetUp() override {
    root_ = fs::temp_directory_path() /
            ("vn_dt_" + std::to_string(::testing::UnitTest::GetInstance()->random_seed()) + "_" +
             ::testing::UnitTest::GetInstance()->current_test_info()->name());
    fs::remove_all(root_);
    fs::create_directories(root_ / "dev");
    fs::create_directories(root_ / "etc/ados");
  }
  void TearDown() override { fs::remove_all(root_); }
  void touch(const std::string& rel, const std::string& content = "") {
    fs::create_directories((root_ / rel).parent_path());
    std::ofstream(root_ / rel) << content;
  }
  fs::path root_;
};

TEST_F(DeviceTreeTest, ResolvesUnderRoot) {
  DeviceTree tree(root_);
  EXPECT_EQ(tree.resolve("/dev/video0"), root_ / "dev/video0");
  EXPECT_EQ(DeviceTree("/").resolve("/dev/video0"), fs::path("/dev/video0"));
  EXPECT_EQ(tree.to_system(root_ / "dev/video0").value(), "/dev/video0");
  EXPECT_FALSE(tree.to_system("/somewhere/else").has_value());
}

TEST_F(DeviceTreeTest, ReadsFilesAndLines) {
  touch("etc/ados/profile.conf", "profile=drone\n");
  touch("sys/class/video4linux/video0/name", "unicam-image  \n");
  DeviceTree tree(root_);
  EXPECT_EQ(*tree.read_text("/etc/ados/profile.conf"), "profile=drone\n");
  EXPECT_EQ(*tree.read_line("/sys/class/video4linux/video0/name"), "unicam-image");
  auto missing = tree.read_text("/etc/ados/nope");
  ASSERT_FALSE(missing);
  EXPECT_EQ(missing.error().code, ErrorCode::kNotFound);
  EXPECT_NE(missing.error().message.find("/etc/ados/nope"), std::string::npos);
}

TEST_F(DeviceTreeTest, ListsNaturallySorted) {
  for (const char* n : {"video10", "video2", "video0", "i2c-1", "ttyS0"})
    touch(std::string("dev/") + n);
  DeviceTree tree(root_);
  const auto videos = tree.list("/dev", "video");
  ASSERT_EQ(videos.size(), 3u);
  EXPECT_EQ(videos[0], "/dev/video0");
  EXPECT_EQ(videos[1], "/dev/video2");
  EXPECT_EQ(videos[2], "/dev/video10");
  EXPECT_TRUE(tree.list("/nonexistent").empty());
}

TEST_F(DeviceTreeTest, CanonicalFollowsSymlinksInsideRoot) {
  touch("dev/ttyAMA0");
  fs::create_symlink("/dev/ttyAMA0", root_ / "dev/serial0");  // absolute target, like udev
  fs::create_symlink("ttyAMA0", root_ / "dev/serial1");       // relative target
  DeviceTree tree(root_);
  EXPECT_EQ(tree.canonical("/dev/serial0"), "/dev/ttyAMA0");
  EXPECT_EQ(tree.canonical("/dev/serial1"), "/dev/ttyAMA0");
  EXPECT_EQ(tree.canonical("/dev/ttyAMA0"), "/dev/ttyAMA0");
  EXPECT_TRUE(tree.exists("/dev/serial0"));
}

TEST(FakeVideoDeviceQuery, UnknownNodeFailsLikeTheIoctl) {
  FakeVideoDeviceQuery q;
  q.set("/x/video0", VideoCaps{"uvcvideo", "Cam", "usb-1", kCapVideoCapture | kCapStreaming});
  EXPECT_EQ(q.query_caps("/x/video0")->driver, "uvcvideo");
  EXPECT_EQ(q.query_caps("/x/video1").error().code, ErrorCode::kIo);
}

TEST(LinuxVideoDeviceQuery, RegularFileIsNotAVideoNode) {
  const fs::path p = fs::temp_directory_path() / "vn_not_a_video_node";
  std::ofstream(p) << "x";
  LinuxVideoDeviceQuery q;
  auto caps = q.query_caps(p.string());
  ASSERT_FALSE(caps);
  EXPECT_EQ(caps.error().code, ErrorCode::kIo);
  fs::remove(p);
}

}  // namespace
}  // namespace vn::hal
