#include "sim/trajectory.hpp"

#include <fmt/ranges.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <functional>
#include <limits>
#include <numbers>
#include <sstream>
#include <string_view>
#include <utility>

#include "sim/rng.hpp"

namespace vn::sim {

Vec3 Trajectory::omega_body(double t) const {
  constexpr double kH = 1e-4;
  // Stay inside a finite span (one-sided at its ends) so the ends do not see the held pose.
  double lo = t - kH;
  double hi = t + kH;
  const double span = span_s();
  if (std::isfinite(span) && span > 4 * kH) {
    if (lo < 0.0 && t >= 0.0) {
      lo = t;
      hi = t + 2 * kH;
    } else if (hi > span && t <= span) {
      lo = t - 2 * kH;
      hi = t;
    }
  }
  const Mat3 r0 = rotation(lo);
  const Mat3 r1 = rotation(hi);
  return log_so3(r0.transpose() * r1) / (hi - lo);
}

Vec3 Trajectory::specific_force_body(double t) const {
  return rotation(t).transpose() * (pva(t).a - kGravityWorld);
}

Iso3 Trajectory::pose(double t) const {
  Iso3 T = Iso3::Identity();
  T.linear() = rotation(t);
  T.translation() = pva(t).p;
  return T;
}

Mat3 tilt_attitude(const Vec3& accel_world, double yaw_rad) {
  const Vec3 z = (accel_world - kGravityWorld).normalized();
  const Vec3 heading(std::cos(yaw_rad), std::sin(yaw_rad), 0.0);
  const Vec3 y = z.cross(heading).normalized();
  const Vec3 x = y.cross(z);
  Mat3 r;
  r.col(0) = x;
  r.col(1) = y;
  r.col(2) = z;
  return r;
}

namespace {

using PvaFn = std::function<Pva(double)>;
using YawFn = std::function<double(double)>;

// p, v, a of a·sin(w t + phase).
struct Sine {
  double amp, w, phase;
  [[nodiscard]] double p(double t) const { return amp * std::sin(w * t + phase); }
  [[nodiscard]] double v(double t) const { return amp * w * std::cos(w * t + phase); }
  [[nodiscard]] double a(double t) const { return -amp * w * w * std::sin(w * t + phase); }
};

// Sum of sines per axis plus a constant offset.
struct SineCurve {
  std::array<std::vector<Sine>, 3> axes;
  Vec3 offset{Vec3::Zero()};
  [[nodiscard]] Pva eval(double t) const {
    Pva s;
    s.p = offset;
    for (int i = 0; i < 3; ++i) {
      for (const Sine& term : axes[static_cast<size_t>(i)]) {
        s.p[i] += term.p(t);
        s.v[i] += term.v(t);
        s.a[i] += term.a(t);
      }
    }
    return s;
  }
  // Peak horizontal speed over `seconds` (sampled finely), to scale amplitudes to a speed.
  [[nodiscard]] double peak_horizontal_speed(double seconds) const {
    double peak = 0.0;
    const auto steps = static_cast<int>(seconds / 0.002);
    for (int i = 0; i < steps; ++i) {
      peak = std::max(peak, eval(0.002 * i).v.head<2>().norm());
    }
    return peak;
  }
  void scale_horizontal(double k) {
    for (int i = 0; i < 2; ++i) {
      for (Sine& term : axes[static_cast<size_t>(i)]) term.amp *= k;
    }
  }
};

class AnalyticTrajectory final : public Trajectory {
 public:
  AnalyticTrajectory(SineCurve curve, YawFn yaw) : curve_(std::move(curve)), yaw_(std::move(yaw)) {}
  [[nodiscard]] Pva pva(double t) const override { return curve_.eval(t); }
  [[nodiscard]] Mat3 rotation(double t) const override {
    return tilt_attitude(curve_.eval(t).a, yaw_(t));
  }
  [[nodiscard]] double span_s() const override { return std::numeric_limits<double>::infinity(); }

