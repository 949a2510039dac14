// The hybrid estimator: frames routed by camera, each half keeps its own state on its outputs,
// the combined state is the worse one, and a VIO failure leaves the flow half flowing.
#include <gtest/gtest.h>

#include "estimators/hybrid.hpp"
#include "estimators/registry.hpp"

namespace vn::estimators {
namespace {

// A half that records what it was fed and answers with its current state.
class Half final : public Estimator {
 public:
  explicit Half(OutputMode mode) : mode_(mode) {}
  [[nodiscard]] std::string_view id() const override { return "half"; }
  void add_imu(const ImuSample&) override { ++imu; }
  void add_range(const RangeReading&) override { ++ranges; }
  void add_scale(const ScalePick&, int64_t) override {}
  std::optional<EstimatorOutput> add_frame(const Frame& f) override {
    frames.push_back(f.camera_id);
    EstimatorOutput o;
    o.t_ns = f.t_exposure_ns;
    o.state = st;
    if (st == EstimatorState::kFailed) return o;  // no half filled
    o.output_mode = mode_;
    if (mode_ == OutputMode::kVio) o.vio = VioOutput{};
    if (mode_ == OutputMode::kOpticalFlow) o.flow = FlowOutput{};
    return o;
  }
  [[nodiscard]] EstimatorState state() const override { return st; }
  void reset() override { ++resets; }
  [[nodiscard]] std::optional<FeatureView> tracked_features() const override {
    if (frames.empty()) return std::nullopt;
    return FeatureView{100 + static_cast<int64_t>(frames.size()),
                       frames.back(),
                       {Vec2(mode_ == OutputMode::kVio ? 1.0 : 2.0, 3.0)}};
  }
  EstimatorState st{EstimatorState::kConverged};
  std::vector<int> frames;
  int imu{0}, ranges{0}, resets{0};

