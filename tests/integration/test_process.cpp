// The vision-nav process as systemd runs it: `vision-nav sim` (the real service on the
// simulator) with NOTIFY_SOCKET and WATCHDOG_USEC set, talking to an "autopilot" that is this
// test on a UDP socket. Checks READY=1, watchdog pings from the pipeline, SIGHUP not stopping
// it, and SIGTERM giving STOPPING=1, FLIGHT_TERMINATION heartbeats and exit code 0.
// Waits are hang guards, not timing asserts.
#include <arpa/inet.h>
#include <fcntl.h>
#include <gtest/gtest.h>
#include <netinet/in.h>
#include <poll.h>
#include <signal.h>
#include <spawn.h>
#include <sys/socket.h>
#include <sys/un.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <array>
#include <chrono>
#include <cstring>
#include <filesystem>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "mavlink/codec.hpp"
#include "mavlink/generated/messages.hpp"

extern char** environ;

namespace {

namespace fs = std::filesystem;
using Clock = std::chrono::steady_clock;

struct Fd {
  int fd{-1};
  explicit Fd(int f) : fd(f) {}
  ~Fd() {
    if (fd >= 0) ::close(fd);
  }
  Fd(const Fd&) = delete;
  Fd& operator=(const Fd&) = delete;
};

// Everything the process told systemd and the autopilot, gathered by one poll loop.
struct Observed {
  std::vector<std::string> notify;   // datagrams on NOTIFY_SOCKET
  std::vector<uint8_t> hb_statuses;  // HEARTBEAT.system_status from the flow component
  int flow_messages{0};              // OPTICAL_FLOW frames
};

void drain(int notify_fd, int udp_fd, vn::mavlink::Parser& parser, Observed& seen, int timeout_ms) {
  std::array<pollfd, 2> p{pollfd{notify_fd, POLLIN, 0}, pollfd{udp_fd, POLLIN, 0}};
  if (::poll(p.data(), p.size(), timeout_ms) <= 0) return;
  std::array<uint8_t, 4096> buf{};
  if ((p[0].revents & POLLIN) != 0) {
    const ssize_t n = ::recv(notify_fd, buf.data(), buf.size(), MSG_DONTWAIT);
    if (n > 0)
      seen.notify.emplace_back(reinterpret_cast<const char*>(buf.data()), static_cast<size_t>(n));
  }
  if ((p[1].revents & POLLIN) != 0) {
    const ssize_t n = ::recv(udp_fd, buf.data(), buf.size(), MSG_DONTWAIT);
    if (n > 0) {
      parser.feed(std::span<const uint8_t>(buf.data(), static_cast<size_t>(n)),
                  [&](const vn::mavlink::Frame& f) {
                    if (f.compid != 198) return;
                    auto m = vn::mavlink::decode(f);
                    if (!m) return;
                    if (const auto* hb = std::get_if<vn::mavlink::Heartbeat>(&*m)) {
                      seen.hb_statuses.push_back(hb->system_status);
                    } else if (std::holds_alternative<vn::mavlink::OpticalFlow>(*m)) {
                      ++seen.flow_messages;
                    }
                  });
    }
  }
}

bool contains(const std::vector<std::string>& v, const std::string& needle) {
  for (const auto& s : v) {
    if (s.find(needle) != std::string::npos) return true;
  }
  return false;
}

int count_of(const std::vector<std::string>& v, const std::string& needle) {
  int n = 0;
  for (const auto& s : v) n += s.find(needle) != std::string::npos ? 1 : 0;
  return n;
}

TEST(Process, SimServiceSpeaksSystemdAndStopsCleanly) {
  const fs::path dir = fs::temp_directory_path() / ("vn_proc_" + std::to_string(::getpid()));
  fs::remove_all(dir);
  fs::create_directories(dir);
  const std::string notify_path = (dir / "notify.sock").string();

  Fd notify(::socket(AF_UNIX, SOCK_DGRAM | SOCK_CLOEXEC, 0));
  ASSERT_GE(notify.fd, 0);
  sockaddr_un un{};
  un.sun_family = AF_UNIX;
  ASSERT_LT(notify_path.size(), sizeof(un.sun_path));
  std::memcpy(un.sun_path, notify_path.c_str(), notify_path.size() + 1);
  ASSERT_EQ(::bind(notify.fd, reinterpret_cast<sockaddr*>(&un), sizeof(un)), 0);

  // The "autopilot": a UDP socket the service sends to (udp://127.0.0.1:PORT).
  Fd udp(::socket(AF_INET, SOCK_DGRAM | SOCK_CLOEXEC, 0));
  ASSERT_GE(udp.fd, 0);
  sockaddr_in in{};
  in.sin_family = AF_INET;
  in.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  ASSERT_EQ(::bind(udp.fd, reinterpret_cast<sockaddr*>(&in), sizeof(in)), 0);
  socklen_t len = sizeof(in);
  ASSERT_EQ(::getsockname(udp.fd, reinterpret_cast<sockaddr*>(&in), &len), 0);
  const std::string url = "udp://127.0.0.1:" + std::to_string(ntohs(in.sin_port));
  // The mirror (a ground station or a logger) gets a copy of every frame.
  Fd mirror(::socket(AF_INET, SOCK_DGRAM | SOCK_CLOEXEC, 0));
  in.sin_port = 0;
  ASSERT_EQ(::bind(mirror.fd, reinterpret_cast<sockaddr*>(&in), sizeof(in)), 0);
  len = sizeof(in);
  ASSERT_EQ(::getsockname(mirror.fd, reinterpret_cast<sockaddr*>(&in), &len), 0);
  const std::string mirror_url = "udp://127.0.0.1:" + std::to_string(ntohs(in.sin_port));
  const std::string health_path = (dir / "health.sock").string();

  std::vector<std::string> args = {VN_CLI_PATH,   "sim",        "--duration",
                                   "60",          "--quiet",    "--fps",
                                   "15",          "--width",    "160",
                                   "--http-port", "0",          "--mavlink",
                                   url,           "--data-dir", (dir / "data").string(),
                                   "--mirror",    mirror_url,   "--health-socket",
                                   health_path};
  std::vector<char*> argv;
  for (auto& a : args) argv.push_back(a.data());
  argv.push_back(nullptr);
  std::vector<std::string> env_store = {"NOTIFY_SOCKET=" + notify_path, "WATCHDOG_USEC=400000"};
  for (char** e = environ; *e != nullptr; ++e) {
    const std::string kv(*e);
    if (kv.rfind("NOTIFY_SOCKET=", 0) != 0 && kv.rfind("WATCHDOG_", 0) != 0)
      env_store.push_back(kv);
  }
  std::vector<char*> envp;
  for (auto& e : env_store) envp.push_back(e.data());
  envp.push_back(nullptr);
  posix_spawn_file_actions_t fa;
  posix_spawn_file_actions_init(&fa);
  const std::string log = (dir / "out.log").string();
  posix_spawn_file_actions_addopen(&fa, STDOUT_FILENO, log.c_str(), O_WRONLY | O_CREAT | O_TRUNC,
                                   0644);
  posix_spawn_file_actions_adddup2(&fa, STDOUT_FILENO, STDERR_FILENO);
  pid_t pid = -1;
  ASSERT_EQ(::posix_spawn(&pid, VN_CLI_PATH, &fa, nullptr, argv.data(), envp.data()), 0);
  posix_spawn_file_actions_destroy(&fa);

  vn::mavlink::Parser parser;
  Observed seen;
  const auto pump_until = [&](auto pred, std::chrono::seconds limit) {
    const auto end = Clock::now() + limit;
    while (Clock::now() < end && !pred()) drain(notify.fd, udp.fd, parser, seen, 50);
    return pred();
  };
  const bool ready =
      pump_until([&] { return contains(seen.notify, "READY=1"); }, std::chrono::seconds(60));
  EXPECT_TRUE(ready) << "no READY=1";
  // The pipeline's own loop pings the watchdog (every WATCHDOG_USEC / 2).
  EXPECT_TRUE(pump_until([&] { return count_of(seen.notify, "WATCHDOG=1") >= 3; },
                         std::chrono::seconds(30)));
  EXPECT_TRUE(pump_until([&] { return seen.flow_messages >= 10; }, std::chrono::seconds(30)))
      << "flow messages at the autopilot: " << seen.flow_messages;

  // The mirror saw the same stream; the health socket gives one snapshot per line.
  {
    vn::mavlink::Parser mp;
    Observed mseen;
    Fd none(::socket(AF_UNIX, SOCK_DGRAM | SOCK_CLOEXEC, 0));
    for (int i = 0; i < 100 && mseen.flow_messages < 5; ++i)
      drain(none.fd, mirror.fd, mp, mseen, 50);
    EXPECT_GE(mseen.flow_messages, 5) << "the mirror got no OPTICAL_FLOW";
    Fd hs(::socket(AF_UNIX, SOCK_STREAM | SOCK_CLOEXEC, 0));
    sockaddr_un ha{};
    ha.sun_family = AF_UNIX;
    std::memcpy(ha.sun_path, health_path.c_str(), health_path.size() + 1);
    ASSERT_EQ(::connect(hs.fd, reinterpret_cast<sockaddr*>(&ha), sizeof(ha)), 0);
    std::string lines;
    std::array<char, 8192> buf{};
    for (int i = 0; i < 100 && std::count(lines.begin(), lines.end(), '\n') < 2; ++i) {
      pollfd p{hs.fd, POLLIN, 0};
      if (::poll(&p, 1, 50) <= 0) continue;
      const ssize_t n = ::recv(hs.fd, buf.data(), buf.size(), 0);
      if (n <= 0) break;
      lines.append(buf.data(), static_cast<size_t>(n));
    }
    ASSERT_GE(std::count(lines.begin(), lines.end(), '\n'), 2) << lines;
    const auto first = nlohmann::json::parse(lines.substr(0, lines.find('\n')), nullptr, false);
    ASSERT_TRUE(first.is_object()) << lines.substr(0, 200);
    EXPECT_EQ(first["mode"], "optical_flow");
    EXPECT_TRUE(first.contains("preArmReport"));
  }

  // SIGHUP reloads (sim has no config file: refused, logged) and does not stop the process.
  ASSERT_EQ(::kill(pid, SIGHUP), 0);
  const int pings = count_of(seen.notify, "WATCHDOG=1");
  EXPECT_TRUE(pump_until([&] { return count_of(seen.notify, "WATCHDOG=1") >= pings + 2; },
                         std::chrono::seconds(30)))
      << "pipeline stopped after SIGHUP";
  int status = 0;
  EXPECT_EQ(::waitpid(pid, &status, WNOHANG), 0) << "the process ended on SIGHUP";

  // SIGTERM: STOPPING=1, FLIGHT_TERMINATION heartbeats to the autopilot, exit code 0.
  const size_t hb_before = seen.hb_statuses.size();
  ASSERT_EQ(::kill(pid, SIGTERM), 0);
  pid_t done = 0;
  const auto end = Clock::now() + std::chrono::seconds(30);
  while (Clock::now() < end && (done = ::waitpid(pid, &status, WNOHANG)) == 0) {
    drain(notify.fd, udp.fd, parser, seen, 20);
  }
  for (int i = 0; i < 10; ++i) drain(notify.fd, udp.fd, parser, seen, 20);  // late datagrams
  if (done == 0) {
    ::kill(pid, SIGKILL);
    ::waitpid(pid, &status, 0);
    FAIL() << "the process did not stop within 30 s of SIGTERM";
  }
  ASSERT_TRUE(WIFEXITED(status));
  EXPECT_EQ(WEXITSTATUS(status), 0);
  EXPECT_TRUE(contains(seen.notify, "STOPPING=1"));
  bool terminated = false;
  for (size_t i = hb_before; i < seen.hb_statuses.size(); ++i) {
    terminated = terminated || seen.hb_statuses[i] == vn::mavlink::MAV_STATE_FLIGHT_TERMINATION;
  }
  EXPECT_TRUE(terminated) << "no FLIGHT_TERMINATION heartbeat after SIGTERM";
  fs::remove_all(dir);
}

}  // namespace
