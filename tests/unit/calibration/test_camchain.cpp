#include <gtest/gtest.h>
#include <yaml-cpp/yaml.h>

#include <filesystem>
#include <opencv2/core/persistence.hpp>

#include "calibration/camchain.hpp"
#include "core/fs.hpp"

namespace vn::calibration {
namespace {

Camchain sample_chain() {
  CameraCalibration k;
  k.width = 640;
  k.height = 480;
  k.fx = 458.654;
  k.fy = 457.296;
  k.cx = 367.215;
  k.cy = 248.375;
  k.model = DistortionModel::kRadtan;
  k.distortion = {-0.28340811, 0.07395907, 0.00019359, 1.76187114e-05};
  Iso3 T_cam_imu = Iso3::Identity();
  T_cam_imu.linear() = exp_so3(Vec3(0.3, -1.2, 0.5));
  T_cam_imu.translation() = Vec3(0.05, -0.02, 1.0);
  k.T_body_cam = T_cam_imu.inverse(Eigen::Isometry);
  k.timeshift_cam_imu_s = -0.0312;
  return Camchain{{CamchainCamera{k, "/cam0/image_raw", {}}}};
}

TEST(Camchain, FloatsAlwaysCarryADecimalPoint) {
  EXPECT_EQ(yaml_float(0.0), "0.0");
  EXPECT_EQ(yaml_float(-0.0), "0.0");
  EXPECT_EQ(yaml_float(1.0), "1.0");
  EXPECT_EQ(yaml_float(-3.0), "-3.0");
  EXPECT_EQ(yaml_float(-0.03), "-0.03");
  EXPECT_EQ(yaml_float(1e-7), "1.0e-07");
  EXPECT_EQ(yaml_float(1.5e20), "1.5e+20");
}

TEST(Camchain, WrittenFormHasKalibrLayout) {
  auto text = write_camchain(sample_chain());
  ASSERT_TRUE(text) << text.error().message;
  EXPECT_EQ(text->rfind("%YAML 1.1\n---\ncam0:\n", 0), 0U);
  EXPECT_NE(text->find("  T_cam_imu:\n    - ["), std::string::npos);
  EXPECT_NE(text->find("  camera_model: pinhole\n"), std::string::npos);
  EXPECT_NE(text->find("  distortion_model: radtan\n"), std::string::npos);
  EXPECT_NE(text->find("  resolution: [640, 480]\n"), std::string::npos);
  EXPECT_NE(text->find("  timeshift_cam_imu: -0.0312\n"), std::string::npos);
  EXPECT_NE(text->find("  cam_overlaps: []\n"), std::string::npos);
  EXPECT_NE(text->find("0.0, 0.0, 0.0, 1.0]"), std::string::npos);  // T bottom row as floats
}

TEST(Camchain, RoundTripOursYamlCppAndOpenCvFileStorage) {
  const Camchain chain = sample_chain();
  auto text = write_camchain(chain);
  ASSERT_TRUE(text);
  const auto path = std::filesystem::temp_directory_path() / "vn_camchain_test.yaml";
  ASSERT_TRUE(write_file_atomic(path, *text));
  const auto& k = chain.cameras[0].calibration;
  const Mat4 T = T_cam_imu_of(k);

  // Our parser.
  CamchainWarnings w;
  auto back = parse_camchain(*text, &w);
  ASSERT_TRUE(back) << back.error().message;
  EXPECT_TRUE(w.messages.empty());
  const auto& b = back->cameras[0].calibration;
  EXPECT_DOUBLE_EQ(b.fx, k.fx);
  EXPECT_DOUBLE_EQ(b.cy, k.cy);
  EXPECT_DOUBLE_EQ(b.distortion[3], k.distortion[3]);
  EXPECT_DOUBLE_EQ(b.timeshift_cam_imu_s, k.timeshift_cam_imu_s);
  EXPECT_TRUE(b.T_body_cam.matrix().isApprox(k.T_body_cam.matrix(), 1e-12));
  EXPECT_FALSE(b.placeholder);

  // yaml-cpp, read raw.
  const YAML::Node y = YAML::LoadFile(path.string());
  EXPECT_EQ(y["cam0"]["camera_model"].as<std::string>(), "pinhole");
  EXPECT_EQ(y["cam0"]["intrinsics"].size(), 4U);
  EXPECT_DOUBLE_EQ(y["cam0"]["intrinsics"][0].as<double>(), k.fx);
  EXPECT_EQ(y["cam0"]["distortion_coeffs"].size(), 4U);
  EXPECT_DOUBLE_EQ(y["cam0"]["T_cam_imu"][1][2].as<double>(), T(1, 2));
  EXPECT_EQ(y["cam0"]["resolution"][1].as<int>(), 480);

  // OpenCV FileStorage (what OpenVINS uses).
  cv::FileStorage fs(path.string(), cv::FileStorage::READ);
  ASSERT_TRUE(fs.isOpened());
  const cv::FileNode cam0 = fs["cam0"];
  ASSERT_FALSE(cam0.empty());
  std::vector<double> intr;
  cam0["intrinsics"] >> intr;
  ASSERT_EQ(intr.size(), 4U);
  EXPECT_DOUBLE_EQ(intr[2], k.cx);
  std::vector<double> dist;
  cam0["distortion_coeffs"] >> dist;
  ASSERT_EQ(dist.size(), 4U);
  EXPECT_DOUBLE_EQ(dist[0], k.distortion[0]);
  std::string model;
  cam0["distortion_model"] >> model;
  EXPECT_EQ(model, "radtan");
  double shift = 0;
  cam0["timeshift_cam_imu"] >> shift;
  EXPECT_DOUBLE_EQ(shift, k.timeshift_cam_imu_s);
  const cv::FileNode rows = cam0["T_cam_imu"];
  ASSERT_EQ(rows.size(), 4U);
  for (int r = 0; r < 4; ++r) {
    std::vector<double> row;
    rows[r] >> row;
    ASSERT_EQ(row.size(), 4U);
    for (int c = 0; c < 4; ++c) EXPECT_DOUBLE_EQ(row[static_cast<size_t>(c)], T(r, c));
  }
  std::vector<int> res;
  cam0["resolution"] >> res;
  ASSERT_EQ(res.size(), 2U);
  EXPECT_EQ(res[0], 640);
  std::filesystem::remove(path);
}

TEST(Camchain, AnyTopicNameIsWrittenSoItReadsBackAsItself) {
  // Found by fuzz_camchain_yaml: a topic was written raw, so quotes or ": " in it broke the file.
  for (const std::string topic : {"/cam0/image_raw", "'''quoted'''", "a: b # c", "~", "null", "1.5",
                                  "back\\slash \"q\"", "-", "/\xc3\xbc/ok"}) {
    Camchain chain = sample_chain();
    chain.cameras[0].rostopic = topic;
    auto text = write_camchain(chain);
    ASSERT_TRUE(text);
    auto back = parse_camchain(*text, nullptr);
    ASSERT_TRUE(back) << topic << ": " << back.error().message << "\n" << *text;
    EXPECT_EQ(back->cameras[0].rostopic, topic) << *text;
  }
}

TEST(Camchain, ATopicWithControlCharactersIsRefusedByName) {
  auto text = write_camchain(sample_chain());
  ASSERT_TRUE(text);
  std::string bad = *text;
  const auto at = bad.find("rostopic: ");
  ASSERT_NE(at, std::string::npos);
  const auto eol = bad.find('\n', at);
  bad.replace(at, eol - at, "rostopic: \"/cam0\\x01x\"");
  auto r = parse_camchain(bad, nullptr);
  ASSERT_FALSE(r);
  EXPECT_NE(r.error().message.find("cam0.rostopic: contains control characters"), std::string::npos)
      << r.error().message;
}

TEST(Camchain, ReadsKalibrOutputWithExtraKeys) {
  // As Kalibr writes it (EuRoC cam0), with an extra camera.
  const std::string kalibr = R"(cam0:
  T_cam_imu:
  - [0.0148655429818, -0.999880929698, 0.00414029679422, -0.0216401454975]
  - [0.999557249008, 0.0149672133247, 0.025715529948, -0.064676986768]
  - [-0.0257744366974, 0.00375618835797, 0.999660727178, 0.00981073058949]
  - [0.0, 0.0, 0.0, 1.0]
  cam_overlaps: [1]
  camera_model: pinhole
  distortion_coeffs: [-0.28340811, 0.07395907, 0.00019359, 1.76187114e-05]
  distortion_model: radtan
  intrinsics: [458.654, 457.296, 367.215, 248.375]
  resolution: [752, 480]
  rostopic: /cam0/image_raw
  timeshift_cam_imu: 0.0
cam1:
  cam_overlaps: [0]
  camera_model: pinhole
  distortion_coeffs: [0.0, 0.0, 0.0, 0.0]
  distortion_model: equidistant
  intrinsics: [400.0, 400.0, 320.0, 240.0]
  resolution: [640, 480]
  rostopic: /cam1/image_raw
)";
  auto c = parse_camchain(kalibr, nullptr);
  ASSERT_TRUE(c) << c.error().message;
  ASSERT_EQ(c->cameras.size(), 2U);
  EXPECT_EQ(c->cameras[0].calibration.width, 752);
  EXPECT_EQ(c->cameras[1].calibration.model, DistortionModel::kEquidistant);
  EXPECT_EQ(c->cameras[0].cam_overlaps, std::vector<int>{1});
  // T_body_cam is the inverse of the file's T_cam_imu.
  const Mat4 t = T_cam_imu_of(c->cameras[0].calibration);
  EXPECT_NEAR(t(0, 3), -0.0216401454975, 1e-12);
  EXPECT_NEAR(c->cameras[0].calibration.T_body_cam.matrix()(0, 1), 0.999557249008, 1e-12);
}

std::string with(const std::string& from, const std::string& to) {
  std::string text = *write_camchain(sample_chain());
  const auto at = text.find(from);
  EXPECT_NE(at, std::string::npos) << from;
  return text.replace(at, from.size(), to);
}

void expect_error(const std::string& text, const std::string& field) {
  auto r = parse_camchain(text, nullptr);
  ASSERT_FALSE(r) << "expected an error naming " << field;
  EXPECT_NE(r.error().message.find(field), std::string::npos) << r.error().message;
}

TEST(Camchain, EveryValidationRuleNamesItsField) {
  // Coefficient count per model: 5 radtan coefficients are rejected (the reference's bug).
  expect_error(with("distortion_coeffs: [", "distortion_coeffs: [0.0, "), "cam0.distortion_coeffs");
  expect_error(with("distortion_model: radtan", "distortion_model: fov"), "cam0.distortion_model");
  expect_error(with("camera_model: pinhole", "camera_model: omni"), "cam0.camera_model");
  expect_error(with("intrinsics: [458.654", "intrinsics: [-458.654"), "cam0.intrinsics[0]");
  expect_error(with("457.296", "0.0"), "cam0.intrinsics[1]");
  expect_error(with("367.215", "900.0"), "cam0.intrinsics[2]");
  expect_error(with("248.375", "-1.0"), "cam0.intrinsics[3]");
  expect_error(with("resolution: [640, 480]", "resolution: [640]"), "cam0.resolution");
  expect_error(with("resolution: [640, 480]", "resolution: [4, 480]"), "cam0.resolution");
  expect_error(with("timeshift_cam_imu: -0.0312", "timeshift_cam_imu: -31.2"),
               "cam0.timeshift_cam_imu");
  expect_error(with("timeshift_cam_imu: -0.0312", "timeshift_cam_imu: 0.6"),
               "cam0.timeshift_cam_imu");
  expect_error(with("    - [0.0, 0.0, 0.0, 1.0]", "    - [0.0, 0.0, 0.1, 1.0]"), "last row");
  expect_error(with("    - [0.0, 0.0, 0.0, 1.0]", "    - [0.0, 0.0, 1.0]"), "cam0.T_cam_imu[3]");
  expect_error("cam1:\n  camera_model: pinhole\n", "no cam0");
  expect_error("[1, 2]", "mapping");
  expect_error("cam0: {camera_model: pinhole}\n", "cam0.intrinsics");
  // A distortion coefficient that is not finite or absurd.
  expect_error(with("-0.28340811", "1000.0"), "cam0.distortion_coeffs[0]");
  // Rotation blocks: a scaled matrix is not orthonormal; a reflection has det −1.
  {
    Camchain c = sample_chain();
    c.cameras[0].calibration.T_body_cam.linear() *= 1.01;
    auto st = validate_camchain(c, nullptr);
    ASSERT_FALSE(st);
    EXPECT_NE(st.error().message.find("orthonormal"), std::string::npos);
    c = sample_chain();
    c.cameras[0].calibration.T_body_cam.linear().col(0) *= -1.0;
    st = validate_camchain(c, nullptr);
    ASSERT_FALSE(st);
    EXPECT_NE(st.error().message.find("determinant"), std::string::npos);
    c = sample_chain();
    c.cameras[0].calibration.T_body_cam.translation() = Vec3(20, 0, 0);
    st = validate_camchain(c, nullptr);
    ASSERT_FALSE(st);
    EXPECT_NE(st.error().message.find("translation"), std::string::npos);
    // The writer validates too.
    EXPECT_FALSE(write_camchain(c));
  }
  // Warning band 0.2 < |shift| <= 0.5 s.
  CamchainWarnings w;
  auto r = parse_camchain(with("timeshift_cam_imu: -0.0312", "timeshift_cam_imu: -0.25"), &w);
  ASSERT_TRUE(r) << r.error().message;
  ASSERT_EQ(w.messages.size(), 1U);
  EXPECT_NE(w.messages[0].find("cam0.timeshift_cam_imu"), std::string::npos);
}

}  // namespace
}  // namespace vn::calibration
