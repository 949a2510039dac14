#include "capture/libcamera_source.hpp"

#include <libcamera/libcamera.h>
#include <sys/mman.h>

#include <algorithm>
#include <condition_variable>
#include <deque>
#include <map>
#include <mutex>
#include <span>

#include "capture/convert.hpp"

namespace vn::capture {

namespace lc = libcamera;

Result<std::vector<std::string>> list_libcamera_cameras() {
  lc::CameraManager cm;
  if (int r = cm.start(); r != 0) {
    return fail(ErrorCode::kUnavailable, "libcamera: camera manager failed to start ({})", r);
  }
  std::vector<std::string> ids;
  for (const auto& cam : cm.cameras()) ids.push_back(cam->id());
  cm.stop();
  return ids;
}

struct LibcameraSource::Impl {
  LibcameraOptions options;
  const Clock* clock;
  std::unique_ptr<lc::CameraManager> manager;
  std::shared_ptr<lc::Camera> camera;
  std::unique_ptr<lc::CameraConfiguration> config;
  std::unique_ptr<lc::FrameBufferAllocator> allocator;
  lc::Stream* stream{nullptr};
  std::vector<std::unique_ptr<lc::Request>> requests;
  struct Mapping {
    void* base{nullptr};
    size_t length{0};
    size_t offset{0};  // of plane 0 inside the mapping
  };
  std::map<const lc::FrameBuffer*, Mapping> maps;
  PixelFormat pixel{PixelFormat::kUnknown};
  int stride{0};
  bool started{false};
  bool opened_once{false};
  bool lost{false};
  int64_t next_retry_ns{0};
  int64_t backoff_ms{0};

  std::mutex mutex;
  std::condition_variable cv;
  std::deque<lc::Request*> done;  // filled by libcamera's thread
  bool disconnected{false};

  NegotiatedFormat format;
  FrameSequencer sequencer;
  JpegGrayDecoder jpeg;
  CaptureStats stats;

  Impl(LibcameraOptions o, const Clock* c)
      : options(std::move(o)),
        clock(c != nullptr ? c : &MonotonicClock::instance()),
        sequencer(FrameSequencerOptions{options.fps}) {}

  void on_complete(lc::Request* request) {
    if (request->status() == lc::Request::RequestCancelled) return;
    std::lock_guard lock(mutex);
    done.push_back(request);
    cv.notify_one();
  }
  void on_disconnect() {
    std::lock_guard lock(mutex);
    disconnected = true;
    cv.notify_one();
  }

  void teardown() {
    if (camera) {
      if (started) camera->stop();
      started = false;
      camera->requestCompleted.disconnect(this);
      camera->disconnected.disconnect(this);
    }
    for (auto& [buf, m] : maps) ::munmap(m.base, m.length);
    maps.clear();
    requests.clear();
    allocator.reset();
    config.reset();
    if (camera) camera->release();
    camera.reset();
    if (manager) manager->stop();
    manager.reset();
    std::lock_guard lock(mutex);
    done.clear();
    disconnected = false;
  }

