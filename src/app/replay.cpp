#include "app/replay.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <deque>
#include <limits>
#include <nlohmann/json.hpp>

#include "app/sim_run.hpp"
#include "capture/dataset_source.hpp"
#include "estimators/registry.hpp"
#include "vio/vio_estimator_adapter.hpp"

namespace vn::app {
namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
constexpr double kRadToDeg = 57.29577951308232;

struct TruthState {
  Iso3 T_world_body{Iso3::Identity()};
  Vec3 v_world_m_s{Vec3::Zero()};
};

// Ground truth at t_ns: position lerp, rotation slerp, velocity lerp (or the finite difference
// of the two neighbours when the file has no velocity). Nullopt outside the truth or across a
// gap in it.
std::optional<TruthState> truth_at(const std::vector<capture::GroundTruthSample>& gt, int64_t t_ns,
                                   int64_t max_gap_ns) {
  if (gt.size() < 2 || t_ns < gt.front().t_ns || t_ns > gt.back().t_ns) return std::nullopt;
  auto it =
      std::lower_bound(gt.begin(), gt.end(), t_ns,
                       [](const capture::GroundTruthSample& g, int64_t t) { return g.t_ns < t; });
  if (it == gt.begin()) ++it;
  const auto& b = *it;
  const auto& a = *(it - 1);
  if (b.t_ns - a.t_ns > max_gap_ns) return std::nullopt;
  const double u = static_cast<double>(t_ns - a.t_ns) / static_cast<double>(b.t_ns - a.t_ns);
  TruthState s;
  const Quat qa(a.T_world_body.linear());
  const Quat qb(b.T_world_body.linear());
  s.T_world_body.linear() = qa.slerp(u, qb).toRotationMatrix();
  s.T_world_body.translation() =
      (1.0 - u) * a.T_world_body.translation() + u * b.T_world_body.translation();
  if (a.v_world_m_s && b.v_world_m_s) {
    s.v_world_m_s = (1.0 - u) * *a.v_world_m_s + u * *b.v_world_m_s;
  } else {
    s.v_world_m_s =
        (b.T_world_body.translation() - a.T_world_body.translation()) / ns_to_s(b.t_ns - a.t_ns);
  }
  return s;
}

// Horizontal truth velocity in body FRD axes (the frame flow_velocity_frd_m_s reports in).
Vec2 truth_velocity_frd(const TruthState& t) {
  const Vec3 v_body_flu = t.T_world_body.linear().transpose() * t.v_world_m_s;
  return {v_body_flu.x(), -v_body_flu.y()};
}

nlohmann::json opt_json(const std::optional<double>& v) {
  return v ? nlohmann::json(*v) : nlohmann::json(nullptr);
}

}  // namespace

// ---- trajectory evaluation -------------------------------------------------------------------

namespace {

// Both point sets pair up one to one, at least `min_pairs` of them.
Status check_pairs(const std::vector<Vec3>& source, const std::vector<Vec3>& target,
                   size_t min_pairs) {
  if (source.size() != target.size()) {
    return fail(ErrorCode::kInvalidArgument, "align: {} estimate vs {} truth points", source.size(),
                target.size());
  }
  if (source.size() < min_pairs) {
    return fail(ErrorCode::kInvalidArgument, "align: need >= {} point pairs, got {}", min_pairs,
                source.size());
  }
  return ok();
}

}  // namespace

Result<Sim3> umeyama_align(const std::vector<Vec3>& source, const std::vector<Vec3>& target,
                           bool with_scale) {
  if (auto s = check_pairs(source, target, 3); !s) return tl::unexpected(s.error());
  Eigen::Matrix3Xd src(3, static_cast<Eigen::Index>(source.size()));
  Eigen::Matrix3Xd dst(3, static_cast<Eigen::Index>(target.size()));
  for (size_t i = 0; i < source.size(); ++i) {
    src.col(static_cast<Eigen::Index>(i)) = source[i];
    dst.col(static_cast<Eigen::Index>(i)) = target[i];
  }
  const Vec3 mean = src.rowwise().mean();
  const double spread = (src.colwise() - mean).squaredNorm() / static_cast<double>(source.size());
  if (!(spread > 1e-18)) {
    return fail(ErrorCode::kInvalidArgument, "align: estimate points coincide (no extent)");
  }
  const Mat4 m = Eigen::umeyama(src, dst, with_scale);
  Sim3 out;
  const Mat3 sr = m.topLeftCorner<3, 3>();
  out.scale = with_scale ? std::cbrt(sr.determinant()) : 1.0;
  out.rotation = sr / out.scale;
  out.translation = m.topRightCorner<3, 1>();
  return out;
}

