// Seed corpora for the fuzz targets, generated from our own encoders and writers so every seed
// is an input the real code accepts (fuzzing then starts from deep paths, not from byte soup).
// Usage: fuzz_make_seeds <fuzz/corpus dir>

#include <cstdint>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>
#include <string>
#include <vector>

#include "calibration/camchain.hpp"
#include "calibration/runner.hpp"
#include "core/config.hpp"
#include "mavlink/msp/msp.hpp"
#include "shim/ipc.hpp"

namespace fs = std::filesystem;

namespace {

fs::path g_root;

void put(const std::string& target, const std::string& name, const std::string& bytes) {
  const fs::path dir = g_root / target;
  fs::create_directories(dir);
  std::ofstream(dir / name, std::ios::binary) << bytes;
}

std::string str(const std::vector<uint8_t>& v) {
  return {v.begin(), v.end()};
}

void msp_seeds() {
  using namespace vn::mavlink::msp;
  const std::string flow = str(encode({'<', 0, kSensorOpticFlow, optic_flow_payload(200, 12, -7)}));
  const std::string range =
      str(encode({'<', 0, kSensorRangefinder, rangefinder_payload(255, 1234)}));
  const std::string oor = str(encode({'<', 0, kSensorRangefinder, rangefinder_payload(0, -1)}));
  const std::string reply = str(encode({'>', 0, 0x0001, {}}));
  put("fuzz_msp_parser", "optic_flow", std::string(1, '\x3f') + flow);
  put("fuzz_msp_parser", "rangefinder", std::string(1, '\x00') + range + oor);
  put("fuzz_msp_parser", "reply_empty", std::string(1, '\x07') + reply);
  // Garbage, a false "$X", a frame with a broken checksum, then good frames split in 3-byte chunks.
  std::string bad = flow;
  bad.back() = static_cast<char>(bad.back() ^ 0x5a);
  put("fuzz_msp_parser", "garbage_mix", std::string(1, '\x02') + "\x01$X?$M<" + bad + flow + range);
}

void ipc_seeds() {
  using namespace vn::shim;
  std::vector<std::pair<std::string, Message>> msgs;
  msgs.emplace_back("hello", Hello{kProtocolVersion, "fuzz-engine"});
  msgs.emplace_back("hello_ack", HelloAck{});
  Config c;
  c.intrinsics = {"radtan", 200.0, 201.0, 159.5, 119.5, 320, 240, {0.01, -0.002, 0.0001, 0.0}};
  c.T_cam_imu = {1, 0, 0, 0.01, 0, 1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1};
  c.timeshift_cam_imu_s = 0.003;
  c.imu_rate_hz = 200.0;
  c.camera_rate_hz = 30.0;
  msgs.emplace_back("config", c);
  msgs.emplace_back("imu", Imu{1234567, {0.01, -0.02, 0.03}, {0.1, 0.2, -9.81}});
  msgs.emplace_back("frame_ready", FrameReady{2000000, 7, 3, 320, 240, 320, PixelFormat::kGray8});
  Pose p;
  p.ts_us = 2000100;
  p.position = {1.0, -2.0, 0.5};
  p.velocity = {0.1, 0.0, -0.05};
  p.covariance[0] = 0.01;
  p.feature_count = 80;
  p.state = "converged";
  msgs.emplace_back("pose", p);
  msgs.emplace_back("alive", Alive{3000000, 51200});
  msgs.emplace_back("log", Log{"warn", "feature count low"});
  msgs.emplace_back("shutdown", Shutdown{});
  for (const auto& [name, m] : msgs) {
    auto bytes = encode(m);
    if (!bytes) {
      std::cerr << name << ": " << bytes.error().message << "\n";
      std::exit(1);
    }
    put("fuzz_ipc_decode", name, str(*bytes));
  }
}

std::string camchain_text(int cameras, vn::DistortionModel model) {
  vn::calibration::Camchain chain;
  for (int i = 0; i < cameras; ++i) {
    vn::calibration::CamchainCamera cam;
    cam.calibration.width = 320;
    cam.calibration.height = 240;
    cam.calibration.fx = cam.calibration.fy = 200.0;
    cam.calibration.cx = 159.5;
    cam.calibration.cy = 119.5;
    cam.calibration.model = model;
    cam.calibration.distortion = {0.01, -0.002, 0.0005, -0.0001};
    cam.calibration.T_body_cam.translation() = vn::Vec3(0.02 * i, 0.01, -0.03);
    cam.calibration.timeshift_cam_imu_s = 0.004;
    cam.calibration.placeholder = false;
    cam.rostopic = "/cam" + std::to_string(i) + "/image_raw";
    if (cameras > 1) cam.cam_overlaps = {1 - i};
    chain.cameras.push_back(cam);
  }
  auto text = vn::calibration::write_camchain(chain);
  if (!text) {
    std::cerr << "camchain: " << text.error().message << "\n";
    std::exit(1);
  }
  return *text;
}

void camchain_seeds() {
  put("fuzz_camchain_yaml", "radtan_1cam.yaml", camchain_text(1, vn::DistortionModel::kRadtan));
  put("fuzz_camchain_yaml", "equidistant_2cam.yaml",
      camchain_text(2, vn::DistortionModel::kEquidistant));
}

void config_seeds() {
  vn::Config c;
  put("fuzz_config_yaml", "default.yaml", vn::to_yaml(c));
  c.mode = vn::Mode::kOff;
  c.firmware = vn::Firmware::kInav;
  c.mavlink.url = "udp://127.0.0.1:14550";
  c.camera.width = 320;
  c.camera.height = 240;
  c.camera.fps = 60.0;
  c.http.bind = "0.0.0.0";
  put("fuzz_config_yaml", "inav_udp.yaml", vn::to_yaml(c));
  put("fuzz_config_yaml", "minimal.yaml", "mode: optical_flow\nfirmware:\n  type: px4\n");
}

std::string png_b64(int w, int h, int phase) {
  cv::Mat img(h, w, CV_8UC1);
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x)
      img.at<uint8_t>(y, x) = static_cast<uint8_t>(((x / 4 + y / 4 + phase) % 2) * 255);
  std::vector<uint8_t> buf;
  cv::imencode(".png", img, buf);
  return vn::calibration::base64_encode(str(buf));
}

