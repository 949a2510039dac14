#include <fmt/format.h>
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <tuple>

#include "calibration/camchain.hpp"
#include "calibration/json_integer.hpp"
#include "calibration/runner.hpp"
#include "calibration/testing/board_view.hpp"
#include "core/fs.hpp"

namespace vn::calibration {
namespace {

namespace fs = std::filesystem;

TEST(JsonInteger, AFieldIsReadOrRefusedUnderTheCallersName) {
  const auto obj = nlohmann::json::parse(R"({"n": 7, "f": 3.5, "big": 4294967296})");
  ASSERT_TRUE(json_integer_field<int>(obj, "n", "x.n"));
  EXPECT_EQ(*json_integer_field<int>(obj, "n", "x.n"), 7);
  const auto message = [&](const nlohmann::json& o, const char* key) {
    auto v = json_integer_field<int>(o, key, "x.field");
    return v ? std::string("accepted") : v.error().message;
  };
  EXPECT_EQ(message(obj, "absent"), "x.field: missing or not an integer");
  EXPECT_EQ(message(obj, "f"), "x.field: missing or not an integer");
  EXPECT_EQ(message(nlohmann::json::array({1, 2}), "n"), "x.field: missing or not an integer");
  EXPECT_EQ(message(obj, "big"), "x.field: 4294967296 is out of range");
}

/// One simulated session shared by the runner tests (rendering is the slow part).
const testing::Session& session() {
  static const testing::Session s = [] {
    testing::SessionOptions o;
    o.camera.fx = 462.0;
    o.camera.fy = 460.0;
    o.camera.cx = 321.0;
    o.camera.cy = 238.5;
    o.timeshift_cam_imu_s = -0.030;
    auto r = testing::simulate_session(o, 21);
    EXPECT_TRUE(r);
    return *r;
  }();
  return s;
}

std::string png_of(const cv::Mat& img) {
  std::vector<uchar> buf;
  cv::imencode(".png", img, buf);
  return {buf.begin(), buf.end()};
}

nlohmann::json bundle_json(const testing::Session& s) {
  nlohmann::json j;
  j["target"] = {
      {"tagCols", 6}, {"tagRows", 6}, {"tagSize", 0.05}, {"tagSpacing", 0.3}, {"tagBorderBits", 1}};
  j["frames"] = nlohmann::json::array();
  for (size_t i = 0; i < s.images.size(); ++i) {
    j["frames"].push_back({{"t_ns", s.t_cam_ns[i]}, {"png", base64_encode(png_of(s.images[i]))}});
  }
  j["imu"] = nlohmann::json::array();
  for (const auto& m : s.imu) {
    j["imu"].push_back({{"t_ns", m.t_sample_ns},
                        {"gyro", {m.gyro_rad_s.x(), m.gyro_rad_s.y(), m.gyro_rad_s.z()}},
                        {"accel", {m.accel_m_s2.x(), m.accel_m_s2.y(), m.accel_m_s2.z()}}});
  }
  return j;
}

fs::path temp_dir(const std::string& name) {
  const auto d = fs::temp_directory_path() / ("vn_calib_runner_" + name);
  fs::remove_all(d);
  fs::create_directories(d);
  return d;
}

TEST(Base64, StrictDecoding) {
  EXPECT_EQ(*base64_decode("TWFu"), "Man");
  EXPECT_EQ(*base64_decode("TWE="), "Ma");
  EXPECT_EQ(*base64_decode("TQ=="), "M");
  EXPECT_EQ(*base64_decode(""), "");
  const std::string all = [] {
    std::string s;
    for (int i = 0; i < 256; ++i) s.push_back(static_cast<char>(i));
    return s;
  }();
  EXPECT_EQ(*base64_decode(base64_encode(all)), all);
  EXPECT_FALSE(base64_decode("TWF"));         // length
  EXPECT_FALSE(base64_decode("TW=u"));        // '=' inside
  EXPECT_FALSE(base64_decode("T==="));        // too much padding
  EXPECT_FALSE(base64_decode("TWFu\nTWFu"));  // whitespace
  EXPECT_FALSE(base64_decode("TR=="));        // non-zero pad bits
  EXPECT_FALSE(base64_decode("TWE=TWFu"));    // data after padding
  auto bad = base64_decode("TW*u");
  ASSERT_FALSE(bad);
  EXPECT_NE(bad.error().message.find("offset 2"), std::string::npos);
}

TEST(Runner, JsonBundleEndToEndWritesCamchainAndReportsProgress) {
  const auto& s = session();
  auto in = parse_bundle_json(bundle_json(s).dump());
  ASSERT_TRUE(in) << in.error().message;
  ASSERT_EQ(in->frames.size(), 25U);
  ASSERT_TRUE(in->target);
  RunnerOptions o;
  o.data_dir = temp_dir("e2e");
  std::vector<std::string> stages;
  double last_percent = -1;
  bool monotonic = true;
  auto r = run_calibration(*in, o, [&](std::string_view stage, double pct, std::string_view) {
    if (stages.empty() || stages.back() != stage) stages.emplace_back(stage);
    monotonic = monotonic && pct >= last_percent;
    last_percent = pct;
  });
  ASSERT_TRUE(r) << r.error().message;
  EXPECT_EQ(stages, (std::vector<std::string>{"decode", "detect", "intrinsics", "timeshift",
                                              "write", "done"}));
  EXPECT_TRUE(monotonic);
  EXPECT_DOUBLE_EQ(last_percent, 100.0);
  EXPECT_NEAR(r->fx, s.camera.fx, 0.003 * s.camera.fx);
  EXPECT_NEAR(r->fy, s.camera.fy, 0.003 * s.camera.fy);
  EXPECT_NEAR(r->cx, s.camera.cx, 1.0);
  EXPECT_NEAR(r->cy, s.camera.cy, 1.0);
  EXPECT_LT(r->reprojection_rms_px, 0.2);
  EXPECT_NEAR(r->timeshift_cam_imu_s, -0.030, 0.002);
  EXPECT_GT(r->timeshift_residual_rad_s, 0.0);
  EXPECT_EQ(r->width, 640);
  EXPECT_EQ(r->height, 480);
  EXPECT_EQ(r->distortion_model, "radtan");
  EXPECT_EQ(r->frames_used + r->frames_rejected, 25);
  EXPECT_EQ(r->frames.size(), 25U);
  const Mat3 R_true = s.T_body_cam.linear().transpose();
  EXPECT_LT(
      Eigen::AngleAxisd(Mat3(r->T_cam_imu.topLeftCorner<3, 3>()).transpose() * R_true).angle(),
      0.02);
  // The file is the camchain and reads back.
  auto text = read_file(o.data_dir / "camchain.yaml");
  ASSERT_TRUE(text);
  EXPECT_EQ(*text, r->camchain_yaml);
  auto chain = parse_camchain(*text, nullptr);
  ASSERT_TRUE(chain) << chain.error().message;
  EXPECT_DOUBLE_EQ(chain->cameras[0].calibration.fx, r->fx);
  // The API's JSON carries the same numbers.
  const auto j = nlohmann::json::parse(result_to_json(*r));
  EXPECT_EQ(j["cameraModel"], "pinhole");
  EXPECT_DOUBLE_EQ(j["fx"].get<double>(), r->fx);
  EXPECT_DOUBLE_EQ(j["timeshiftCamImuS"].get<double>(), r->timeshift_cam_imu_s);
  EXPECT_EQ(j["distortion"].size(), 4U);
  EXPECT_EQ(j["T_cam_imu"].size(), 4U);
  EXPECT_EQ(j["framesUsed"].get<int>(), r->frames_used);
  EXPECT_EQ(j["frames"].size(), 25U);
  EXPECT_EQ(j["camchainPath"].get<std::string>(), (o.data_dir / "camchain.yaml").string());
  fs::remove_all(o.data_dir);
}

TEST(Runner, EurocFolderBundle) {
  const auto& s = session();
  const auto dir = temp_dir("euroc");
  fs::create_directories(dir / "mav0/cam0/data");
  fs::create_directories(dir / "mav0/imu0");
  std::ofstream cam(dir / "mav0/cam0/data.csv");
  cam << "#timestamp [ns],filename\n";
  for (size_t i = 0; i < s.images.size(); ++i) {
    const std::string name = std::to_string(s.t_cam_ns[i]) + ".png";
    cv::imwrite((dir / "mav0/cam0/data" / name).string(), s.images[i]);
    cam << s.t_cam_ns[i] << "," << name << "\n";
  }
  cam.close();
  std::ofstream imu(dir / "mav0/imu0/data.csv");
  imu << "#timestamp [ns],w_RS_S_x [rad s^-1],w_RS_S_y [rad s^-1],w_RS_S_z [rad s^-1],"
         "a_RS_S_x [m s^-2],a_RS_S_y [m s^-2],a_RS_S_z [m s^-2]\n";
  imu.precision(17);
  for (const auto& m : s.imu) {
    imu << m.t_sample_ns << "," << m.gyro_rad_s.x() << "," << m.gyro_rad_s.y() << ","
        << m.gyro_rad_s.z() << "," << m.accel_m_s2.x() << "," << m.accel_m_s2.y() << ","
        << m.accel_m_s2.z() << "\n";
  }
  imu.close();
  auto in = load_euroc_bundle(dir, 0);
  ASSERT_TRUE(in) << in.error().message;
  EXPECT_EQ(in->frames.size(), 25U);
  EXPECT_EQ(in->frames[3].t_capture_ns, s.t_cam_ns[3]);  // real stamps, not spread
  EXPECT_EQ(in->imu.size(), s.imu.size());
  RunnerOptions o;
  o.grid = AprilGrid{6, 6, 0.05, 0.3, 1};
  auto r = run_calibration(*in, o, nullptr);
  ASSERT_TRUE(r) << r.error().message;
  EXPECT_NEAR(r->timeshift_cam_imu_s, -0.030, 0.002);
  EXPECT_TRUE(r->camchain_path.empty());  // no data dir: nothing written
  auto sub = load_euroc_bundle(dir, 10);
  ASSERT_TRUE(sub);
  EXPECT_EQ(sub->frames.size(), 10U);
  EXPECT_EQ(sub->frames.back().t_capture_ns, s.t_cam_ns.back());
  EXPECT_FALSE(load_euroc_bundle(dir / "missing", 0));
  fs::remove_all(dir);
}

void expect_failure(const Result<CalibrationResult>& r, const std::string& what) {
  ASSERT_FALSE(r) << "expected failure: " << what;
  EXPECT_NE(r.error().message.find(what), std::string::npos) << r.error().message;
}

TEST(Runner, BadInputsGiveClearErrors) {
  const auto& s = session();
  const nlohmann::json good = bundle_json(s);
  {
    auto j = good;
    j["frames"][2]["png"] = "not base64!";
    auto in = parse_bundle_json(j.dump());
    ASSERT_FALSE(in);
    EXPECT_NE(in.error().message.find("bundle.frames[2].png: base64"), std::string::npos)
        << in.error().message;
  }
  EXPECT_FALSE(parse_bundle_json("{not json"));
  // Tag counts must be JSON integers in int's range: a float is refused, never cast (the fuzz
  // smoke found 3.3e105 cast to int, which is undefined behaviour), and 2^32 + 6 does not wrap
  // to a valid 6.
  for (const char* cols : {"3.3e105", "3.5", "4294967302"}) {
    auto j = good;
    j["target"] = nlohmann::json::parse(std::string(R"({"tagCols": )") + cols +
                                        R"(, "tagRows": 6, "tagSize": 0.088, "tagSpacing": 0.3})");
    auto in = parse_bundle_json(j.dump());
    ASSERT_FALSE(in) << cols;
    EXPECT_NE(in.error().message.find("bundle.target.tagCols: "), std::string::npos)
        << in.error().message;
  }
  {
    auto j = good;
    j["target"] = {{"tagCols", 6}, {"tagRows", 0}, {"tagSize", 0.088}, {"tagSpacing", 0.3}};
    auto in = parse_bundle_json(j.dump());
    ASSERT_FALSE(in);
    EXPECT_NE(in.error().message.find("bundle.target.tagRows: must be in [1, 50]"),
              std::string::npos)
        << in.error().message;
  }
  {
    auto j = good;
    j["frames"][0].erase("t_ns");
    auto in = parse_bundle_json(j.dump());
    ASSERT_FALSE(in);
    EXPECT_NE(in.error().message.find("frames[0].t_ns"), std::string::npos);
  }
  // A time above 2^63 is held by nlohmann as unsigned; read as int64_t it would wrap to a
  // negative stamp instead of being refused.
  for (const auto& [where, index, t_ns] :
       {std::tuple{"frames", std::size_t{0}, uint64_t{9223372036854775808U}},
        std::tuple{"imu", std::size_t{3}, uint64_t{18446744073709551615U}}}) {
    auto j = good;
    j[where][index]["t_ns"] = t_ns;
    auto in = parse_bundle_json(j.dump());
    ASSERT_FALSE(in) << where;
    EXPECT_NE(in.error().message.find(
                  fmt::format("bundle.{}[{}].t_ns: {} is out of range", where, index, t_ns)),
              std::string::npos)
        << in.error().message;
  }
  {
    auto j = good;
    j["imu"][5]["gyro"] = {1.0, 2.0};
    auto in = parse_bundle_json(j.dump());
    ASSERT_FALSE(in);
    EXPECT_NE(in.error().message.find("imu[5].gyro"), std::string::npos);
  }
  auto base = parse_bundle_json(good.dump());
  ASSERT_TRUE(base);
  const RunnerOptions o;
  {
    auto in = *base;
    in.frames[4].png = "\x89PNG but not really";
    expect_failure(run_calibration(in, o, nullptr), "bundle.frames[4].png: not a decodable image");
  }
  {
    auto in = *base;
    in.imu.clear();
    expect_failure(run_calibration(in, o, nullptr), "no IMU samples in the window");
  }
  {
    auto in = *base;
    cv::Mat small;
    cv::resize(s.images[7], small, cv::Size(320, 240));
    in.frames[7].png = png_of(small);
    expect_failure(run_calibration(in, o, nullptr), "bundle.frames[7]: size 320x240 differs");
  }
  {
    auto in = *base;
    const cv::Mat blank(480, 640, CV_8UC1, cv::Scalar(128));
    for (auto& f : in.frames) f.png = png_of(blank);
    expect_failure(run_calibration(in, o, nullptr), "too few tags");
  }
  {
    auto in = *base;
    std::swap(in.frames[3], in.frames[4]);
    expect_failure(run_calibration(in, o, nullptr), "capture stamps must increase");
  }
}

TEST(Runner, FailureKeepsThePreviousCamchain) {
  const auto& s = session();
  auto in = parse_bundle_json(bundle_json(s).dump());
  ASSERT_TRUE(in);
  RunnerOptions o;
  o.data_dir = temp_dir("atomic");
  const auto path = o.data_dir / "camchain.yaml";
  ASSERT_TRUE(write_file_atomic(path, "previous camchain\n"));
  // Fails late, in the time-offset stage: the IMU covers only the middle of the frames.
  auto cut = *in;
  const int64_t lo = s.t_cam_ns[8];
  const int64_t hi = s.t_cam_ns[12];
  std::erase_if(cut.imu,
                [&](const ImuSample& m) { return m.t_sample_ns < lo || m.t_sample_ns > hi; });
  std::vector<std::string> stages;
  auto r = run_calibration(
      cut, o, [&](std::string_view st, double, std::string_view) { stages.emplace_back(st); });
  ASSERT_FALSE(r);
  EXPECT_NE(r.error().message.find("imu"), std::string::npos) << r.error().message;
  EXPECT_NE(std::find(stages.begin(), stages.end(), "intrinsics"), stages.end());
  EXPECT_EQ(*read_file(path), "previous camchain\n");
  // No temp files left behind.
  size_t files = 0;
  for ([[maybe_unused]] const auto& e : fs::directory_iterator(o.data_dir)) ++files;
  EXPECT_EQ(files, 1U);
  // A good run replaces it.
  auto ok_run = run_calibration(*in, o, nullptr);
  ASSERT_TRUE(ok_run) << ok_run.error().message;
  EXPECT_EQ(*read_file(path), ok_run->camchain_yaml);
  fs::remove_all(o.data_dir);
}

}  // namespace
}  // namespace vn::calibration
