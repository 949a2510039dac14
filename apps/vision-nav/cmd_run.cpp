// vision-nav run --config FILE: the long-running service (systemd Type=notify).

#include <unistd.h>

#include <cstdlib>
#include <filesystem>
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
    std::string mirror;
    std::string health_socket;
  };
  auto o = std::make_shared<Opts>();
  auto* cmd = root.add_subcommand(
      "run", "Run the service (SIGTERM/SIGINT stop, SIGHUP reloads the config)");
  cmd->add_option("--config", o->config, "YAML config file")->capture_default_str();
  cmd->add_option("--web-root", o->web_root, "dashboard files to serve at /");
  cmd->add_option("--data-dir", o->data_dir, "override the config's data_dir");
  cmd->add_option("--mirror", o->mirror,
                  "copy every frame sent to the autopilot to this link (udp://host:port, ...)");
  cmd->add_option("--health-socket", o->health_socket,
                  "stream the health snapshot as JSON lines on this Unix socket");
  return {cmd, [o] {
            vn::app::ServiceOptions so;
            so.config_path = o->config;
            so.web_root = o->web_root;
            if (!o->data_dir.empty()) so.data_dir = o->data_dir;
            so.mirror_url = o->mirror;
            // VIO engines are looked up under this install's prefix only (<prefix>/bin/vision-nav
            // → <prefix>/libexec/vision-nav, <prefix>/vendor); the control socket goes to
            // systemd's RuntimeDirectory when set.
            std::error_code ec;
            const auto exe = std::filesystem::read_symlink("/proc/self/exe", ec);
            if (!ec && exe.parent_path().filename() == "bin") {
              so.vio.engine.install_dir = exe.parent_path().parent_path();
            }
            if (const char* rt = std::getenv("RUNTIME_DIRECTORY"); rt != nullptr && *rt != '\0') {
              so.vio.engine.runtime_dir = rt;
            }
            so.health_socket = o->health_socket;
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
