#pragma once
// Helpers to run the flow estimators on the simulator and compare with its truth (tests and
// bench/flow_accuracy). Header-only so vn_estimators does not depend on vn_sim; include it only
// from targets that link vn_sim.

#include <cmath>
#include <functional>
#include <vector>

#include "core/camera.hpp"
#include "core/records.hpp"
#include "estimators/optical_flow.hpp"
#include "sim/calibration.hpp"
#include "sim/simulator.hpp"

namespace vn::estimators::simrun {

/// The simulator's camera as a calibration (intrinsics, radtan, mount, time offset).
inline CameraCalibration calibration_of(const sim::Simulator& s) {
  return sim::calibration_of(s.options());
}

/// Truth for one output window, in the output's axes (body FRD).
struct WindowTruth {
  Vec3 v_frd{Vec3::Zero()};      ///< body velocity at the window middle [m/s]
  Vec3 omega_frd{Vec3::Zero()};  ///< body rate at the window middle [rad/s]
  double height_m{0.0};          ///< vertical height [m]
  double axis_distance_m{0.0};   ///< camera-to-ground distance along the optical axis [m]
  Vec2 comp_rate{Vec2::Zero()};  ///< true compensated flow rate (x, y) [rad/s]: (−vy, vx)/d
};

/// Truth at IMU-clock time t_ns.
inline WindowTruth truth_for(const sim::Simulator& s, int64_t t_ns) {
  const sim::GroundTruth g = s.truth_at(t_ns);
  const Mat3 frd = Vec3(1, -1, -1).asDiagonal();
  const Mat3 r_wb = g.T_world_body.linear();
  WindowTruth w;
  w.v_frd = frd * (r_wb.transpose() * g.v_world_m_s);
  w.omega_frd = frd * g.omega_body_rad_s;
  w.height_m = g.height_m;
  const Vec3 axis_world = r_wb * s.T_body_cam().linear().col(2);
  const Vec3 cam_world = g.T_world_body * s.T_body_cam().translation();
  w.axis_distance_m = axis_world.z() < -1e-6 ? cam_world.z() / -axis_world.z() : 0.0;
  if (w.axis_distance_m > 0.0) {
    w.comp_rate = Vec2(-w.v_frd.y(), w.v_frd.x()) / w.axis_distance_m;
  }
  return w;
}

/// One estimator output with the truth at its window's middle.
struct Sample {
  EstimatorOutput out;
  WindowTruth truth;
};

/// Feeds the whole simulation to `est` (IMU up to each frame's shifted stamp + margin, range,
/// then the frame); `on_frame` may edit each image first (flicker, contrast) and see it.
inline std::vector<Sample> run(sim::Simulator& s, Estimator& est,
                               const std::function<void(Frame&)>& on_frame = {}) {
  std::vector<Sample> samples;
  const int64_t shift_ns =
      static_cast<int64_t>(std::llround(s.options().timeshift_cam_imu_s * 1e9));
  while (auto sf = s.next_frame()) {
    const int64_t t_imu = sf->frame.t_exposure_ns + shift_ns;
    for (const auto& imu : s.imu_until(t_imu + 3'000'000)) est.add_imu(imu);
    for (const auto& r : s.range_until(t_imu)) est.add_range(r);
    if (on_frame) on_frame(sf->frame);
    if (auto out = est.add_frame(sf->frame)) {
      const auto& f = *out->flow;
      const int64_t mid = out->t_ns - f.integration_time_us * 500;
      samples.push_back({*out, truth_for(s, mid)});
    }
  }
  return samples;
}

/// Body velocity (FRD x, y) recovered from an output: d·(flow − gyro)/dt; NaN when unknown.
inline Vec2 velocity_of(const FlowOutput& f) {
  const double dt = static_cast<double>(f.integration_time_us) * 1e-6;
  if (f.flow_distance_m <= 0.0 || dt <= 0.0) return Vec2(std::nan(""), std::nan(""));
  return Vec2(f.flow_distance_m * (f.integrated_y - f.integrated_ygyro) / dt,
              -f.flow_distance_m * (f.integrated_x - f.integrated_xgyro) / dt);
}

}  // namespace vn::estimators::simrun