std::string bundle_text(int frames, bool target, bool data_url) {
  nlohmann::json j;
  if (target)
    j["target"] = {{"tagCols", 6},
                   {"tagRows", 6},
                   {"tagSize", 0.088},
                   {"tagSpacing", 0.3},
                   {"tagBorderBits", 1}};
  j["frames"] = nlohmann::json::array();
  for (int i = 0; i < frames; ++i) {
    const std::string b64 = png_b64(32, 24, i);
    j["frames"].push_back({{"t_ns", 1000000000LL + i * 50000000LL},
                           {"png", data_url ? "data:image/png;base64," + b64 : b64}});
  }
  j["imu"] = nlohmann::json::array();
  for (int i = 0; i < 4; ++i) {
    j["imu"].push_back({{"t_ns", 1000000000LL + i * 5000000LL},
                        {"gyro", {0.01 * i, 0.0, -0.01}},
                        {"accel", {0.0, 0.0, 9.81}}});
  }
  return j.dump();
}

void bundle_seeds() {
  put("fuzz_calibration_bundle", "two_frames.json", bundle_text(2, true, false));
  put("fuzz_calibration_bundle", "data_url_no_target.json", bundle_text(1, false, true));
}

std::string request(const std::string& method, const std::string& path, const std::string& body,
                    bool token, const std::string& type = "application/json") {
  std::string r = method + " " + path + " HTTP/1.1\r\nHost: 127.0.0.1\r\n";
  if (token) r += "Authorization: Bearer fuzz-token-0123456789abcdef\r\n";
  if (!body.empty() || method != "GET") {
    r += "Content-Type: " + type + "\r\nContent-Length: " + std::to_string(body.size()) + "\r\n";
  }
  return r + "\r\n" + body;
}

void http_seeds() {
  const std::string t = "fuzz_http_api";
  put(t, "get_health", request("GET", "/api/v1/health", "", false));
  put(t, "get_config", request("GET", "/api/v1/config", "", false));
  put(t, "get_events", request("GET", "/api/v1/events", "", false));
  put(t, "get_unknown", request("GET", "/api/v1/nope?x=1", "", false));
  put(t, "post_mode_token", request("POST", "/api/v1/mode", R"({"mode":"optical_flow"})", true));
  put(t, "post_mode_no_token", request("POST", "/api/v1/mode", R"({"mode":"off"})", false));
  put(t, "put_camchain_token",
      request("PUT", "/api/v1/calibration/camchain", camchain_text(1, vn::DistortionModel::kRadtan),
              true, "application/yaml"));
  put(t, "post_calibration_token",
      request("POST", "/api/v1/calibration", bundle_text(1, true, false), true));
  put(t, "pipelined",
      request("GET", "/api/v1/health", "", false) +
          request("POST", "/api/v1/mode", R"({"mode":"vio"})", true));
  std::string chunked =
      "POST /api/v1/mode HTTP/1.1\r\nHost: x\r\nAuthorization: Bearer "
      "fuzz-token-0123456789abcdef\r\n"
      "Transfer-Encoding: chunked\r\n\r\n9\r\n{\"mode\":\"\r\n6\r\noff\"}\n\r\n0\r\n\r\n";
  put(t, "chunked_mode", chunked);
}

}  // namespace

int main(int argc, char** argv) {
  if (argc != 2) {
    std::cerr << "usage: fuzz_make_seeds <fuzz/corpus dir>\n";
    return 2;
  }
  g_root = argv[1];
  msp_seeds();
  ipc_seeds();
  camchain_seeds();
  config_seeds();
  bundle_seeds();
  http_seeds();
  std::cout << "seeds written under " << g_root << "\n";
  return 0;
}
