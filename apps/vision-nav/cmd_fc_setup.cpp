// vision-nav fc-setup: read the autopilot's parameters for a mode, show what would change, and
// write them only with --apply (each write read back).

#include <fmt/format.h>

#include <chrono>
#include <iostream>
#include <memory>
#include <string>
#include <thread>

#include "commands.hpp"
#include "core/config.hpp"
#include "mavlink/link.hpp"
#include "mavlink/link_url.hpp"
#include "mavlink/params.hpp"
#include "mavlink/router.hpp"

namespace vn::cli {
namespace {

struct FcSetupCli {
  std::string config_path;
  std::string mavlink_url;
  std::string firmware;
  std::string mode;
  bool apply{false};
  bool no_companion_rangefinder{false};
  double flow_delay_ms{-1.0};
  double vio_delay_ms{-1.0};
  double timeout_s{1.0};
};

int run(const FcSetupCli& cli) {
  Config config;
  if (!cli.config_path.empty()) {
    auto loaded = load_config_file(cli.config_path);
    if (!loaded) {
      std::cerr << "vision-nav fc-setup: " << loaded.error().message << "\n";
      return 1;
    }
    config = *loaded;
  }
  // Command-line values override the config; run them through the same validation.
  if (!cli.mavlink_url.empty()) config.mavlink.url = cli.mavlink_url;
  if (!cli.mode.empty()) {
    auto m = parse_mode(cli.mode);
    if (!m) {
      std::cerr << "vision-nav fc-setup: --mode: " << m.error().message << "\n";
      return 1;
    }
    config.mode = *m;
  }
  if (!cli.firmware.empty()) {
    auto fw = parse_firmware(cli.firmware);
    if (!fw) {
      std::cerr << "vision-nav fc-setup: --firmware: " << fw.error().message << "\n";
      return 1;
    }
    config.firmware = *fw;
  }
  if (auto issues = validate(config); !issues.empty()) {
    for (const auto& i : issues)
      std::cerr << "vision-nav fc-setup: " << i.field << ": " << i.message << "\n";
    return 1;
  }

  mavlink::FcSetupOptions so;
  so.firmware = config.firmware;
  so.mode = std::string(to_string(config.mode));
  so.companion_rangefinder = !cli.no_companion_rangefinder &&
                             (config.rangefinder.topology == RangefinderTopology::kCompanion ||
                              config.rangefinder.topology == RangefinderTopology::kBoth);
  if (cli.flow_delay_ms >= 0) so.flow_delay_ms = cli.flow_delay_ms;
  if (cli.vio_delay_ms >= 0) so.vio_delay_ms = cli.vio_delay_ms;
  so.flow_quality_min = config.flow_quality_min;

  // iNav has no MAVLink parameters: the table call explains what to set in its CLI instead.
  if (auto targets = mavlink::fc_param_targets(so); !targets) {
    std::cerr << "vision-nav fc-setup: " << targets.error().message << "\n";
    return 1;
  }

  auto url = mavlink::parse_link_url(config.mavlink.url);
  if (!url) {
    std::cerr << "vision-nav fc-setup: mavlink.url: " << url.error().message << "\n";
    return 1;
  }
  auto link = mavlink::make_link(*url);
  if (!link) {
    std::cerr << "vision-nav fc-setup: " << link.error().message << "\n";
    return 1;
  }
  const Clock& clock = MonotonicClock::instance();
  mavlink::RouterOptions ro;
  ro.system_id = static_cast<uint8_t>(config.mavlink.system_id);
  ro.fc_system_id = static_cast<uint8_t>(config.mavlink.fc_system_id);
  ro.flow_component_id = static_cast<uint8_t>(config.mavlink.flow_component_id);
  ro.vio_component_id = static_cast<uint8_t>(config.mavlink.vio_component_id);
  mavlink::Router router(ro, [&](std::span<const uint8_t> b) { return (*link)->send(b); });
  uint8_t seq = 0;
  mavlink::ParamClient client(
      {.firmware = config.firmware,
       .target_system = static_cast<uint8_t>(config.mavlink.fc_system_id),
       .target_component = static_cast<uint8_t>(config.mavlink.fc_component_id),
       .timeout_ns = s_to_ns(cli.timeout_s)},
      [&](const mavlink::Message& msg) {
        (*link)->send(mavlink::encode(msg, {seq++, ro.system_id, ro.flow_component_id}));
      });
  router.subscribe<mavlink::ParamValue>(
      [&](const mavlink::ParamValue& pv, const mavlink::RxMeta&) { client.on_param_value(pv); });
  (*link)->set_receive_handler(
      [&](std::span<const uint8_t> b) { router.on_bytes(b, clock.now_ns()); });
  (*link)->start();
  router.tick(clock.now_ns());  // a heartbeat first, so an FC or router learns who we are

  const auto stop_link = [&] { (*link)->stop(); };
  std::cout << fmt::format("fc-setup: {} for mode {} over {}\n", to_string(config.firmware),
                           so.mode, config.mavlink.url);
  auto plan = mavlink::plan_fc_setup(client, so);
  if (!plan) {
    stop_link();
    std::cerr << "vision-nav fc-setup: " << plan.error().message << "\n";
    return 1;
  }
  if (!plan->changes.empty() && plan->missing.size() == plan->changes.size()) {
    stop_link();
    std::cerr << fmt::format(
        "vision-nav fc-setup: the autopilot answered none of {} parameter reads within {} s each "
        "over {}; check the link URL, that the FC is powered and that it is {}\n",
        plan->changes.size(), cli.timeout_s, config.mavlink.url, to_string(config.firmware));
    return 1;
  }
  int to_change = 0;
  for (const auto& c : plan->changes) {
    const std::string current = c.current ? fmt::format("{:g}", *c.current) : "(unknown)";
    std::cout << fmt::format("  {:<16} {:>10} -> {:<8} {}  {}\n", c.target.name, current,
                             fmt::format("{:g}", c.target.value),
                             c.needs_change ? "CHANGE" : "ok    ", c.target.why);
    to_change += c.needs_change ? 1 : 0;
  }
  for (const auto& m : plan->missing) std::cout << "  missing on the FC: " << m << "\n";
  if (!cli.apply) {
    stop_link();
    std::cout << fmt::format("{} parameter(s) would change; run again with --apply to write them\n",
                             to_change);
    return 0;
  }
  auto applied = mavlink::apply_fc_setup(client, *plan);
  stop_link();
  if (!applied) {
    std::cerr << "vision-nav fc-setup: " << applied.error().message << "\n";
    return 1;
  }
  for (const auto& a : *applied) {
    std::cout << fmt::format("  wrote {:<16} {:g} -> {:g} (read back)\n", a.name, a.before,
                             a.after);
  }
  std::cout << fmt::format(
      "{} parameter(s) written and confirmed; reboot the autopilot if it asks\n", applied->size());
  return 0;
}

}  // namespace

Command add_fc_setup(CLI::App& root) {
  auto cli = std::make_shared<FcSetupCli>();
  auto* cmd = root.add_subcommand(
      "fc-setup", "Show (and with --apply write) the autopilot parameters for a mode");
  cmd->add_option("--config", cli->config_path,
                  "Config file (link, firmware, mode, component ids)");
  cmd->add_option("--mavlink", cli->mavlink_url, "FC link URL, overrides the config");
  cmd->add_option("--firmware", cli->firmware, "ardupilot | px4 | inav, overrides the config");
  cmd->add_option("--mode", cli->mode, "Mode to prepare the autopilot for, overrides the config");
  cmd->add_flag("--apply", cli->apply, "Write the changes (each is read back)");
  cmd->add_flag("--no-companion-rangefinder", cli->no_companion_rangefinder,
                "The FC owns the rangefinder (do not set RNGFND1_TYPE=10)");
  cmd->add_option("--flow-delay-ms", cli->flow_delay_ms,
                  "Measured flow latency for EK3_FLOW_DELAY / EKF2_OF_DELAY");
  cmd->add_option("--vio-delay-ms", cli->vio_delay_ms,
                  "Measured VIO latency for VISO_DELAY_MS / EKF2_EV_DELAY");
  cmd->add_option("--timeout", cli->timeout_s, "Seconds to wait for each PARAM_VALUE")
      ->capture_default_str();
  return {cmd, [cli] { return run(*cli); }};
}

}  // namespace vn::cli