 private:
  SineCurve curve_;
  YawFn yaw_;
};

// Vertical bob that never takes the body lower than 0.85 h.
Sine bob(double h, double w) {
  return {0.1 * h, w, 0.0};
}

// C3 rest-to-rest profile f(u) = 35u⁴ − 84u⁵ + 70u⁶ − 20u⁷ on u in [0, 1]: zero velocity,
// acceleration and jerk at both ends, so joined moves keep the angular rate continuous.
struct Profile {
  double f{0.0};
  double df{0.0};   // d/dt
  double ddf{0.0};  // d²/dt²
};
Profile rest_to_rest(double t, double t0, double duration) {
  const double u = (t - t0) / duration;
  if (u <= 0.0) return {0.0, 0.0, 0.0};
  if (u >= 1.0) return {1.0, 0.0, 0.0};
  const double u2 = u * u;
  const double u3 = u2 * u;
  const double u4 = u3 * u;
  const double u5 = u4 * u;
  const double u6 = u5 * u;
  const double u7 = u6 * u;
  return {35 * u4 - 84 * u5 + 70 * u6 - 20 * u7,
          (140 * u3 - 420 * u4 + 420 * u5 - 140 * u6) / duration,
          (420 * u2 - 1680 * u3 + 2100 * u4 - 840 * u5) / (duration * duration)};
}
// Peak of df for a unit move of unit duration (at u = 1/2).
constexpr double kProfilePeakRate = 2.1875;

// A chain of rest-to-rest moves from `start`; between moves the body holds still.
struct Move {
  double t0{0.0};
  double duration{1.0};
  Vec3 delta{Vec3::Zero()};
};
Pva eval_moves(const Vec3& start, const std::vector<Move>& moves, double t) {
  Pva s;
  s.p = start;
  for (const Move& m : moves) {
    const Profile f = rest_to_rest(t, m.t0, m.duration);
    s.p += f.f * m.delta;
    s.v += f.df * m.delta;
    s.a += f.ddf * m.delta;
  }
  return s;
}

using PvaFn = std::function<Pva(double)>;

class PlannedTrajectory final : public Trajectory {
 public:
  PlannedTrajectory(PvaFn pva, YawFn yaw) : pva_(std::move(pva)), yaw_(std::move(yaw)) {}
  [[nodiscard]] Pva pva(double t) const override { return pva_(t); }
  [[nodiscard]] Mat3 rotation(double t) const override { return tilt_attitude(pva_(t).a, yaw_(t)); }
  [[nodiscard]] double span_s() const override { return std::numeric_limits<double>::infinity(); }

