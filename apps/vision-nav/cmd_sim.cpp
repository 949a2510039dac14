// vision-nav sim: the service on the built-in simulator (camera, IMU, rangefinder and a
// simulated flight controller on a real MAVLink link), scored against ground truth. --fast runs
// the estimator in-process as fast as possible instead (deterministic, for scoring).

#include <unistd.h>

#include <iostream>
#include <memory>
#include <string>

#include "app/sim_run.hpp"
#include "app/sim_service.hpp"
#include "commands.hpp"
#include "core/config.hpp"
#include "core/fs.hpp"
#include "estimators/registry.hpp"
#include "sim/simulator.hpp"

namespace vn::cli {
namespace {

struct SimCli {
  std::string config_path;
  std::string mode{"auto"};
  std::string write_dataset;
  std::string json_path;
  bool fast{false};
  bool quiet{false};
  std::string firmware;  // empty = the config's (ardupilot by default)
  int http_port{8080};
  std::string mavlink;
  std::string mirror;
  std::string token;
  std::string web_root;
  std::string data_dir;
  std::string health_socket;
  bool truth_from_fc{false};
  int width{0};  // 0 = 320 for the real-time service, the simulator's default for --fast
};

// The simulator's camera at `width` px, 4:3, the same field of view at every size.
void set_camera_width(vn::sim::SimOptions& o, int width) {
  const double scale = static_cast<double>(width) / o.camera.width;
  o.camera.width = width;
  o.camera.height = width * 3 / 4;
  o.camera.fx *= scale;
  o.camera.fy *= scale;
  o.camera.cx = (o.camera.width - 1) / 2.0;
  o.camera.cy = (o.camera.height - 1) / 2.0;
}

// "auto" runs the flow estimator when this build has it, else the null estimator (mode off).
vn::Result<vn::Mode> resolve_sim_mode(const std::string& name) {
  if (name != "auto") return vn::parse_mode(name);
  const auto& reg = vn::estimators::builtin_registry();
  return reg.available(vn::estimators::estimator_id_for_mode(vn::Mode::kOpticalFlow))
             ? vn::Mode::kOpticalFlow
             : vn::Mode::kOff;
}

// The real service on the simulator, paced in real time.
int cmd_sim_service(const SimCli& cli, vn::app::SimRunOptions run) {
  vn::app::SimServiceRunOptions o;
  o.world.sim = run.sim;
  // The renderer must keep real time beside the estimator on a small CPU: 320 px unless asked.
  if (cli.width <= 0) set_camera_width(o.world.sim, 320);
  o.config = run.config;
  o.mavlink_url = cli.mavlink;
  o.mirror_url = cli.mirror;
  o.http_port = cli.http_port;
  o.http_token = cli.token;
  o.web_root = cli.web_root;
  o.data_dir = cli.data_dir;
  o.health_socket = cli.health_socket;
  o.truth_from_fc = cli.truth_from_fc;
  o.sd_notify = true;
  const bool tty = ::isatty(STDOUT_FILENO) != 0;
  vn::app::SimServiceCallbacks cb;
  cb.started = [&](const std::string& api, const std::string& link) {
    std::cout << "vision-nav sim: mode " << vn::to_string(o.config.mode) << " on "
              << vn::to_string(o.config.firmware) << ", trajectory " << o.world.sim.trajectory
              << ", " << o.world.sim.duration_s << " s, " << o.world.sim.camera.width << "x"
              << o.world.sim.camera.height << " at " << o.world.sim.camera_fps << " fps\n"
              << "  autopilot link " << link << (cli.mirror.empty() ? "" : ", mirror " + cli.mirror)
              << "\n  dashboard " << api << "  (API " << api << "api/v1/health)" << std::endl;
  };
  cb.status = [&](const vn::app::SimStatus& st) {
    if (cli.quiet) return;
    if (tty) {
      std::cout << "\r" << vn::app::format_status(st) << "\033[K" << std::flush;
    } else {
      std::cout << vn::app::format_status(st) << "\n";
    }
  };
  auto summary = vn::app::run_sim_service(o, cb);
  if (tty && !cli.quiet) std::cout << "\n";
  if (!summary) {
    std::cerr << "vision-nav sim: " << summary.error().message << "\n";
    return 1;
  }
  std::cout << vn::app::format_summary(*summary) << "\n";
  if (!cli.json_path.empty()) {
    if (auto w = vn::write_file_atomic(cli.json_path, vn::app::summary_json(*summary) + "\n"); !w) {
      std::cerr << "vision-nav sim: --json: " << w.error().message << "\n";
      return 1;
    }
  }
  return 0;
}

int cmd_sim(const SimCli& cli, vn::sim::SimOptions sim_options) {
  vn::app::SimRunOptions options;
  options.sim = std::move(sim_options);
  if (!cli.config_path.empty()) {
    auto config = vn::load_config_file(cli.config_path);
    if (!config) {
      std::cerr << "vision-nav sim: " << config.error().message << "\n";
      return 1;
    }
    options.config = *config;
  }
  if (!cli.write_dataset.empty()) {
    std::cout << "writing simulated dataset (" << options.sim.duration_s << " s, trajectory "
              << options.sim.trajectory << ", seed " << options.sim.seed << ") to "
              << cli.write_dataset << "\n";
    auto written = vn::sim::write_dataset(options.sim, cli.write_dataset);
    if (!written) {
      std::cerr << "vision-nav sim: " << written.error().message << "\n";
      return 1;
    }
    std::cout << "done: " << cli.write_dataset << " (EuRoC/ASL layout, mav0/)\n";
    return 0;
  }
  if (cli.config_path.empty() || cli.mode != "auto") {
    auto mode = resolve_sim_mode(cli.mode);
    if (!mode) {
      std::cerr << "vision-nav sim: --mode: " << mode.error().message << "\n";
      return 1;
    }
    options.config.mode = *mode;
  }
  // The simulator's downward camera has no rangefinder-ownership question; keep the config valid.
  if (auto issues = vn::validate(options.config); !issues.empty()) {
    std::cerr << "vision-nav sim: config invalid for mode " << vn::to_string(options.config.mode)
              << ":\n";
    for (const auto& i : issues) std::cerr << "  " << i.field << ": " << i.message << "\n";
    return 1;
  }
  options.realtime = !cli.fast;
  if (!cli.firmware.empty()) {
    auto fw = vn::parse_firmware(cli.firmware);
    if (!fw) {
      std::cerr << "vision-nav sim: --firmware: " << fw.error().message << "\n";
      return 1;
    }
    options.config.firmware = *fw;
  }
  if (cli.width > 0) set_camera_width(options.sim, cli.width);
  if (!cli.fast) return cmd_sim_service(cli, options);

  const bool tty = ::isatty(STDOUT_FILENO) != 0;
  std::cout << "vision-nav sim: mode " << vn::to_string(options.config.mode) << ", trajectory "
            << options.sim.trajectory << ", " << options.sim.duration_s << " s, seed "
            << options.sim.seed << (options.realtime ? ", real time" : ", as fast as possible")
            << "\n";
  auto summary = vn::app::run_sim(options, [&](const vn::app::SimStatus& st) {
    if (cli.quiet) return;
    if (tty) {
      std::cout << "\r" << vn::app::format_status(st) << "\033[K" << std::flush;
    } else {
      std::cout << vn::app::format_status(st) << "\n";
    }
  });
  if (tty && !cli.quiet) std::cout << "\n";
  if (!summary) {
    std::cerr << "vision-nav sim: " << summary.error().message << "\n";
    return 1;
  }
  std::cout << vn::app::format_summary(*summary) << "\n";
  if (!cli.json_path.empty()) {
    if (auto w = vn::write_file_atomic(cli.json_path, vn::app::summary_json(*summary) + "\n"); !w) {
      std::cerr << "vision-nav sim: --json: " << w.error().message << "\n";
      return 1;
    }
  }
  return 0;
}

}  // namespace

Command add_sim(CLI::App& root) {
  auto cli = std::make_shared<SimCli>();
  auto opts = std::make_shared<vn::sim::SimOptions>();
  auto* sim = root.add_subcommand(
      "sim", "Run the service on the built-in simulator and score it against truth");
  sim->add_option("--duration", opts->duration_s, "Simulated seconds")->capture_default_str();
  sim->add_option("--seed", opts->seed, "Random seed (same seed, same run)")->capture_default_str();
  sim->add_option("--trajectory", opts->trajectory,
                  "hover | straight | figure8 | yaw_spin | aggressive | file:<path of 't x y z qx "
                  "qy qz qw'>")
      ->capture_default_str();
  sim->add_option("--height", opts->height_m, "Flight height above the floor [m]")
      ->capture_default_str();
  sim->add_option("--speed", opts->speed_m_s, "Peak horizontal speed [m/s]")->capture_default_str();
  sim->add_option("--fps", opts->camera_fps, "Camera frame rate [Hz]")->capture_default_str();
  sim->add_option("--imu-rate", opts->imu_rate_hz, "IMU rate [Hz]")->capture_default_str();
  sim->add_option("--timeshift", opts->timeshift_cam_imu_s,
                  "Camera-IMU offset t_imu = t_cam + shift [s]")
      ->capture_default_str();
  sim->add_option("--mode", cli->mode, "Estimator mode (auto = optical_flow when built, else off)")
      ->capture_default_str();
  sim->add_option("--config", cli->config_path, "Config file (mode and estimator settings)");
  sim->add_option("--write-dataset", cli->write_dataset,
                  "Write the run as an EuRoC/ASL dataset to DIR and exit");
  sim->add_option("--json", cli->json_path, "Also write the summary as JSON to FILE");
  sim->add_flag("--fast", cli->fast,
                "Run the estimator in-process as fast as possible (no service, no MAVLink)");
  sim->add_option("--firmware", cli->firmware, "ardupilot | px4 | inav (default: the config's)");
  sim->add_option("--http-port", cli->http_port, "API and dashboard port (0 = any free one)")
      ->capture_default_str();
  sim->add_option("--mavlink", cli->mavlink,
                  "Talk to this autopilot or GCS (udp://, udpin://, tcp://, serial:) instead of "
                  "the simulated flight controller");
  sim->add_option("--mirror", cli->mirror, "Copy every frame sent to the autopilot to this link");
  sim->add_option("--token", cli->token, "Bearer token for mutating API calls");
  sim->add_option("--web-root", cli->web_root, "Dashboard files to serve at /");
  sim->add_option("--data-dir", cli->data_dir, "Calibration and state dir (default: a temp dir)");
  sim->add_flag("--truth-from-fc", cli->truth_from_fc,
                "Autopilot in the loop: render along the pose the --mavlink autopilot reports "
                "(SIM_STATE from ArduPilot SITL, else LOCAL_POSITION_NED + ATTITUDE)");
  sim->add_option("--health-socket", cli->health_socket,
                  "Stream the health snapshot as JSON lines on this Unix socket");
  sim->add_option("--width", cli->width,
                  "Simulated image width [px], 4:3 (default 320 in real time, 640 with --fast)")
      ->check(CLI::Range(64, 1280));
  sim->add_flag("--quiet", cli->quiet, "No live status line, summary only");
  return {sim, [cli, opts] { return cmd_sim(*cli, *opts); }};
}

}  // namespace vn::cli