Result<Sim3> align_position_yaw(const std::vector<Vec3>& source, const std::vector<Vec3>& target) {
  if (auto s = check_pairs(source, target, 2); !s) return tl::unexpected(s.error());
  Vec3 ms = Vec3::Zero();
  Vec3 mt = Vec3::Zero();
  for (size_t i = 0; i < source.size(); ++i) {
    ms += source[i];
    mt += target[i];
  }
  const auto n = static_cast<double>(source.size());
  ms /= n;
  mt /= n;
  // Rotation about z only: maximise Σ (R_z e')·g' over the horizontal parts of the centred
  // points, θ = atan2(Σ e'×g' (z), Σ e'·g' (xy)).
  double sin_sum = 0.0;
  double cos_sum = 0.0;
  double spread = 0.0;
  for (size_t i = 0; i < source.size(); ++i) {
    const Vec3 e = source[i] - ms;
    const Vec3 g = target[i] - mt;
    sin_sum += e.x() * g.y() - e.y() * g.x();
    cos_sum += e.x() * g.x() + e.y() * g.y();
    spread += e.head<2>().squaredNorm();
  }
  if (!(spread / n > 1e-18)) {
    return fail(ErrorCode::kInvalidArgument,
                "align: estimate points have no horizontal extent (yaw unobservable)");
  }
  Sim3 out;
  out.rotation = Eigen::AngleAxisd(std::atan2(sin_sum, cos_sum), Vec3::UnitZ()).toRotationMatrix();
  out.translation = mt - out.rotation * ms;
  return out;
}

namespace {

AteResult ate_with(const std::vector<Vec3>& e, const std::vector<Vec3>& g, const Sim3& align) {
  AteResult r;
  r.alignment = align;
  r.pairs = e.size();
  double sq = 0.0;
  double sum = 0.0;
  for (size_t i = 0; i < e.size(); ++i) {
    const double err = (align.apply(e[i]) - g[i]).norm();
    r.errors_m.push_back(err);
    sq += err * err;
    sum += err;
    r.max_m = std::max(r.max_m, err);
  }
  const auto n = static_cast<double>(e.size());
  r.rmse_m = std::sqrt(sq / n);
  r.mean_m = sum / n;
  std::vector<double> sorted = r.errors_m;
  std::sort(sorted.begin(), sorted.end());
  r.median_m = sorted.size() % 2 == 1
                   ? sorted[sorted.size() / 2]
                   : 0.5 * (sorted[sorted.size() / 2 - 1] + sorted[sorted.size() / 2]);
  return r;
}

std::vector<Vec3> positions(const std::vector<StampedPose>& poses) {
  std::vector<Vec3> out;
  out.reserve(poses.size());
  for (const auto& p : poses) out.push_back(p.T_world_body.translation());
  return out;
}

// ATE of the estimate's positions after `align` (estimate points, truth points) -> Sim3.
template <typename Align>
Result<AteResult> ate_after(const std::vector<StampedPose>& estimate,
                            const std::vector<StampedPose>& truth, Align align) {
  const std::vector<Vec3> e = positions(estimate);
  const std::vector<Vec3> g = positions(truth);
  auto sim3 = align(e, g);
  if (!sim3) return tl::unexpected(sim3.error());
  return ate_with(e, g, *sim3);
}

}  // namespace

Result<AteResult> compute_ate(const std::vector<StampedPose>& estimate,
                              const std::vector<StampedPose>& truth, bool with_scale) {
  return ate_after(estimate, truth, [with_scale](const auto& e, const auto& g) {
    return umeyama_align(e, g, with_scale);
  });
}

Result<AteResult> compute_ate_yaw(const std::vector<StampedPose>& estimate,
                                  const std::vector<StampedPose>& truth) {
  return ate_after(estimate, truth, align_position_yaw);
}