 private:
  PvaFn pva_;
  YawFn yaw_;
};

struct Plan {
  PvaFn pva;
  YawFn yaw;
  double end_s{0.0};
};

constexpr double kHoverSquareRestZ = 0.3;  // on its legs: body origin above the floor [m]

Plan hover_square_plan(const TrajectoryParams& p) {
  const double speed = std::max(p.speed_m_s, 0.1);
  std::vector<Move> moves;
  double t = 2.0;
  moves.push_back({t, 6.0, Vec3(0, 0, p.height_m - kHoverSquareRestZ)});
  t += 6.0;
  const double jitter_full_s = t;
  t += 60.0;
  const double half = 0.5 * kHoverSquareSide_m;
  for (const Vec2& d :
       {Vec2(0, half), Vec2(-2 * half, 0), Vec2(0, -2 * half), Vec2(2 * half, 0), Vec2(0, half)}) {
    const double duration = kProfilePeakRate * d.norm() / speed;
    moves.push_back({t, duration, Vec3(d.x(), d.y(), 0.0)});
    t += duration + 1.0;
  }
  t -= 1.0;
  const double end_s = t + 50.0;
  // Jitter: two sines per axis with seeded frequencies and phases, ±2.5 cm at most, faded in
  // over the climb (C3) so the rest on the ground is still.
  std::array<std::array<Sine, 2>, 3> jitter{};
  Rng rng(stream_seed(p.seed, 4242));
  for (auto& axis : jitter) {
    for (Sine& term : axis) {
      term = {0.0125, rng.uniform(0.6, 2.2), rng.uniform(0.0, 2.0 * std::numbers::pi)};
    }
  }
  const Vec3 start(0, 0, kHoverSquareRestZ);
  PvaFn pva = [moves, jitter, start, jitter_full_s](double tt) {
    Pva s = eval_moves(start, moves, tt);
    const Profile r = rest_to_rest(tt, 2.0, jitter_full_s - 2.0);
    for (size_t i = 0; i < 3; ++i) {
      double j = 0.0;
      double dj = 0.0;
      double ddj = 0.0;
      for (const Sine& term : jitter[i]) {
        j += term.p(tt);
        dj += term.v(tt);
        ddj += term.a(tt);
      }
      const auto k = static_cast<Eigen::Index>(i);
      s.p[k] += r.f * j;
      s.v[k] += r.df * j + r.f * dj;
      s.a[k] += r.ddf * j + 2.0 * r.df * dj + r.f * ddj;
    }
    return s;
  };
  return {pva, [](double) { return 0.0; }, end_s};
}

constexpr double kCorridorRun_m = 60.0;

// The corridor runs' weave as functions of the distance run x (so the body is still whenever
// x is): ±0.4 m lateral, ±0.15 m vertical, ±0.12 rad of yaw.
constexpr double kTwoPi = 2.0 * std::numbers::pi;
constexpr double kWeaveKy = kTwoPi / 15.0;
constexpr double kWeaveKz = kTwoPi / 23.0;
constexpr double kWeaveKyaw = kTwoPi / 19.0;
Pva corridor_weave(double h, double x, double vx, double ax) {
  Pva s;
  const double ky = kWeaveKy;
  const double kz = kWeaveKz;
  s.p = Vec3(x, 0.4 * std::sin(ky * x), h + 0.15 * std::sin(kz * x));
  s.v = Vec3(vx, 0.4 * ky * std::cos(ky * x) * vx, 0.15 * kz * std::cos(kz * x) * vx);
  s.a = Vec3(ax, 0.4 * ky * (std::cos(ky * x) * ax - ky * std::sin(ky * x) * vx * vx),
             0.15 * kz * (std::cos(kz * x) * ax - kz * std::sin(kz * x) * vx * vx));
  return s;
}
double corridor_yaw(double x) {
  return 0.12 * std::sin(kWeaveKyaw * x);
}

Plan corridor_run_plan(const TrajectoryParams& p) {
  const double speed = std::max(p.speed_m_s, 0.1);
  const double duration = kProfilePeakRate * kCorridorRun_m / speed;
  const double h = p.height_m;
  PvaFn pva = [duration, h](double t) {
    const Profile f = rest_to_rest(t, 3.0, duration);
    return corridor_weave(h, kCorridorRun_m * f.f, kCorridorRun_m * f.df, kCorridorRun_m * f.ddf);
  };
  YawFn yaw = [duration](double t) {
    return corridor_yaw(kCorridorRun_m * rest_to_rest(t, 3.0, duration).f);
  };
  return {pva, yaw, 3.0 + duration + 2.0};
}

// Distance along a C3 speed ramp 0 → 1 over unit time: ∫ f = 7u⁵ − 14u⁶ + 10u⁷ − 2.5u⁸.
double ramp_distance(double u) {
  u = std::clamp(u, 0.0, 1.0);
  const double u5 = std::pow(u, 5.0);
  return u5 * (7.0 - 14.0 * u + 10.0 * u * u - 2.5 * u * u * u);
}

constexpr double kDashPeakAccel_m_s2 = 1.0;  // a multirotor's waypoint acceleration, gentle end

// corridor_dash: the corridor run flown as a multirotor flies it: up to speed in a few
// seconds (peak 1 m/s²), cruise, brake; the same weave.
Plan corridor_dash_plan(const TrajectoryParams& p) {
  const double v = std::max(p.speed_m_s, 0.1);
  const double ramp_s = kProfilePeakRate * v / kDashPeakAccel_m_s2;
  const double cruise_s = std::max(0.0, kCorridorRun_m / v - ramp_s);
  const double t_go = 3.0;
  const double t_brake = t_go + ramp_s + cruise_s;
  const double h = p.height_m;
  // Each ramp covers v·ramp_s/2: the speed profile is symmetric about its middle.
  auto along = [=](double t) {
    double x = 0.0;
    double vx = 0.0;
    double ax = 0.0;
    if (t <= t_go + ramp_s) {
      const Profile f = rest_to_rest(t, t_go, ramp_s);
      x = v * ramp_s * ramp_distance((t - t_go) / ramp_s);
      vx = v * f.f;
      ax = v * f.df;
    } else if (t <= t_brake) {
      x = 0.5 * v * ramp_s + v * (t - t_go - ramp_s);
      vx = v;
    } else {
      const Profile f = rest_to_rest(t, t_brake, ramp_s);
      const double u = std::min(1.0, (t - t_brake) / ramp_s);
      x = 0.5 * v * ramp_s + v * cruise_s + v * ramp_s * (0.5 - ramp_distance(1.0 - u));
      vx = v * (1.0 - f.f);
      ax = -v * f.df;
    }
    return std::array<double, 3>{x, vx, ax};
  };
  PvaFn pva = [along, h](double t) {
    const auto [x, vx, ax] = along(t);
    return corridor_weave(h, x, vx, ax);
  };
  YawFn yaw = [along](double t) { return corridor_yaw(along(t)[0]); };
  return {pva, yaw, t_brake + ramp_s + 2.0};
}

// The names make_builtin_trajectory accepts, in the order its error lists them.
constexpr std::array<std::string_view, 9> kBuiltinNames{
    "hover",      "straight",     "figure8",      "survey",       "yaw_spin",
    "aggressive", "hover_square", "corridor_run", "corridor_dash"};

tl::unexpected<Error> unknown_trajectory(const std::string& name) {
  return fail(ErrorCode::kInvalidArgument, "trajectory: unknown '{}' ({}|file:<path>)", name,
              fmt::join(kBuiltinNames, "|"));
}

bool is_builtin_trajectory(const std::string& name) {
  return std::find(kBuiltinNames.begin(), kBuiltinNames.end(), name) != kBuiltinNames.end();
}

}  // namespace

Status validate_trajectory_name(const std::string& name) {
  if (is_builtin_trajectory(name) || (name.rfind("file:", 0) == 0 && name.size() > 5)) return ok();
  return unknown_trajectory(name);
}

Result<std::shared_ptr<const Trajectory>> make_builtin_trajectory(const std::string& name,
                                                                  const TrajectoryParams& params) {
  const double h = params.height_m;
  const double speed = params.speed_m_s;
  SineCurve c;
  c.offset = Vec3(0, 0, h);
  YawFn yaw = [](double) { return 0.0; };
  if (name == "hover_square" || name == "corridor_run" || name == "corridor_dash") {
    if (!(speed >= 0.1)) {
      return fail(ErrorCode::kOutOfRange, "speed_m_s: {} needs at least 0.1 m/s, got {}", name,
                  speed);
    }
    const Plan plan = name == "hover_square"   ? hover_square_plan(params)
                      : name == "corridor_run" ? corridor_run_plan(params)
                                               : corridor_dash_plan(params);
    return std::shared_ptr<const Trajectory>(
        std::make_shared<PlannedTrajectory>(plan.pva, plan.yaw));
  }
  if (name == "hover") {
    // Slow drift of ~0.05 m/s around the spot, small yaw wander.
    c.axes[0] = {{0.15, 0.31, 0.0}, {0.04, 0.83, 0.4}};
    c.axes[1] = {{0.12, 0.23, 1.0}, {0.03, 0.71, 2.0}};
    c.axes[2] = {{0.03 * h, 0.41, 0.3}};
    yaw = [](double t) { return 0.1 * std::sin(0.17 * t); };
  } else if (name == "straight") {
    // Back and forth along world x: a triangle wave's first three harmonics (near-constant
    // speed on the runs, smooth turnarounds), peak speed = speed_m_s.
    const double half_length = std::max(2.0, 3.0 * speed);
    constexpr double kA = 8.0 / (std::numbers::pi * std::numbers::pi);
    for (int k : {1, 3, 5}) {
      const double sign = ((k - 1) / 2) % 2 == 0 ? 1.0 : -1.0;
      c.axes[0].push_back({sign * kA * half_length / (k * k), static_cast<double>(k), 0.0});
    }
    // Unit angular frequency so far; rescale time to reach the peak speed.
    SineCurve unit = c;
    const double peak = unit.peak_horizontal_speed(2.0 * std::numbers::pi);
    const double w = speed > 0.0 ? speed / peak : 0.0;
    for (Sine& s : c.axes[0]) s.w *= w;
    c.axes[2] = {bob(h, 0.37)};
    c.axes[2][0].amp = 0.02 * h;
  } else if (name == "figure8") {
    const double a = std::max(1.5, 2.0 * speed);
    const double w = speed / (a * std::sqrt(2.0));
    c.axes[0] = {{a, w, 0.0}};
    c.axes[1] = {{0.5 * a, 2.0 * w, 0.0}};
    c.axes[2] = {{0.05 * h, w, 0.5}};
    yaw = [w](double t) { return 0.5 * std::sin(w * t); };
  } else if (name == "survey") {
    // figure8's path while the height sweeps h/3 .. 5h/3 (1–5 m for h = 3) over 63 s.
    const double a = std::max(1.5, 2.0 * speed);
    const double w = speed / (a * std::sqrt(2.0));
    c.axes[0] = {{a, w, 0.0}};
    c.axes[1] = {{0.5 * a, 2.0 * w, 0.0}};
    c.axes[2] = {{-2.0 * h / 3.0, 0.1, 0.5 * std::numbers::pi}};
    yaw = [w](double t) { return 0.5 * std::sin(w * t); };
  } else if (name == "yaw_spin") {
    c.axes[0] = {{0.1, 0.29, 0.0}};
    c.axes[1] = {{0.1, 0.21, 1.3}};
    c.axes[2] = {{0.02 * h, 0.33, 0.0}};
    const double rate = params.yaw_rate_rad_s;
    yaw = [rate](double t) { return rate * t; };
  } else if (name == "aggressive") {
    constexpr double kW = 0.9;
    c.axes[0] = {{1.0, kW, 0.0}, {0.45, 2.3 * kW, 0.7}};
    c.axes[1] = {{1.0, 1.3 * kW, 1.1}, {0.35, 2.9 * kW, 0.0}};
    c.axes[2] = {bob(h, 1.7 * kW)};
    const double peak = c.peak_horizontal_speed(60.0);  // the peak of the first minute
    c.scale_horizontal(speed > 0.0 ? speed / peak : 0.0);
    const double yaw_w = 1.1;
    const double yaw_amp = params.yaw_rate_rad_s / yaw_w;
    yaw = [yaw_amp, yaw_w](double t) { return yaw_amp * std::sin(yaw_w * t); };
  } else {
    return unknown_trajectory(name);
  }
  return std::shared_ptr<const Trajectory>(std::make_shared<AnalyticTrajectory>(c, yaw));
}

double builtin_trajectory_end_s(const std::string& name, const TrajectoryParams& params) {
  if (name == "hover_square") return hover_square_plan(params).end_s;
  if (name == "corridor_run") return corridor_run_plan(params).end_s;
  if (name == "corridor_dash") return corridor_dash_plan(params).end_s;
  return 0.0;
}

Result<std::vector<PoseSample>> parse_pose_samples(const std::string& text) {
  std::vector<PoseSample> out;
  std::istringstream lines(text);
  std::string line;
  int line_no = 0;
  while (std::getline(lines, line)) {
    ++line_no;
    const auto first = line.find_first_not_of(" \t\r");
    if (first == std::string::npos || line[first] == '#') continue;
    std::istringstream fields(line);
    std::array<double, 8> v{};
    for (double& x : v) {
      if (!(fields >> x)) {
        return fail(ErrorCode::kParse, "trajectory file line {}: need 't tx ty tz qx qy qz qw'",
                    line_no);
      }
    }
    for (double x : v) {
      if (!std::isfinite(x)) {
        return fail(ErrorCode::kParse, "trajectory file line {}: non-finite value", line_no);
      }
    }
    PoseSample s;
    s.t_s = v[0];
    s.p_world = Vec3(v[1], v[2], v[3]);
    s.q_world_body = Quat(v[7], v[4], v[5], v[6]);
    if (s.q_world_body.norm() < 0.5) {
      return fail(ErrorCode::kParse, "trajectory file line {}: quaternion is not unit", line_no);
    }
    s.q_world_body.normalize();
    if (!out.empty() && !(s.t_s > out.back().t_s)) {
      return fail(ErrorCode::kParse, "trajectory file line {}: time {} does not increase", line_no,
                  s.t_s);
    }
    out.push_back(s);
  }
  return out;
}

namespace {

// Uniform cubic B-spline over knots k*dt; segment i (t in [i, i+1) dt) uses controls i-1..i+2.
class SplineTrajectory final : public Trajectory {
 public:
  SplineTrajectory(double dt, std::vector<Vec3> positions, std::vector<Mat3> rotations,
                   std::vector<double> yaws, bool file_attitude)
      : dt_(dt),
        p_(std::move(positions)),
        r_(std::move(rotations)),
        yaw_(std::move(yaws)),
        file_attitude_(file_attitude) {
    for (size_t k = 0; k + 1 < r_.size(); ++k) {
      dlog_.push_back(log_so3(r_[k].transpose() * r_[k + 1]));
    }
  }

