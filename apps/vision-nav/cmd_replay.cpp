// vision-nav replay DIR: an estimator on a recorded EuRoC/ASL dataset, as fast as it runs, with
// error figures against ground truth when the dataset has it.

#include <unistd.h>

#include <iostream>
#include <memory>
#include <string>

#include "app/replay.hpp"
#include "commands.hpp"
#include "core/config.hpp"
#include "core/fs.hpp"

namespace vn::cli {
namespace {

struct ReplayCli {
  std::string dir;
  std::string mode{"optical_flow"};
  std::string config_path;
  std::string json_path;
  std::string plot_path;
  bool sim3{false};
  bool se3{false};
};

int run(const ReplayCli& cli) {
  app::ReplayOptions o;
  o.dir = cli.dir;
  if (!cli.config_path.empty()) {
    auto config = load_config_file(cli.config_path);
    if (!config) {
      std::cerr << "vision-nav replay: " << config.error().message << "\n";
      return 1;
    }
    o.config = *config;
  }
  auto mode = parse_mode(cli.mode);
  if (!mode) {
    std::cerr << "vision-nav replay: --mode: " << mode.error().message << "\n";
    return 1;
  }
  o.config.mode = *mode;
  if (*mode == Mode::kOpticalFlowDegraded)
    o.config.rangefinder.topology = RangefinderTopology::kNone;
  o.align_sim3 = cli.sim3;
  o.vio_align_position_yaw = !cli.se3;
  const bool tty = ::isatty(STDOUT_FILENO) != 0;
  auto report = app::run_replay(o, [&](const app::ReplayProgress& p) {
    if (tty) {
      std::cout << "\r" << app::format_progress(p) << "\033[K" << std::flush;
    } else {
      std::cout << app::format_progress(p) << "\n";
    }
  });
  if (tty) std::cout << "\n";
  if (!report) {
    std::cerr << "vision-nav replay: " << report.error().message << "\n";
    return 1;
  }
  std::cout << app::format_replay(*report) << "\n";
  if (!cli.json_path.empty()) {
    if (auto st = write_file_atomic(cli.json_path, app::replay_json(*report) + "\n"); !st) {
      std::cerr << "vision-nav replay: --json: " << st.error().message << "\n";
      return 1;
    }
  }
  if (!cli.plot_path.empty()) {
    if (auto st = write_file_atomic(cli.plot_path, app::replay_svg(*report)); !st) {
      std::cerr << "vision-nav replay: --plot: " << st.error().message << "\n";
      return 1;
    }
  }
  return 0;
}

}  // namespace

Command add_replay(CLI::App& root) {
  auto cli = std::make_shared<ReplayCli>();
  auto* cmd = root.add_subcommand("replay",
                                  "Run an estimator on a recorded EuRoC/ASL dataset and score it");
  cmd->add_option("dir", cli->dir, "Dataset folder (holds mav0/)")->required();
  cmd->add_option("--mode", cli->mode, "Estimator mode")->capture_default_str();
  cmd->add_option("--config", cli->config_path, "Config file for estimator settings");
  cmd->add_option("--json", cli->json_path, "Write the error figures as JSON to FILE");
  cmd->add_option("--plot", cli->plot_path, "Write an SVG of estimate against ground truth");
  cmd->add_flag("--sim3", cli->sim3, "VIO: align with Sim(3) (monocular without metric scale)");
  cmd->add_flag("--se3", cli->se3,
                "VIO: align with SE(3) instead of position+yaw (the default for VIO, whose roll "
                "and pitch are observable)");
  return {cmd, [cli] { return run(*cli); }};
}

}  // namespace vn::cli
