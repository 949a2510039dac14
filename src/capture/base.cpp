#include "capture/base.hpp"

#include <cmath>

#include "core/time.hpp"

namespace vn::capture {

std::string_view to_string(PixelFormat format) {
  switch (format) {
    case PixelFormat::kGrey:
      return "grey";
    case PixelFormat::kYuyv:
      return "yuyv";
    case PixelFormat::kMjpeg:
      return "mjpeg";
    case PixelFormat::kUnknown:
      return "unknown";
  }
  return "unknown";
}

std::string_view to_string(TimestampSource source) {
  switch (source) {
    case TimestampSource::kStartOfExposure:
      return "start_of_exposure";
    case TimestampSource::kEndOfFrameCorrected:
      return "end_of_frame_corrected";
    case TimestampSource::kEndOfFrame:
      return "end_of_frame";
    case TimestampSource::kDequeueTime:
      return "dequeue_time";
    case TimestampSource::kRecorded:
      return "recorded";
    case TimestampSource::kSynthetic:
      return "synthetic";
    case TimestampSource::kSimulated:
      return "simulated";
  }
  return "unknown";
}

FrameSequencer::Verdict FrameSequencer::observe(uint64_t driver_seq, int64_t t_ns) {
  Verdict v;
  if (!have_last_) {
    have_last_ = true;
    reopened_ = false;
    last_driver_seq_ = driver_seq;
    last_seq_ = 0;
    last_t_ns_ = t_ns;
    ++accepted_;
    v.accept = true;
    v.seq = 0;
    return v;
  }
  // Frames the driver skipped (or, across a reopen or a counter restart, the frames the elapsed
  // time implies: the device was gone, so at least one was lost).
  uint64_t missed = 0;
  if (reopened_ || driver_seq <= last_driver_seq_) {
    missed = 1;
    if (options_.nominal_fps > 0.0 && t_ns > last_t_ns_) {
      const double periods = ns_to_s(t_ns - last_t_ns_) * options_.nominal_fps;
      const auto whole = static_cast<int64_t>(std::llround(periods)) - 1;
      if (whole > 1) missed = static_cast<uint64_t>(whole);
    }
    reopened_ = false;
  } else {
    missed = driver_seq - last_driver_seq_ - 1;
  }
  last_driver_seq_ = driver_seq;
  if (t_ns <= last_t_ns_) {
    // A stamp that does not advance cannot be integrated against an IMU: discard, but keep the
    // counter moving so the consumer sees the hole.
    last_seq_ += 1 + missed;
    dropped_ += missed;
    ++rejected_;
    v.dropped = missed;
    return v;
  }
  last_seq_ += 1 + missed;
  last_t_ns_ = t_ns;
  dropped_ += missed;
  ++accepted_;
  v.accept = true;
  v.seq = last_seq_;
  v.dropped = missed;
  return v;
}

}  // namespace vn::capture