  [[nodiscard]] double span_s() const override { return static_cast<double>(p_.size() - 3) * dt_; }

  [[nodiscard]] Pva pva(double t) const override {
    const auto [i, u, held] = locate(t);
    const std::array<double, 4> b = basis(u);
    const std::array<double, 4> db = dbasis(u);
    const std::array<double, 4> ddb = ddbasis(u);
    Pva s;
    for (size_t j = 0; j < 4; ++j) {
      const Vec3& c = p_[i - 1 + j];
      s.p += b[j] * c;
      s.v += db[j] / dt_ * c;
      s.a += ddb[j] / (dt_ * dt_) * c;
    }
    if (held) {
      s.v.setZero();
      s.a.setZero();
    }
    return s;
  }

  [[nodiscard]] Mat3 rotation(double t) const override {
    if (!file_attitude_) {
      const auto [i, u, held] = locate(t);
      const std::array<double, 4> b = basis(u);
      double yaw = 0.0;
      for (size_t j = 0; j < 4; ++j) yaw += b[j] * yaw_[i - 1 + j];
      return tilt_attitude(pva(t).a, yaw);
    }
    const auto [i, u, held] = locate(t);
    const double u2 = u * u;
    const double u3 = u2 * u;
    const std::array<double, 3> cb{(5.0 + 3.0 * u - 3.0 * u2 + u3) / 6.0,
                                   (1.0 + 3.0 * u + 3.0 * u2 - 2.0 * u3) / 6.0, u3 / 6.0};
    Mat3 r = r_[i - 1];
    for (size_t j = 0; j < 3; ++j) r = r * exp_so3(cb[j] * dlog_[i - 1 + j]);
    return r;
  }

