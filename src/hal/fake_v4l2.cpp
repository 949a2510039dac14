#include "hal/fake_v4l2.hpp"

#include <poll.h>

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>

namespace vn::hal {

bool FakeCamera::produce(const std::vector<uint8_t>& payload, int64_t t_ns, uint32_t extra_flags) {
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

void FakeCamera::replug() {
  plugged = true;
  streaming = false;
  queued.clear();
  done.clear();
  bufs.clear();  // the source unmapped everything when it saw the unplug
  driver_seq = 0;
}

uint32_t FakeCamera::size_image() const {
  if (fmt_fourcc == V4L2_PIX_FMT_MJPEG) return static_cast<uint32_t>(fmt_w * fmt_h * 2);
  return bytesperline * static_cast<uint32_t>(fmt_h);
}

int FakeCamera::ioctl(unsigned long request, void* arg) {
  if (!plugged) return -ENODEV;
  switch (request) {
    case VIDIOC_QUERYCAP: {
      auto* c = static_cast<v4l2_capability*>(arg);
      *c = {};
      std::strncpy(reinterpret_cast<char*>(c->driver), driver.c_str(), sizeof c->driver - 1);
      std::strncpy(reinterpret_cast<char*>(c->card), card.c_str(), sizeof c->card - 1);
      std::strncpy(reinterpret_cast<char*>(c->bus_info), bus_info.c_str(), sizeof c->bus_info - 1);
      c->device_caps = device_caps;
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

std::shared_ptr<FakeCamera> FakeV4l2Device::add_node(const std::string& path,
                                                     const VideoCaps& caps) {
  auto cam = std::make_shared<FakeCamera>();
  cam->path = path;
  cam->driver = caps.driver;
  cam->card = caps.card;
  cam->bus_info = caps.bus_info;
  cam->device_caps = caps.capabilities;
  add(cam);
  return cam;
}

FakeCamera* FakeV4l2Device::by_fd(int fd) {
  auto it = fds_.find(fd);
  return it == fds_.end() ? nullptr : it->second;
}

int FakeV4l2Device::open(const std::string& path) {
  for (const auto& cam : cams_) {
    if (cam->path != path) continue;
    if (!cam->plugged) return -ENOENT;
    ++cam->open_fds;
    ++cam->opens;
    const int fd = next_fd_++;
    fds_[fd] = cam.get();
    return fd;
  }
  return -ENOENT;
}

int FakeV4l2Device::close(int fd) {
  FakeCamera* cam = by_fd(fd);
  if (cam == nullptr) return -EBADF;
  fds_.erase(fd);
  --cam->open_fds;
  if (cam->open_fds == 0 && cam->plugged) {
    // Last close releases the queue, as the kernel does.
    cam->streaming = false;
    if (cam->mapped == 0) cam->bufs.clear();
  }
  return 0;
}

int FakeV4l2Device::ioctl(int fd, unsigned long request, void* arg) {
  FakeCamera* cam = by_fd(fd);
  return cam == nullptr ? -EBADF : cam->ioctl(request, arg);
}

void* FakeV4l2Device::mmap(int fd, size_t length, int64_t offset, int* error) {
  FakeCamera* cam = by_fd(fd);
  if (cam == nullptr || !cam->plugged) {
    *error = cam == nullptr ? -EBADF : -ENODEV;
    return nullptr;
  }
  const auto i = static_cast<size_t>(offset / 0x100000);
  if (i >= cam->bufs.size() || cam->bufs[i].mem.size() != length) {
    *error = -EINVAL;
    return nullptr;
  }
  ++cam->mapped;
  void* p = cam->bufs[i].mem.data();
  maps_[p] = cam;
  return p;
}

int FakeV4l2Device::munmap(void* address, size_t /*length*/) {
  auto it = maps_.find(address);
  if (it == maps_.end()) return -EINVAL;
  --it->second->mapped;
  maps_.erase(it);
  return 0;
}

int FakeV4l2Device::poll(int fd, int /*timeout_ms*/) {
  FakeCamera* cam = by_fd(fd);
  if (cam == nullptr) return -EBADF;
  if (!cam->plugged) return POLLERR | POLLHUP;
  return cam->done.empty() ? 0 : POLLIN;
}

}  // namespace vn::hal
