#include "capture/v4l2_source.hpp"

#include <linux/videodev2.h>
#include <spdlog/spdlog.h>

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <cstring>
#include <thread>

namespace vn::capture {
namespace {

// strerror_r: strerror is not thread-safe and two cameras may fail at once.
std::string err_text(int neg_errno) {
  return hal::errno_text(neg_errno);
}

uint32_t fourcc_of(PixelFormat f) {
  switch (f) {
    case PixelFormat::kGrey:
      return V4L2_PIX_FMT_GREY;
    case PixelFormat::kYuyv:
      return V4L2_PIX_FMT_YUYV;
    case PixelFormat::kMjpeg:
      return V4L2_PIX_FMT_MJPEG;
    case PixelFormat::kUnknown:
      return 0;
  }
  return 0;
}

PixelFormat pixel_format_of(uint32_t fourcc) {
  switch (fourcc) {
    case V4L2_PIX_FMT_GREY:
      return PixelFormat::kGrey;
    case V4L2_PIX_FMT_YUYV:
      return PixelFormat::kYuyv;
    case V4L2_PIX_FMT_MJPEG:
    case V4L2_PIX_FMT_JPEG:  // some UVC cameras say JPEG for the same stream
      return PixelFormat::kMjpeg;
    default:
      return PixelFormat::kUnknown;
  }
}

std::string cstr(const uint8_t* bytes, size_t n) {
  const auto* end = std::find(bytes, bytes + n, uint8_t{0});
  return std::string(bytes, end);
}

// Interprets what ENODEV/EIO-like errors mean for a streaming device: it is gone.
bool is_device_lost(int neg_errno) {
  return neg_errno == -ENODEV || neg_errno == -EIO || neg_errno == -ENXIO;
}

int64_t timeval_ns(const timeval& tv) {
  return static_cast<int64_t>(tv.tv_sec) * kNsPerSec + static_cast<int64_t>(tv.tv_usec) * kNsPerUs;
}

void default_sleep(int64_t ns) {
  if (ns > 0) std::this_thread::sleep_for(std::chrono::nanoseconds(ns));
}

}  // namespace

std::string fourcc_to_string(uint32_t fourcc) {
  std::string s(4, '?');
  for (size_t i = 0; i < 4; ++i) {
    const auto c = static_cast<char>((fourcc >> (8 * i)) & 0xFFu);
    if (c >= 32 && c < 127) s[i] = c;
  }
  return s;
}

Result<V4l2Probe> probe_v4l2(hal::V4l2Device& device, const std::string& path) {
  const int fd = device.open(path);
  if (fd < 0) {
    return fail(fd == -ENOENT ? ErrorCode::kNotFound : ErrorCode::kIo, "{}: cannot open: {}", path,
                err_text(fd));
  }
  auto caps = hal::query_caps(device, fd, path);
  if (!caps) {
    device.close(fd);
    return tl::unexpected(caps.error());
  }
  V4l2Probe probe;
  probe.driver = caps->driver;
  probe.card = caps->card;
  probe.bus_info = caps->bus_info;
  probe.device_caps = caps->capabilities;
  probe.video_capture = (probe.device_caps & V4L2_CAP_VIDEO_CAPTURE) != 0;
  probe.streaming = (probe.device_caps & V4L2_CAP_STREAMING) != 0;
  if (probe.video_capture) {
    for (uint32_t i = 0; i < 64; ++i) {
      v4l2_fmtdesc d{};
      d.index = i;
      d.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
      if (device.ioctl(fd, VIDIOC_ENUM_FMT, &d) != 0) break;
      probe.fourccs.push_back(fourcc_to_string(d.pixelformat));
    }
  }
  device.close(fd);
  return probe;
}

V4l2Source::V4l2Source(V4l2Options options, std::unique_ptr<hal::V4l2Device> device,
                       const Clock* clock, Sleeper sleeper)
    : options_(std::move(options)),
      device_(device ? std::move(device) : hal::make_system_v4l2_device()),
      clock_(clock != nullptr ? clock : &MonotonicClock::instance()),
      sleeper_(sleeper ? std::move(sleeper) : Sleeper(default_sleep)),
      sequencer_(FrameSequencerOptions{options_.fps}) {
  if (options_.exposure_100us) exposure_ns_ = int64_t{*options_.exposure_100us} * 100 * kNsPerUs;
}

V4l2Source::~V4l2Source() {
  close();
}

std::string V4l2Source::name() const {
  return "v4l2:" + options_.device;
}

CaptureStats V4l2Source::stats() const {
  CaptureStats s = stats_;
  s.dropped = sequencer_.dropped();
  s.timestamp_rejects = sequencer_.rejected();
  return s;
}

Status V4l2Source::open() {
  if (fd_ >= 0) return ok();
  if (options_.buffer_count < 2 || options_.buffer_count > 32) {
    return fail(ErrorCode::kInvalidArgument, "{}: buffer_count must be in [2, 32], got {}",
                options_.device, options_.buffer_count);
  }
  if (options_.width <= 0 || options_.height <= 0 || !(options_.fps > 0.0)) {
    return fail(ErrorCode::kInvalidArgument, "{}: bad request {}x{} @ {} Hz", options_.device,
                options_.width, options_.height, options_.fps);
  }
  if (auto s = open_device(); !s) return s;
  opened_once_ = true;
  lost_ = false;
  backoff_ms_ = options_.reopen_backoff_initial_ms;
  return ok();
}

Status V4l2Source::open_device() {
  const int fd = device_->open(options_.device);
  if (fd < 0) {
    return fail(fd == -ENOENT ? ErrorCode::kNotFound : ErrorCode::kIo, "{}: cannot open: {}",
                options_.device, err_text(fd));
  }
  fd_ = fd;
  Status s = negotiate();
  if (s) s = apply_controls();
  if (s) s = start_streaming();
  if (!s) teardown();
  return s;
}

Status V4l2Source::negotiate() {
  const std::string& dev = options_.device;
  auto node = hal::query_caps(*device_, fd_, dev);
  if (!node) return tl::unexpected(node.error());
  const uint32_t caps = node->capabilities;
  if ((caps & V4L2_CAP_VIDEO_CAPTURE) == 0) {
    return fail(ErrorCode::kUnavailable, "{}: not a video capture node (caps 0x{:08x})", dev, caps);
  }
  if ((caps & V4L2_CAP_STREAMING) == 0) {
    return fail(ErrorCode::kUnavailable, "{}: driver '{}' has no streaming I/O", dev, node->driver);
  }

  std::vector<uint32_t> offered;
  for (uint32_t i = 0; i < 64; ++i) {
    v4l2_fmtdesc d{};
    d.index = i;
    d.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
    if (device_->ioctl(fd_, VIDIOC_ENUM_FMT, &d) != 0) break;
    offered.push_back(d.pixelformat);
  }
  uint32_t chosen = 0;
  for (PixelFormat want : options_.formats) {
    const uint32_t cc = fourcc_of(want);
    if (std::find(offered.begin(), offered.end(), cc) != offered.end()) {
      chosen = cc;
      break;
    }
    if (want == PixelFormat::kMjpeg &&
        std::find(offered.begin(), offered.end(), V4L2_PIX_FMT_JPEG) != offered.end()) {
      chosen = V4L2_PIX_FMT_JPEG;
      break;
    }
  }
  if (chosen == 0) {
    std::string list;
    for (uint32_t cc : offered) {
      if (!list.empty()) list += ',';
      list += fourcc_to_string(cc);
    }
    return fail(ErrorCode::kUnavailable, "{}: offers [{}], none of GREY/YUYV/MJPEG requested", dev,
                list);
  }

  v4l2_format fmt{};
  fmt.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
  fmt.fmt.pix.width = static_cast<uint32_t>(options_.width);
  fmt.fmt.pix.height = static_cast<uint32_t>(options_.height);
  fmt.fmt.pix.pixelformat = chosen;
  fmt.fmt.pix.field = V4L2_FIELD_NONE;
  if (int r = device_->ioctl(fd_, VIDIOC_S_FMT, &fmt); r != 0) {
    return fail(ErrorCode::kIo, "{}: VIDIOC_S_FMT {} {}x{}: {}", dev, fourcc_to_string(chosen),
                options_.width, options_.height, err_text(r));
  }
  // The driver writes back what it will really deliver.
  pixfmt_ = fmt.fmt.pix.pixelformat;
  const PixelFormat pf = pixel_format_of(pixfmt_);
  if (pf == PixelFormat::kUnknown) {
    return fail(ErrorCode::kUnavailable, "{}: driver switched to unsupported format {}", dev,
                fourcc_to_string(pixfmt_));
  }
  const int w = static_cast<int>(fmt.fmt.pix.width);
  const int h = static_cast<int>(fmt.fmt.pix.height);
  if (w <= 0 || h <= 0) return fail(ErrorCode::kIo, "{}: driver reports size {}x{}", dev, w, h);
  const int bpp = pf == PixelFormat::kYuyv ? 2 : 1;
  stride_ = fmt.fmt.pix.bytesperline != 0 ? static_cast<int>(fmt.fmt.pix.bytesperline) : w * bpp;

  double fps = 0.0;
  v4l2_streamparm parm{};
  parm.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
  if (device_->ioctl(fd_, VIDIOC_G_PARM, &parm) == 0 &&
      (parm.parm.capture.capability & V4L2_CAP_TIMEPERFRAME) != 0) {
    // timeperframe is a period: 1/fps as a fraction; a µs-resolution fraction is close enough.
    parm.parm.capture.timeperframe.numerator = 1000;
    parm.parm.capture.timeperframe.denominator =
        static_cast<uint32_t>(std::lround(options_.fps * 1000.0));
    if (int r = device_->ioctl(fd_, VIDIOC_S_PARM, &parm); r != 0) {
      return fail(ErrorCode::kIo, "{}: VIDIOC_S_PARM {} Hz: {}", dev, options_.fps, err_text(r));
    }
    if (device_->ioctl(fd_, VIDIOC_G_PARM, &parm) == 0 &&
        parm.parm.capture.timeperframe.numerator != 0) {
      fps = static_cast<double>(parm.parm.capture.timeperframe.denominator) /
            static_cast<double>(parm.parm.capture.timeperframe.numerator);
    }
  }

  NegotiatedFormat f;
  f.width = w;
  f.height = h;
  f.fps = fps;
  f.pixel_format = pf;
  f.fourcc = fourcc_to_string(pixfmt_);
  f.timestamp_source = format_.timestamp_source;  // refined by the first frame
  f.description = fmt::format("{} ({} '{}'): {} {}x{} @ {:.3g} Hz, {} mmap buffers", dev,
                              node->driver, node->card, f.fourcc, w, h, fps, options_.buffer_count);
  std::string warn;
  if (w != options_.width || h != options_.height) {
    warn += fmt::format("asked {}x{}, camera gives {}x{}. ", options_.width, options_.height, w, h);
  }
  if (fps > 0.0 && std::abs(fps - options_.fps) > 0.01 * options_.fps) {
    warn += fmt::format("asked {:.3g} Hz, camera gives {:.3g} Hz. ", options_.fps, fps);
  }
  if (fps == 0.0) warn += "frame rate not settable on this device. ";
  f.warning = warn;
  format_ = f;
  return ok();
}

Status V4l2Source::set_control(uint32_t id, int32_t value) {
  if (fd_ < 0) return fail(ErrorCode::kUnavailable, "{}: not open", options_.device);
  v4l2_queryctrl q{};
  q.id = id;
  if (int r = device_->ioctl(fd_, VIDIOC_QUERYCTRL, &q); r != 0) {
    return fail(ErrorCode::kNotFound, "{}: control 0x{:08x} not supported: {}", options_.device, id,
                err_text(r));
  }
  const std::string cname = cstr(q.name, sizeof q.name);
  if ((q.flags & V4L2_CTRL_FLAG_DISABLED) != 0 || (q.flags & V4L2_CTRL_FLAG_READ_ONLY) != 0) {
    return fail(ErrorCode::kUnavailable, "{}: control '{}' is disabled or read-only",
                options_.device, cname);
  }
  if (q.type == V4L2_CTRL_TYPE_INTEGER && (value < q.minimum || value > q.maximum)) {
    return fail(ErrorCode::kOutOfRange, "{}: control '{}' = {} outside [{}, {}]", options_.device,
                cname, value, q.minimum, q.maximum);
  }
  v4l2_control c{};
  c.id = id;
  c.value = value;
  if (int r = device_->ioctl(fd_, VIDIOC_S_CTRL, &c); r != 0) {
    return fail(ErrorCode::kIo, "{}: VIDIOC_S_CTRL '{}' = {}: {}", options_.device, cname, value,
                err_text(r));
  }
  return ok();
}

Result<int32_t> V4l2Source::get_control(uint32_t id) {
  if (fd_ < 0) return fail(ErrorCode::kUnavailable, "{}: not open", options_.device);
  v4l2_control c{};
  c.id = id;
  if (int r = device_->ioctl(fd_, VIDIOC_G_CTRL, &c); r != 0) {
    return fail(ErrorCode::kIo, "{}: VIDIOC_G_CTRL 0x{:08x}: {}", options_.device, id, err_text(r));
  }
  return c.value;
}

Status V4l2Source::set_exposure_100us(int32_t exposure) {
  options_.exposure_100us = exposure;
  if (fd_ < 0) return ok();  // applied at the next open
  if (auto s = set_control(V4L2_CID_EXPOSURE_AUTO, V4L2_EXPOSURE_MANUAL); !s) return s;
  if (auto s = set_control(V4L2_CID_EXPOSURE_ABSOLUTE, exposure); !s) return s;
  exposure_ns_ = int64_t{exposure} * 100 * kNsPerUs;
  return ok();
}

Status V4l2Source::set_gain(int32_t gain) {
  options_.gain = gain;
  if (fd_ < 0) return ok();
  return set_control(V4L2_CID_GAIN, gain);
}

Status V4l2Source::apply_controls() {
  if (options_.exposure_100us) {
    if (auto s = set_exposure_100us(*options_.exposure_100us); !s) return s;
  }
  if (options_.gain) {
    if (auto s = set_gain(*options_.gain); !s) return s;
  }
  return ok();
}

Status V4l2Source::start_streaming() {
  const std::string& dev = options_.device;
  v4l2_requestbuffers req{};
  req.count = options_.buffer_count;
  req.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
  req.memory = V4L2_MEMORY_MMAP;
  if (int r = device_->ioctl(fd_, VIDIOC_REQBUFS, &req); r != 0) {
    return fail(ErrorCode::kIo, "{}: VIDIOC_REQBUFS {}: {}", dev, options_.buffer_count,
                err_text(r));
  }
  if (req.count < 2) {
    return fail(ErrorCode::kUnavailable, "{}: driver granted {} buffers, need 2", dev, req.count);
  }
  for (uint32_t i = 0; i < req.count; ++i) {
    v4l2_buffer b{};
    b.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
    b.memory = V4L2_MEMORY_MMAP;
    b.index = i;
    if (int r = device_->ioctl(fd_, VIDIOC_QUERYBUF, &b); r != 0) {
      return fail(ErrorCode::kIo, "{}: VIDIOC_QUERYBUF {}: {}", dev, i, err_text(r));
    }
    int err = 0;
    void* p = device_->mmap(fd_, b.length, static_cast<int64_t>(b.m.offset), &err);
    if (p == nullptr) return fail(ErrorCode::kIo, "{}: mmap buffer {}: {}", dev, i, err_text(err));
    buffers_.push_back(Buffer{p, b.length});
    if (int r = device_->ioctl(fd_, VIDIOC_QBUF, &b); r != 0) {
      return fail(ErrorCode::kIo, "{}: VIDIOC_QBUF {}: {}", dev, i, err_text(r));
    }
  }
  int type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
  if (int r = device_->ioctl(fd_, VIDIOC_STREAMON, &type); r != 0) {
    return fail(ErrorCode::kIo, "{}: VIDIOC_STREAMON: {}", dev, err_text(r));
  }
  return ok();
}

void V4l2Source::teardown() {
  if (fd_ < 0) return;
  // Best effort: on an unplugged device these fail with ENODEV, which is fine.
  int type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
  (void)device_->ioctl(fd_, VIDIOC_STREAMOFF, &type);
  for (const Buffer& b : buffers_) (void)device_->munmap(b.data, b.length);
  buffers_.clear();
  v4l2_requestbuffers req{};
  req.count = 0;
  req.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
  req.memory = V4L2_MEMORY_MMAP;
  (void)device_->ioctl(fd_, VIDIOC_REQBUFS, &req);
  (void)device_->close(fd_);
  fd_ = -1;
}

void V4l2Source::close() {
  teardown();
  lost_ = false;
  opened_once_ = false;
}

void V4l2Source::on_lost(const char* what, int error) {
  // ENODEV is an unplug; EIO/ENXIO a driver that gave up. Either way a fresh open is the only
  // recovery, and the consumer sees a gap in seq.
  spdlog::warn("{}: camera lost ({}: {}), will reopen", options_.device, what, err_text(error));
  teardown();
  lost_ = true;
  backoff_ms_ = options_.reopen_backoff_initial_ms;
  next_retry_ns_ = clock_->now_ns() + backoff_ms_ * kNsPerMs;
}

Result<std::optional<Frame>> V4l2Source::try_reopen(int timeout_ms) {
  const int64_t now = clock_->now_ns();
  if (now < next_retry_ns_) {
    // Wait (at most the caller's timeout) instead of spinning on a missing device.
    sleeper_(std::min<int64_t>(next_retry_ns_ - now, int64_t{std::max(timeout_ms, 0)} * kNsPerMs));
    if (clock_->now_ns() < next_retry_ns_) return std::optional<Frame>{};
  }
  if (auto s = open_device(); !s) {
    spdlog::debug("{}: reopen failed: {}", options_.device, s.error().message);
    backoff_ms_ = std::min(backoff_ms_ * 2, options_.reopen_backoff_max_ms);
    next_retry_ns_ = clock_->now_ns() + backoff_ms_ * kNsPerMs;
    return std::optional<Frame>{};
  }
  lost_ = false;
  ++stats_.reopen_count;
  spdlog::info("{}: camera back: {}", options_.device, format_.description);
  sequencer_.on_reopen();
  return std::optional<Frame>{};
}

Result<cv::Mat> V4l2Source::convert(const Buffer& buffer, size_t bytesused) {
  const std::span<const uint8_t> all(static_cast<const uint8_t*>(buffer.data), buffer.length);
  switch (format_.pixel_format) {
    case PixelFormat::kGrey:
      return grey_to_gray(all, format_.width, format_.height, stride_);
    case PixelFormat::kYuyv:
      return yuyv_to_gray(all, format_.width, format_.height, stride_);
    case PixelFormat::kMjpeg:
      return jpeg_.decode(all.first(std::min(bytesused, buffer.length)), format_.width,
                          format_.height);
    case PixelFormat::kUnknown:
      break;
  }
  return fail(ErrorCode::kInternal, "{}: no converter for {}", options_.device, format_.fourcc);
}

Result<std::optional<Frame>> V4l2Source::next(int timeout_ms) {
  if (fd_ < 0) {
    if (lost_) return try_reopen(timeout_ms);
    return fail(ErrorCode::kUnavailable, "{}: next() before open()", options_.device);
  }
  const int revents = device_->poll(fd_, timeout_ms);
  if (revents < 0) {
    if (is_device_lost(revents)) {
      on_lost("poll", revents);
      return std::optional<Frame>{};
    }
    return fail(ErrorCode::kIo, "{}: poll: {}", options_.device, err_text(revents));
  }
  if (revents == 0) return std::optional<Frame>{};

  v4l2_buffer b{};
  b.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
  b.memory = V4L2_MEMORY_MMAP;
  if (int r = device_->ioctl(fd_, VIDIOC_DQBUF, &b); r != 0) {
    if (r == -EAGAIN) return std::optional<Frame>{};
    if (is_device_lost(r)) {
      on_lost("VIDIOC_DQBUF", r);
      return std::optional<Frame>{};
    }
    return fail(ErrorCode::kIo, "{}: VIDIOC_DQBUF: {}", options_.device, err_text(r));
  }
  if (b.index >= buffers_.size()) {
    return fail(ErrorCode::kInternal, "{}: driver returned buffer index {} of {}", options_.device,
                b.index, buffers_.size());
  }

  // Stamp: the driver's buffer time when it is on CLOCK_MONOTONIC, else our clock now.
  int64_t t_ns = 0;
  TimestampSource tsrc = TimestampSource::kDequeueTime;
  if ((b.flags & V4L2_BUF_FLAG_TIMESTAMP_MASK) == V4L2_BUF_FLAG_TIMESTAMP_MONOTONIC) {
    t_ns = timeval_ns(b.timestamp);
    if ((b.flags & V4L2_BUF_FLAG_TSTAMP_SRC_MASK) == V4L2_BUF_FLAG_TSTAMP_SRC_SOE) {
      tsrc = TimestampSource::kStartOfExposure;
    } else {
      const int64_t correction = exposure_ns_.value_or(0) + options_.eof_readout_ns;
      t_ns -= correction;
      tsrc = correction != 0 ? TimestampSource::kEndOfFrameCorrected : TimestampSource::kEndOfFrame;
    }
  } else {
    t_ns = clock_->now_ns();
  }
  if (tsrc != format_.timestamp_source || stats_.frames == 0) {
    format_.timestamp_source = tsrc;
    if (tsrc == TimestampSource::kDequeueTime &&
        format_.warning.find("no monotonic") == std::string::npos) {
      format_.warning += "driver gives no monotonic buffer timestamps: using dequeue time. ";
    }
  }

  Result<cv::Mat> gray = fail(ErrorCode::kIo, "buffer flagged as corrupt by the driver");
  if ((b.flags & V4L2_BUF_FLAG_ERROR) == 0) gray = convert(buffers_[b.index], b.bytesused);

  // The conversion copied the pixels, so the buffer goes straight back to the driver.
  const int qr = device_->ioctl(fd_, VIDIOC_QBUF, &b);
  const FrameSequencer::Verdict verdict = sequencer_.observe(b.sequence, t_ns);
  if (qr != 0) {
    if (is_device_lost(qr)) {
      on_lost("VIDIOC_QBUF", qr);
    } else {
      return fail(ErrorCode::kIo, "{}: VIDIOC_QBUF: {}", options_.device, err_text(qr));
    }
  }
  if (!gray) {
    ++stats_.decode_errors;
    return std::optional<Frame>{};
  }
  if (!verdict.accept) return std::optional<Frame>{};
  ++stats_.frames;
  Frame f;
  f.t_exposure_ns = t_ns;
  f.seq = verdict.seq;
  f.camera_id = options_.camera_id;
  f.gray = std::move(*gray);
  return std::optional<Frame>(std::move(f));
}

}  // namespace vn::capture
