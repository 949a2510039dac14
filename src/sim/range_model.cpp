#include "sim/range_model.hpp"

#include <cmath>
#include <limits>

namespace vn::sim {

Status validate(const RangeOptions& o, const char* prefix) {
  if (!(o.rate_hz >= 1.0 && o.rate_hz <= 1000.0)) {
    return fail(ErrorCode::kOutOfRange, "{}.rate_hz: must be in [1, 1000], got {}", prefix,
                o.rate_hz);
  }
  if (!(o.noise_std_m >= 0.0 && o.noise_std_m <= 1.0)) {
    return fail(ErrorCode::kOutOfRange, "{}.noise_std_m: must be in [0, 1] m, got {}", prefix,
                o.noise_std_m);
  }
  if (!(o.min_range_m >= 0.0 && o.min_range_m < o.max_range_m)) {
    return fail(ErrorCode::kOutOfRange, "{}.min_range_m: must be in [0, max_range_m), got {}",
                prefix, o.min_range_m);
  }
  if (!(o.max_range_m <= 1000.0)) {
    return fail(ErrorCode::kOutOfRange, "{}.max_range_m: must be <= 1000 m, got {}", prefix,
                o.max_range_m);
  }
  if (!(o.dropout_probability >= 0.0 && o.dropout_probability <= 1.0)) {
    return fail(ErrorCode::kOutOfRange, "{}.dropout_probability: must be in [0, 1], got {}", prefix,
                o.dropout_probability);
  }
  return ok();
}

double true_beam_range_m(const Vec3& p_world_body, const Mat3& R_world_body) {
  const Vec3 beam = R_world_body * Vec3(0, 0, -1);
  if (!(beam.z() < -1e-9) || p_world_body.z() <= 0.0) {
    return std::numeric_limits<double>::infinity();
  }
  return p_world_body.z() / -beam.z();
}

RangeReading RangeModel::measure(int64_t t_ns, const Vec3& p_world_body, const Mat3& R_world_body) {
  // Both draws happen every reading so the stream does not depend on the geometry.
  const double noise = rng_.normal() * opt_.noise_std_m;
  const bool dropped = rng_.uniform() < opt_.dropout_probability;
  RangeReading r;
  r.t_sample_ns = t_ns;
  r.min_range_m = opt_.min_range_m;
  r.max_range_m = opt_.max_range_m;
  const double measured = true_beam_range_m(p_world_body, R_world_body) + noise;
  r.valid = !dropped && std::isfinite(measured) && measured >= opt_.min_range_m &&
            measured <= opt_.max_range_m;
  r.range_m = r.valid ? measured : 0.0;
  r.signal_quality = r.valid ? 100 : 0;
  return r;
}

}  // namespace vn::sim
