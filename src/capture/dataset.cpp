#include "capture/dataset.hpp"

#include <fmt/format.h>
#include <yaml-cpp/yaml.h>

#include <cctype>
#include <charconv>
#include <cstdio>
#include <fstream>
#include <sstream>

#include "core/fs.hpp"

namespace vn::capture {
namespace {

std::vector<double> yaml_doubles(const YAML::Node& n) {
  std::vector<double> v;
  if (!n || !n.IsSequence()) return v;
  for (const auto& e : n) v.push_back(e.as<double>());
  return v;
}

}  // namespace

std::filesystem::path DatasetLayout::cam_dir(int camera) const {
  return mav0() / fmt::format("cam{}", camera);
}

Status write_pgm(const std::filesystem::path& path, const cv::Mat& gray) {
  if (gray.empty() || gray.type() != CV_8UC1) {
    return fail(ErrorCode::kInvalidArgument, "{}: PGM needs a non-empty CV_8UC1 image",
                path.string());
  }
  std::FILE* f = std::fopen(path.c_str(), "wb");
  if (f == nullptr) return fail(ErrorCode::kIo, "{}: cannot create", path.string());
  bool good = std::fprintf(f, "P5\n%d %d\n255\n", gray.cols, gray.rows) > 0;
  for (int y = 0; good && y < gray.rows; ++y) {
    good = std::fwrite(gray.ptr<uint8_t>(y), 1, static_cast<size_t>(gray.cols), f) ==
           static_cast<size_t>(gray.cols);
  }
  good = (std::fclose(f) == 0) && good;
  if (!good) return fail(ErrorCode::kIo, "{}: write failed", path.string());
  return ok();
}

Result<cv::Mat> read_pgm(const std::filesystem::path& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) return fail(ErrorCode::kNotFound, "{}: cannot open", path.string());
  // Header: magic, width, height, maxval as whitespace-separated tokens, '#' to end of line.
  auto token = [&in]() {
    std::string t;
    char c = 0;
    while (in.get(c)) {
      if (c == '#') {
        std::string rest;
        std::getline(in, rest);
        continue;
      }
      if (std::isspace(static_cast<unsigned char>(c)) != 0) {
        if (!t.empty()) break;
        continue;
      }
      t += c;
    }
    return t;
  };
  const std::string magic = token();
  int64_t w = 0;
  int64_t h = 0;
  int64_t maxval = 0;
  if (magic != "P5" || !parse_csv_i64(token(), w) || !parse_csv_i64(token(), h) ||
      !parse_csv_i64(token(), maxval)) {
    return fail(ErrorCode::kParse, "{}: not a binary PGM (P5)", path.string());
  }
  if (w <= 0 || h <= 0 || w > 16384 || h > 16384 || maxval != 255) {
    return fail(ErrorCode::kParse, "{}: unsupported PGM {}x{} maxval {}", path.string(), w, h,
                maxval);
  }
  cv::Mat img(static_cast<int>(h), static_cast<int>(w), CV_8UC1);
  in.read(reinterpret_cast<char*>(img.data), static_cast<std::streamsize>(w * h));
  if (in.gcount() != static_cast<std::streamsize>(w * h)) {
    return fail(ErrorCode::kParse, "{}: truncated PGM", path.string());
  }
  return img;
}

bool parse_csv_i64(const std::string& cell, int64_t& out) {
  const auto* end = cell.data() + cell.size();
  auto [p, ec] = std::from_chars(cell.data(), end, out);
  return ec == std::errc() && p == end;
}

bool parse_csv_f64(const std::string& cell, double& out) {
  const auto* end = cell.data() + cell.size();
  auto [p, ec] = std::from_chars(cell.data(), end, out);
  return ec == std::errc() && p == end;
}