  Status open_camera() {
    manager = std::make_unique<lc::CameraManager>();
    if (int r = manager->start(); r != 0) {
      return fail(ErrorCode::kUnavailable, "libcamera: camera manager failed to start ({})", r);
    }
    if (manager->cameras().empty()) return fail(ErrorCode::kNotFound, "libcamera: no cameras");
    camera = options.camera.empty() ? manager->cameras().front() : manager->get(options.camera);
    if (!camera) return fail(ErrorCode::kNotFound, "libcamera: no camera '{}'", options.camera);
    if (camera->acquire() != 0) {
      camera.reset();
      return fail(ErrorCode::kUnavailable, "libcamera: '{}' is in use", options.camera);
    }
    config = camera->generateConfiguration({lc::StreamRole::Viewfinder});
    if (!config || config->empty()) {
      return fail(ErrorCode::kUnavailable, "libcamera: no configuration for a viewfinder stream");
    }
    lc::StreamConfiguration& sc = config->at(0);
    sc.size = lc::Size(static_cast<unsigned>(options.width), static_cast<unsigned>(options.height));
    sc.bufferCount = options.buffer_count;
    // Cheapest gray first: R8 is gray, the YUV formats carry Y as plane 0, MJPEG decodes to Y.
    const std::pair<lc::PixelFormat, PixelFormat> prefs[] = {
        {lc::formats::R8, PixelFormat::kGrey},
        {lc::formats::YUV420, PixelFormat::kGrey},
        {lc::formats::NV12, PixelFormat::kGrey},
        {lc::formats::YUYV, PixelFormat::kYuyv},
        {lc::formats::MJPEG, PixelFormat::kMjpeg}};
    const std::vector<lc::PixelFormat> offered = sc.formats().pixelformats();
    pixel = PixelFormat::kUnknown;
    for (const auto& [lf, pf] : prefs) {
      if (std::find(offered.begin(), offered.end(), lf) != offered.end()) {
        sc.pixelFormat = lf;
        pixel = pf;
        break;
      }
    }
    if (pixel == PixelFormat::kUnknown) {
      return fail(ErrorCode::kUnavailable, "libcamera: '{}' offers no gray/YUV/MJPEG format",
                  camera->id());
    }
    const lc::PixelFormat asked = sc.pixelFormat;
    if (config->validate() == lc::CameraConfiguration::Invalid) {
      return fail(ErrorCode::kUnavailable, "libcamera: configuration {} rejected", sc.toString());
    }
    if (sc.pixelFormat != asked) {
      return fail(ErrorCode::kUnavailable, "libcamera: driver replaced {} by {}", asked.toString(),
                  sc.pixelFormat.toString());
    }
    if (camera->configure(config.get()) != 0) {
      return fail(ErrorCode::kIo, "libcamera: configure {} failed", sc.toString());
    }
    stream = sc.stream();
    stride = static_cast<int>(sc.stride);
    allocator = std::make_unique<lc::FrameBufferAllocator>(camera);
    if (allocator->allocate(stream) < 0)
      return fail(ErrorCode::kIo, "libcamera: buffer allocation failed");
    for (const auto& buffer : allocator->buffers(stream)) {
      const lc::FrameBuffer::Plane& p0 = buffer->planes()[0];
      // mmap offsets must be page aligned: map from the page holding plane 0.
      const size_t page = 4096;
      const size_t aligned = (p0.offset / page) * page;
      const size_t length = p0.offset - aligned + p0.length;
      void* base =
          ::mmap(nullptr, length, PROT_READ, MAP_SHARED, p0.fd.get(), static_cast<off_t>(aligned));
      if (base == MAP_FAILED) return fail(ErrorCode::kIo, "libcamera: mmap of a buffer failed");
      maps[buffer.get()] = Mapping{base, length, p0.offset - aligned};
      std::unique_ptr<lc::Request> req = camera->createRequest();
      if (!req || req->addBuffer(stream, buffer.get()) != 0) {
        return fail(ErrorCode::kIo, "libcamera: cannot build a request");
      }
      requests.push_back(std::move(req));
    }
    camera->requestCompleted.connect(this, &Impl::on_complete);
    camera->disconnected.connect(this, &Impl::on_disconnect);

    lc::ControlList start(lc::controls::controls);
    const auto period_us = static_cast<int64_t>(1e6 / options.fps);
    start.set(lc::controls::FrameDurationLimits,
              lc::Span<const int64_t, 2>({period_us, period_us}));
    if (options.exposure_us) {
      start.set(lc::controls::AeEnable, false);
      start.set(lc::controls::ExposureTime, *options.exposure_us);
    }
    if (options.analogue_gain) start.set(lc::controls::AnalogueGain, *options.analogue_gain);
    if (camera->start(&start) != 0) return fail(ErrorCode::kIo, "libcamera: start failed");
    started = true;
    for (auto& r : requests) {
      if (camera->queueRequest(r.get()) != 0)
        return fail(ErrorCode::kIo, "libcamera: queueRequest failed");
    }

    NegotiatedFormat f;
    f.width = static_cast<int>(sc.size.width);
    f.height = static_cast<int>(sc.size.height);
    f.fps = options.fps;  // requested via FrameDurationLimits; libcamera does not echo it
    f.pixel_format = pixel;
    f.fourcc = sc.pixelFormat.toString();
    f.timestamp_source = TimestampSource::kStartOfExposure;
    f.description = fmt::format("libcamera {}: {}", camera->id(), sc.toString());
    if (f.width != options.width || f.height != options.height) {
      f.warning = fmt::format("asked {}x{}, camera gives {}x{}. ", options.width, options.height,
                              f.width, f.height);
    }
    format = f;
    return ok();
  }

  Status open_or_teardown() {
    Status s = open_camera();
    if (!s) teardown();
    return s;
  }

