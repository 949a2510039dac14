#pragma once
// A fake V4L2 capture node behind the V4l2Device seam: formats and sizes, S_FMT adjustment,
// frame intervals, controls, the mmap buffer queue (REQBUFS/QUERYBUF/QBUF/DQBUF/STREAMON),
// driver sequence numbers (frames with no queued buffer are lost, as in a real driver) and an
// unplug/replug. Tests keep a shared_ptr<FakeCamera> to drive it while the source owns the seam.

#include <linux/videodev2.h>
#include <poll.h>

#include <algorithm>
#include <cerrno>
#include <cstring>
#include <deque>
#include <map>
#include <memory>
#include <string>
#include <utility>
#include <vector>

#include "capture/v4l2_device.hpp"

namespace vn::capture::testing {

struct FakeFormat {
  uint32_t fourcc{V4L2_PIX_FMT_YUYV};
  std::vector<std::pair<int, int>> sizes{{640, 480}};
};

struct FakeControl {
  int32_t minimum{0};
  int32_t maximum{100};
  int32_t value{0};
  uint32_t flags{0};
};

class FakeCamera {
 public:
  std::string path{"/dev/video0"};
  std::vector<FakeFormat> formats{FakeFormat{}};
  std::vector<double> rates{30.0};
  uint32_t max_buffers{8};
  int row_padding{0};  // bytes added to each row's bytesperline (raw formats)
  uint32_t timestamp_flags{V4L2_BUF_FLAG_TIMESTAMP_MONOTONIC | V4L2_BUF_FLAG_TSTAMP_SRC_SOE};
  std::map<uint32_t, FakeControl> controls{
      {V4L2_CID_EXPOSURE_AUTO, {0, 3, 3, 0}},
      {V4L2_CID_EXPOSURE_ABSOLUTE, {1, 5000, 100, 0}},
      {V4L2_CID_GAIN, {0, 255, 32, 0}},
  };

  // --- state the tests inspect ---
  bool plugged{true};
  int open_fds{0};
  int mapped{0};
  bool streaming{false};
  int opens{0};
  uint32_t fmt_fourcc{0};
  int fmt_w{0}, fmt_h{0};
  uint32_t bytesperline{0};
  double rate{30.0};
  uint32_t driver_seq{0};
  uint64_t lost_no_buffer{0};

  struct Buf {
    std::vector<uint8_t> mem;
    bool queued{false};
    uint32_t bytesused{0};
    uint32_t sequence{0};
    uint32_t flags{0};
    timeval ts{};
  };
  std::vector<Buf> bufs;
  std::deque<uint32_t> queued;  // driver's incoming queue (to fill)
  std::deque<uint32_t> done;    // filled, waiting for DQBUF