Status for_each_csv_row(
    const std::filesystem::path& path, size_t min_cols,
    const std::function<Status(const std::vector<std::string>& cells, int line_no)>& row) {
  std::ifstream in(path);
  if (!in) return fail(ErrorCode::kNotFound, "{}: cannot open", path.string());
  std::string line;
  int line_no = 0;
  while (std::getline(in, line)) {
    ++line_no;
    if (line.empty() || line[0] == '#' || line.find_first_not_of(" \t\r") == std::string::npos) {
      continue;
    }
    auto cells = split_csv_line(line);
    if (cells.size() < min_cols) {
      return fail(ErrorCode::kParse, "{}:{}: need {} columns, got {}", path.string(), line_no,
                  min_cols, cells.size());
    }
    if (auto s = row(cells, line_no); !s) return s;
  }
  return ok();
}

std::vector<std::string> split_csv_line(const std::string& line) {
  std::vector<std::string> out;
  size_t start = 0;
  for (;;) {
    const size_t comma = line.find(',', start);
    std::string cell =
        line.substr(start, comma == std::string::npos ? std::string::npos : comma - start);
    const size_t b = cell.find_first_not_of(" \t\r");
    const size_t e = cell.find_last_not_of(" \t\r");
    out.push_back(b == std::string::npos ? std::string() : cell.substr(b, e - b + 1));
    if (comma == std::string::npos) break;
    start = comma + 1;
  }
  return out;
}

Result<CameraCalibration> load_euroc_camera_yaml(const std::filesystem::path& path) {
  auto text = read_file(path);
  if (!text) return tl::unexpected(text.error());
  // OpenCV-style "%YAML:1.0" is not a directive yaml-cpp accepts.
  std::string body = *text;
  if (body.rfind("%YAML", 0) == 0) {
    const size_t nl = body.find('\n');
    body = nl == std::string::npos ? std::string() : body.substr(nl + 1);
  }
  CameraCalibration cal;
  try {
    const YAML::Node y = YAML::Load(body);
    const auto res = yaml_doubles(y["resolution"]);
    if (res.size() != 2)
      return fail(ErrorCode::kParse, "{}: resolution must be [w, h]", path.string());
    cal.width = static_cast<int>(res[0]);
    cal.height = static_cast<int>(res[1]);
    const auto k = yaml_doubles(y["intrinsics"]);
    if (k.size() != 4) {
      return fail(ErrorCode::kParse, "{}: intrinsics must be [fu, fv, cu, cv]", path.string());
    }
    cal.fx = k[0];
    cal.fy = k[1];
    cal.cx = k[2];
    cal.cy = k[3];
    const std::string model =
        y["distortion_model"] ? y["distortion_model"].as<std::string>() : "radial-tangential";
    if (model == "radial-tangential" || model == "radtan" || model == "plumb_bob") {
      cal.model = DistortionModel::kRadtan;
    } else if (model == "equidistant" || model == "fisheye") {
      cal.model = DistortionModel::kEquidistant;
    } else if (model == "none") {
      cal.model = DistortionModel::kNone;
    } else {
      return fail(ErrorCode::kParse, "{}: distortion_model '{}' not supported", path.string(),
                  model);
    }
    const auto d = yaml_doubles(y["distortion_coefficients"]);
    if (!d.empty() && d.size() != 4) {
      return fail(ErrorCode::kParse, "{}: distortion_coefficients must have 4 values, got {}",
                  path.string(), d.size());
    }
    for (size_t i = 0; i < d.size(); ++i) cal.distortion[i] = d[i];
    if (y["T_BS"]) {
      const auto t = yaml_doubles(y["T_BS"]["data"]);
      if (t.size() != 16)
        return fail(ErrorCode::kParse, "{}: T_BS.data must have 16 values", path.string());
      Mat4 m;
      for (int r = 0; r < 4; ++r) {
        for (int c = 0; c < 4; ++c)
          m(r, c) = t[static_cast<size_t>(r) * 4 + static_cast<size_t>(c)];
      }
      cal.T_body_cam.matrix() = m;
    }
    if (y["timeshift_cam_imu"]) cal.timeshift_cam_imu_s = y["timeshift_cam_imu"].as<double>();
  } catch (const YAML::Exception& e) {
    return fail(ErrorCode::kParse, "{}: {}", path.string(), e.what());
  }
  if (cal.width <= 0 || cal.height <= 0 || !(cal.fx > 0.0) || !(cal.fy > 0.0)) {
    return fail(ErrorCode::kParse, "{}: resolution and focal lengths must be positive",
                path.string());
  }
  cal.placeholder = false;
  return cal;
}

