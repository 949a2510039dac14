#pragma once
// Downward rangefinder (beam along body −z) over the ground plane z = 0.

#include <cstdint>

#include "core/geometry.hpp"
#include "core/records.hpp"
#include "core/result.hpp"
#include "sim/rng.hpp"

namespace vn::sim {

/// Rangefinder behaviour.
struct RangeOptions {
  double rate_hz{50.0};              ///< reading rate [Hz]
  double noise_std_m{0.01};          ///< Gaussian noise on the range [m]
  double min_range_m{0.1};           ///< below: valid=false (sensor blind zone) [m]
  double max_range_m{12.0};          ///< above: valid=false [m]
  double dropout_probability{0.01};  ///< chance a reading is lost (valid=false), per reading
};

/// Checks ranges of every field; message names "<prefix>.<field>".
Status validate(const RangeOptions& options, const char* prefix);

/// Exact distance along body −z from the body origin to the plane z = 0 (h / cos tilt); +inf
/// when the beam does not point down.
double true_beam_range_m(const Vec3& p_world_body, const Mat3& R_world_body);

/// Makes readings; invalid readings carry range_m = 0.
class RangeModel {
 public:
  RangeModel(const RangeOptions& options, uint64_t seed) : opt_(options), rng_(seed) {}
  /// One reading at t_ns for the body pose.
  RangeReading measure(int64_t t_ns, const Vec3& p_world_body, const Mat3& R_world_body);

 private:
  RangeOptions opt_;
  Rng rng_;
};

}  // namespace vn::sim
