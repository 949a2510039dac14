// Rangefinder: tilt, limits, dropout, noise.
#include <gtest/gtest.h>

#include "sim/range_model.hpp"
#include "sim/simulator.hpp"
#include "sim_test_util.hpp"

namespace vn::sim {
namespace {

Mat3 rolled(double roll) {
  return Eigen::AngleAxisd(roll, Vec3::UnitX()).toRotationMatrix();
}

TEST(SimRange, BeamRangeIsHeightOverCosTilt) {
  const Mat3 r = Eigen::AngleAxisd(0.2, Vec3::UnitY()).toRotationMatrix() * rolled(0.25);
  const double tilt = std::acos(r(2, 2));
  EXPECT_NEAR(true_beam_range_m(Vec3(3, 4, 2.0), r), 2.0 / std::cos(tilt), 1e-12);
  EXPECT_NEAR(true_beam_range_m(Vec3(0, 0, 2.0), Mat3::Identity()), 2.0, 1e-12);
  EXPECT_TRUE(std::isinf(true_beam_range_m(Vec3(0, 0, 2.0), rolled(1.7))));  // beam above horizon
}

TEST(SimRange, TiltedVehicleInTheSimulatorReadsTheSlantRange) {
  test::TempDir dir("range_tilt");
  const double roll = 0.4;
  const auto file = test::write_pose_file(dir.path() / "t.txt", 3.0, 50.0, [&](double) {
    Iso3 T = Iso3::Identity();
    T.linear() = rolled(roll);
    T.translation() = Vec3(0, 0, 2.5);
    return T;
  });
  SimOptions o;
  o.trajectory = "file:" + file.string();
  o.file_attitude = true;
  o.height_m = 2.5;
  o.duration_s = 1.0;
  o.range.noise_std_m = 0.0;
  o.range.dropout_probability = 0.0;
  auto sim = Simulator::create(o);
  ASSERT_TRUE(sim);
  const auto readings = sim->range_until(sim->end_ns());
  ASSERT_EQ(readings.size(), 51U);  // 1 s at 50 Hz, both ends
  for (const auto& r : readings) {
    ASSERT_TRUE(r.valid);
    EXPECT_NEAR(r.range_m, 2.5 / std::cos(roll), 1e-9);
  }
  EXPECT_EQ(readings[1].t_sample_ns - readings[0].t_sample_ns, 20'000'000);
}

TEST(SimRange, OutsideMinMaxIsInvalid) {
  RangeOptions o;
  o.noise_std_m = 0.0;
  o.dropout_probability = 0.0;
  o.min_range_m = 0.5;
  o.max_range_m = 4.0;
  RangeModel model(o, 3);
  EXPECT_FALSE(model.measure(0, Vec3(0, 0, 0.3), Mat3::Identity()).valid);
  EXPECT_TRUE(model.measure(0, Vec3(0, 0, 0.6), Mat3::Identity()).valid);
  EXPECT_TRUE(model.measure(0, Vec3(0, 0, 3.9), Mat3::Identity()).valid);
  // 3.9 m high but tilted 0.5 rad: slant 4.4 m is beyond the max.
  const auto slant = model.measure(0, Vec3(0, 0, 3.9), rolled(0.5));
  EXPECT_FALSE(slant.valid);
  EXPECT_EQ(slant.range_m, 0.0);
  EXPECT_FALSE(model.measure(0, Vec3(0, 0, 1.0), rolled(2.0)).valid);  // upside down
}

TEST(SimRange, DropoutRateAndNoiseStdMatchTheOptions) {
  RangeOptions o;
  o.noise_std_m = 0.02;
  o.dropout_probability = 0.2;
  RangeModel model(o, 11);
  int dropped = 0;
  double sum = 0.0;
  double sum2 = 0.0;
  int valid = 0;
  constexpr int kN = 20000;
  for (int i = 0; i < kN; ++i) {
    const auto r = model.measure(i, Vec3(0, 0, 3.0), Mat3::Identity());
    if (!r.valid) {
      ++dropped;
      continue;
    }
    ++valid;
    sum += r.range_m - 3.0;
    sum2 += (r.range_m - 3.0) * (r.range_m - 3.0);
  }
  EXPECT_NEAR(dropped / static_cast<double>(kN), 0.2, 0.015);
  EXPECT_NEAR(sum / valid, 0.0, 0.001);
  EXPECT_NEAR(std::sqrt(sum2 / valid), 0.02, 0.001);
}

TEST(SimRange, ValidateNamesTheField) {
  RangeOptions o;
  o.min_range_m = 5.0;
  o.max_range_m = 4.0;
  auto s = validate(o, "range");
  ASSERT_FALSE(s);
  EXPECT_NE(s.error().message.find("range.min_range_m"), std::string::npos);
  o = RangeOptions{};
  o.dropout_probability = 1.5;
  s = validate(o, "range");
  ASSERT_FALSE(s);
  EXPECT_NE(s.error().message.find("range.dropout_probability"), std::string::npos);
}

}  // namespace
}  // namespace vn::sim
