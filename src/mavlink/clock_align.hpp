#pragma once
// Flight-controller clock alignment from TIMESYNC round trips (DESIGN §5). Pure: time is passed in.

#include <cstdint>
#include <optional>

#include "mavlink/encoders.hpp"
#include "mavlink/generated/messages.hpp"

namespace vn::mavlink {

/// Filter settings for ClockAlign.
struct ClockAlignOptions {
  int64_t max_rtt_ns{20 * kNsPerMs};  ///< round trips longer than this are never used
  double rtt_outlier_factor{3.0};     ///< and those longer than this × the typical round trip
  int64_t rtt_outlier_floor_ns{1 * kNsPerMs};  ///< …unless within this of the typical one (jitter)
  double offset_gain{0.1};                     ///< low-pass weight of a new sample once converged
  int converge_samples{5};                     ///< samples averaged before the offset is trusted
  int64_t jump_threshold_ns{50 *
                            kNsPerMs};  ///< a sample this far from the estimate is a jump candidate
  int jump_confirm_samples{3};  ///< consecutive far samples that confirm a jump (then reset)
};

/// What happened to one TIMESYNC reply.
enum class SyncSample {
  kAccepted,     ///< folded into the estimate
  kNotOurs,      ///< not a reply to a request of ours (or a request for us)
  kRejectedRtt,  ///< round trip too long (absolute or relative)
  kJumpPending,  ///< far from the estimate; waiting for confirmation
  kJumpReset,    ///< confirmed jump: estimate reset to the new offset
};

/// Counters of a ClockAlign.
struct ClockAlignStats {
  uint64_t requests{0};      ///< requests built
  uint64_t accepted{0};      ///< samples used
  uint64_t rejected_rtt{0};  ///< samples dropped for round trip
  uint64_t not_ours{0};      ///< replies that matched no request
  uint64_t jumps{0};         ///< confirmed clock jumps (resets)
};

/// Estimates offset = fc_time − local_time from TIMESYNC.
class ClockAlign {
 public:
  explicit ClockAlign(const ClockAlignOptions& options = {}) : options_(options) {}
  /// A request to send now: tc1 = 0, ts1 = now (local ns).
  Timesync make_request(int64_t now_ns);
  /// Folds a reply (tc1 = FC time, ts1 = our echoed request time) received at now_ns.
  SyncSample on_reply(const Timesync& reply, int64_t now_ns);
  /// The answer to the FC's own request (tc1 == 0), or nullopt if msg is not a request.
  static std::optional<Timesync> answer(const Timesync& request, int64_t now_ns);
  /// True once enough samples have converged.
  [[nodiscard]] bool valid() const { return samples_ >= options_.converge_samples; }
  /// fc − local [ns] (meaningful when valid()).
  [[nodiscard]] int64_t offset_ns() const { return static_cast<int64_t>(offset_ns_); }
  /// Typical round trip [ns].
  [[nodiscard]] int64_t rtt_ns() const { return static_cast<int64_t>(rtt_ns_); }
  /// True while far samples wait for confirmation: the FC clock may have jumped, so the old
  /// offset is not trusted (a 10 s step mapped with it puts every FC sample 10 s off).
  [[nodiscard]] bool jump_pending() const { return far_count_ > 0; }
  /// The mapping encoders use (invalid while a jump is pending).
  [[nodiscard]] TimeMap time_map() const {
    return TimeMap{offset_ns(), valid() && !jump_pending()};
  }
  /// Local monotonic ns of an FC time in ns, or nullopt before convergence or while a jump is
  /// pending.
  [[nodiscard]] std::optional<int64_t> fc_to_local_ns(int64_t fc_ns) const;
  /// Counters.
  [[nodiscard]] const ClockAlignStats& stats() const { return stats_; }

 private:
  ClockAlignOptions options_;
  ClockAlignStats stats_;
  double offset_ns_{0};
  double rtt_ns_{0};
  int samples_{0};
  int far_count_{0};
  double far_sum_ns_{0};
  int64_t last_request_ns_{-1};
  int64_t earliest_pending_ns_{-1};
};

}  // namespace vn::mavlink
