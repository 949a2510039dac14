#pragma once
// Each subcommand lives in its own cmd_<name>.cpp and registers itself here: it adds its
// CLI11 subcommand to the root app and returns the action to run when it was chosen.

#include <CLI/CLI.hpp>
#include <functional>

namespace vn::cli {

/// A registered subcommand: its CLI11 node and what to run when it is parsed.
struct Command {
  CLI::App* app{nullptr};    ///< the subcommand (owned by the root app)
  std::function<int()> run;  ///< returns the process exit code
};

Command add_check_config(CLI::App& root);
Command add_sim(CLI::App& root);
Command add_run(CLI::App& root);
Command add_serve_sim(CLI::App& root);
Command add_fc_setup(CLI::App& root);
Command add_calibrate(CLI::App& root);
Command add_detect(CLI::App& root);
Command add_replay(CLI::App& root);
Command add_record(CLI::App& root);

}  // namespace vn::cli
