// vision-nav run --config FILE: the long-running service (systemd Type=notify).

#include <iostream>
#include <memory>
#include <string>

#include "app/service.hpp"
#include "commands.hpp"

namespace vn::cli {

Command add_run(CLI::App& root) {
  struct Opts {
    std::string config{"/etc/vision-nav/vision-nav.yaml"};
    std::string web_root;
    std::string data_dir;
  };
  auto o = std::make_shared<Opts>();
  auto* cmd = root.add_subcommand(
      "run", "Run the service (SIGTERM/SIGINT stop, SIGHUP reloads the config)");
  cmd->add_option("--config", o->config, "YAML config file")->capture_default_str();
  cmd->add_option("--web-root", o->web_root, "dashboard files to serve at /");
  cmd->add_option("--data-dir", o->data_dir, "override the config's data_dir");
  return {cmd, [o] {
            vn::app::ServiceOptions so;
            so.config_path = o->config;
            so.web_root = o->web_root;
            if (!o->data_dir.empty()) so.data_dir = o->data_dir;
            vn::app::Service service(so);
            if (auto r = service.start(); !r) {
              std::cerr << "vision-nav run: " << r.error().message << "\n";
              return 1;
            }
            std::cerr << "vision-nav run: started (" << o->config << "), HTTP port "
                      << service.http_port() << "\n";
            return service.run_until_signal();
          }};
}

}  // namespace vn::cli
