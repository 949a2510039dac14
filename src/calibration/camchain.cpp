#include "calibration/camchain.hpp"

#include <yaml-cpp/yaml.h>

#include <algorithm>
#include <cctype>
#include <cmath>

namespace vn::calibration {
namespace {

std::string_view model_name(DistortionModel m) {
  switch (m) {
    case DistortionModel::kRadtan:
      return "radtan";
    case DistortionModel::kEquidistant:
      return "equidistant";
    case DistortionModel::kNone:
      return "none";
  }
  return "none";
}

Status validate_camera(const CamchainCamera& c, const std::string& p, CamchainWarnings* w) {
  const CameraCalibration& k = c.calibration;
  if (k.width < 16 || k.width > 16384 || k.height < 16 || k.height > 16384) {
    return fail(ErrorCode::kOutOfRange, "{}.resolution: must be in [16, 16384], got [{}, {}]", p,
                k.width, k.height);
  }
  const double f_max = 50.0 * std::max(k.width, k.height);
  if (!(std::isfinite(k.fx) && k.fx > 0.0 && k.fx < f_max)) {
    return fail(ErrorCode::kOutOfRange, "{}.intrinsics[0] (fu): must be in (0, {}) px, got {}", p,
                f_max, k.fx);
  }
  if (!(std::isfinite(k.fy) && k.fy > 0.0 && k.fy < f_max)) {
    return fail(ErrorCode::kOutOfRange, "{}.intrinsics[1] (fv): must be in (0, {}) px, got {}", p,
                f_max, k.fy);
  }
  if (!(std::isfinite(k.cx) && k.cx >= 0.0 && k.cx <= k.width)) {
    return fail(ErrorCode::kOutOfRange,
                "{}.intrinsics[2] (pu): must be inside the image [0, {}], got {}", p, k.width,
                k.cx);
  }
  if (!(std::isfinite(k.cy) && k.cy >= 0.0 && k.cy <= k.height)) {
    return fail(ErrorCode::kOutOfRange,
                "{}.intrinsics[3] (pv): must be inside the image [0, {}], got {}", p, k.height,
                k.cy);
  }
  if (k.model == DistortionModel::kNone) {
    return fail(ErrorCode::kInvalidArgument, "{}.distortion_model: must be radtan or equidistant",
                p);
  }
  for (size_t i = 0; i < 4; ++i) {
    if (!std::isfinite(k.distortion[i]) || std::abs(k.distortion[i]) > 10.0) {
      return fail(ErrorCode::kOutOfRange,
                  "{}.distortion_coeffs[{}]: must be finite, |.| <= 10, got {}", p, i,
                  k.distortion[i]);
    }
  }
  const Mat4 t = T_cam_imu_of(k);
  for (int r = 0; r < 4; ++r) {
    for (int col = 0; col < 4; ++col) {
      if (!std::isfinite(t(r, col))) {
        return fail(ErrorCode::kInvalidArgument, "{}.T_cam_imu[{}][{}]: not finite", p, r, col);
      }
    }
  }
  const Mat3 r = k.T_body_cam.linear();
  const double orth = (r * r.transpose() - Mat3::Identity()).cwiseAbs().maxCoeff();
  if (orth > 1e-6) {
    return fail(ErrorCode::kInvalidArgument,
                "{}.T_cam_imu: rotation block is not orthonormal (max |R Rᵀ − I| = {:.3g})", p,
                orth);
  }
  if (r.determinant() < 0.0) {
    return fail(ErrorCode::kInvalidArgument,
                "{}.T_cam_imu: rotation block has determinant −1 (a reflection)", p);
  }
  const Eigen::Matrix<double, 1, 4> bottom = k.T_body_cam.matrix().row(3);
  if ((bottom - Eigen::Matrix<double, 1, 4>(0, 0, 0, 1)).cwiseAbs().maxCoeff() > 1e-9) {
    return fail(ErrorCode::kInvalidArgument, "{}.T_cam_imu: last row must be [0, 0, 0, 1]", p);
  }
  if (k.T_body_cam.translation().norm() > 10.0) {
    return fail(ErrorCode::kOutOfRange,
                "{}.T_cam_imu: translation {:.3f} m is implausible (> 10 m)", p,
                k.T_body_cam.translation().norm());
  }
  if (!std::isfinite(k.timeshift_cam_imu_s) || std::abs(k.timeshift_cam_imu_s) > 0.5) {
    return fail(
        ErrorCode::kOutOfRange,
        "{}.timeshift_cam_imu: |{} s| > 0.5 s is not a camera-IMU latency (check units: seconds)",
        p, k.timeshift_cam_imu_s);
  }
  if (std::abs(k.timeshift_cam_imu_s) > 0.2 && w != nullptr) {
    w->messages.push_back(
        fmt::format("{}.timeshift_cam_imu: {} s is unusually large (> 0.2 s); USB/CSI cameras are "
                    "−0.02…−0.05 s",
                    p, k.timeshift_cam_imu_s));
  }
  for (int o : c.cam_overlaps) {
    if (o < 0) return fail(ErrorCode::kOutOfRange, "{}.cam_overlaps: negative index {}", p, o);
  }
  return ok();
}

std::string list(const std::vector<double>& v) {
  std::string s = "[";
  for (size_t i = 0; i < v.size(); ++i) s += (i ? ", " : "") + yaml_float(v[i]);
  return s + "]";
}

// A string as a YAML scalar that reads back as itself: bare when it is a plain absolute topic
// name (a leading '/' keeps YAML from reading it as null, a bool or a number), else double-quoted
// (parse_camchain refuses control characters, so only backslash and '"' need escapes).
std::string yaml_string(const std::string& s) {
  const bool bare = !s.empty() && s.front() == '/' && std::all_of(s.begin(), s.end(), [](char ch) {
    return std::isalnum(static_cast<unsigned char>(ch)) != 0 || ch == '/' || ch == '_' ||
           ch == '~' || ch == '-' || ch == '.';
  });
  if (bare) return s;
  std::string out = "\"";
  for (char ch : s) {
    if (ch == '"' || ch == '\\') out += '\\';
    out += ch;
  }
  return out + "\"";
}

}  // namespace

std::string yaml_float(double v) {
  if (v == 0.0) return "0.0";  // also turns −0 into 0.0
  std::string s = fmt::format("{}", v);
  const auto e = s.find_first_of("eE");
  std::string mant = e == std::string::npos ? s : s.substr(0, e);
  std::string exp = e == std::string::npos ? "" : s.substr(e);
  if (mant.find('.') == std::string::npos) mant += ".0";
  if (!exp.empty() && exp.size() > 1 && exp[1] != '-' && exp[1] != '+') exp.insert(1, "+");
  return mant + exp;
}

Mat4 T_cam_imu_of(const CameraCalibration& k) {
  return k.T_body_cam.inverse(Eigen::Isometry).matrix();
}

Status validate_camchain(const Camchain& chain, CamchainWarnings* w) {
  if (chain.cameras.empty()) return fail(ErrorCode::kInvalidArgument, "camchain: no cam0");
  for (size_t i = 0; i < chain.cameras.size(); ++i) {
    if (auto st = validate_camera(chain.cameras[i], fmt::format("cam{}", i), w); !st) return st;
  }
  return ok();
}

Result<std::string> write_camchain(const Camchain& chain) {
  if (auto st = validate_camchain(chain, nullptr); !st) return tl::unexpected(st.error());
  std::string out = "%YAML 1.1\n---\n";
  for (size_t i = 0; i < chain.cameras.size(); ++i) {
    const auto& c = chain.cameras[i];
    const auto& k = c.calibration;
    const Mat4 t = T_cam_imu_of(k);
    out += fmt::format("cam{}:\n", i);
    out += "  T_cam_imu:\n";
    for (int r = 0; r < 4; ++r) {
      out += "    - " + list({t(r, 0), t(r, 1), t(r, 2), t(r, 3)}) + "\n";
    }
    out += "  cam_overlaps: [";
    for (size_t j = 0; j < c.cam_overlaps.size(); ++j) {
      out += fmt::format("{}{}", j ? ", " : "", c.cam_overlaps[j]);
    }
    out += "]\n";
    out += "  camera_model: pinhole\n";
    out += "  distortion_coeffs: " +
           list({k.distortion[0], k.distortion[1], k.distortion[2], k.distortion[3]}) + "\n";
    out += fmt::format("  distortion_model: {}\n", model_name(k.model));
    out += "  intrinsics: " + list({k.fx, k.fy, k.cx, k.cy}) + "\n";
    out += fmt::format("  resolution: [{}, {}]\n", k.width, k.height);
    out += "  rostopic: " + yaml_string(c.rostopic.empty() ? "/cam0/image_raw" : c.rostopic) + "\n";
    out += "  timeshift_cam_imu: " + yaml_float(k.timeshift_cam_imu_s) + "\n";
  }
  return out;
}

Result<Camchain> parse_camchain(std::string_view text, CamchainWarnings* warnings) {
  // yaml-cpp accepts the %YAML 1.1 directive (it only rejects major versions other than 1).
  YAML::Node root;
  try {
    root = YAML::Load(std::string(text));
  } catch (const YAML::Exception& e) {
    return fail(ErrorCode::kParse, "camchain: {}", e.what());
  }
  if (!root.IsMap())
    return fail(ErrorCode::kParse, "camchain: expected a mapping of cam0, cam1, ...");
  Camchain chain;
  for (int i = 0;; ++i) {
    const std::string name = fmt::format("cam{}", i);
    const YAML::Node n = root[name];
    if (!n) break;
    CamchainCamera c;
    CameraCalibration& k = c.calibration;
    try {
      const auto need = [&](const char* key) -> Result<YAML::Node> {
        if (!n[key]) return fail(ErrorCode::kInvalidArgument, "{}.{}: missing", name, key);
        return n[key];
      };
      auto model = need("camera_model");
      if (!model) return tl::unexpected(model.error());
      if (model->as<std::string>() != "pinhole") {
        return fail(ErrorCode::kInvalidArgument,
                    "{}.camera_model: only 'pinhole' is supported, got '{}'", name,
                    model->as<std::string>());
      }
      auto intr = need("intrinsics");
      if (!intr) return tl::unexpected(intr.error());
      if (!intr->IsSequence() || intr->size() != 4) {
        return fail(ErrorCode::kInvalidArgument,
                    "{}.intrinsics: must be [fu, fv, pu, pv] (4 values)", name);
      }
      k.fx = (*intr)[0].as<double>();
      k.fy = (*intr)[1].as<double>();
      k.cx = (*intr)[2].as<double>();
      k.cy = (*intr)[3].as<double>();
      auto dm = need("distortion_model");
      if (!dm) return tl::unexpected(dm.error());
      const auto dms = dm->as<std::string>();
      if (dms == "radtan") {
        k.model = DistortionModel::kRadtan;
      } else if (dms == "equidistant") {
        k.model = DistortionModel::kEquidistant;
      } else {
        return fail(ErrorCode::kInvalidArgument,
                    "{}.distortion_model: must be radtan or equidistant, got '{}'", name, dms);
      }
      auto dc = need("distortion_coeffs");
      if (!dc) return tl::unexpected(dc.error());
      if (!dc->IsSequence() || dc->size() != 4) {
        return fail(ErrorCode::kInvalidArgument,
                    "{}.distortion_coeffs: {} needs exactly 4 coefficients, got {}", name, dms,
                    dc->IsSequence() ? dc->size() : 0);
      }
      for (size_t j = 0; j < 4; ++j) k.distortion[j] = (*dc)[j].as<double>();
      auto res = need("resolution");
      if (!res) return tl::unexpected(res.error());
      if (!res->IsSequence() || res->size() != 2) {
        return fail(ErrorCode::kInvalidArgument, "{}.resolution: must be [width, height]", name);
      }
      k.width = (*res)[0].as<int>();
      k.height = (*res)[1].as<int>();
      Mat4 t = Mat4::Identity();
      if (n["T_cam_imu"]) {
        const auto tn = n["T_cam_imu"];
        if (!tn.IsSequence() || tn.size() != 4) {
          return fail(ErrorCode::kInvalidArgument, "{}.T_cam_imu: must be 4 rows of 4", name);
        }
        for (size_t r = 0; r < 4; ++r) {
          if (!tn[r].IsSequence() || tn[r].size() != 4) {
            return fail(ErrorCode::kInvalidArgument, "{}.T_cam_imu[{}]: must have 4 values", name,
                        r);
          }
          for (size_t col = 0; col < 4; ++col) {
            t(static_cast<Eigen::Index>(r), static_cast<Eigen::Index>(col)) =
                tn[r][col].as<double>();
          }
        }
      }
      // Check the raw matrix before inverting (inverse of a non-rigid matrix hides the fault).
      const Mat3 r = t.topLeftCorner<3, 3>();
      if (!t.allFinite())
        return fail(ErrorCode::kInvalidArgument, "{}.T_cam_imu: not finite", name);
      const double orth = (r * r.transpose() - Mat3::Identity()).cwiseAbs().maxCoeff();
      if (orth > 1e-6) {
        return fail(ErrorCode::kInvalidArgument,
                    "{}.T_cam_imu: rotation block is not orthonormal (max |R Rᵀ − I| = {:.3g})",
                    name, orth);
      }
      if (r.determinant() < 0.0) {
        return fail(ErrorCode::kInvalidArgument,
                    "{}.T_cam_imu: rotation block has determinant −1 (a reflection)", name);
      }
      if ((t.row(3) - Eigen::Matrix<double, 1, 4>(0, 0, 0, 1)).cwiseAbs().maxCoeff() > 1e-9) {
        return fail(ErrorCode::kInvalidArgument, "{}.T_cam_imu: last row must be [0, 0, 0, 1]",
                    name);
      }
      Iso3 t_cam_imu = Iso3::Identity();
      t_cam_imu.linear() = r;
      t_cam_imu.translation() = t.topRightCorner<3, 1>();
      k.T_body_cam = t_cam_imu.inverse(Eigen::Isometry);
      k.timeshift_cam_imu_s = n["timeshift_cam_imu"] ? n["timeshift_cam_imu"].as<double>() : 0.0;
      if (n["rostopic"]) {
        c.rostopic = n["rostopic"].as<std::string>();
        if (std::any_of(c.rostopic.begin(), c.rostopic.end(), [](char ch) {
              return static_cast<unsigned char>(ch) < 0x20 || ch == 0x7f;
            })) {
          return fail(ErrorCode::kInvalidArgument,
                      "{}.rostopic: contains control characters (not a topic name)", name);
        }
      }
      if (n["cam_overlaps"]) {
        for (const auto& o : n["cam_overlaps"]) c.cam_overlaps.push_back(o.as<int>());
      }
    } catch (const YAML::Exception& e) {
      return fail(ErrorCode::kParse, "{}: {}", name, e.what());
    }
    k.placeholder = false;
    chain.cameras.push_back(std::move(c));
  }
  if (chain.cameras.empty()) return fail(ErrorCode::kInvalidArgument, "camchain: no cam0");
  if (auto st = validate_camchain(chain, warnings); !st) return tl::unexpected(st.error());
  return chain;
}

}  // namespace vn::calibration
