// vision-nav sim: an estimator on the built-in simulator, scored against ground truth.

#include <unistd.h>

#include <iostream>
#include <memory>
#include <string>

#include "app/sim_run.hpp"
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
};

// "auto" runs the flow estimator when this build has it, else the null estimator (mode off).
vn::Result<vn::Mode> resolve_sim_mode(const std::string& name) {
  if (name != "auto") return vn::parse_mode(name);
  const auto& reg = vn::estimators::builtin_registry();
  return reg.available(vn::estimators::estimator_id_for_mode(vn::Mode::kOpticalFlow))
             ? vn::Mode::kOpticalFlow
             : vn::Mode::kOff;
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
      "sim", "Run an estimator on the built-in simulator and score it against truth");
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
  sim->add_flag("--fast", cli->fast, "Run as fast as possible instead of in real time");
  sim->add_flag("--quiet", cli->quiet, "No live status line, summary only");
  return {sim, [cli, opts] { return cmd_sim(*cli, *opts); }};
}

}  // namespace vn::cli