std::string euroc_camera_yaml(const CameraCalibration& c, double rate_hz) {
  std::string t;
  for (int r = 0; r < 4; ++r) {
    for (int col = 0; col < 4; ++col) {
      t +=
          fmt::format("{:.17g}{}", c.T_body_cam.matrix()(r, col), (r == 3 && col == 3) ? "" : ", ");
    }
  }
  const char* model = c.model == DistortionModel::kEquidistant ? "equidistant"
                      : c.model == DistortionModel::kNone      ? "none"
                                                               : "radial-tangential";
  return fmt::format(
      "%YAML:1.0\n"
      "sensor_type: camera\n"
      "comment: recorded by vision-nav\n"
      "T_BS:\n  cols: 4\n  rows: 4\n  data: [{}]\n"
      "rate_hz: {:.17g}\n"
      "resolution: [{}, {}]\n"
      "camera_model: pinhole\n"
      "intrinsics: [{:.17g}, {:.17g}, {:.17g}, {:.17g}]\n"
      "distortion_model: {}\n"
      "distortion_coefficients: [{:.17g}, {:.17g}, {:.17g}, {:.17g}]\n"
      "timeshift_cam_imu: {:.17g}\n",
      t, rate_hz, c.width, c.height, c.fx, c.fy, c.cx, c.cy, model, c.distortion[0],
      c.distortion[1], c.distortion[2], c.distortion[3], c.timeshift_cam_imu_s);
}

Result<std::vector<GroundTruthSample>> load_groundtruth_csv(const std::filesystem::path& path) {
  std::vector<GroundTruthSample> out;
  // t, p xyz, q wxyz at least.
  auto status =
      for_each_csv_row(path, 8, [&](const std::vector<std::string>& cells, int line_no) -> Status {
        GroundTruthSample g;
        double v[10]{};
        const size_t n = std::min<size_t>(cells.size() - 1, 10);
        if (!parse_csv_i64(cells[0], g.t_ns)) {
          return fail(ErrorCode::kParse, "{}:{}: bad timestamp '{}'", path.string(), line_no,
                      cells[0]);
        }
        for (size_t i = 0; i < n; ++i) {
          if (!parse_csv_f64(cells[i + 1], v[i])) {
            return fail(ErrorCode::kParse, "{}:{}: bad number '{}'", path.string(), line_no,
                        cells[i + 1]);
          }
        }
        Quat q(v[3], v[4], v[5], v[6]);
        if (q.norm() < 1e-6)
          return fail(ErrorCode::kParse, "{}:{}: zero quaternion", path.string(), line_no);
        q.normalize();
        g.T_world_body = Iso3::Identity();
        g.T_world_body.linear() = q.toRotationMatrix();
        g.T_world_body.translation() = Vec3(v[0], v[1], v[2]);
        if (n >= 10) g.v_world_m_s = Vec3(v[7], v[8], v[9]);
        if (!out.empty() && g.t_ns <= out.back().t_ns) {
          return fail(ErrorCode::kParse, "{}:{}: timestamp {} does not increase", path.string(),
                      line_no, g.t_ns);
        }
        out.push_back(g);
        return ok();
      });
  if (!status) return tl::unexpected(status.error());
  return out;
}

}  // namespace vn::capture
