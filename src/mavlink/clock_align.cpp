#include "mavlink/clock_align.hpp"

#include <algorithm>
#include <cmath>

namespace vn::mavlink {

Timesync ClockAlign::make_request(int64_t now_ns) {
  Timesync t;
  t.tc1_ns = 0;
  t.ts1_ns = now_ns;
  if (earliest_pending_ns_ < 0) earliest_pending_ns_ = now_ns;
  last_request_ns_ = now_ns;
  ++stats_.requests;
  return t;
}

std::optional<Timesync> ClockAlign::answer(const Timesync& request, int64_t now_ns) {
  if (request.tc1_ns != 0) return std::nullopt;
  Timesync t;
  t.tc1_ns = now_ns;
  t.ts1_ns = request.ts1_ns;
  return t;
}

SyncSample ClockAlign::on_reply(const Timesync& reply, int64_t now_ns) {
  // A reply echoes one of our ts1 values: within the window of requests we made, not in the future.
  if (reply.tc1_ns == 0 || last_request_ns_ < 0 || reply.ts1_ns > now_ns ||
      reply.ts1_ns < earliest_pending_ns_ || reply.ts1_ns > last_request_ns_) {
    ++stats_.not_ours;
    return SyncSample::kNotOurs;
  }
  const auto rtt = static_cast<double>(now_ns - reply.ts1_ns);
  if (rtt > static_cast<double>(options_.max_rtt_ns)) {
    ++stats_.rejected_rtt;
    return SyncSample::kRejectedRtt;
  }
  if (samples_ > 0 && rtt > options_.rtt_outlier_factor * rtt_ns_ &&
      rtt > rtt_ns_ + static_cast<double>(options_.rtt_outlier_floor_ns)) {
    // Slowly let the typical round trip follow a link that really got slower.
    rtt_ns_ += 0.05 * (rtt - rtt_ns_);
    ++stats_.rejected_rtt;
    return SyncSample::kRejectedRtt;
  }
  // offset = tc1 − (ts1 + now)/2: the FC stamped tc1 half-way through the round trip.
  const double sample = static_cast<double>(reply.tc1_ns) -
                        (static_cast<double>(reply.ts1_ns) + static_cast<double>(now_ns)) / 2.0;
  rtt_ns_ = samples_ == 0 ? rtt : rtt_ns_ + 0.2 * (rtt - rtt_ns_);
  if (samples_ > 0 &&
      std::abs(sample - offset_ns_) > static_cast<double>(options_.jump_threshold_ns)) {
    ++far_count_;
    far_sum_ns_ += sample;
    if (far_count_ < options_.jump_confirm_samples) return SyncSample::kJumpPending;
    // Confirmed: the FC rebooted or its clock stepped. Restart from the far samples' mean.
    offset_ns_ = far_sum_ns_ / far_count_;
    samples_ = std::max(far_count_, options_.converge_samples);  // stay valid: 3 samples agree
    far_count_ = 0;
    far_sum_ns_ = 0;
    ++stats_.jumps;
    ++stats_.accepted;
    return SyncSample::kJumpReset;
  }
  far_count_ = 0;
  far_sum_ns_ = 0;
  ++samples_;
  if (samples_ <= options_.converge_samples) {
    offset_ns_ += (sample - offset_ns_) / samples_;  // running mean while converging
  } else {
    offset_ns_ += options_.offset_gain * (sample - offset_ns_);
  }
  ++stats_.accepted;
  return SyncSample::kAccepted;
}

std::optional<int64_t> ClockAlign::fc_to_local_ns(int64_t fc_ns) const {
  if (!valid() || jump_pending()) return std::nullopt;
  return fc_ns - offset_ns();
}

}  // namespace vn::mavlink
