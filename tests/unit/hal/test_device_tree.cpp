#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>

#include "hal/device_tree.hpp"
#include "hal/fake_v4l2.hpp"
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

TEST(V4l2QueryCaps, AnswersFromTheFakeNodeAndFailsLikeTheKernelElsewhere) {
  auto cam = std::make_shared<FakeCamera>();
  cam->path = "/x/video0";
  cam->driver = "uvcvideo";
  cam->card = "Cam";
  cam->bus_info = "usb-1";
  cam->device_caps = kCapVideoCapture | kCapStreaming;
  FakeV4l2Device dev(cam);
  auto caps = query_caps(dev, "/x/video0");
  ASSERT_TRUE(caps) << caps.error().describe();
  EXPECT_EQ(caps->driver, "uvcvideo");
  EXPECT_EQ(caps->card, "Cam");
  EXPECT_EQ(caps->bus_info, "usb-1");
  EXPECT_EQ(caps->capabilities, kCapVideoCapture | kCapStreaming);  // device_caps, not the union
  EXPECT_EQ(cam->open_fds, 0);                                      // opened and closed again
  EXPECT_EQ(query_caps(dev, "/x/video1").error().code, ErrorCode::kNotFound);
  cam->unplug();
  EXPECT_EQ(query_caps(dev, "/x/video0").error().code, ErrorCode::kNotFound);
}

TEST(V4l2QueryCaps, RealSyscallsOnARegularFileAreNotAVideoNode) {
  const fs::path p = fs::temp_directory_path() / "vn_not_a_video_node";
  std::ofstream(p) << "x";
  auto dev = make_system_v4l2_device();
  auto caps = query_caps(*dev, p.string());
  ASSERT_FALSE(caps);
  EXPECT_EQ(caps.error().code, ErrorCode::kIo);
  EXPECT_NE(caps.error().message.find("VIDIOC_QUERYCAP"), std::string::npos)
      << caps.error().message;
  fs::remove(p);
  EXPECT_EQ(query_caps(*dev, p.string()).error().code, ErrorCode::kNotFound);
}

}  // namespace
}  // namespace vn::hal
