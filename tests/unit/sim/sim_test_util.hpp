#pragma once
// Helpers shared by the simulator tests: temp dirs, trajectory files, LK tracking.

#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <functional>
#include <opencv2/imgproc.hpp>
#include <opencv2/video/tracking.hpp>
#include <string>
#include <vector>

#include "core/geometry.hpp"

namespace vn::sim::test {

/// A fresh directory under the system temp dir, removed on destruction.
class TempDir {
 public:
  explicit TempDir(const std::string& tag) {
    path_ =
        std::filesystem::temp_directory_path() /
        ("vn_sim_" + tag + "_" + std::to_string(::getpid()) + "_" + std::to_string(counter()++));
    std::filesystem::remove_all(path_);
    std::filesystem::create_directories(path_);
  }
  ~TempDir() {
    std::error_code ec;
    std::filesystem::remove_all(path_, ec);
  }
  TempDir(const TempDir&) = delete;
  TempDir& operator=(const TempDir&) = delete;
  [[nodiscard]] const std::filesystem::path& path() const { return path_; }

 private:
  static int& counter() {
    static int c = 0;
    return c;
  }
  std::filesystem::path path_;
};

/// Writes `t tx ty tz qx qy qz qw` lines for t in [0, duration] at `rate_hz` from a pose function.
inline std::filesystem::path write_pose_file(const std::filesystem::path& path, double duration_s,
                                             double rate_hz,
                                             const std::function<Iso3(double)>& pose) {
  std::ofstream out(path);
  out << "# timestamp(s) tx ty tz qx qy qz qw\n";
  out.precision(17);
  const int n = static_cast<int>(duration_s * rate_hz);
  for (int i = 0; i <= n; ++i) {
    const double t = i / rate_hz;
    const Iso3 T = pose(t);
    const Quat q(T.linear());
    out << 1000.0 + t << ' ' << T.translation().x() << ' ' << T.translation().y() << ' '
        << T.translation().z() << ' ' << q.x() << ' ' << q.y() << ' ' << q.z() << ' ' << q.w()
        << '\n';
  }
  return path;
}

/// Pose with yaw about world z and position p.
inline Iso3 yaw_pose(const Vec3& p, double yaw) {
  Iso3 T = Iso3::Identity();
  T.linear() = Eigen::AngleAxisd(yaw, Vec3::UnitZ()).toRotationMatrix();
  T.translation() = p;
  return T;
}

/// A feature tracked from one image to the next.
struct Track {
  Vec2 from;
  Vec2 to;
};

/// Shi–Tomasi corners in `a` tracked into `b` with pyramidal LK (forward-backward checked).
inline std::vector<Track> track_features(const cv::Mat& a, const cv::Mat& b, int max_corners = 400,
                                         const cv::Rect& roi = cv::Rect()) {
  cv::Mat mask;
  if (roi.area() > 0) {
    mask = cv::Mat::zeros(a.size(), CV_8U);
    mask(roi).setTo(255);
  }
  std::vector<cv::Point2f> p0;
  cv::goodFeaturesToTrack(a, p0, max_corners, 0.01, 8, mask, 5);
  std::vector<Track> out;
  if (p0.empty()) return out;
  std::vector<cv::Point2f> p1;
  std::vector<cv::Point2f> back;
  std::vector<uchar> st1;
  std::vector<uchar> st2;
  std::vector<float> err;
  const cv::TermCriteria term(cv::TermCriteria::COUNT | cv::TermCriteria::EPS, 50, 1e-4);
  cv::calcOpticalFlowPyrLK(a, b, p0, p1, st1, err, cv::Size(21, 21), 4, term);
  cv::calcOpticalFlowPyrLK(b, a, p1, back, st2, err, cv::Size(21, 21), 4, term);
  for (size_t i = 0; i < p0.size(); ++i) {
    if (!st1[i] || !st2[i]) continue;
    const double fb = std::hypot(back[i].x - p0[i].x, back[i].y - p0[i].y);
    if (fb > 0.2) continue;
    out.push_back({Vec2(p0[i].x, p0[i].y), Vec2(p1[i].x, p1[i].y)});
  }
  return out;
}

/// Median of a vector (copied).
inline double median(std::vector<double> v) {
  if (v.empty()) return 0.0;
  std::nth_element(v.begin(), v.begin() + static_cast<long>(v.size() / 2), v.end());
  return v[v.size() / 2];
}

}  // namespace vn::sim::test