RpeResult compute_rpe(const std::vector<StampedPose>& estimate,
                      const std::vector<StampedPose>& truth, double segment_m, double scale) {
  RpeResult r;
  r.segment_m = segment_m;
  const size_t n = std::min(estimate.size(), truth.size());
  if (n < 2 || !(segment_m > 0.0)) return r;
  std::vector<double> dist(n, 0.0);
  for (size_t i = 1; i < n; ++i) {
    dist[i] =
        dist[i - 1] +
        (truth[i].T_world_body.translation() - truth[i - 1].T_world_body.translation()).norm();
  }
  auto scaled = [&](size_t i) {
    Iso3 t = estimate[i].T_world_body;
    t.translation() *= scale;
    return t;
  };
  double sq_t = 0.0;
  double sum_t = 0.0;
  double sum_pct = 0.0;
  double sq_r = 0.0;
  size_t j = 0;
  for (size_t i = 0; i < n; ++i) {
    j = std::max(j, i + 1);
    while (j < n && dist[j] - dist[i] < segment_m) ++j;
    if (j >= n) break;
    const Iso3 rel_gt = truth[i].T_world_body.inverse() * truth[j].T_world_body;
    const Iso3 rel_est = scaled(i).inverse() * scaled(j);
    const Iso3 err = rel_gt.inverse() * rel_est;
    const double te = err.translation().norm();
    const double re = Eigen::AngleAxisd(err.linear()).angle() * kRadToDeg;
    sq_t += te * te;
    sum_t += te;
    sum_pct += 100.0 * te / segment_m;
    sq_r += re * re;
    ++r.segments;
  }
  if (r.segments > 0) {
    const auto k = static_cast<double>(r.segments);
    r.trans_rmse_m = std::sqrt(sq_t / k);
    r.trans_mean_m = sum_t / k;
    r.trans_mean_percent = sum_pct / k;
    r.rot_rmse_deg = std::sqrt(sq_r / k);
  }
  return r;
}

// ---- replay ----------------------------------------------------------------------------------

