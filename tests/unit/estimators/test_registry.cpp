// Contract: registry keys equal the classes' ids, and every config mode has a registry entry.
#include <gtest/gtest.h>

#include "estimators/null_estimator.hpp"
#include "estimators/registry.hpp"

namespace vn::estimators {
namespace {

TEST(EstimatorRegistry, EveryModeHasAnEntry) {
  const auto& reg = builtin_registry();
  for (const Mode mode : all_modes()) {
    const auto id = estimator_id_for_mode(mode);
    EXPECT_TRUE(reg.contains(id)) << "mode '" << to_string(mode) << "' maps to unregistered estimator '" << id << "'";
  }
}

TEST(EstimatorRegistry, KeyEqualsClassIdForEveryAvailableEntry) {
  const auto& reg = builtin_registry();
  EstimatorParams params;
  int built = 0;
  for (const auto& id : reg.ids()) {
    if (!reg.available(id)) continue;
    auto made = reg.create(id, params);
    // A factory may refuse these default params (e.g. placeholder intrinsics); if it builds, the
    // id must match. create() itself also enforces this; check the object directly too.
    if (made) {
      EXPECT_EQ((*made)->id(), id);
      ++built;
    }
  }
  EXPECT_GE(built, 1);
  EXPECT_TRUE(reg.available(NullEstimator::kId));
}

TEST(EstimatorRegistry, OffModeBuildsNullEstimator) {
  EstimatorParams params;
  params.config.mode = Mode::kOff;
  auto est = create_for_mode(params);
  ASSERT_TRUE(est.has_value()) << est.error().describe();
  EXPECT_EQ((*est)->id(), "null");
  EXPECT_EQ((*est)->state(), EstimatorState::kOff);
}

TEST(EstimatorRegistry, UnknownAndUnavailableIdsAreClearErrors) {
  EstimatorRegistry reg;
  ASSERT_TRUE(reg.add<NullEstimator>().has_value());
  ASSERT_TRUE(reg.add_unavailable("vio", "engine binary not installed").has_value());
  EstimatorParams params;
  auto missing = reg.create("nope", params);
  ASSERT_FALSE(missing);
  EXPECT_EQ(missing.error().code, ErrorCode::kNotFound);
  EXPECT_NE(missing.error().message.find("registered: null, vio"), std::string::npos) << missing.error().message;
  auto unavailable = reg.create("vio", params);
  ASSERT_FALSE(unavailable);
  EXPECT_EQ(unavailable.error().code, ErrorCode::kUnavailable);
  EXPECT_NE(unavailable.error().message.find("engine binary not installed"), std::string::npos);
  EXPECT_FALSE(reg.available("vio"));
  EXPECT_TRUE(reg.contains("vio"));
}

TEST(EstimatorRegistry, DuplicateIdRefused) {
  EstimatorRegistry reg;
  ASSERT_TRUE(reg.add<NullEstimator>().has_value());
  EXPECT_FALSE(reg.add<NullEstimator>().has_value());
}

// A factory whose object lies about its id is caught at create().
class Liar final : public Estimator {
 public:
  static constexpr std::string_view kId = "liar";
  [[nodiscard]] std::string_view id() const override { return "someone_else"; }
  void add_imu(const ImuSample&) override {}
  void add_range(const RangeReading&) override {}
  void add_scale(const ScalePick&, int64_t) override {}
  std::optional<EstimatorOutput> add_frame(const Frame&) override { return std::nullopt; }
  [[nodiscard]] EstimatorState state() const override { return EstimatorState::kOff; }
  void reset() override {}
};

TEST(EstimatorRegistry, MismatchedIdIsRejected) {
  EstimatorRegistry reg;
  ASSERT_TRUE(reg.add<Liar>().has_value());
  auto made = reg.create("liar", EstimatorParams{});
  ASSERT_FALSE(made);
  EXPECT_EQ(made.error().code, ErrorCode::kInternal);
}

TEST(NullEstimator, CountsInputsAndEmitsEmptyOutputs) {
  NullEstimator est;
  est.add_imu(ImuSample{});
  est.add_imu(ImuSample{});
  est.add_range(RangeReading{});
  Frame f;
  f.t_exposure_ns = 42;
  auto out = est.add_frame(f);
  ASSERT_TRUE(out.has_value());
  EXPECT_EQ(out->t_ns, 42);
  EXPECT_EQ(out->output_mode, OutputMode::kNone);
  EXPECT_TRUE(out->is_consistent());
  EXPECT_EQ(est.imu_seen(), 2);
  EXPECT_EQ(est.ranges_seen(), 1);
  EXPECT_EQ(est.frames_seen(), 1);
  est.reset();
  EXPECT_EQ(est.frames_seen(), 0);
}

}  // namespace
}  // namespace vn::estimators
