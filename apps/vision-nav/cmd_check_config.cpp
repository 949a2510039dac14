// vision-nav check-config FILE: validate and print the effective config.

#include <iostream>
#include <memory>
#include <string>

#include "commands.hpp"
#include "core/config.hpp"

namespace vn::cli {

Command add_check_config(CLI::App& root) {
  auto path = std::make_shared<std::string>();
  auto* cmd =
      root.add_subcommand("check-config", "Validate a config file and print the effective config");
  cmd->add_option("file", *path, "YAML config file")->required();
  return {cmd, [path] {
            auto config = load_config_file(*path);
            if (!config) {
              std::cerr << "vision-nav check-config: " << config.error().message << "\n";
              return 1;
            }
            std::cout << "# effective config of " << *path << " (valid)\n" << to_yaml(*config);
            return 0;
          }};
}

}  // namespace vn::cli