Result<ReplayReport> run_replay(const ReplayOptions& o,
                                const std::function<void(const ReplayProgress&)>& on_progress) {
  const auto wall0 = std::chrono::steady_clock::now();
  capture::DatasetSource src(capture::DatasetSourceOptions{o.dir});
  if (auto s = src.open(); !s) return tl::unexpected(s.error());
  const capture::DatasetInfo& info = src.info();

  ReplayReport rep;
  rep.dataset = o.dir.string();
  rep.mode = std::string(to_string(o.config.mode));
  rep.has_ground_truth = info.has_groundtruth;

  estimators::EstimatorParams params;
  params.config = o.config;
  if (o.camera) {
    params.camera = *o.camera;
  } else if (src.camera_calibration()) {
    params.camera = *src.camera_calibration();
    rep.calibration_from_dataset = true;
  } else {
    rep.warnings.push_back(
        "no mav0/cam0/sensor.yaml and no calibration given: placeholder intrinsics in use, "
        "velocities will be wrong in scale");
  }
  if (src.format().width > 0 &&
      (src.format().width != params.camera.width || src.format().height != params.camera.height)) {
    rep.warnings.push_back(fmt::format("images are {}x{} but the calibration says {}x{}",
                                       src.format().width, src.format().height, params.camera.width,
                                       params.camera.height));
  }
  if (!src.format().warning.empty()) rep.warnings.push_back(src.format().warning);
  // The built-in VIO engine runs in-process here (no supervisor, no socket): as fast as the
  // machine allows and deterministic. The service runs the same engine out of process.
  estimators::EstimatorRegistry registry = estimators::builtin_registry();
  if (auto s = registry.replace(vio::VioEstimatorAdapter::kId, vio::make_inprocess_vio_factory());
      !s) {
    return tl::unexpected(s.error());
  }
  auto made = estimators::create_for_mode(registry, params);
  if (!made) return tl::unexpected(made.error());
  estimators::Estimator& est = **made;
  rep.estimator_id = std::string(est.id());

  const int64_t shift_ns = s_to_ns(params.camera.timeshift_cam_imu_s);
  const auto& gt = src.ground_truth();
  const int64_t t_origin = info.t_first_ns;
  const double duration_s = ns_to_s(info.t_last_ns - info.t_first_ns);
  // A frame waits until the IMU covering its (time-shifted) interval has been fed, plus two
  // samples, so the aligner can interpolate its end, as the live pipeline delivers them.
  int64_t imu_period_ns = 5 * kNsPerMs;
  if (info.imu_samples >= 2 && info.t_last_ns > info.t_first_ns) {
    imu_period_ns = std::max<int64_t>(
        1, (info.t_last_ns - info.t_first_ns) / static_cast<int64_t>(info.imu_samples));
  }
  const int64_t frame_hold_ns = std::max<int64_t>(0, shift_ns) + 2 * imu_period_ns;
  const bool have_imu = info.imu_samples > 0;

  std::deque<Frame> pending;
  std::vector<StampedPose> vio_est;
  std::vector<StampedPose> vio_truth;
  std::vector<double> vio_t;
  double sq_err = 0.0;
  ReplayProgress prog;
  prog.duration_s = duration_s;
  prog.total_frames = static_cast<int64_t>(info.frames);
  const int64_t progress_every_ns = std::max<int64_t>(1, s_to_ns(o.progress_interval_s));
  int64_t next_progress_ns = t_origin + progress_every_ns;

  auto feed_frame = [&](const Frame& f) {
    auto out = est.add_frame(f);
    ++rep.frames;
    if (!out) return;
    ++rep.outputs;
    const double t_s = ns_to_s(out->t_ns - t_origin);
    // Flow outputs are stamped with the frame (camera clock): its truth is shift later. VIO
    // outputs carry the state's IMU-clock time already (frame stamp + shift).
    const int64_t t_truth_ns = out->vio ? out->t_ns : out->t_ns + shift_ns;
    const auto truth = truth_at(gt, t_truth_ns, o.max_truth_gap_ns);
    if (out->flow) {
      ++rep.flow_outputs;
      FlowPlotSample ps;
      ps.t_s = t_s;
      if (truth) ps.truth = truth_velocity_frd(*truth);
      if (out->flow->flow_quality > 0) {
        ++rep.valid_flow_outputs;
        ps.estimate = flow_velocity_frd_m_s(*out->flow);
        if (ps.estimate && ps.truth) {
          const double err = (*ps.estimate - *ps.truth).norm();
          sq_err += err * err;
          ++rep.velocity_pairs;
          rep.velocity_max_m_s = std::max(rep.velocity_max_m_s.value_or(0.0), err);
        }
      }
      rep.flow_plot.push_back(ps);
    }
    if (out->vio) {
      ++rep.vio_outputs;
      if (truth) {
        Iso3 pose = Iso3::Identity();
        pose.linear() = out->vio->orientation.normalized().toRotationMatrix();
        pose.translation() = out->vio->position_m;
        vio_est.push_back(StampedPose{out->t_ns, pose});
        vio_truth.push_back(StampedPose{out->t_ns, truth->T_world_body});
        vio_t.push_back(t_s);
      }
    }
  };
  auto flush_until = [&](int64_t imu_t_ns) {
    while (!pending.empty() && pending.front().t_exposure_ns + frame_hold_ns <= imu_t_ns) {
      feed_frame(pending.front());
      pending.pop_front();
    }
  };
  auto progress = [&](int64_t t_ns) {
    if (t_ns < next_progress_ns) return;
    prog.t_s = ns_to_s(t_ns - t_origin);
    prog.frames = rep.frames;
    prog.outputs = rep.outputs;
    if (on_progress) on_progress(prog);
    while (next_progress_ns <= t_ns) next_progress_ns += progress_every_ns;
  };

  for (;;) {
    auto ev = src.next_event();
    if (!ev) return tl::unexpected(ev.error());
    if (!ev->has_value()) break;
    if (auto* m = std::get_if<ImuSample>(&**ev)) {
      est.add_imu(*m);
      ++rep.imu_samples;
      flush_until(m->t_sample_ns);
      progress(m->t_sample_ns);
    } else if (auto* r = std::get_if<RangeReading>(&**ev)) {
      est.add_range(*r);
      ++rep.range_readings;
    } else if (auto* f = std::get_if<Frame>(&**ev)) {
      const int64_t t = f->t_exposure_ns;
      if (have_imu) {
        pending.push_back(std::move(*f));
      } else {
        feed_frame(*f);
      }
      progress(t);
    }
  }
  while (!pending.empty()) {
    feed_frame(pending.front());
    pending.pop_front();
  }
  prog.t_s = duration_s;
  prog.frames = rep.frames;
  prog.outputs = rep.outputs;
  if (on_progress) on_progress(prog);

  rep.duration_s = duration_s;
  rep.frames_skipped = static_cast<int64_t>(src.stats().decode_errors + info.rows_rejected);
  if (rep.flow_outputs > 0) {
    rep.valid_fraction =
        static_cast<double>(rep.valid_flow_outputs) / static_cast<double>(rep.flow_outputs);
  }
  if (rep.velocity_pairs > 0) {
    rep.velocity_rms_m_s = std::sqrt(sq_err / static_cast<double>(rep.velocity_pairs));
  }
  if (rep.has_ground_truth && rep.vio_outputs > 0) {
    // VIO observes roll, pitch (gravity) and scale (IMU): only position and yaw are aligned,
    // unless asked for Sim(3) (monocular without metric scale) or SE(3).
    Result<AteResult> ate = tl::unexpected(Error{});
    if (o.align_sim3) {
      ate = compute_ate(vio_est, vio_truth, true);
      rep.alignment = "Sim(3)";
    } else if (o.vio_align_position_yaw) {
      ate = compute_ate_yaw(vio_est, vio_truth);
      rep.alignment = "position+yaw";
    } else {
      ate = compute_ate(vio_est, vio_truth, false);
      rep.alignment = "SE(3)";
    }
    if (ate) {
      for (double seg : o.rpe_segments_m) {
        rep.rpe.push_back(compute_rpe(vio_est, vio_truth, seg, ate->alignment.scale));
      }
      for (size_t i = 0; i < vio_est.size(); ++i) {
        rep.vio_plot.push_back(
            VioPlotSample{vio_t[i], ate->alignment.apply(vio_est[i].T_world_body.translation()),
                          vio_truth[i].T_world_body.translation(), ate->errors_m[i]});
      }
      rep.ate = std::move(*ate);
    } else {
      rep.warnings.push_back("ATE not computed: " + ate.error().message);
    }
  }
  if (rep.has_ground_truth && rep.flow_outputs > 0 && rep.velocity_pairs == 0) {
    rep.warnings.push_back("no flow output fell inside the ground truth's time span");
  }
  rep.wall_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - wall0).count();
  return rep;
}