 private:
  struct Where {
    size_t i;
    double u;
    bool held;
  };
  // Sim time 0 is knot 1 (the first with a full support).
  [[nodiscard]] Where locate(double t) const {
    const double span = span_s();
    bool held = false;
    if (t < 0.0) {
      t = 0.0;
      held = true;
    } else if (t > span) {
      t = span;
      held = true;
    }
    const double x = t / dt_;
    auto seg = static_cast<size_t>(std::floor(x));
    const size_t last = p_.size() - 4;  // segments 0..last (controls seg..seg+3)
    if (seg > last) seg = last;
    return {seg + 1, x - static_cast<double>(seg), held};
  }
  static std::array<double, 4> basis(double u) {
    const double u2 = u * u;
    const double u3 = u2 * u;
    return {(1 - 3 * u + 3 * u2 - u3) / 6.0, (4 - 6 * u2 + 3 * u3) / 6.0,
            (1 + 3 * u + 3 * u2 - 3 * u3) / 6.0, u3 / 6.0};
  }
  static std::array<double, 4> dbasis(double u) {
    const double u2 = u * u;
    return {(-3 + 6 * u - 3 * u2) / 6.0, (-12 * u + 9 * u2) / 6.0, (3 + 6 * u - 9 * u2) / 6.0,
            3 * u2 / 6.0};
  }
  static std::array<double, 4> ddbasis(double u) {
    return {(6 - 6 * u) / 6.0, (-12 + 18 * u) / 6.0, (6 - 18 * u) / 6.0, 6 * u / 6.0};
  }

