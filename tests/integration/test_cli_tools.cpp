// The operator tools end to end through the built binary: fc-setup against a simulated FC on a
// real UDP link, calibrate --make-board, detect on a fake device tree, replay of a sim dataset.
#include <arpa/inet.h>
#include <gtest/gtest.h>
#include <netinet/in.h>
#include <sys/socket.h>
#include <sys/wait.h>
#include <unistd.h>

#include <array>
#include <cstdio>
#include <filesystem>
#include <nlohmann/json.hpp>
#include <string>

#include "core/fs.hpp"
#include "mavlink/link.hpp"
#include "mavlink/link_url.hpp"
#include "mavlink/sim_fc.hpp"
#include "support/run_cli.hpp"

namespace {

namespace fs = std::filesystem;

using vn::testing::run_cli;

uint16_t free_udp_port() {
  const int fd = ::socket(AF_INET, SOCK_DGRAM, 0);
  sockaddr_in a{};
  a.sin_family = AF_INET;
  a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  ::bind(fd, reinterpret_cast<sockaddr*>(&a), sizeof(a));
  socklen_t len = sizeof(a);
  ::getsockname(fd, reinterpret_cast<sockaddr*>(&a), &len);
  ::close(fd);
  return ntohs(a.sin_port);
}

class Tools : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = fs::temp_directory_path() /
           ("vn_tools_" + std::to_string(::getpid()) + "_" +
            ::testing::UnitTest::GetInstance()->current_test_info()->name());
    fs::create_directories(dir_);
  }
  void TearDown() override { fs::remove_all(dir_); }
  fs::path dir_;
};

TEST_F(Tools, FcSetupPlansThenAppliesOverUdp) {
  using namespace vn::mavlink;
  const uint16_t port = free_udp_port();
  auto link = make_link(*parse_link_url("udpin://127.0.0.1:" + std::to_string(port)));
  ASSERT_TRUE(link);
  SimFcOptions fo;
  fo.firmware = Firmware::kArduPilot;
  SimFc fc(fo, nullptr, [&](std::span<const uint8_t> b) { return (*link)->send(b); });
  fc.set_param("FLOW_TYPE", 0, MAV_PARAM_TYPE_INT8);
  fc.set_param("EK3_SRC1_VELXY", 3, MAV_PARAM_TYPE_INT8);
  fc.set_param("EK3_SRC1_POSXY", 3, MAV_PARAM_TYPE_INT8);
  fc.set_param("EK3_SRC1_POSZ", 1, MAV_PARAM_TYPE_INT8);
  fc.set_param("RNGFND1_TYPE", 0, MAV_PARAM_TYPE_INT8);
  fc.set_param("RNGFND1_ORIENT", 25, MAV_PARAM_TYPE_INT8);
  (*link)->set_receive_handler(
      [&](std::span<const uint8_t> b) { fc.on_bytes(b, vn::MonotonicClock::instance().now_ns()); });
  (*link)->start();
  const std::string url = "--mavlink udp://127.0.0.1:" + std::to_string(port);

  auto plan = run_cli("fc-setup " + url + " --mode optical_flow --firmware ardupilot");
  EXPECT_EQ(plan.exit_code, 0) << plan.output;
  EXPECT_NE(plan.output.find("FLOW_TYPE"), std::string::npos) << plan.output;
  EXPECT_NE(plan.output.find("CHANGE"), std::string::npos) << plan.output;
  EXPECT_NE(plan.output.find("4 parameter(s) would change"), std::string::npos) << plan.output;
  EXPECT_EQ(fc.param("FLOW_TYPE"), 0.0);  // a plan writes nothing

  auto applied = run_cli("fc-setup " + url + " --mode optical_flow --firmware ardupilot --apply");
  EXPECT_EQ(applied.exit_code, 0) << applied.output;
  EXPECT_EQ(fc.param("FLOW_TYPE"), 5.0);
  EXPECT_EQ(fc.param("EK3_SRC1_VELXY"), 5.0);
  EXPECT_EQ(fc.param("EK3_SRC1_POSXY"), 0.0);
  EXPECT_EQ(fc.param("RNGFND1_TYPE"), 10.0);
  EXPECT_NE(applied.output.find("confirmed"), std::string::npos) << applied.output;
  (*link)->stop();
}

