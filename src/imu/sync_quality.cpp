#include "imu/sync_quality.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <vector>

#include "core/time.hpp"

namespace vn::imu {

std::string_view to_string(SyncBand band) {
  switch (band) {
    case SyncBand::kGreen:
      return "green";
    case SyncBand::kYellow:
      return "yellow";
    case SyncBand::kRed:
      return "red";
  }
  return "red";
}

SyncBand sync_band(double offset_ms) {
  const double m = std::abs(offset_ms);
  if (m <= 10.0) return SyncBand::kGreen;
  if (m <= 30.0) return SyncBand::kYellow;
  return SyncBand::kRed;
}

void SyncQualityMeter::add_image_rotation(int64_t t0_cam_ns, int64_t t1_cam_ns,
                                          const Vec3& delta_angle_body_rad) {
  if (t1_cam_ns <= t0_cam_ns) return;
  std::lock_guard lock(mutex_);
  obs_.push_back({t0_cam_ns, t1_cam_ns, delta_angle_body_rad, Vec3::Zero()});
  while (obs_.size() > options_.window) obs_.pop_front();
}

void SyncQualityMeter::add_axis_rotation(int64_t t0_cam_ns, int64_t t1_cam_ns,
                                         const Vec3& axis_body, double angle_rad) {
  if (t1_cam_ns <= t0_cam_ns || !(axis_body.norm() > 0.5) || !std::isfinite(angle_rad)) return;
  const Vec3 axis = axis_body.normalized();
  std::lock_guard lock(mutex_);
  obs_.push_back({t0_cam_ns, t1_cam_ns, axis * angle_rad, axis});
  while (obs_.size() > options_.window) obs_.pop_front();
}

size_t SyncQualityMeter::size() const {
  std::lock_guard lock(mutex_);
  return obs_.size();
}

void SyncQualityMeter::clear() {
  std::lock_guard lock(mutex_);
  obs_.clear();
}

std::optional<SyncQuality> SyncQualityMeter::measure(const TimeAligner& aligner,
                                                     double timeshift_cam_imu_s) const {
  std::vector<Obs> obs;
  {
    std::lock_guard lock(mutex_);
    obs.assign(obs_.begin(), obs_.end());
  }
  if (obs.size() < options_.min_observations) return std::nullopt;

  // Timing is only observable when the rotation rate changes; a constant rate integrates to the
  // same angle whatever the shift.
  Vec3 mean = Vec3::Zero();
  for (const auto& o : obs) mean += o.delta_rad / ns_to_s(o.t1_ns - o.t0_ns);
  mean /= static_cast<double>(obs.size());
  double var = 0.0;
  for (const auto& o : obs) var += (o.delta_rad / ns_to_s(o.t1_ns - o.t0_ns) - mean).squaredNorm();
  var /= static_cast<double>(obs.size());
  if (std::sqrt(var) < options_.min_rate_std_rad_s) return std::nullopt;

  // Mean squared rate residual for an extra shift; observations the gyro cannot cover at every
  // candidate shift are left out for all of them, so costs stay comparable.
  std::vector<char> usable(obs.size(), 1);
  for (size_t i = 0; i < obs.size(); ++i) {
    for (double edge : {-options_.search_ms, options_.search_ms}) {
      const double shift = timeshift_cam_imu_s + edge * 1e-3;
      if (!aligner.integrate_gyro(obs[i].t0_ns, obs[i].t1_ns, shift)) usable[i] = 0;
    }
  }
  size_t n_used = 0;
  for (char u : usable) n_used += static_cast<size_t>(u);
  if (n_used < options_.min_observations) return std::nullopt;

  auto cost = [&](double extra_ms) -> double {
    double sum = 0.0;
    size_t n = 0;
    for (size_t i = 0; i < obs.size(); ++i) {
      if (!usable[i]) continue;
      auto w =
          aligner.integrate_gyro(obs[i].t0_ns, obs[i].t1_ns, timeshift_cam_imu_s + extra_ms * 1e-3);
      if (!w) return std::numeric_limits<double>::infinity();
      const double dt = ns_to_s(obs[i].t1_ns - obs[i].t0_ns);
      const Vec3 d =
          obs[i].axis.isZero()
              ? Vec3(w->delta_angle_rad - obs[i].delta_rad)
              : Vec3(obs[i].axis * (obs[i].axis.dot(w->delta_angle_rad)) - obs[i].delta_rad);
      sum += (d / dt).squaredNorm();
      ++n;
    }
    return n == 0 ? std::numeric_limits<double>::infinity() : sum / static_cast<double>(n);
  };

  // Coarse pass over the whole range, then a fine pass around its best point.
  const int coarse = static_cast<int>(std::ceil(options_.search_ms / options_.coarse_step_ms));
  double coarse_best_ms = 0.0;
  double coarse_best_cost = std::numeric_limits<double>::infinity();
  for (int k = -coarse; k <= coarse; ++k) {
    const double ms =
        std::clamp(k * options_.coarse_step_ms, -options_.search_ms, options_.search_ms);
    const double c = cost(ms);
    if (c < coarse_best_cost) {
      coarse_best_cost = c;
      coarse_best_ms = ms;
    }
  }
  const int fine = static_cast<int>(std::ceil(options_.coarse_step_ms / options_.step_ms));
  auto fine_cost = [&](int k) {
    const double ms = coarse_best_ms + k * options_.step_ms;
    if (ms < -options_.search_ms - 1e-9 || ms > options_.search_ms + 1e-9) {
      return std::numeric_limits<double>::infinity();
    }
    return cost(ms);
  };
  std::vector<double> costs(static_cast<size_t>(2 * fine + 1));
  const auto at = [&costs](int i) -> double& { return costs[static_cast<size_t>(i)]; };
  int best = 0;
  for (int k = -fine; k <= fine; ++k) {
    at(k + fine) = fine_cost(k);
    if (at(k + fine) < at(best + fine)) best = k;
  }
  double best_ms = coarse_best_ms + best * options_.step_ms;
  const bool at_limit = std::abs(best_ms) >= options_.search_ms - 1e-9;
  double std_ms = 0.0;
  if (!at_limit && best > -fine && best < fine) {
    // Parabola through the best grid point and its neighbours for sub-step resolution.
    const double c0 = at(best + fine - 1);
    const double c1 = at(best + fine);
    const double c2 = at(best + fine + 1);
    const double denom = c0 - 2.0 * c1 + c2;
    if (denom > 0.0) best_ms += 0.5 * (c0 - c2) / denom * options_.step_ms;
    // cost(Δ) ≈ σ² + a·Δ² with a = mean squared rate slope: var(Δ̂) = σ² / (n·a).
    const double a = denom / (2.0 * options_.step_ms * options_.step_ms);
    std_ms = a > 0.0 ? std::sqrt(c1 / (static_cast<double>(n_used) * a))
                     : std::numeric_limits<double>::infinity();
    if (!(std_ms <= options_.max_std_ms)) return std::nullopt;
  } else if (at_limit && !(cost(best_ms) < options_.edge_min_improvement * cost(0.0))) {
    return std::nullopt;
  }
  SyncQuality q;
  q.offset_ms = best_ms;
  q.abs_offset_ms = std::abs(best_ms);
  q.band = at_limit ? SyncBand::kRed : sync_band(best_ms);
  q.residual_rms_rad_s = std::sqrt(cost(0.0));
  q.best_residual_rms_rad_s = std::sqrt(cost(best_ms));
  q.observations = n_used;
  q.std_ms = std_ms;
  q.at_search_limit = at_limit;
  return q;
}

}  // namespace vn::imu
