// vision-nav record DIR: the live camera, IMU, rangefinder and FC telemetry into an EuRoC/ASL
// folder (docs/datasets.md), with a progress line and a drop report. --sim records the built-in
// simulator (camera, IMU, rangefinder, ground truth) and a simulated FC on a loopback UDP link.

#include <unistd.h>

#include <csignal>
#include <filesystem>
#include <iostream>
#include <memory>
#include <string>

#include "app/hardware_sources.hpp"
#include "app/record.hpp"
#include "app/saved_calibration.hpp"
#include "app/signals.hpp"
#include "app/sim_service.hpp"
#include "commands.hpp"
#include "core/config.hpp"
#include "core/fs.hpp"

namespace vn::cli {
namespace {

struct RecordCli {
  std::string dir;
  std::string config_path;
  std::string format{"png"};
  double duration_s{0.0};
  bool sim{false};
  std::string mavlink;
  std::string trajectory{"figure8"};
  double fps{15.0};
  int png_level{1};
  size_t frame_queue{32};
};

// The camchain in the data dir (what `run` uses), so a recording carries its intrinsics.
std::optional<CameraCalibration> saved_calibration(const Config& config, std::string& note) {
  auto saved = vn::app::load_saved_calibration(config.data_dir);
  if (!saved) {
    note = saved.error().message;
    return std::nullopt;
  }
  if (!*saved) {
    note = "no " + (std::filesystem::path(config.data_dir) / "camchain.yaml").string();
    return std::nullopt;
  }
  return (*saved)->front();
}

int run(const RecordCli& cli) {
  Config config;
  if (!cli.config_path.empty()) {
    auto c = load_config_file(cli.config_path);
    if (!c) {
      std::cerr << "vision-nav record: " << c.error().message << "\n";
      return 1;
    }
    config = *c;
  }
  app::RecordOptions o;
  o.recorder.dir = cli.dir;
  if (cli.format == "png") {
    o.recorder.image_format = capture::RecordImageFormat::kPng;
  } else if (cli.format == "raw" || cli.format == "pgm") {
    o.recorder.image_format = capture::RecordImageFormat::kPgm;
  } else {
    std::cerr << "vision-nav record: --format must be png or raw, got '" << cli.format << "'\n";
    return 2;
  }
  o.recorder.png_compression = cli.png_level;
  o.recorder.frame_queue = cli.frame_queue;
  o.duration_s = cli.duration_s;
  o.skip_before_start = true;  // live sources, all on this computer's monotonic clock

  app::RecordInputs in;
  in.router.system_id = static_cast<uint8_t>(config.mavlink.system_id);
  in.router.fc_system_id = static_cast<uint8_t>(config.mavlink.fc_system_id);
  in.router.flow_component_id = static_cast<uint8_t>(config.mavlink.flow_component_id);
  in.router.vio_component_id = static_cast<uint8_t>(config.mavlink.vio_component_id);
  std::unique_ptr<app::SimWorld> world;
  std::unique_ptr<app::SimFcRig> rig;
  if (cli.sim) {
    app::SimWorldOptions wo;
    wo.sim.trajectory = cli.trajectory;
    // The simulated flight starts when the world is built; building the camera's renderer takes
    // seconds on a small CPU, and what happens before the recording starts is left out. So the
    // flight is much longer than the recording (an open-ended one ends with the simulation).
    wo.sim.duration_s = cli.duration_s > 0.0 ? cli.duration_s + 60.0 : 600.0;
    // 320x240 keeps the renderer in real time on a small CPU (as serve-sim).
    wo.sim.camera.width = 320;
    wo.sim.camera.height = 240;
    wo.sim.camera.fx = wo.sim.camera.fy = 200.0;
    wo.sim.camera.cx = 159.5;
    wo.sim.camera.cy = 119.5;
    wo.sim.camera_fps = cli.fps;
    wo.lead_s = 0.2;
    auto w = app::SimWorld::create(wo);
    if (!w) {
      std::cerr << "vision-nav record: " << w.error().message << "\n";
      return 1;
    }
    world = std::move(*w);
    auto sources = world->sources_factory()(config);
    if (!sources) {
      std::cerr << "vision-nav record: " << sources.error().message << "\n";
      return 1;
    }
    in.sources = std::move(*sources);
    in.calibration = world->calibration();
    in.calibration->placeholder = false;  // the simulator's camera is known exactly
    const app::SimWorld* wp = world.get();
    in.truth = [wp](int64_t t_ns) -> std::optional<capture::GroundTruthSample> {
      if (t_ns > wp->end_ns()) return std::nullopt;
      const auto g = wp->truth_at(t_ns);
      return capture::GroundTruthSample{t_ns, g.T_world_body, g.v_world_m_s};
    };
    if (cli.mavlink.empty()) {
      auto r = app::SimFcRig::start(mavlink::SimFcOptions{}, *world);
      if (!r) {
        std::cerr << "vision-nav record: " << r.error().message << "\n";
        return 1;
      }
      rig = std::move(*r);
      in.mavlink_url = rig->companion_url();
    } else {
      in.mavlink_url = cli.mavlink;
    }
  } else {
    auto sources = app::make_hardware_sources(config);
    if (!sources) {
      std::cerr << "vision-nav record: " << sources.error().message << "\n";
      return 1;
    }
    in.sources = std::move(*sources);
    std::string note;
    in.calibration = saved_calibration(config, note);
    if (!in.calibration)
      std::cerr << "vision-nav record: no calibration recorded: " << note << "\n";
    in.mavlink_url = cli.mavlink.empty() ? config.mavlink.url : cli.mavlink;
  }

  app::SignalWatcher signals;
  if (!signals.valid()) {
    std::cerr << "vision-nav record: cannot install the SIGINT/SIGTERM handlers\n";
    return 1;
  }
  const bool tty = ::isatty(STDOUT_FILENO) != 0;
  std::cout << "vision-nav record: " << in.sources.camera->name() << " -> " << cli.dir
            << (cli.duration_s > 0.0 ? " for " + std::to_string(cli.duration_s) + " s"
                                     : std::string(" until Ctrl-C"))
            << std::endl;
  auto summary = app::run_record(
      std::move(o), std::move(in),
      [&] {
        const auto sig = signals.wait(0);
        return sig && *sig != SIGHUP;  // SIGINT / SIGTERM stop cleanly; SIGHUP is ignored
      },
      [&](const app::RecordStats& s) {
        if (tty) {
          std::cout << "\r" << app::format_record_progress(s) << "\033[K" << std::flush;
        } else {
          std::cout << app::format_record_progress(s) << std::endl;
        }
      });
  if (tty) std::cout << "\n";
  if (rig) rig->stop();
  if (!summary) {
    std::cerr << "vision-nav record: " << summary.error().message << "\n";
    return 1;
  }
  std::cout << app::format_record_summary(*summary) << std::endl;
  return 0;
}

}  // namespace

Command add_record(CLI::App& root) {
  auto cli = std::make_shared<RecordCli>();
  auto* cmd = root.add_subcommand(
      "record", "Record camera, IMU, rangefinder and FC telemetry into an EuRoC/ASL folder");
  cmd->add_option("dir", cli->dir, "Output folder (mav0/ is created inside)")->required();
  cmd->add_option("--config", cli->config_path, "Config file: camera, rangefinder, MAVLink link");
  cmd->add_option("--duration", cli->duration_s, "Stop after S seconds (0 = until Ctrl-C)")
      ->capture_default_str();
  cmd->add_option("--format", cli->format, "Image files: png (lossless) or raw (PGM, least CPU)")
      ->capture_default_str();
  cmd->add_option("--png-level", cli->png_level, "PNG zlib level 0-9")->capture_default_str();
  cmd->add_option("--queue", cli->frame_queue, "Frames waiting for the disk before drops")
      ->capture_default_str();
  cmd->add_option("--mavlink", cli->mavlink, "FC link URL (default: the config's mavlink.url)");
  cmd->add_flag("--sim", cli->sim, "Record the built-in simulator and a simulated FC");
  cmd->add_option("--trajectory", cli->trajectory, "--sim: trajectory")->capture_default_str();
  cmd->add_option("--fps", cli->fps, "--sim: camera rate [Hz]")->capture_default_str();
  return {cmd, [cli] { return run(*cli); }};
}

}  // namespace vn::cli
