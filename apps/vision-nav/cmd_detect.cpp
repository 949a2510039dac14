// vision-nav detect: what autodetect finds on this machine (cameras, rangefinders, IMU, profile)
// and the mode it suggests.

#include <iostream>
#include <memory>
#include <string>

#include "autodetect/detect.hpp"
#include "commands.hpp"
#include "core/config.hpp"

namespace vn::cli {
namespace {

struct DetectCli {
  std::string config_path;
  std::string root{"/"};
  bool json{false};
  bool no_uart{false};
  bool no_i2c{false};
};

int run(const DetectCli& cli) {
  autodetect::DetectOptions o;
  o.tree = hal::DeviceTree{cli.root};
  o.probe_uart = !cli.no_uart;
  o.probe_i2c = !cli.no_i2c;
  // The FC's serial port (from the link config) is never probed.
  if (!cli.config_path.empty()) {
    auto config = load_config_file(cli.config_path);
    if (!config) {
      std::cerr << "vision-nav detect: " << config.error().message << "\n";
      return 1;
    }
    o.mavlink_url = config->mavlink.url;
  } else {
    o.mavlink_url = Config{}.mavlink.url;
  }
  auto report = autodetect::detect(o);
  if (!report) {
    std::cerr << "vision-nav detect: " << report.error().message << "\n";
    return 1;
  }
  if (cli.json) {
    std::cout << autodetect::to_json(*report).dump(2) << "\n";
  } else {
    std::cout << autodetect::to_text(*report);
  }
  return 0;
}

}  // namespace

Command add_detect(CLI::App& root) {
  auto cli = std::make_shared<DetectCli>();
  auto* cmd = root.add_subcommand(
      "detect", "Print the cameras, rangefinders and IMU found, and the suggested mode");
  cmd->add_option("--config", cli->config_path, "Config file (its FC serial port is never probed)");
  cmd->add_option("--root", cli->root, "Look for /dev, /sys, /etc under this folder (testing)")
      ->capture_default_str();
  cmd->add_flag("--json", cli->json, "Machine-readable output");
  cmd->add_flag("--no-uart", cli->no_uart, "Do not listen on serial ports");
  cmd->add_flag("--no-i2c", cli->no_i2c, "Do not probe I2C buses");
  return {cmd, [cli] { return run(*cli); }};
}

}  // namespace vn::cli
