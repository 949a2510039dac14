// The shipped systemd unit and default config: the unit drops privileges and device access it
// does not need (asserted directive by directive, and checked by `systemd-analyze verify`), and
// the default config keeps the API on loopback.
#include <gtest/gtest.h>
#include <unistd.h>

#include <cstdio>
#include <filesystem>
#include <fstream>
#include <map>
#include <sstream>
#include <string>
#include <vector>

#include "core/config.hpp"
#include "core/fs.hpp"

namespace vn {
namespace {

namespace fs = std::filesystem;
const fs::path kUnit = fs::path(VN_SOURCE_DIR) / "packaging" / "vision-nav.service";

// [Service] key → every value it is given (DeviceAllow appears many times).
std::multimap<std::string, std::string> service_section(const std::string& text) {
  std::multimap<std::string, std::string> out;
  std::istringstream in(text);
  std::string line, section;
  while (std::getline(in, line)) {
    if (line.empty() || line[0] == '#' || line[0] == ';') continue;
    if (line[0] == '[') {
      section = line;
      continue;
    }
    const auto eq = line.find('=');
    if (section == "[Service]" && eq != std::string::npos)
      out.emplace(line.substr(0, eq), line.substr(eq + 1));
  }
  return out;
}

std::vector<std::string> values(const std::multimap<std::string, std::string>& m,
                                const std::string& key) {
  std::vector<std::string> v;
  for (auto [it, end] = m.equal_range(key); it != end; ++it) v.push_back(it->second);
  return v;
}

std::string only(const std::multimap<std::string, std::string>& m, const std::string& key) {
  const auto v = values(m, key);
  return v.size() == 1 ? v[0] : "<" + std::to_string(v.size()) + " values>";
}

std::string run(const std::string& cmd) {
  std::string out;
  FILE* p = ::popen((cmd + " 2>&1").c_str(), "r");
  if (p == nullptr) return "popen failed";
  char buf[512];
  while (std::fgets(buf, sizeof buf, p) != nullptr) out += buf;
  const int rc = ::pclose(p);
  if (rc != 0) out += "exit status " + std::to_string(rc);
  return out;
}

// The unit with the CMake placeholders filled so systemd can check every path it names.
fs::path configured_unit(const std::string& text, const std::string& extra = "") {
  std::string s = text;
  for (const auto& [from, to] :
       {std::pair<std::string, std::string>{"@CMAKE_INSTALL_FULL_BINDIR@/vision-nav", "/bin/true"},
        {"@CMAKE_INSTALL_FULL_DATADIR@", "/usr/share"}}) {
    for (auto pos = s.find(from); pos != std::string::npos; pos = s.find(from))
      s.replace(pos, from.size(), to);
  }
  if (!extra.empty()) s.replace(s.find("[Service]\n"), 10, "[Service]\n" + extra);
  const fs::path dir = fs::temp_directory_path() / ("vn-unit-" + std::to_string(::getpid()));
  fs::create_directories(dir);
  const fs::path p = dir / "vision-nav.service";
  std::ofstream(p) << s;
  return p;
}

TEST(SystemdUnit, DropsPrivilegesAndLimitsDevices) {
  auto text = read_file(kUnit);
  ASSERT_TRUE(text) << text.error().message;
  const auto s = service_section(*text);
  EXPECT_EQ(only(s, "NoNewPrivileges"), "yes");
  EXPECT_EQ(only(s, "ProtectSystem"), "strict");
  EXPECT_EQ(only(s, "ProtectHome"), "yes");
  EXPECT_EQ(only(s, "PrivateTmp"), "yes");
  EXPECT_EQ(only(s, "CapabilityBoundingSet"), "") << "no capabilities at all";
  EXPECT_EQ(only(s, "AmbientCapabilities"), "");
  EXPECT_EQ(only(s, "StateDirectory"), "vision-nav")
      << "the one writable place (calibration, state)";
  EXPECT_TRUE(values(s, "ReadWritePaths").empty()) << "nothing else writable";
  EXPECT_EQ(only(s, "DevicePolicy"), "closed");
  const auto allowed = values(s, "DeviceAllow");
  for (const char* dev : {"char-video4linux rw", "char-media rw", "char-ttyS rw", "char-ttyAMA rw",
                          "char-ttyUSB rw", "char-ttyACM rw", "char-i2c rw"}) {
    EXPECT_NE(std::find(allowed.begin(), allowed.end(), dev), allowed.end())
        << "missing DeviceAllow=" << dev;
  }
  for (const auto& a : allowed) {
    EXPECT_EQ(a.find("block-"), std::string::npos) << "no block devices: " << a;
    EXPECT_NE(a.rfind("char-", 0), std::string::npos) << "device classes only, no wildcard: " << a;
  }
  EXPECT_EQ(only(s, "SupplementaryGroups"), "video dialout");
  // The watchdog and notify wiring the service relies on stays.
  EXPECT_EQ(only(s, "Type"), "notify");
  EXPECT_EQ(only(s, "WatchdogSec"), "5");
}

TEST(SystemdUnit, SystemdAnalyzeVerifyIsClean) {
  auto text = read_file(kUnit);
  ASSERT_TRUE(text) << text.error().message;
  const fs::path unit = configured_unit(*text);
  EXPECT_EQ(run("systemd-analyze verify --man=no " + unit.string()), "");
  // The check is real: a misspelt directive is reported.
  const fs::path bad = configured_unit(*text, "ProtectSystem=sometimes\nNoNewPrivilege=yes\n");
  const auto out = run("systemd-analyze verify --man=no " + bad.string());
  EXPECT_NE(out.find("NoNewPrivilege"), std::string::npos) << out;
  EXPECT_NE(out.find("protect system"), std::string::npos) << out;
  fs::remove_all(unit.parent_path());
}

TEST(DefaultConfig, ApiStaysOnLoopback) {
  auto c = load_config_file(fs::path(VN_SOURCE_DIR) / "packaging" / "vision-nav.yaml");
  ASSERT_TRUE(c) << c.error().message;
  EXPECT_EQ(c->http.bind, "127.0.0.1");
  EXPECT_EQ(c->http.token_file, "/etc/vision-nav/token");
}

}  // namespace
}  // namespace vn