  void mark_lost() {
    teardown();
    lost = true;
    backoff_ms = options.reopen_backoff_initial_ms;
    next_retry_ns = clock->now_ns() + backoff_ms * kNsPerMs;
  }
};

LibcameraSource::LibcameraSource(LibcameraOptions options, const Clock* clock)
    : impl_(std::make_unique<Impl>(std::move(options), clock)) {}

LibcameraSource::~LibcameraSource() {
  close();
}

std::string LibcameraSource::name() const {
  return fmt::format("libcamera:{}",
                     impl_->options.camera.empty() ? std::string("first") : impl_->options.camera);
}

NegotiatedFormat LibcameraSource::format() const {
  return impl_->format;
}

CaptureStats LibcameraSource::stats() const {
  CaptureStats s = impl_->stats;
  s.dropped = impl_->sequencer.dropped();
  s.timestamp_rejects = impl_->sequencer.rejected();
  return s;
}

Status LibcameraSource::open() {
  if (impl_->camera) return ok();
  if (impl_->options.buffer_count < 2 || !(impl_->options.fps > 0.0)) {
    return fail(ErrorCode::kInvalidArgument, "libcamera: need buffer_count >= 2 and fps > 0");
  }
  if (auto s = impl_->open_or_teardown(); !s) return s;
  impl_->opened_once = true;
  impl_->lost = false;
  return ok();
}

void LibcameraSource::close() {
  impl_->teardown();
  impl_->lost = false;
  impl_->opened_once = false;
}

Result<std::optional<Frame>> LibcameraSource::next(int timeout_ms) {
  Impl& d = *impl_;
  if (!d.camera) {
    if (!d.lost) return fail(ErrorCode::kUnavailable, "{}: next() before open()", name());
    if (d.clock->now_ns() < d.next_retry_ns) return std::optional<Frame>{};
    if (auto s = d.open_or_teardown(); !s) {
      d.backoff_ms = std::min(d.backoff_ms * 2, d.options.reopen_backoff_max_ms);
      d.next_retry_ns = d.clock->now_ns() + d.backoff_ms * kNsPerMs;
      return std::optional<Frame>{};
    }
    d.lost = false;
    ++d.stats.reopen_count;
    d.sequencer.on_reopen();
  }
  lc::Request* req = nullptr;
  {
    std::unique_lock lock(d.mutex);
    d.cv.wait_for(lock, std::chrono::milliseconds(std::max(timeout_ms, 0)),
                  [&] { return d.disconnected || !d.done.empty(); });
    if (d.disconnected) {
      lock.unlock();
      d.mark_lost();
      return std::optional<Frame>{};
    }
    if (d.done.empty()) return std::optional<Frame>{};
    req = d.done.front();
    d.done.pop_front();
  }
  lc::FrameBuffer* buffer = req->buffers().begin()->second;
  const lc::FrameMetadata& md = buffer->metadata();
  int64_t t_ns = static_cast<int64_t>(md.timestamp);
  TimestampSource tsrc = TimestampSource::kEndOfFrame;
  if (auto sensor = req->metadata().get(lc::controls::SensorTimestamp)) {
    t_ns = *sensor;
    tsrc = TimestampSource::kStartOfExposure;
  }
  d.format.timestamp_source = tsrc;
  const int64_t now = d.clock->now_ns();
  if ((t_ns > now + kNsPerSec || t_ns < now - kNsPerSec) &&
      d.format.warning.find("clock") == std::string::npos) {
    d.format.warning +=
        "frame stamps are over 1 s from CLOCK_MONOTONIC (boottime after suspend?). ";
  }

  Result<cv::Mat> gray = fail(ErrorCode::kIo, "libcamera: frame reported as failed");
  if (md.status == lc::FrameMetadata::FrameSuccess) {
    const Impl::Mapping& m = d.maps.at(buffer);
    const auto* base = static_cast<const uint8_t*>(m.base) + m.offset;
    const std::span<const uint8_t> plane(base, m.length - m.offset);
    switch (d.pixel) {
      case PixelFormat::kGrey:
        gray = grey_to_gray(plane, d.format.width, d.format.height, d.stride);
        break;
      case PixelFormat::kYuyv:
        gray = yuyv_to_gray(plane, d.format.width, d.format.height, d.stride);
        break;
      case PixelFormat::kMjpeg: {
        const size_t used = md.planes().empty() ? plane.size() : md.planes()[0].bytesused;
        gray = d.jpeg.decode(plane.first(std::min(used, plane.size())), d.format.width,
                             d.format.height);
        break;
      }
      case PixelFormat::kUnknown:
        break;
    }
  }
  const FrameSequencer::Verdict v = d.sequencer.observe(md.sequence, t_ns);
  // Pixels are copied: the request goes straight back with the same buffer.
  req->reuse(lc::Request::ReuseBuffers);
  if (d.camera->queueRequest(req) != 0) {
    d.mark_lost();
  }
  if (!gray) {
    ++d.stats.decode_errors;
    return std::optional<Frame>{};
  }
  if (!v.accept) return std::optional<Frame>{};
  ++d.stats.frames;
  Frame f;
  f.t_exposure_ns = t_ns;
  f.seq = v.seq;
  f.camera_id = d.options.camera_id;
  f.gray = std::move(*gray);
  return std::optional<Frame>(std::move(f));
}

}  // namespace vn::capture