std::string format_progress(const ReplayProgress& p) {
  const double pct = p.duration_s > 0.0 ? 100.0 * p.t_s / p.duration_s : 100.0;
  return fmt::format("replay {:5.1f}%  {:.1f}/{:.1f} s  {}/{} frames  {} outputs", pct, p.t_s,
                     p.duration_s, p.frames, p.total_frames, p.outputs);
}

std::string format_replay(const ReplayReport& r) {
  const auto opt = [](const std::optional<double>& v, const char* unit) {
    return v ? fmt::format("{:.4f}{}", *v, unit) : std::string("n/a");
  };
  std::string s = fmt::format(
      "replay: {} mode={} estimator={}\n"
      "  data:      {:.1f} s, {} frames ({} skipped), {} IMU, {} range; processed in {:.2f} s "
      "({:.1f}x realtime)\n"
      "  outputs:   {} ({} flow, {} valid, {} VIO)\n",
      r.dataset, r.mode, r.estimator_id, r.duration_s, r.frames, r.frames_skipped, r.imu_samples,
      r.range_readings, r.wall_s, r.wall_s > 0.0 ? r.duration_s / r.wall_s : 0.0, r.outputs,
      r.flow_outputs, r.valid_flow_outputs, r.vio_outputs);
  if (!r.has_ground_truth) {
    s += "  no ground truth in this dataset: no error figures\n";
  } else {
    if (r.flow_outputs > 0) {
      s += fmt::format("  flow:      valid fraction {}, velocity RMS {} (max {}) over {} outputs\n",
                       opt(r.valid_fraction, ""), opt(r.velocity_rms_m_s, " m/s"),
                       opt(r.velocity_max_m_s, " m/s"), r.velocity_pairs);
    }
    if (r.ate) {
      s += fmt::format(
          "  VIO ATE:   RMSE {:.4f} m, mean {:.4f} m, max {:.4f} m over {} poses ({}, "
          "scale {:.4f})\n",
          r.ate->rmse_m, r.ate->mean_m, r.ate->max_m, r.ate->pairs,
          r.alignment.empty() ? (r.ate->alignment.scale == 1.0 ? "SE(3)" : "Sim(3)")
                              : r.alignment.c_str(),
          r.ate->alignment.scale);
      for (const RpeResult& e : r.rpe) {
        s += e.segments == 0
                 ? fmt::format("  VIO RPE {:5.1f} m: trajectory too short\n", e.segment_m)
                 : fmt::format(
                       "  VIO RPE {:5.1f} m: trans RMSE {:.4f} m ({:.2f}%), rot RMSE "
                       "{:.3f} deg over {} segments\n",
                       e.segment_m, e.trans_rmse_m, e.trans_mean_percent, e.rot_rmse_deg,
                       e.segments);
      }
    }
  }
  for (const std::string& w : r.warnings) s += fmt::format("  WARNING: {}\n", w);
  return s;
}

