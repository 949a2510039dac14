// vision-nav serve-sim: the service wired to the simulator's camera, IMU and rangefinder and to
// a simulated flight controller on a loopback UDP link (or an external one with --mavlink).

#include <chrono>
#include <filesystem>
#include <iostream>
#include <memory>
#include <string>

#include "app/service.hpp"
#include "app/sim_service.hpp"
#include "commands.hpp"
#include "core/config.hpp"

namespace vn::cli {

Command add_serve_sim(CLI::App& root) {
  struct Opts {
    std::string firmware{"ardupilot"};
    std::string mode{"optical_flow"};
    double duration_s{30.0};
    int http_port{8080};
    std::string mavlink;
    std::string config;
    std::string data_dir;
    std::string token;
    std::string web_root;
    std::string trajectory{"figure8"};
    double fps{15.0};
    int width{320};  // the soak picks a smaller size when the renderer cannot keep 60 fps
  };
  auto o = std::make_shared<Opts>();
  auto* cmd = root.add_subcommand(
      "serve-sim", "Run the service on the simulator with a simulated flight controller");
  cmd->add_option("--firmware", o->firmware, "ardupilot | px4 | inav")->capture_default_str();
  cmd->add_option("--mode", o->mode, "estimator mode")->capture_default_str();
  cmd->add_option("--duration", o->duration_s, "simulated flight length [s]")
      ->capture_default_str();
  cmd->add_option("--http-port", o->http_port, "HTTP API port (0 = any free one)")
      ->capture_default_str();
  cmd->add_option("--mavlink", o->mavlink,
                  "external autopilot link URL instead of the simulated FC");
  cmd->add_option("--config", o->config, "base YAML config (mode/firmware/link are overridden)");
  cmd->add_option("--data-dir", o->data_dir, "data dir (default: a temp dir)");
  cmd->add_option("--token", o->token, "bearer token for mutating API calls");
  cmd->add_option("--web-root", o->web_root, "dashboard files to serve at /");
  cmd->add_option("--trajectory", o->trajectory, "simulated trajectory")->capture_default_str();
  cmd->add_option("--fps", o->fps, "simulated camera rate [Hz]; the renderer must keep real time")
      ->capture_default_str();
  cmd->add_option("--width", o->width, "simulated image width [px]; height is 3/4 of it")
      ->check(CLI::Range(64, 640))
      ->capture_default_str();
  return {cmd, [o] {
            vn::Config config;
            if (!o->config.empty()) {
              auto c = vn::load_config_file(o->config);
              if (!c) {
                std::cerr << "vision-nav serve-sim: " << c.error().message << "\n";
                return 1;
              }
              config = *c;
            }
            auto mode = vn::parse_mode(o->mode);
            auto fw = vn::app::parse_sim_firmware(o->firmware);
            if (!mode || !fw) {
              std::cerr << "vision-nav serve-sim: "
                        << (!mode ? mode.error().message : fw.error().message) << "\n";
              return 2;
            }
            config.mode = *mode;
            config.firmware = *fw == vn::mavlink::Firmware::kPx4    ? vn::Firmware::kPx4
                              : *fw == vn::mavlink::Firmware::kInav ? vn::Firmware::kInav
                                                                    : vn::Firmware::kArduPilot;
            vn::app::SimWorldOptions wo;
            wo.sim.trajectory = o->trajectory;
            wo.sim.duration_s = o->duration_s;
            // 320x240: the renderer keeps real time on a small companion-class CPU at this size
            // (at 640x480 a loaded 2-core machine falls seconds behind and every sample is stale).
            // Other widths scale the same 4:3 camera (same field of view).
            wo.sim.camera.width = o->width;
            wo.sim.camera.height = o->width * 3 / 4;
            wo.sim.camera.fx = wo.sim.camera.fy = 200.0 * o->width / 320.0;
            wo.sim.camera.cx = (wo.sim.camera.width - 1) / 2.0;
            wo.sim.camera.cy = (wo.sim.camera.height - 1) / 2.0;
            wo.sim.camera_fps = o->fps;
            config.camera.width = wo.sim.camera.width;
            config.camera.height = wo.sim.camera.height;
            config.camera.fps = wo.sim.camera_fps;
            auto world = vn::app::SimWorld::create(wo);
            if (!world) {
              std::cerr << "vision-nav serve-sim: " << world.error().message << "\n";
              return 1;
            }
            std::unique_ptr<vn::app::SimFcRig> rig;
            if (o->mavlink.empty()) {
              vn::mavlink::SimFcOptions fo;
              fo.firmware = *fw;
              auto r = vn::app::SimFcRig::start(fo, **world);
              if (!r) {
                std::cerr << "vision-nav serve-sim: " << r.error().message << "\n";
                return 1;
              }
              rig = std::move(*r);
              config.mavlink.url = rig->companion_url();
            } else {
              config.mavlink.url = o->mavlink;
            }
            std::string data_dir = o->data_dir;
            if (data_dir.empty())
              data_dir = (std::filesystem::temp_directory_path() / "vision-nav-sim").string();
            config.data_dir = std::filesystem::absolute(data_dir).string();
            vn::app::ServiceOptions so;
            so.config = config;
            so.sources = (*world)->sources_factory();
            so.skip_profile_gate = true;
            so.http_port = o->http_port;
            so.http_token = o->token;
            so.web_root = o->web_root;
            vn::app::Service service(so);
            if (auto r = service.start(); !r) {
              std::cerr << "vision-nav serve-sim: " << r.error().message << "\n";
              return 1;
            }
            std::cout << "vision-nav serve-sim: " << o->mode << " on " << o->firmware << " via "
                      << config.mavlink.url << ", API http://127.0.0.1:" << service.http_port()
                      << "/api/v1/health, data " << config.data_dir
                      << std::endl;  // flushed: scripts wait for it
            const int64_t end_ns = (*world)->end_ns();
            const int rc = service.run_until_signal(
                [&] { return vn::MonotonicClock::instance().now_ns() > end_ns; });
            const auto st = service.pipeline_stats();
            std::cout << "frames " << st.frames_captured << " (dropped " << st.frames_dropped
                      << "), outputs " << st.outputs << ", sent " << st.published
                      << ", latency exposure->estimate " << st.latency.exposure_to_estimate_ms
                      << " ms, estimate->link " << st.latency.estimate_to_link_ms << " ms\n";
            if (rig) rig->stop();
            return rc;
          }};
}

}  // namespace vn::cli
