#pragma once
// The small simulated world the service-level tests share: a figure-eight at 0.8 m/s seen by a
// 240×180 camera at 20 fps (the renderer keeps real time also under sanitizers), IMU at 200 Hz,
// and the service options that run it without a profile gate, systemd or a fixed port.
//
// Why 240×180 and not smaller: at 160×120 (fx = 100, 1.5 cm of floor per pixel) the ground's
// fine texture averages out, the flow keeps 16–30 features over the large flat tiles and its
// quality sits below the default gate (50) for ~45 % of the path, so whether a test sees
// "converged"/ACTIVE depended on where on the path its window fell — on the machine's speed.
// At 240×180 the quality stays ≥ 149 along the whole path (TestWorld.* asserts the margin).

#include <filesystem>
#include <string>

#include "app/service.hpp"
#include "app/sim_service.hpp"
#include "core/config.hpp"

namespace vn::testing {

/// Image size of small_world_options() [px].
inline constexpr int kSmallWidth = 240;
inline constexpr int kSmallHeight = 180;

/// World options: figure8, 0.8 m/s, 240×180 (fx = fy = 150), 20 fps, IMU 200 Hz, 1 s lead.
inline app::SimWorldOptions small_world_options(double duration_s = 60.0) {
  app::SimWorldOptions wo;
  wo.sim.trajectory = "figure8";
  wo.sim.duration_s = duration_s;  // longer than the test: the service is stopped before the end
  wo.sim.speed_m_s = 0.8;
  wo.sim.camera.width = kSmallWidth;
  wo.sim.camera.height = kSmallHeight;
  wo.sim.camera.fx = wo.sim.camera.fy = 150.0;
  wo.sim.camera.cx = (kSmallWidth - 1) / 2.0;
  wo.sim.camera.cy = (kSmallHeight - 1) / 2.0;
  wo.sim.camera_fps = 20.0;
  wo.sim.imu_rate_hz = 200.0;
  wo.lead_s = 1.0;
  return wo;
}

/// Optical flow for ArduPilot over `url`, sized for small_world_options(), state in `data_dir`.
inline Config small_flow_config(const std::string& url, const std::filesystem::path& data_dir) {
  Config config;
  config.mode = Mode::kOpticalFlow;
  config.firmware = Firmware::kArduPilot;
  config.mavlink.url = url;
  config.camera.width = kSmallWidth;
  config.camera.height = kSmallHeight;
  config.output_rate_hz = 20.0;
  config.data_dir = data_dir.string();
  return config;
}

/// The service on `world`: no profile gate, any free HTTP port, no sd_notify.
inline app::ServiceOptions sim_service_options(const Config& config, app::SimWorld& world,
                                               const std::string& token = "") {
  app::ServiceOptions so;
  so.config = config;
  so.sources = world.sources_factory();
  so.skip_profile_gate = true;
  so.http_port = 0;
  so.http_token = token;
  so.sd_notify = false;
  return so;
}

}  // namespace vn::testing
