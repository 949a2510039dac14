#include <gtest/gtest.h>

#include "vio/engine.hpp"

namespace vn::vio {
namespace {

TEST(VioEngine, RejectsNonPositiveFocalLength) {
  CameraCalibration camera;
  camera.fx = 0.0;
  auto engine = VioEngine::create(VioOptions{}, camera);
  ASSERT_FALSE(engine.has_value());
  EXPECT_NE(engine.error().message.find("focal"), std::string::npos);
}

TEST(VioEngine, ResetCountsUp) {
  auto engine = VioEngine::create(VioOptions{}, CameraCalibration{});
  ASSERT_TRUE(engine.has_value());
  EXPECT_EQ(engine->reset_counter(), 0);
  engine->reset();
  EXPECT_EQ(engine->reset_counter(), 1);
}

}  // namespace
}  // namespace vn::vio