  /// The camera captures one frame: copied into the oldest queued buffer, or lost if none.
  /// `extra_flags` may carry V4L2_BUF_FLAG_ERROR. Returns false when it was lost.
  bool produce(const std::vector<uint8_t>& payload, int64_t t_ns, uint32_t extra_flags = 0) {
    const uint32_t seq = driver_seq++;
    if (!plugged || !streaming || queued.empty()) {
      ++lost_no_buffer;
      return false;
    }
    const uint32_t i = queued.front();
    queued.pop_front();
    Buf& b = bufs[i];
    const size_t n = std::min(payload.size(), b.mem.size());
    std::copy_n(payload.begin(), n, b.mem.begin());
    b.bytesused = static_cast<uint32_t>(n);
    b.sequence = seq;
    b.flags = timestamp_flags | extra_flags | V4L2_BUF_FLAG_DONE;
    b.ts.tv_sec = static_cast<time_t>(t_ns / 1'000'000'000);
    b.ts.tv_usec = static_cast<suseconds_t>((t_ns % 1'000'000'000) / 1000);
    b.queued = false;
    done.push_back(i);
    return true;
  }

  /// The cable is pulled: every call on an open fd fails with ENODEV, open() with ENOENT.
  void unplug() { plugged = false; }
  /// The camera is back as a fresh device (queue, formats and counters reset).
  void replug() {
    plugged = true;
    streaming = false;
    queued.clear();
    done.clear();
    bufs.clear();  // the source unmapped everything when it saw the unplug
    driver_seq = 0;
  }

  [[nodiscard]] uint32_t size_image() const {
    if (fmt_fourcc == V4L2_PIX_FMT_MJPEG) return static_cast<uint32_t>(fmt_w * fmt_h * 2);
    return bytesperline * static_cast<uint32_t>(fmt_h);
  }

  int ioctl(unsigned long request, void* arg) {
    if (!plugged) return -ENODEV;
    switch (request) {
      case VIDIOC_QUERYCAP: {
        auto* c = static_cast<v4l2_capability*>(arg);
        *c = {};
        std::strncpy(reinterpret_cast<char*>(c->driver), "fakecam", sizeof c->driver - 1);
        std::strncpy(reinterpret_cast<char*>(c->card), "Fake Camera", sizeof c->card - 1);
        std::strncpy(reinterpret_cast<char*>(c->bus_info), "fake:0", sizeof c->bus_info - 1);
        c->device_caps = V4L2_CAP_VIDEO_CAPTURE | V4L2_CAP_STREAMING;
        c->capabilities = c->device_caps | V4L2_CAP_DEVICE_CAPS;
        return 0;
      }
      case VIDIOC_ENUM_FMT: {
        auto* d = static_cast<v4l2_fmtdesc*>(arg);
        if (d->type != V4L2_BUF_TYPE_VIDEO_CAPTURE || d->index >= formats.size()) return -EINVAL;
        d->pixelformat = formats[d->index].fourcc;
        return 0;
      }
      case VIDIOC_S_FMT: {
        if (streaming || !bufs.empty()) return -EBUSY;
        auto* f = static_cast<v4l2_format*>(arg);
        if (f->type != V4L2_BUF_TYPE_VIDEO_CAPTURE) return -EINVAL;
        const FakeFormat* chosen = &formats.front();
        for (const FakeFormat& ff : formats) {
          if (ff.fourcc == f->fmt.pix.pixelformat) chosen = &ff;
        }
        // Nearest supported size, like real drivers do.
        auto best = chosen->sizes.front();
        long best_d = -1;
        for (auto s : chosen->sizes) {
          const long d = std::labs(s.first - static_cast<long>(f->fmt.pix.width)) +
                         std::labs(s.second - static_cast<long>(f->fmt.pix.height));
          if (best_d < 0 || d < best_d) {
            best_d = d;
            best = s;
          }
        }
        fmt_fourcc = chosen->fourcc;
        fmt_w = best.first;
        fmt_h = best.second;
        const int bpp = fmt_fourcc == V4L2_PIX_FMT_YUYV ? 2 : 1;
        bytesperline =
            fmt_fourcc == V4L2_PIX_FMT_MJPEG ? 0 : static_cast<uint32_t>(fmt_w * bpp + row_padding);
        f->fmt.pix.pixelformat = fmt_fourcc;
        f->fmt.pix.width = static_cast<uint32_t>(fmt_w);
        f->fmt.pix.height = static_cast<uint32_t>(fmt_h);
        f->fmt.pix.bytesperline = bytesperline;
        f->fmt.pix.sizeimage = size_image();
        f->fmt.pix.field = V4L2_FIELD_NONE;
        return 0;
      }
      case VIDIOC_G_PARM: {
        auto* p = static_cast<v4l2_streamparm*>(arg);
        p->parm.capture.capability = V4L2_CAP_TIMEPERFRAME;
        p->parm.capture.timeperframe.numerator = 1000;
        p->parm.capture.timeperframe.denominator = static_cast<uint32_t>(rate * 1000.0 + 0.5);
        return 0;
      }
      case VIDIOC_S_PARM: {
        auto* p = static_cast<v4l2_streamparm*>(arg);
        const auto& tpf = p->parm.capture.timeperframe;
        if (tpf.numerator == 0) return -EINVAL;
        const double want = static_cast<double>(tpf.denominator) / tpf.numerator;
        double best = rates.front();
        for (double r : rates) {
          if (std::abs(r - want) < std::abs(best - want)) best = r;
        }
        rate = best;
        return ioctl(VIDIOC_G_PARM, arg);
      }
      case VIDIOC_QUERYCTRL: {
        auto* q = static_cast<v4l2_queryctrl*>(arg);
        auto it = controls.find(q->id);
        if (it == controls.end()) return -EINVAL;
        q->type = V4L2_CTRL_TYPE_INTEGER;
        q->minimum = it->second.minimum;
        q->maximum = it->second.maximum;
        q->flags = it->second.flags;
        std::snprintf(reinterpret_cast<char*>(q->name), sizeof q->name, "ctrl%08x", q->id);
        return 0;
      }
      case VIDIOC_S_CTRL: {
        auto* c = static_cast<v4l2_control*>(arg);
        auto it = controls.find(c->id);
        if (it == controls.end()) return -EINVAL;
        if (c->value < it->second.minimum || c->value > it->second.maximum) return -ERANGE;
        it->second.value = c->value;
        return 0;
      }
      case VIDIOC_G_CTRL: {
        auto* c = static_cast<v4l2_control*>(arg);
        auto it = controls.find(c->id);
        if (it == controls.end()) return -EINVAL;
        c->value = it->second.value;
        return 0;
      }
      case VIDIOC_REQBUFS: {
        auto* r = static_cast<v4l2_requestbuffers*>(arg);
        if (r->memory != V4L2_MEMORY_MMAP) return -EINVAL;
        if (streaming) return -EBUSY;
        if (r->count == 0) {
          if (mapped > 0) return -EBUSY;
          bufs.clear();
          queued.clear();
          done.clear();
          return 0;
        }
        if (!bufs.empty()) return -EBUSY;
        r->count = std::min(r->count, max_buffers);
        bufs.assign(r->count, Buf{});
        for (Buf& b : bufs) b.mem.assign(size_image(), 0);
        return 0;
      }
      case VIDIOC_QUERYBUF: {
        auto* b = static_cast<v4l2_buffer*>(arg);
        if (b->index >= bufs.size()) return -EINVAL;
        b->length = static_cast<uint32_t>(bufs[b->index].mem.size());
        b->m.offset = b->index * 0x100000u;
        return 0;
      }
      case VIDIOC_QBUF: {
        auto* b = static_cast<v4l2_buffer*>(arg);
        if (b->index >= bufs.size() || bufs[b->index].queued) return -EINVAL;
        if (std::find(done.begin(), done.end(), b->index) != done.end()) return -EINVAL;
        bufs[b->index].queued = true;
        queued.push_back(b->index);
        return 0;
      }
      case VIDIOC_DQBUF: {
        auto* b = static_cast<v4l2_buffer*>(arg);
        if (!streaming) return -EINVAL;
        if (done.empty()) return -EAGAIN;
        const uint32_t i = done.front();
        done.pop_front();
        const Buf& d = bufs[i];
        b->index = i;
        b->bytesused = d.bytesused;
        b->sequence = d.sequence;
        b->flags = d.flags;
        b->timestamp = d.ts;
        b->length = static_cast<uint32_t>(d.mem.size());
        return 0;
      }
      case VIDIOC_STREAMON:
        if (bufs.empty()) return -EINVAL;
        streaming = true;
        return 0;
      case VIDIOC_STREAMOFF:
        streaming = false;
        // Like the kernel: all buffers return to the application, dequeued.
        queued.clear();
        done.clear();
        for (Buf& b : bufs) b.queued = false;
        return 0;
      default:
        return -ENOTTY;
    }
  }
};

/// The seam the source owns; forwards to the shared FakeCamera.
class FakeV4l2Device final : public V4l2Device {
 public:
  explicit FakeV4l2Device(std::shared_ptr<FakeCamera> cam) : cam_(std::move(cam)) {}
  int open(const std::string& path) override {
    if (!cam_->plugged || path != cam_->path) return -ENOENT;
    ++cam_->open_fds;
    ++cam_->opens;
    return 100 + cam_->opens;
  }
  int close(int /*fd*/) override {
    --cam_->open_fds;
    if (cam_->open_fds == 0 && cam_->plugged) {
      // Last close releases the queue, as the kernel does.
      cam_->streaming = false;
      if (cam_->mapped == 0) cam_->bufs.clear();
    }
    return 0;
  }
  int ioctl(int /*fd*/, unsigned long request, void* arg) override {
    return cam_->ioctl(request, arg);
  }
  void* mmap(int /*fd*/, size_t length, int64_t offset, int* error) override {
    if (!cam_->plugged) {
      *error = -ENODEV;
      return nullptr;
    }
    const auto i = static_cast<size_t>(offset / 0x100000);
    if (i >= cam_->bufs.size() || cam_->bufs[i].mem.size() != length) {
      *error = -EINVAL;
      return nullptr;
    }
    ++cam_->mapped;
    return cam_->bufs[i].mem.data();
  }
  int munmap(void* /*address*/, size_t /*length*/) override {
    --cam_->mapped;
    return 0;
  }
  int poll(int /*fd*/, int /*timeout_ms*/) override {
    if (!cam_->plugged) return POLLERR | POLLHUP;
    return cam_->done.empty() ? 0 : POLLIN;
  }

 private:
  std::shared_ptr<FakeCamera> cam_;
};

}  // namespace vn::capture::testing
