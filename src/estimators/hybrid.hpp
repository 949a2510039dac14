#pragma once
// The hybrid flow + VIO estimator (DESIGN §1, §4): VIO on the forward camera and optical flow on
// the downward one, each fed only its own camera's frames. It composes two estimators built
// elsewhere (the VIO one runs out of process), so it stays pure: no I/O of its own.

#include <memory>
#include <optional>
#include <string_view>
#include <vector>

#include "estimators/base.hpp"

namespace vn::estimators {

/// The worse of two states for the operator: failed > off > init > degraded > converging >
/// converged (a half that gives nothing is worse than one that gives poor data).
EstimatorState worse_state(EstimatorState a, EstimatorState b);

/// VIO primary, flow secondary; outputs keep their own half's state so a failed VIO never zeroes
/// the flow quality the autopilot sees, while state() is the worse of the two.
class HybridEstimator final : public Estimator {
 public:
  static constexpr std::string_view kId = "hybrid";
  /// `vio` takes frames with camera_id == vio_camera_id, `flow` those with flow_camera_id.
  HybridEstimator(std::unique_ptr<Estimator> vio, int vio_camera_id,
                  std::unique_ptr<Estimator> flow, int flow_camera_id);
  [[nodiscard]] std::string_view id() const override { return kId; }
  void add_imu(const ImuSample& sample) override;
  void add_range(const RangeReading& reading) override;
  void add_scale(const ScalePick& pick, int64_t t_ns) override;
  /// Routes the frame to its half; the output carries extras hybrid_half (0 VIO, 1 flow) and
  /// hybrid_vio_failed (1 from VIO failing, going off or re-initialising after it was up, until
  /// it is converging or converged again: flow alone reaches the autopilot meanwhile).
  std::optional<EstimatorOutput> add_frame(const Frame& frame) override;
  [[nodiscard]] EstimatorState state() const override;
  void reset() override;
  /// Both halves' events plus this estimator's own (VIO lost / back while flow keeps flowing).
  std::vector<EstimatorEvent> drain_events() override;
  /// The flow half's features (the VIO engine's are not visible here).
  [[nodiscard]] std::optional<FeatureView> tracked_features() const override {
    return flow_->tracked_features();
  }

  [[nodiscard]] EstimatorState vio_state() const { return vio_->state(); }
  [[nodiscard]] EstimatorState flow_state() const { return flow_->state(); }
  [[nodiscard]] int vio_camera_id() const { return vio_camera_id_; }
  [[nodiscard]] int flow_camera_id() const { return flow_camera_id_; }

 private:
  std::unique_ptr<Estimator> vio_;
  std::unique_ptr<Estimator> flow_;
  int vio_camera_id_;
  int flow_camera_id_;
  bool vio_was_down_{false};  ///< VIO lost after it was up (or failed), not yet back
  bool vio_was_up_{false};    ///< VIO has been converging or converged at least once
  std::vector<EstimatorEvent> events_;
};

}  // namespace vn::estimators
