// vision-nav command line: the only place CLI11 is used. Each subcommand (cmd_<name>.cpp) maps
// options onto a library call and turns its Result into an exit code and a message.

#include <CLI/CLI.hpp>
#include <vector>

#include "commands.hpp"

int main(int argc, char** argv) {
  CLI::App app{"vision-nav: GPS-free position and velocity for ArduPilot, PX4 and iNav"};
  app.require_subcommand(1);
  const std::vector<vn::cli::Command> commands{
      vn::cli::add_check_config(app), vn::cli::add_sim(app),      vn::cli::add_run(app),
      vn::cli::add_serve_sim(app),    vn::cli::add_fc_setup(app), vn::cli::add_calibrate(app),
      vn::cli::add_detect(app),       vn::cli::add_replay(app),   vn::cli::add_record(app),
  };
  CLI11_PARSE(app, argc, argv);
  for (const auto& c : commands) {
    if (c.app->parsed()) return c.run();
  }
  return 2;
}