std::string replay_json(const ReplayReport& r) {
  nlohmann::json j;
  j["dataset"] = r.dataset;
  j["mode"] = r.mode;
  j["estimator"] = r.estimator_id;
  j["hasGroundTruth"] = r.has_ground_truth;
  j["calibrationFromDataset"] = r.calibration_from_dataset;
  j["durationS"] = r.duration_s;
  j["wallS"] = r.wall_s;
  j["frames"] = r.frames;
  j["framesSkipped"] = r.frames_skipped;
  j["imuSamples"] = r.imu_samples;
  j["rangeReadings"] = r.range_readings;
  j["outputs"] = r.outputs;
  j["flowOutputs"] = r.flow_outputs;
  j["validFlowOutputs"] = r.valid_flow_outputs;
  j["validFraction"] = opt_json(r.valid_fraction);
  j["velocityPairs"] = r.velocity_pairs;
  j["velocityRmsMS"] = opt_json(r.velocity_rms_m_s);
  j["velocityMaxMS"] = opt_json(r.velocity_max_m_s);
  j["vioOutputs"] = r.vio_outputs;
  if (r.ate) {
    j["ate"] = {{"rmseM", r.ate->rmse_m},
                {"meanM", r.ate->mean_m},
                {"medianM", r.ate->median_m},
                {"maxM", r.ate->max_m},
                {"pairs", r.ate->pairs},
                {"alignment", r.alignment == "position+yaw"   ? "posyaw"
                              : r.ate->alignment.scale == 1.0 ? "se3"
                                                              : "sim3"},
                {"scale", r.ate->alignment.scale}};
  } else {
    j["ate"] = nullptr;
  }
  j["rpe"] = nlohmann::json::array();
  for (const RpeResult& e : r.rpe) {
    j["rpe"].push_back(
        {{"segmentM", e.segment_m},
         {"segments", e.segments},
         {"transRmseM", e.segments ? nlohmann::json(e.trans_rmse_m) : nullptr},
         {"transMeanPercent", e.segments ? nlohmann::json(e.trans_mean_percent) : nullptr},
         {"rotRmseDeg", e.segments ? nlohmann::json(e.rot_rmse_deg) : nullptr}});
  }
  j["warnings"] = r.warnings;
  return j.dump(2, ' ', false, nlohmann::json::error_handler_t::replace);  // paths may not be UTF-8
}

// ---- SVG -------------------------------------------------------------------------------------