  double dt_;
  std::vector<Vec3> p_;
  std::vector<Mat3> r_;
  std::vector<double> yaw_;
  std::vector<Vec3> dlog_;
  bool file_attitude_;
};

}  // namespace

Result<std::shared_ptr<const Trajectory>> make_spline_trajectory(
    const std::vector<PoseSample>& samples, const TrajectoryParams& params) {
  const double dt = params.knot_dt_s;
  if (!(dt >= 0.001 && dt <= 1.0)) {
    return fail(ErrorCode::kOutOfRange, "knot_dt_s: must be in [0.001, 1] s, got {}", dt);
  }
  if (samples.size() < 2) {
    return fail(ErrorCode::kInvalidArgument, "trajectory file: needs at least 2 poses, got {}",
                samples.size());
  }
  const double t0 = samples.front().t_s;
  const double total = samples.back().t_s - t0;
  const auto knots = static_cast<size_t>(std::floor(total / dt + 1e-9)) + 1;
  if (knots < 6) {
    return fail(ErrorCode::kInvalidArgument,
                "trajectory file: spans {:.3f} s, need at least {:.3f} s for the spline", total,
                5.0 * dt);
  }
  std::vector<Vec3> positions;
  std::vector<Mat3> rotations;
  size_t s = 0;
  for (size_t k = 0; k < knots; ++k) {
    const double t = t0 + static_cast<double>(k) * dt;
    while (s + 2 < samples.size() && samples[s + 1].t_s <= t) ++s;
    const PoseSample& a = samples[s];
    const PoseSample& b = samples[std::min(s + 1, samples.size() - 1)];
    const double f = b.t_s > a.t_s ? std::clamp((t - a.t_s) / (b.t_s - a.t_s), 0.0, 1.0) : 0.0;
    positions.push_back(a.p_world + f * (b.p_world - a.p_world));
    rotations.push_back(a.q_world_body.slerp(f, b.q_world_body).toRotationMatrix());
  }
  // Heading for the quadrotor attitude: the body axis that is most horizontal on average.
  size_t axis = 0;
  double best = -1.0;
  for (size_t a = 0; a < 3; ++a) {
    double sum = 0.0;
    for (const Mat3& r : rotations) sum += r.col(static_cast<Eigen::Index>(a)).head<2>().norm();
    if (sum > best) {
      best = sum;
      axis = a;
    }
  }
  std::vector<double> yaws;
  for (const Mat3& r : rotations) {
    const Vec3 h = r.col(static_cast<Eigen::Index>(axis));
    double yaw = std::atan2(h.y(), h.x()) - (axis == 1 ? std::numbers::pi / 2 : 0.0);
    if (!yaws.empty()) {  // unwrap
      while (yaw - yaws.back() > std::numbers::pi) yaw -= 2 * std::numbers::pi;
      while (yaw - yaws.back() < -std::numbers::pi) yaw += 2 * std::numbers::pi;
    }
    yaws.push_back(yaw);
  }
  double mean_z = 0.0;
  for (const Vec3& p : positions) mean_z += p.z();
  mean_z /= static_cast<double>(positions.size());
  double min_z = std::numeric_limits<double>::infinity();
  for (Vec3& p : positions) {
    p.z() += params.height_m - mean_z;
    min_z = std::min(min_z, p.z());
  }
  if (min_z < 0.1) {
    return fail(ErrorCode::kOutOfRange,
                "height_m: with the file's mean height moved to {} m the path goes down to {:.3f} "
                "m (below 0.1 m); raise height_m",
                params.height_m, min_z);
  }
  return std::shared_ptr<const Trajectory>(std::make_shared<SplineTrajectory>(
      dt, std::move(positions), std::move(rotations), std::move(yaws), params.file_attitude));
}

}  // namespace vn::sim