TEST_F(Tools, FcSetupWithNoAutopilotFailsClearly) {
  const auto r = run_cli("fc-setup --mavlink udp://127.0.0.1:" + std::to_string(free_udp_port()) +
                         " --mode optical_flow --timeout 0.2");
  EXPECT_EQ(r.exit_code, 1) << r.output;
  EXPECT_NE(r.output.find("answered none"), std::string::npos) << r.output;
  const auto inav =
      run_cli("fc-setup --mavlink udp://127.0.0.1:1 --firmware inav --mode optical_flow");
  EXPECT_EQ(inav.exit_code, 1) << inav.output;
}

TEST_F(Tools, MakeBoardWritesPngPdfAndTarget) {
  const auto r =
      run_cli("calibrate --make-board --rows 4 --cols 4 --tag-size 0.035 --out " + dir_.string());
  ASSERT_EQ(r.exit_code, 0) << r.output;
  for (const char* f : {"aprilgrid.png", "aprilgrid.pdf", "aprilgrid.yaml"}) {
    EXPECT_TRUE(fs::exists(dir_ / f)) << f;
    EXPECT_GT(fs::file_size(dir_ / f), 100u) << f;
  }
  auto yaml = vn::read_file(dir_ / "aprilgrid.yaml");
  ASSERT_TRUE(yaml);
  EXPECT_NE(yaml->find("tagRows: 4"), std::string::npos) << *yaml;
  const auto too_big =
      run_cli("calibrate --make-board --rows 8 --cols 8 --tag-size 0.1 --out " + dir_.string());
  EXPECT_EQ(too_big.exit_code, 1);
  EXPECT_NE(too_big.output.find("does not fit"), std::string::npos) << too_big.output;
}

TEST_F(Tools, CalibrateRejectsBadBundle) {
  const auto bundle = dir_ / "bundle.json";
  ASSERT_TRUE(vn::write_file_atomic(
      bundle, R"({"frames":[{"t_ns": 1, "png": "!!notbase64"}], "imu": []})"));
  const auto r = run_cli("calibrate " + bundle.string() + " --out " + dir_.string());
  EXPECT_EQ(r.exit_code, 1) << r.output;
  EXPECT_FALSE(fs::exists(dir_ / "camchain.yaml"));
}

TEST_F(Tools, DetectOnAFakeTreeSuggestsOff) {
  fs::create_directories(dir_ / "dev");
  fs::create_directories(dir_ / "etc/ados");
  ASSERT_TRUE(vn::write_file_atomic(dir_ / "etc/ados/profile.conf", "profile=drone\n"));
  const auto r = run_cli("detect --json --no-uart --no-i2c --root " + dir_.string());
  ASSERT_EQ(r.exit_code, 0) << r.output;
  const auto j = nlohmann::json::parse(r.output, nullptr, false);
  ASSERT_FALSE(j.is_discarded()) << r.output;
  EXPECT_EQ(j["suggestedMode"], "off") << r.output;
  EXPECT_TRUE(j.contains("suggestedModeReason")) << r.output;
}

TEST_F(Tools, ReplayOfASimDatasetScoresTheFlow) {
  const auto ds = dir_ / "ds";
  ASSERT_EQ(
      run_cli("sim --duration 3 --trajectory straight --seed 4 --write-dataset " + ds.string())
          .exit_code,
      0);
  const auto json = dir_ / "replay.json";
  const auto svg = dir_ / "replay.svg";
  const auto r = run_cli("replay " + ds.string() + " --mode optical_flow --json " + json.string() +
                         " --plot " + svg.string());
  ASSERT_EQ(r.exit_code, 0) << r.output;
  auto text = vn::read_file(json);
  ASSERT_TRUE(text);
  const auto j = nlohmann::json::parse(*text);
  EXPECT_TRUE(j["hasGroundTruth"].get<bool>());
  EXPECT_GT(j["flowOutputs"].get<int>(), 20);
  ASSERT_FALSE(j["velocityRmsMS"].is_null()) << *text;
  EXPECT_LT(j["velocityRmsMS"].get<double>(), 0.1) << *text;
  auto plot = vn::read_file(svg);
  ASSERT_TRUE(plot);
  EXPECT_NE(plot->find("<svg"), std::string::npos);
  EXPECT_NE(run_cli("replay " + (dir_ / "missing").string()).exit_code, 0);
}

}  // namespace
