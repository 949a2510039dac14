#include "calibration/runner.hpp"

#include <algorithm>
#include <array>
#include <fstream>
#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>
#include <sstream>

#include "calibration/camchain.hpp"
#include "calibration/json_integer.hpp"
#include "core/fs.hpp"

namespace vn::calibration {
namespace {

constexpr std::string_view kAlphabet =
    "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";

int b64_value(char c) {
  if (c >= 'A' && c <= 'Z') return c - 'A';
  if (c >= 'a' && c <= 'z') return c - 'a' + 26;
  if (c >= '0' && c <= '9') return c - '0' + 52;
  if (c == '+') return 62;
  if (c == '/') return 63;
  return -1;
}

// Largest calibration image side accepted from a bundle [px] (the camera config's own limit).
constexpr uint32_t kMaxBundleImageSide = 4096;

// PNG signature and IHDR width/height within kMaxBundleImageSide, without decoding.
Status check_png_header(std::string_view png, size_t index) {
  constexpr std::string_view kSignature("\x89PNG\r\n\x1a\n", 8);
  if (png.size() < 24 || png.substr(0, 8) != kSignature || png.substr(12, 4) != "IHDR") {
    return fail(ErrorCode::kParse,
                "bundle.frames[{}].png: not a decodable image (no PNG header, {} bytes)", index,
                png.size());
  }
  const auto be32 = [&](size_t at) {
    uint32_t v = 0;
    for (size_t k = 0; k < 4; ++k) v = (v << 8) | static_cast<uint8_t>(png[at + k]);
    return v;
  };
  const uint32_t w = be32(16);
  const uint32_t h = be32(20);
  if (w == 0 || h == 0 || w > kMaxBundleImageSide || h > kMaxBundleImageSide) {
    return fail(ErrorCode::kInvalidArgument,
                "bundle.frames[{}].png: {}x{} px is outside 1..{} per side", index, w, h,
                kMaxBundleImageSide);
  }
  return ok();
}

std::string_view model_name(DistortionModel m) {
  return m == DistortionModel::kEquidistant ? "equidistant" : "radtan";
}

void report(const ProgressFn& fn, std::string_view stage, double percent,
            const std::string& detail) {
  if (fn) fn(stage, percent, detail);
}

Result<std::vector<std::string>> split_csv_line(const std::string& line) {
  std::vector<std::string> out;
  std::stringstream ss(line);
  std::string cell;
  while (std::getline(ss, cell, ',')) {
    cell.erase(0, cell.find_first_not_of(" \t\r"));
    cell.erase(cell.find_last_not_of(" \t\r") + 1);
    out.push_back(cell);
  }
  return out;
}

}  // namespace

Result<std::string> base64_decode(std::string_view text) {
  if (text.size() % 4 != 0) {
    return fail(ErrorCode::kParse, "base64: length {} is not a multiple of 4", text.size());
  }
  std::string out;
  out.reserve(text.size() / 4 * 3);
  for (size_t i = 0; i < text.size(); i += 4) {
    std::array<int, 4> v{};
    int pad = 0;
    for (size_t j = 0; j < 4; ++j) {
      const char c = text[i + j];
      if (c == '=') {
        // Padding only in the last quartet, only at its end, at most two.
        if (i + 4 != text.size() || j < 2) {
          return fail(ErrorCode::kParse, "base64: misplaced '=' at offset {}", i + j);
        }
        ++pad;
        v[j] = 0;
        continue;
      }
      if (pad > 0) return fail(ErrorCode::kParse, "base64: data after '=' at offset {}", i + j);
      v[j] = b64_value(c);
      if (v[j] < 0) {
        return fail(ErrorCode::kParse, "base64: invalid character 0x{:02x} at offset {}",
                    static_cast<unsigned>(static_cast<unsigned char>(c)), i + j);
      }
    }
    const auto n = static_cast<uint32_t>((v[0] << 18) | (v[1] << 12) | (v[2] << 6) | v[3]);
    if ((pad == 1 && (n & 0xFFU) != 0U) || (pad == 2 && (n & 0xFFFFU) != 0U)) {
      return fail(ErrorCode::kParse, "base64: non-zero padding bits at offset {}", i);
    }
    out.push_back(static_cast<char>((n >> 16U) & 0xFFU));
    if (pad < 2) out.push_back(static_cast<char>((n >> 8U) & 0xFFU));
    if (pad < 1) out.push_back(static_cast<char>(n & 0xFFU));
  }
  return out;
}

std::string base64_encode(std::string_view bytes) {
  std::string out;
  out.reserve((bytes.size() + 2) / 3 * 4);
  for (size_t i = 0; i < bytes.size(); i += 3) {
    uint32_t n = static_cast<uint32_t>(static_cast<unsigned char>(bytes[i])) << 16U;
    if (i + 1 < bytes.size())
      n |= static_cast<uint32_t>(static_cast<unsigned char>(bytes[i + 1])) << 8U;
    if (i + 2 < bytes.size()) n |= static_cast<uint32_t>(static_cast<unsigned char>(bytes[i + 2]));
    out.push_back(kAlphabet[(n >> 18U) & 63U]);
    out.push_back(kAlphabet[(n >> 12U) & 63U]);
    out.push_back(i + 1 < bytes.size() ? kAlphabet[(n >> 6U) & 63U] : '=');
    out.push_back(i + 2 < bytes.size() ? kAlphabet[n & 63U] : '=');
  }
  return out;
}

std::string result_to_json(const CalibrationResult& r) {
  nlohmann::json j;
  j["cameraModel"] = r.camera_model;
  j["fx"] = r.fx;
  j["fy"] = r.fy;
  j["cx"] = r.cx;
  j["cy"] = r.cy;
  j["width"] = r.width;
  j["height"] = r.height;
  j["distortionModel"] = r.distortion_model;
  j["distortion"] = r.distortion;
  j["T_cam_imu"] = nlohmann::json::array();
  for (int row = 0; row < 4; ++row) {
    j["T_cam_imu"].push_back(
        {r.T_cam_imu(row, 0), r.T_cam_imu(row, 1), r.T_cam_imu(row, 2), r.T_cam_imu(row, 3)});
  }
  j["timeshiftCamImuS"] = r.timeshift_cam_imu_s;
  j["reprojectionRmsPx"] = r.reprojection_rms_px;
  j["timeshiftResidualRadS"] = r.timeshift_residual_rad_s;
  j["framesUsed"] = r.frames_used;
  j["framesRejected"] = r.frames_rejected;
  j["frames"] = nlohmann::json::array();
  for (const auto& f : r.frames) {
    j["frames"].push_back({{"tNs", f.t_capture_ns},
                           {"tags", f.tags},
                           {"used", f.used},
                           {"rmsPx", f.rms_px},
                           {"reason", f.reason}});
  }
  j["coverage"] = {{"good", r.coverage.good},
                   {"coveredFraction", r.coverage.covered_fraction},
                   {"tiltedFrames", r.coverage.tilted_frames},
                   {"messages", r.coverage.messages}};
  j["warnings"] = r.warnings;
  j["camchainPath"] =
      r.camchain_path.empty() ? nlohmann::json(nullptr) : nlohmann::json(r.camchain_path.string());
  return j.dump();
}

Result<CalibrationInput> parse_bundle_json(std::string_view text) {
  nlohmann::json j;
  try {
    j = nlohmann::json::parse(text);
  } catch (const nlohmann::json::exception& e) {
    return fail(ErrorCode::kParse, "bundle: not JSON: {}", e.what());
  }
  if (!j.is_object()) return fail(ErrorCode::kParse, "bundle: expected an object");
  CalibrationInput in;
  try {
    if (j.contains("target") && !j["target"].is_null()) {
      auto grid = aprilgrid_from_json(j["target"], "bundle.target");
      if (!grid) return tl::unexpected(grid.error());
      in.target = *grid;
    }
    if (!j.contains("frames") || !j["frames"].is_array()) {
      return fail(ErrorCode::kInvalidArgument, "bundle.frames: missing or not a list");
    }
    for (size_t i = 0; i < j["frames"].size(); ++i) {
      const auto& f = j["frames"][i];
      auto t_frame_ns =
          json_integer_field<int64_t>(f, "t_ns", fmt::format("bundle.frames[{}].t_ns", i));
      if (!t_frame_ns) return tl::unexpected(t_frame_ns.error());
      if (!f.contains("png") || !f["png"].is_string()) {
        return fail(ErrorCode::kInvalidArgument, "bundle.frames[{}].png: missing or not a string",
                    i);
      }
      std::string_view b64 = f["png"].get_ref<const std::string&>();
      // Browsers hand out data URLs; the payload after the comma is the base64.
      constexpr std::string_view kDataUrl = "data:image/png;base64,";
      if (b64.substr(0, kDataUrl.size()) == kDataUrl) b64.remove_prefix(kDataUrl.size());
      auto bytes = base64_decode(b64);
      if (!bytes)
        return fail(ErrorCode::kParse, "bundle.frames[{}].png: {}", i, bytes.error().message);
      in.frames.push_back({*t_frame_ns, std::move(*bytes), cv::Mat()});
    }
    if (j.contains("imu")) {
      if (!j["imu"].is_array()) return fail(ErrorCode::kInvalidArgument, "bundle.imu: not a list");
      for (size_t i = 0; i < j["imu"].size(); ++i) {
        const auto& s = j["imu"][i];
        auto t_imu_ns =
            json_integer_field<int64_t>(s, "t_ns", fmt::format("bundle.imu[{}].t_ns", i));
        if (!t_imu_ns) return tl::unexpected(t_imu_ns.error());
        if (!s.contains("gyro") || !s["gyro"].is_array() || s["gyro"].size() != 3) {
          return fail(ErrorCode::kInvalidArgument, "bundle.imu[{}].gyro: must be [x, y, z] rad/s",
                      i);
        }
        ImuSample m;
        m.t_sample_ns = *t_imu_ns;
        m.gyro_rad_s = Vec3(s["gyro"][0].get<double>(), s["gyro"][1].get<double>(),
                            s["gyro"][2].get<double>());
        if (s.contains("accel") && s["accel"].is_array() && s["accel"].size() == 3) {
          m.accel_m_s2 = Vec3(s["accel"][0].get<double>(), s["accel"][1].get<double>(),
                              s["accel"][2].get<double>());
        }
        in.imu.push_back(m);
      }
    }
  } catch (const nlohmann::json::exception& e) {
    return fail(ErrorCode::kParse, "bundle: {}", e.what());
  }
  return in;
}

Result<CalibrationInput> load_euroc_bundle(const std::filesystem::path& dir, size_t max_frames) {
  const auto cam_csv = dir / "mav0" / "cam0" / "data.csv";
  const auto imu_csv = dir / "mav0" / "imu0" / "data.csv";
  auto cam_text = read_file(cam_csv);
  if (!cam_text) return tl::unexpected(cam_text.error());
  auto imu_text = read_file(imu_csv);
  if (!imu_text) return tl::unexpected(imu_text.error());
  std::vector<std::pair<int64_t, std::string>> rows;
  {
    std::stringstream ss(*cam_text);
    std::string line;
    size_t n = 0;
    while (std::getline(ss, line)) {
      ++n;
      if (line.empty() || line[0] == '#') continue;
      auto cells = split_csv_line(line);
      if (!cells || cells->size() < 2) {
        return fail(ErrorCode::kParse, "{}:{}: expected 'timestamp,filename'", cam_csv.string(), n);
      }
      try {
        rows.emplace_back(std::stoll((*cells)[0]), (*cells)[1]);
      } catch (const std::exception&) {
        return fail(ErrorCode::kParse, "{}:{}: bad timestamp '{}'", cam_csv.string(), n,
                    (*cells)[0]);
      }
    }
  }
  if (rows.empty()) return fail(ErrorCode::kInvalidArgument, "{}: no frames", cam_csv.string());
  std::vector<size_t> pick;
  if (max_frames == 0 || rows.size() <= max_frames) {
    for (size_t i = 0; i < rows.size(); ++i) pick.push_back(i);
  } else {
    for (size_t i = 0; i < max_frames; ++i)
      pick.push_back(i * (rows.size() - 1) / (max_frames - 1));
  }
  CalibrationInput in;
  for (size_t i : pick) {
    auto png = read_file(dir / "mav0" / "cam0" / "data" / rows[i].second);
    if (!png) return tl::unexpected(png.error());
    in.frames.push_back({rows[i].first, std::move(*png), cv::Mat()});
  }
  std::stringstream ss(*imu_text);
  std::string line;
  size_t n = 0;
  while (std::getline(ss, line)) {
    ++n;
    if (line.empty() || line[0] == '#') continue;
    auto cells = split_csv_line(line);
    if (!cells || cells->size() < 7) {
      return fail(ErrorCode::kParse, "{}:{}: expected 7 columns (t, w xyz, a xyz)",
                  imu_csv.string(), n);
    }
    try {
      ImuSample s;
      s.t_sample_ns = std::stoll((*cells)[0]);
      s.gyro_rad_s = Vec3(std::stod((*cells)[1]), std::stod((*cells)[2]), std::stod((*cells)[3]));
      s.accel_m_s2 = Vec3(std::stod((*cells)[4]), std::stod((*cells)[5]), std::stod((*cells)[6]));
      in.imu.push_back(s);
    } catch (const std::exception&) {
      return fail(ErrorCode::kParse, "{}:{}: bad number", imu_csv.string(), n);
    }
  }
  return in;
}

Result<CalibrationResult> run_calibration(const CalibrationInput& input, const RunnerOptions& o,
                                          const ProgressFn& progress) {
  // The camchain goes into data_dir and nowhere else: a name with a directory part ("../x",
  // "/etc/x", "sub/x") would let whoever sets it write outside.
  if (!o.data_dir.empty()) {
    const std::filesystem::path name(o.camchain_filename);
    if (o.camchain_filename.empty() || name.has_parent_path() || name.is_absolute() ||
        o.camchain_filename == "." || o.camchain_filename == "..") {
      return fail(ErrorCode::kInvalidArgument,
                  "camchain_filename '{}': must be a plain file name inside the data dir",
                  o.camchain_filename);
    }
  }
  const AprilGrid grid = input.target ? *input.target : o.grid;
  if (auto st = validate(grid); !st) return tl::unexpected(st.error());
  if (input.frames.empty()) return fail(ErrorCode::kInvalidArgument, "bundle.frames: no frames");
  for (size_t i = 1; i < input.frames.size(); ++i) {
    if (input.frames[i].t_capture_ns <= input.frames[i - 1].t_capture_ns) {
      return fail(ErrorCode::kInvalidArgument,
                  "bundle.frames[{}].t_ns: capture stamps must increase ({} after {})", i,
                  input.frames[i].t_capture_ns, input.frames[i - 1].t_capture_ns);
    }
  }
  if (o.estimate_timeshift) {
    // IMU samples near the frames: the window must hold some before the search can start.
    const int64_t margin = static_cast<int64_t>(o.timeshift.search_range_s * 1e9);
    const int64_t lo = input.frames.front().t_capture_ns - margin;
    const int64_t hi = input.frames.back().t_capture_ns + margin;
    const auto in_window = std::count_if(
        input.imu.begin(), input.imu.end(),
        [&](const ImuSample& s) { return s.t_sample_ns >= lo && s.t_sample_ns <= hi; });
    if (in_window < 2) {
      return fail(ErrorCode::kInvalidArgument,
                  "bundle.imu: no IMU samples in the window of the frames ({} given in total)",
                  input.imu.size());
    }
  }

  // Decode.
  const size_t n = input.frames.size();
  std::vector<cv::Mat> images(n);
  for (size_t i = 0; i < n; ++i) {
    const auto& f = input.frames[i];
    if (!f.gray.empty()) {
      images[i] = f.gray;
    } else {
      if (f.png.empty())
        return fail(ErrorCode::kInvalidArgument, "bundle.frames[{}].png: empty", i);
      // A few hundred kB of PNG can claim 20000x20000 px; read the size from IHDR before
      // decoding so a bundle cannot make the service allocate gigabytes.
      if (auto st = check_png_header(f.png, i); !st) return tl::unexpected(st.error());
      const cv::Mat buf(1, static_cast<int>(f.png.size()), CV_8U, const_cast<char*>(f.png.data()));
      images[i] = cv::imdecode(buf, cv::IMREAD_GRAYSCALE);
      if (images[i].empty()) {
        return fail(ErrorCode::kParse, "bundle.frames[{}].png: not a decodable image ({} bytes)", i,
                    f.png.size());
      }
    }
    if (images[i].type() != CV_8UC1) {
      return fail(ErrorCode::kInvalidArgument, "bundle.frames[{}]: must be 8-bit gray", i);
    }
    if (images[i].size() != images[0].size()) {
      return fail(ErrorCode::kInvalidArgument,
                  "bundle.frames[{}]: size {}x{} differs from frame 0's {}x{}", i, images[i].cols,
                  images[i].rows, images[0].cols, images[0].rows);
    }
    report(progress, "decode", 10.0 * static_cast<double>(i + 1) / static_cast<double>(n),
           fmt::format("frame {}/{}", i + 1, n));
  }

  // Detect.
  auto detector = BoardDetector::create(grid, o.detector);
  if (!detector) return tl::unexpected(detector.error());
  std::vector<FrameDetection> detections(n);
  int accepted = 0;
  for (size_t i = 0; i < n; ++i) {
    auto d = (*detector)->detect(images[i]);
    if (!d) return fail(d.error().code, "bundle.frames[{}]: {}", i, d.error().message);
    detections[i] = std::move(*d);
    accepted += detections[i].accepted ? 1 : 0;
    report(progress, "detect", 10.0 + 50.0 * static_cast<double>(i + 1) / static_cast<double>(n),
           fmt::format("frame {}/{}: {} tags", i + 1, n, detections[i].tags.size()));
  }
  if (accepted < o.intrinsics.min_frames) {
    return fail(ErrorCode::kInvalidArgument,
                "too few tags: only {} of {} frames show >= {} board tags, need {} frames (is the "
                "target right? {}x{} tags, border {} bit)",
                accepted, n, o.detector.min_tags, o.intrinsics.min_frames, grid.cols, grid.rows,
                grid.border_bits);
  }

  // Intrinsics.
  report(progress, "intrinsics", 62.0, fmt::format("solving with {} frames", accepted));
  auto intr = calibrate_intrinsics(detections, images[0].size(), o.intrinsics);
  if (!intr) return tl::unexpected(intr.error());
  report(progress, "intrinsics", 80.0,
         fmt::format("RMS {:.3f} px, {} frames", intr->rms_px, intr->frames_used));

  CalibrationResult r;
  CameraCalibration cam = intr->camera;
  TimeshiftResult ts;
  if (o.estimate_timeshift) {
    std::vector<CameraRotationSample> rots;
    for (const auto& f : intr->frames) {
      if (f.used) rots.push_back({input.frames[f.index].t_capture_ns, f.T_cam_board.linear()});
    }
    auto t = estimate_timeshift(rots, input.imu, o.timeshift);
    if (!t) return tl::unexpected(t.error());
    ts = *t;
    report(progress, "timeshift", 90.0,
           fmt::format("{:.2f} ms, residual {:.3f} rad/s", ts.timeshift_cam_imu_s * 1e3,
                       ts.residual_rad_s));
  }
  Iso3 T_cam_imu = Iso3::Identity();
  T_cam_imu.linear() = ts.R_cam_imu;
  T_cam_imu.translation() = o.p_cam_imu_m;
  cam.T_body_cam = T_cam_imu.inverse(Eigen::Isometry);
  cam.timeshift_cam_imu_s = ts.timeshift_cam_imu_s;
  cam.placeholder = false;

  Camchain chain;
  chain.cameras.push_back({cam, o.rostopic, {}});
  CamchainWarnings warnings;
  if (auto st = validate_camchain(chain, &warnings); !st) return tl::unexpected(st.error());
  auto yaml = write_camchain(chain);
  if (!yaml) return tl::unexpected(yaml.error());
  r.warnings = warnings.messages;
  if (!o.estimate_timeshift) {
    r.warnings.emplace_back(
        "timeshift not estimated: timeshift_cam_imu = 0 and T_cam_imu rotation = identity");
  }
  r.warnings.emplace_back(
      "T_cam_imu translation is not observable from this bundle: set from options");

  if (!o.data_dir.empty()) {
    std::error_code ec;
    std::filesystem::create_directories(o.data_dir, ec);
    if (ec) return fail(ErrorCode::kIo, "data dir '{}': {}", o.data_dir.string(), ec.message());
    r.camchain_path = o.data_dir / o.camchain_filename;
    if (auto st = write_file_atomic(r.camchain_path, *yaml); !st) return tl::unexpected(st.error());
    report(progress, "write", 98.0, r.camchain_path.string());
  }

  r.distortion_model = std::string(model_name(cam.model));
  r.fx = cam.fx;
  r.fy = cam.fy;
  r.cx = cam.cx;
  r.cy = cam.cy;
  r.width = cam.width;
  r.height = cam.height;
  r.distortion = cam.distortion;
  r.T_cam_imu = T_cam_imu.matrix();
  r.timeshift_cam_imu_s = ts.timeshift_cam_imu_s;
  r.reprojection_rms_px = intr->rms_px;
  r.timeshift_residual_rad_s = ts.residual_rad_s;
  r.frames_used = intr->frames_used;
  r.frames_rejected = intr->frames_rejected;
  for (size_t i = 0; i < n; ++i) {
    const auto& f = intr->frames[i];
    r.frames.push_back({input.frames[i].t_capture_ns, static_cast<int>(detections[i].tags.size()),
                        f.used, f.rms_px, f.reason});
  }
  r.coverage = intr->coverage;
  r.calibration = cam;
  r.camchain_yaml = std::move(*yaml);
  report(progress, "done", 100.0,
         fmt::format("fx {:.1f} fy {:.1f} RMS {:.3f} px, shift {:.1f} ms", r.fx, r.fy,
                     r.reprojection_rms_px, r.timeshift_cam_imu_s * 1e3));
  return r;
}

}  // namespace vn::calibration