 private:
  OutputMode mode_;
};

Frame frame(int camera, int64_t t_ns) {
  Frame f;
  f.camera_id = camera;
  f.t_exposure_ns = t_ns;
  return f;
}

TEST(HybridEstimator, WorseStateOrdersFailedAboveEverything) {
  EXPECT_EQ(worse_state(EstimatorState::kConverged, EstimatorState::kFailed),
            EstimatorState::kFailed);
  EXPECT_EQ(worse_state(EstimatorState::kDegraded, EstimatorState::kConverged),
            EstimatorState::kDegraded);
  EXPECT_EQ(worse_state(EstimatorState::kInit, EstimatorState::kDegraded), EstimatorState::kInit);
  EXPECT_EQ(worse_state(EstimatorState::kConverging, EstimatorState::kConverged),
            EstimatorState::kConverging);
}

TEST(HybridEstimator, EachHalfGetsOnlyItsCameraAndVioFailureLeavesFlowFlowing) {
  auto vio = std::make_unique<Half>(OutputMode::kVio);
  auto flow = std::make_unique<Half>(OutputMode::kOpticalFlow);
  Half* v = vio.get();
  Half* f = flow.get();
  HybridEstimator h(std::move(vio), 1, std::move(flow), 0);
  EXPECT_EQ(h.id(), "hybrid");
  h.add_imu(ImuSample{});
  h.add_range(RangeReading{});
  EXPECT_EQ(v->imu, 1);
  EXPECT_EQ(f->imu, 1);
  EXPECT_EQ(f->ranges, 1);

  auto a = h.add_frame(frame(0, 10));
  auto b = h.add_frame(frame(1, 11));
  EXPECT_FALSE(h.add_frame(frame(2, 12)));  // not a camera of this mode
  EXPECT_EQ(f->frames, std::vector<int>{0});
  EXPECT_EQ(v->frames, std::vector<int>{1});
  ASSERT_TRUE(a && b);
  EXPECT_EQ(a->output_mode, OutputMode::kOpticalFlow);
  EXPECT_EQ(b->output_mode, OutputMode::kVio);
  EXPECT_EQ(a->extras.at("hybrid_half"), 1.0);
  EXPECT_EQ(b->extras.at("hybrid_half"), 0.0);
  EXPECT_EQ(h.state(), EstimatorState::kConverged);

  // VIO fails: the combined state is failed, but flow outputs keep their own (good) state so the
  // autopilot keeps getting non-zero flow quality.
  v->st = EstimatorState::kFailed;
  auto vf = h.add_frame(frame(1, 20));
  ASSERT_TRUE(vf);
  EXPECT_EQ(vf->output_mode, OutputMode::kNone);
  EXPECT_EQ(vf->state, EstimatorState::kFailed);
  auto ff = h.add_frame(frame(0, 21));
  ASSERT_TRUE(ff);
  EXPECT_EQ(ff->output_mode, OutputMode::kOpticalFlow);
  EXPECT_EQ(ff->state, EstimatorState::kConverged);
  EXPECT_EQ(ff->extras.at("hybrid_vio_failed"), 1.0);
  EXPECT_EQ(h.state(), EstimatorState::kFailed);
  auto ev = h.drain_events();
  ASSERT_EQ(ev.size(), 1u);
  EXPECT_EQ(ev[0].level, "error");
  EXPECT_NE(ev[0].text.find("optical-flow half keeps flowing"), std::string::npos);
  EXPECT_TRUE(h.drain_events().empty());  // reported once

  v->st = EstimatorState::kConverging;
  (void)h.add_frame(frame(1, 30));
  EXPECT_EQ(h.state(), EstimatorState::kConverging);
  ev = h.drain_events();
  ASSERT_EQ(ev.size(), 1u);
  EXPECT_EQ(ev[0].text, "hybrid: VIO is back");
  h.reset();
  EXPECT_EQ(v->resets, 1);
  EXPECT_EQ(f->resets, 1);
}

// A supervisor that respawns a crashed engine at once goes from running straight to handshaking
// (init): no frame ever sees "failed", yet only flow reaches the autopilot until VIO is back.
TEST(HybridEstimator, VioReinitialisingAfterItWasUpIsDownUntilItConvergesAgain) {
  auto vio = std::make_unique<Half>(OutputMode::kVio);
  auto flow = std::make_unique<Half>(OutputMode::kOpticalFlow);
  Half* v = vio.get();
  HybridEstimator h(std::move(vio), 1, std::move(flow), 0);
  v->st = EstimatorState::kInit;  // first start: initialising is not "down"
  auto a = h.add_frame(frame(1, 10));
  auto b = h.add_frame(frame(0, 11));
  ASSERT_TRUE(a && b);
  EXPECT_EQ(b->extras.at("hybrid_vio_failed"), 0.0);
  EXPECT_TRUE(h.drain_events().empty());

  v->st = EstimatorState::kConverged;
  (void)h.add_frame(frame(1, 20));
  EXPECT_TRUE(h.drain_events().empty());

  v->st = EstimatorState::kInit;  // respawned engine handshaking, or the engine reset itself
  (void)h.add_frame(frame(1, 30));
  auto f = h.add_frame(frame(0, 31));
  ASSERT_TRUE(f);
  EXPECT_EQ(f->output_mode, OutputMode::kOpticalFlow);
  EXPECT_EQ(f->extras.at("hybrid_vio_failed"), 1.0);
  auto ev = h.drain_events();
  ASSERT_EQ(ev.size(), 1u);
  EXPECT_EQ(ev[0].level, "error");

  v->st = EstimatorState::kDegraded;  // a stale pose is not "back"
  f = h.add_frame(frame(0, 41));
  ASSERT_TRUE(f);
  EXPECT_EQ(f->extras.at("hybrid_vio_failed"), 1.0);
  EXPECT_TRUE(h.drain_events().empty());

  v->st = EstimatorState::kConverging;
  f = h.add_frame(frame(0, 51));
  ASSERT_TRUE(f);
  EXPECT_EQ(f->extras.at("hybrid_vio_failed"), 0.0);
  ev = h.drain_events();
  ASSERT_EQ(ev.size(), 1u);
  EXPECT_EQ(ev[0].text, "hybrid: VIO is back");
}

TEST(EstimatorRegistry, ReplaceMakesAnUnavailableEntryBuildable) {
  EstimatorRegistry r = builtin_registry();
  EXPECT_FALSE(r.available("vio"));
  ASSERT_TRUE(r.replace("vio", [](const EstimatorParams&) -> Result<std::unique_ptr<Estimator>> {
    return fail(ErrorCode::kUnavailable, "engine binary not installed");
  }));
  EXPECT_TRUE(r.available("vio"));
  auto made = r.create("vio", EstimatorParams{});
  ASSERT_FALSE(made);
  EXPECT_EQ(made.error().message, "engine binary not installed");
  EXPECT_FALSE(
      r.replace("teleport", [](const EstimatorParams&) -> Result<std::unique_ptr<Estimator>> {
        return fail(ErrorCode::kInternal, "x");
      }));
  EXPECT_FALSE(builtin_registry().available("vio"));  // the built-in one is untouched
}

}  // namespace
}  // namespace vn::estimators

namespace vn::estimators {
namespace {

// The live view shows the flow half's features: the VIO half's points never leak into it.
TEST(HybridEstimator, TrackedFeaturesAreTheFlowHalfs) {
  HybridEstimator h(std::make_unique<Half>(OutputMode::kVio), 1,
                    std::make_unique<Half>(OutputMode::kOpticalFlow), 0);
  (void)h.add_frame(frame(1, 10));  // VIO only so far
  EXPECT_FALSE(h.tracked_features().has_value());
  (void)h.add_frame(frame(0, 11));
  (void)h.add_frame(frame(1, 12));
  auto v = h.tracked_features();
  ASSERT_TRUE(v.has_value());
  EXPECT_EQ(v->camera_id, 0);
  ASSERT_EQ(v->points_px.size(), 1u);
  EXPECT_EQ(v->points_px[0].x(), 2.0);
}

}  // namespace
}  // namespace vn::estimators
