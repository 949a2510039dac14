// EuRoC/ASL dataset writer (DESIGN §9). CSV/YAML/PNG files are written to a temporary name and
// renamed, so a reader never sees a half-written file.
#include <fmt/format.h>
#include <yaml-cpp/yaml.h>

#include <fstream>
#include <opencv2/imgcodecs.hpp>
#include <system_error>

#include "sim/simulator.hpp"

namespace vn::sim {
namespace {

namespace fs = std::filesystem;

Status write_atomic(const fs::path& path, const std::string& content) {
  const fs::path tmp = path.string() + ".tmp";
  {
    std::ofstream out(tmp, std::ios::binary | std::ios::trunc);
    if (!out) return fail(ErrorCode::kIo, "cannot create '{}'", tmp.string());
    out.write(content.data(), static_cast<std::streamsize>(content.size()));
    out.flush();
    if (!out) return fail(ErrorCode::kIo, "cannot write '{}'", tmp.string());
  }
  std::error_code ec;
  fs::rename(tmp, path, ec);
  if (ec) return fail(ErrorCode::kIo, "cannot rename '{}': {}", tmp.string(), ec.message());
  return ok();
}

Status make_dir(const fs::path& dir) {
  std::error_code ec;
  fs::create_directories(dir, ec);
  if (ec)
    return fail(ErrorCode::kIo, "cannot create directory '{}': {}", dir.string(), ec.message());
  return ok();
}

std::string matrix_rows(const Iso3& t) {
  std::string s;
  for (int r = 0; r < 4; ++r) {
    s += r == 0 ? "[" : "         ";
    for (int c = 0; c < 4; ++c) {
      s += fmt::format("{:.17g}", t.matrix()(r, c));
      s += (r == 3 && c == 3) ? "]" : (c == 3 ? "," : ", ");
    }
    s += "\n";
  }
  return s;
}

std::string cam_sensor_yaml(const SimOptions& o) {
  const CameraIntrinsics& k = o.camera;
  return fmt::format(
      "%YAML:1.0\n"
      "# General sensor definitions.\n"
      "sensor_type: camera\n"
      "comment: vision-nav simulator, downward camera (image top toward the nose)\n"
      "# Sensor extrinsics wrt. the body-frame (p_body = T_BS * p_sensor).\n"
      "T_BS:\n"
      "  cols: 4\n"
      "  rows: 4\n"
      "  data: {}"
      "# Camera specific definitions.\n"
      "rate_hz: {:.17g}\n"
      "resolution: [{}, {}]\n"
      "camera_model: pinhole\n"
      "intrinsics: [{:.17g}, {:.17g}, {:.17g}, {:.17g}] #fu, fv, cu, cv\n"
      "distortion_model: radial-tangential\n"
      "distortion_coefficients: [{:.17g}, {:.17g}, {:.17g}, {:.17g}]\n"
      "# Kalibr convention: t_imu = t_cam + timeshift_cam_imu [s].\n"
      "timeshift_cam_imu: {:.17g}\n",
      matrix_rows(o.T_body_cam), o.camera_fps, k.width, k.height, k.fx, k.fy, k.cx, k.cy,
      k.radtan[0], k.radtan[1], k.radtan[2], k.radtan[3], o.timeshift_cam_imu_s);
}

std::string imu_sensor_yaml(const SimOptions& o) {
  return fmt::format(
      "%YAML:1.0\n"
      "# General sensor definitions.\n"
      "sensor_type: imu\n"
      "comment: vision-nav simulator IMU (body frame FLU)\n"
      "# Sensor extrinsics wrt. the body-frame.\n"
      "T_BS:\n"
      "  cols: 4\n"
      "  rows: 4\n"
      "  data: {}"
      "rate_hz: {:.17g}\n"
      "# inertial sensor noise model parameters (static)\n"
      "gyroscope_noise_density: {:.17g}     # [ rad / s / sqrt(Hz) ]   ( gyro \"white noise\" )\n"
      "gyroscope_random_walk: {:.17g}       # [ rad / s^2 / sqrt(Hz) ] ( gyro bias diffusion )\n"
      "accelerometer_noise_density: {:.17g}  # [ m / s^2 / sqrt(Hz) ]  ( accel \"white noise\" )\n"
      "accelerometer_random_walk: {:.17g}    # [ m / s^3 / sqrt(Hz) ].  ( accel bias diffusion )\n",
      matrix_rows(Iso3::Identity()), o.imu_rate_hz, o.imu.gyro_noise_density,
      o.imu.gyro_random_walk, o.imu.accel_noise_density, o.imu.accel_random_walk);
}

std::string range_sensor_yaml(const SimOptions& o) {
  return fmt::format(
      "%YAML:1.0\n"
      "sensor_type: rangefinder\n"
      "comment: vision-nav simulator, beam along body -z from the body origin\n"
      "rate_hz: {:.17g}\n"
      "min_range_m: {:.17g}\n"
      "max_range_m: {:.17g}\n"
      "noise_std_m: {:.17g}\n"
      "dropout_probability: {:.17g}\n",
      o.range.rate_hz, o.range.min_range_m, o.range.max_range_m, o.range.noise_std_m,
      o.range.dropout_probability);
}

std::string sim_yaml(const SimOptions& o, int64_t end_ns) {
  YAML::Emitter e;
  e.SetDoublePrecision(17);
  auto vec = [&](const Vec3& v) {
    e << YAML::Flow << YAML::BeginSeq << v.x() << v.y() << v.z() << YAML::EndSeq;
  };
  e << YAML::BeginMap;
  e << YAML::Key << "seed" << YAML::Value << o.seed;
  e << YAML::Key << "trajectory" << YAML::Value << o.trajectory;
  e << YAML::Key << "duration_s" << YAML::Value << o.duration_s;
  e << YAML::Key << "start_ns" << YAML::Value << o.start_ns;
  e << YAML::Key << "end_ns" << YAML::Value << end_ns;
  e << YAML::Key << "height_m" << YAML::Value << o.height_m;
  e << YAML::Key << "speed_m_s" << YAML::Value << o.speed_m_s;
  e << YAML::Key << "yaw_rate_rad_s" << YAML::Value << o.yaw_rate_rad_s;
  e << YAML::Key << "camera_fps" << YAML::Value << o.camera_fps;
  e << YAML::Key << "camera" << YAML::Value << YAML::BeginMap;
  e << YAML::Key << "width" << YAML::Value << o.camera.width;
  e << YAML::Key << "height" << YAML::Value << o.camera.height;
  e << YAML::Key << "fx" << YAML::Value << o.camera.fx;
  e << YAML::Key << "fy" << YAML::Value << o.camera.fy;
  e << YAML::Key << "cx" << YAML::Value << o.camera.cx;
  e << YAML::Key << "cy" << YAML::Value << o.camera.cy;
  e << YAML::Key << "radtan" << YAML::Value << YAML::Flow << YAML::BeginSeq;
  for (double d : o.camera.radtan) e << d;
  e << YAML::EndSeq << YAML::EndMap;
  e << YAML::Key << "T_body_cam" << YAML::Value << YAML::Flow << YAML::BeginSeq;
  for (int r = 0; r < 4; ++r) {
    for (int c = 0; c < 4; ++c) e << o.T_body_cam.matrix()(r, c);
  }
  e << YAML::EndSeq;
  e << YAML::Key << "imu_rate_hz" << YAML::Value << o.imu_rate_hz;
  e << YAML::Key << "timeshift_cam_imu_s" << YAML::Value << o.timeshift_cam_imu_s;
  e << YAML::Key << "imu" << YAML::Value << YAML::BeginMap;
  e << YAML::Key << "gyro_noise_density" << YAML::Value << o.imu.gyro_noise_density;
  e << YAML::Key << "gyro_random_walk" << YAML::Value << o.imu.gyro_random_walk;
  e << YAML::Key << "accel_noise_density" << YAML::Value << o.imu.accel_noise_density;
  e << YAML::Key << "accel_random_walk" << YAML::Value << o.imu.accel_random_walk;
  e << YAML::Key << "gyro_bias_initial" << YAML::Value;
  vec(o.imu.gyro_bias_initial);
  e << YAML::Key << "accel_bias_initial" << YAML::Value;
  vec(o.imu.accel_bias_initial);
  e << YAML::EndMap;
  e << YAML::Key << "range" << YAML::Value << YAML::BeginMap;
  e << YAML::Key << "rate_hz" << YAML::Value << o.range.rate_hz;
  e << YAML::Key << "noise_std_m" << YAML::Value << o.range.noise_std_m;
  e << YAML::Key << "min_range_m" << YAML::Value << o.range.min_range_m;
  e << YAML::Key << "max_range_m" << YAML::Value << o.range.max_range_m;
  e << YAML::Key << "dropout_probability" << YAML::Value << o.range.dropout_probability;
  e << YAML::EndMap;
  e << YAML::Key << "texture" << YAML::Value << YAML::BeginMap;
  e << YAML::Key << "path" << YAML::Value << o.texture.path;
  e << YAML::Key << "file_m_per_texel" << YAML::Value << o.texture.file_m_per_texel;
  e << YAML::Key << "texture_seed" << YAML::Value << o.texture.texture_seed;
  e << YAML::Key << "detail_weight" << YAML::Value << o.texture.detail_weight;
  e << YAML::EndMap;
  e << YAML::Key << "render" << YAML::Value << YAML::BeginMap;
  e << YAML::Key << "image_noise_std" << YAML::Value << o.render.image_noise_std;
  e << YAML::Key << "motion_blur_samples" << YAML::Value << o.render.motion_blur_samples;
  e << YAML::Key << "exposure_s" << YAML::Value << o.render.exposure_s;
  e << YAML::Key << "sky_gray" << YAML::Value << o.render.sky_gray;
  e << YAML::EndMap;
  e << YAML::Key << "file_knot_dt_s" << YAML::Value << o.file_knot_dt_s;
  e << YAML::Key << "file_attitude" << YAML::Value << o.file_attitude;
  e << YAML::EndMap;
  return std::string("# vision-nav simulator run (vn::sim::SimOptions)\n") + e.c_str() + "\n";
}

}  // namespace

Status write_dataset(const SimOptions& options, const std::filesystem::path& dir) {
  auto created = Simulator::create(options);
  if (!created) return tl::unexpected(created.error());
  Simulator& sim = *created;
  const fs::path mav0 = dir / "mav0";
  const fs::path cam_data = mav0 / "cam0" / "data";
  for (const fs::path& d :
       {cam_data, mav0 / "imu0", mav0 / "range0", mav0 / "state_groundtruth_estimate0"}) {
    if (auto s = make_dir(d); !s) return s;
  }

  std::string cam_csv = "#timestamp [ns],filename\n";
  while (auto f = sim.next_frame()) {
    const std::string name = fmt::format("{}.png", f->frame.t_exposure_ns);
    const fs::path final_path = cam_data / name;
    const fs::path tmp_path = cam_data / fmt::format("{}.tmp.png", f->frame.t_exposure_ns);
    bool written = false;
    try {
      written = cv::imwrite(tmp_path.string(), f->frame.gray);
    } catch (const cv::Exception& e) {
      return fail(ErrorCode::kIo, "cannot write '{}': {}", tmp_path.string(), e.what());
    }
    if (!written) return fail(ErrorCode::kIo, "cannot write '{}'", tmp_path.string());
    std::error_code ec;
    fs::rename(tmp_path, final_path, ec);
    if (ec) return fail(ErrorCode::kIo, "cannot rename '{}': {}", tmp_path.string(), ec.message());
    cam_csv += fmt::format("{},{}\n", f->frame.t_exposure_ns, name);
  }

  std::string imu_csv =
      "#timestamp [ns],w_RS_S_x [rad s^-1],w_RS_S_y [rad s^-1],w_RS_S_z [rad s^-1],"
      "a_RS_S_x [m s^-2],a_RS_S_y [m s^-2],a_RS_S_z [m s^-2]\n";
  std::string gt_csv =
      "#timestamp, p_RS_R_x [m], p_RS_R_y [m], p_RS_R_z [m], q_RS_w [], q_RS_x [], q_RS_y [], "
      "q_RS_z [], v_RS_R_x [m s^-1], v_RS_R_y [m s^-1], v_RS_R_z [m s^-1], b_w_RS_S_x [rad s^-1], "
      "b_w_RS_S_y [rad s^-1], b_w_RS_S_z [rad s^-1], b_a_RS_S_x [m s^-2], b_a_RS_S_y [m s^-2], "
      "b_a_RS_S_z [m s^-2]\n";
  for (const ImuTruthSample& s : sim.imu_truth_until(sim.end_ns())) {
    const ImuSample& m = s.sample;
    imu_csv += fmt::format("{},{:.17g},{:.17g},{:.17g},{:.17g},{:.17g},{:.17g}\n", m.t_sample_ns,
                           m.gyro_rad_s.x(), m.gyro_rad_s.y(), m.gyro_rad_s.z(), m.accel_m_s2.x(),
                           m.accel_m_s2.y(), m.accel_m_s2.z());
    const GroundTruth g = sim.truth_at(m.t_sample_ns);
    const Vec3 p = g.T_world_body.translation();
    Quat q(g.T_world_body.linear());
    q.normalize();
    if (q.w() < 0.0) q.coeffs() = -q.coeffs();  // EuRoC files keep w >= 0
    gt_csv += fmt::format(
        "{},{:.17g},{:.17g},{:.17g},{:.17g},{:.17g},{:.17g},{:.17g},{:.17g},{:.17g},{:.17g},"
        "{:.17g},{:.17g},{:.17g},{:.17g},{:.17g},{:.17g}\n",
        m.t_sample_ns, p.x(), p.y(), p.z(), q.w(), q.x(), q.y(), q.z(), g.v_world_m_s.x(),
        g.v_world_m_s.y(), g.v_world_m_s.z(), s.gyro_bias_rad_s.x(), s.gyro_bias_rad_s.y(),
        s.gyro_bias_rad_s.z(), s.accel_bias_m_s2.x(), s.accel_bias_m_s2.y(), s.accel_bias_m_s2.z());
  }

  std::string range_csv = "#timestamp [ns],range [m],valid\n";
  for (const RangeReading& r : sim.range_until(sim.end_ns())) {
    range_csv += fmt::format("{},{:.17g},{}\n", r.t_sample_ns, r.range_m, r.valid ? 1 : 0);
  }

  const std::pair<fs::path, std::string> files[] = {
      {mav0 / "cam0" / "data.csv", cam_csv},
      {mav0 / "cam0" / "sensor.yaml", cam_sensor_yaml(options)},
      {mav0 / "imu0" / "data.csv", imu_csv},
      {mav0 / "imu0" / "sensor.yaml", imu_sensor_yaml(options)},
      {mav0 / "state_groundtruth_estimate0" / "data.csv", gt_csv},
      {mav0 / "range0" / "data.csv", range_csv},
      {mav0 / "range0" / "sensor.yaml", range_sensor_yaml(options)},
      {dir / "sim.yaml", sim_yaml(options, sim.end_ns())},
  };
  for (const auto& [path, content] : files) {
    if (auto s = write_atomic(path, content); !s) return s;
  }
  return ok();
}

}  // namespace vn::sim