namespace {

struct Series {
  std::vector<Vec2> points;  // NaN y (or x) breaks the line
  std::string color;
  std::string label;
};

std::string esc(const std::string& s) {
  std::string o;
  for (char c : s) {
    switch (c) {
      case '<':
        o += "&lt;";
        break;
      case '>':
        o += "&gt;";
        break;
      case '&':
        o += "&amp;";
        break;
      case '"':
        o += "&quot;";
        break;
      default:
        o += c;
    }
  }
  return o;
}

// One framed plot at (x0, y0) of size w×h. equal_aspect keeps metres square (trajectories).
std::string panel(double x0, double y0, double w, double h, const std::string& title,
                  const std::string& xlabel, const std::string& ylabel,
                  const std::vector<Series>& series, bool equal_aspect) {
  double xmin = std::numeric_limits<double>::infinity();
  double xmax = -xmin;
  double ymin = xmin;
  double ymax = -xmin;
  for (const Series& s : series) {
    for (const Vec2& p : s.points) {
      if (!std::isfinite(p.x()) || !std::isfinite(p.y())) continue;
      xmin = std::min(xmin, p.x());
      xmax = std::max(xmax, p.x());
      ymin = std::min(ymin, p.y());
      ymax = std::max(ymax, p.y());
    }
  }
  std::string out = fmt::format(
      "<g><rect x=\"{:.1f}\" y=\"{:.1f}\" width=\"{:.1f}\" height=\"{:.1f}\" fill=\"white\" "
      "stroke=\"#888\"/>\n<text x=\"{:.1f}\" y=\"{:.1f}\" font-size=\"14\" "
      "text-anchor=\"middle\">{}</text>\n",
      x0, y0, w, h, x0 + w / 2, y0 - 8, esc(title));
  out += fmt::format(
      "<text x=\"{:.1f}\" y=\"{:.1f}\" font-size=\"11\" text-anchor=\"middle\">{}</text>\n"
      "<text x=\"{:.1f}\" y=\"{:.1f}\" font-size=\"11\" text-anchor=\"middle\" "
      "transform=\"rotate(-90 {:.1f} {:.1f})\">{}</text>\n",
      x0 + w / 2, y0 + h + 30, esc(xlabel), x0 - 42, y0 + h / 2, x0 - 42, y0 + h / 2, esc(ylabel));
  if (!std::isfinite(xmin)) {
    out += fmt::format(
        "<text x=\"{:.1f}\" y=\"{:.1f}\" font-size=\"12\" "
        "text-anchor=\"middle\">no data</text></g>\n",
        x0 + w / 2, y0 + h / 2);
    return out;
  }
  if (xmax - xmin < 1e-9) {
    xmin -= 0.5;
    xmax += 0.5;
  }
  if (ymax - ymin < 1e-9) {
    ymin -= 0.5;
    ymax += 0.5;
  }
  const double padx = 0.05 * (xmax - xmin);
  const double pady = 0.05 * (ymax - ymin);
  xmin -= padx;
  xmax += padx;
  ymin -= pady;
  ymax += pady;
  double sx = w / (xmax - xmin);
  double sy = h / (ymax - ymin);
  if (equal_aspect) {
    const double s = std::min(sx, sy);
    const double cxm = 0.5 * (xmin + xmax);
    const double cym = 0.5 * (ymin + ymax);
    sx = sy = s;
    xmin = cxm - w / (2 * s);
    xmax = cxm + w / (2 * s);
    ymin = cym - h / (2 * s);
    ymax = cym + h / (2 * s);
  }
  auto px = [&](double x) { return x0 + (x - xmin) * sx; };
  auto py = [&](double y) { return y0 + h - (y - ymin) * sy; };
  // Axis extremes and zero lines, enough to read the scale.
  out += fmt::format(
      "<text x=\"{:.1f}\" y=\"{:.1f}\" font-size=\"10\">{:.3g}</text>\n"
      "<text x=\"{:.1f}\" y=\"{:.1f}\" font-size=\"10\" text-anchor=\"end\">{:.3g}</text>\n"
      "<text x=\"{:.1f}\" y=\"{:.1f}\" font-size=\"10\" text-anchor=\"end\">{:.3g}</text>\n"
      "<text x=\"{:.1f}\" y=\"{:.1f}\" font-size=\"10\" text-anchor=\"end\">{:.3g}</text>\n",
      x0, y0 + h + 14, xmin, x0 + w, y0 + h + 14, xmax, x0 - 4, y0 + h, ymin, x0 - 4, y0 + 10,
      ymax);
  if (ymin < 0.0 && ymax > 0.0) {
    out += fmt::format(
        "<line x1=\"{:.1f}\" y1=\"{:.1f}\" x2=\"{:.1f}\" y2=\"{:.1f}\" "
        "stroke=\"#ddd\"/>\n",
        x0, py(0.0), x0 + w, py(0.0));
  }
  int legend = 0;
  for (const Series& s : series) {
    std::string path;
    bool pen_down = false;
    for (const Vec2& p : s.points) {
      if (!std::isfinite(p.x()) || !std::isfinite(p.y())) {
        pen_down = false;
        continue;
      }
      path += fmt::format("{}{:.1f},{:.1f} ", pen_down ? "L" : "M", px(p.x()), py(p.y()));
      pen_down = true;
    }
    out += fmt::format("<path d=\"{}\" fill=\"none\" stroke=\"{}\" stroke-width=\"1.3\"/>\n", path,
                       s.color);
    out += fmt::format(
        "<line x1=\"{:.1f}\" y1=\"{:.1f}\" x2=\"{:.1f}\" y2=\"{:.1f}\" stroke=\"{}\" "
        "stroke-width=\"2\"/><text x=\"{:.1f}\" y=\"{:.1f}\" font-size=\"11\">{}</text>\n",
        x0 + 8, y0 + 14 + 14 * legend, x0 + 26, y0 + 14 + 14 * legend, s.color, x0 + 30,
        y0 + 18 + 14 * legend, esc(s.label));
    ++legend;
  }
  out += "</g>\n";
  return out;
}

}  // namespace

std::string replay_svg(const ReplayReport& r) {
  const double W = 900;
  const double H = 640;
  std::string body;
  const std::string title =
      fmt::format("vision-nav replay: {} ({}, {})", r.dataset, r.mode, r.estimator_id);
  if (!r.vio_plot.empty()) {
    Series est{{}, "#1f77b4", "estimate (aligned)"};
    Series gt{{}, "#000000", "ground truth"};
    Series err{{}, "#d62728", "position error"};
    for (const VioPlotSample& s : r.vio_plot) {
      est.points.emplace_back(s.estimate_m.x(), s.estimate_m.y());
      gt.points.emplace_back(s.truth_m.x(), s.truth_m.y());
      err.points.emplace_back(s.t_s, s.error_m);
    }
    body += panel(70, 60, 360, 500, "trajectory from above", "x [m]", "y [m]", {gt, est}, true);
    body += panel(510, 60, 360, 500,
                  r.ate ? fmt::format("position error (ATE RMSE {:.3f} m)", r.ate->rmse_m)
                        : std::string("position error"),
                  "t [s]", "error [m]", {err}, false);
  } else {
    Series ex{{}, "#1f77b4", "flow estimate"};
    Series gx{{}, "#000000", "ground truth"};
    Series ey{{}, "#1f77b4", "flow estimate"};
    Series gy{{}, "#000000", "ground truth"};
    for (const FlowPlotSample& s : r.flow_plot) {
      ex.points.emplace_back(s.t_s, s.estimate ? s.estimate->x() : kNaN);
      ey.points.emplace_back(s.t_s, s.estimate ? s.estimate->y() : kNaN);
      gx.points.emplace_back(s.t_s, s.truth ? s.truth->x() : kNaN);
      gy.points.emplace_back(s.t_s, s.truth ? s.truth->y() : kNaN);
    }
    const std::string rms =
        r.velocity_rms_m_s ? fmt::format(" (RMS error {:.3f} m/s)", *r.velocity_rms_m_s) : "";
    body += panel(70, 60, 800, 230, fmt::format("forward velocity, body FRD x{}", rms), "t [s]",
                  "vx [m/s]", {gx, ex}, false);
    body += panel(70, 360, 800, 230, "right velocity, body FRD y (gaps: invalid flow)", "t [s]",
                  "vy [m/s]", {gy, ey}, false);
  }
  return fmt::format(
      "<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n"
      "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"{:.0f}\" height=\"{:.0f}\" "
      "viewBox=\"0 0 {:.0f} {:.0f}\" font-family=\"sans-serif\">\n"
      "<rect width=\"100%\" height=\"100%\" fill=\"#f8f8f8\"/>\n"
      "<text x=\"{:.0f}\" y=\"24\" font-size=\"15\" text-anchor=\"middle\">{}</text>\n{}</svg>\n",
      W, H, W, H, W / 2, esc(title), body);
}

}  // namespace vn::app
