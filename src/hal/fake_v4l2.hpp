#pragma once
// A fake V4L2 node model behind the V4l2Device seam (hal/v4l2.hpp), shared by the capture and
// autodetect tests: identity (QUERYCAP), formats and sizes, S_FMT adjustment, frame intervals,
// controls, the mmap buffer queue (REQBUFS/QUERYBUF/QBUF/DQBUF/STREAMON), driver sequence numbers
// (frames with no queued buffer are lost, as in a real driver) and an unplug/replug. Tests keep
// a shared_ptr<FakeCamera> to drive it while the code under test owns the seam.

#include <linux/videodev2.h>
#include <sys/time.h>

#include <cstdint>
#include <deque>
#include <map>
#include <memory>
#include <string>
#include <utility>
#include <vector>

#include "hal/v4l2.hpp"

namespace vn::hal {

/// One capture format the fake offers, with its frame sizes.
struct FakeFormat {
  uint32_t fourcc{V4L2_PIX_FMT_YUYV};                  ///< V4L2_PIX_FMT_*
  std::vector<std::pair<int, int>> sizes{{640, 480}};  ///< width, height [px]
};

/// One integer control of the fake.
struct FakeControl {
  int32_t minimum{0};    ///< range start
  int32_t maximum{100};  ///< range end
  int32_t value{0};      ///< current value
  uint32_t flags{0};     ///< V4L2_CTRL_FLAG_*
};

/// The device model: public fields are the configuration and the state tests inspect.
class FakeCamera {
 public:
  // --- identity and configuration ---
  std::string path{"/dev/video0"};                                    ///< what open() must be given
  std::string driver{"fakecam"};                                      ///< QUERYCAP driver
  std::string card{"Fake Camera"};                                    ///< QUERYCAP card
  std::string bus_info{"fake:0"};                                     ///< QUERYCAP bus_info
  uint32_t device_caps{V4L2_CAP_VIDEO_CAPTURE | V4L2_CAP_STREAMING};  ///< node caps
  std::vector<FakeFormat> formats{FakeFormat{}};                      ///< ENUM_FMT answers
  std::vector<double> rates{30.0};  ///< frame rates S_PARM snaps to [Hz]
  uint32_t max_buffers{8};          ///< REQBUFS cap
  int row_padding{0};               ///< bytes added to each row's bytesperline (raw formats)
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

  /// One mmap buffer.
  struct Buf {
    std::vector<uint8_t> mem;
    bool queued{false};
    uint32_t bytesused{0};
    uint32_t sequence{0};
    uint32_t flags{0};
    timeval ts{};
  };
  std::vector<Buf> bufs;
  std::deque<uint32_t> queued;  ///< driver's incoming queue (to fill)
  std::deque<uint32_t> done;    ///< filled, waiting for DQBUF

  /// The camera captures one frame: copied into the oldest queued buffer, or lost if none.
  /// `extra_flags` may carry V4L2_BUF_FLAG_ERROR. Returns false when it was lost.
  bool produce(const std::vector<uint8_t>& payload, int64_t t_ns, uint32_t extra_flags = 0);
  /// The cable is pulled: every call on an open fd fails with ENODEV, open() with ENOENT.
  void unplug() { plugged = false; }
  /// The camera is back as a fresh device (queue, formats and counters reset).
  void replug();
  /// Bytes of one image in the negotiated format.
  [[nodiscard]] uint32_t size_image() const;
  /// The ioctls the model answers; anything else is -ENOTTY.
  int ioctl(unsigned long request, void* arg);
};

/// The seam the code under test owns; forwards to shared FakeCameras by path (one or several
/// nodes, as autodetect enumerates /dev/video*). Unknown paths fail open() with -ENOENT.
class FakeV4l2Device final : public V4l2Device {
 public:
  FakeV4l2Device() = default;
  /// A device with one node.
  explicit FakeV4l2Device(std::shared_ptr<FakeCamera> cam) { add(std::move(cam)); }
  /// Adds a node (answering at cam->path).
  void add(std::shared_ptr<FakeCamera> cam) { cams_.push_back(std::move(cam)); }
  /// Adds a node at `path` whose QUERYCAP answers `caps` (enumeration tests); returns the model.
  std::shared_ptr<FakeCamera> add_node(const std::string& path, const VideoCaps& caps);

  int open(const std::string& path) override;
  int close(int fd) override;
  int ioctl(int fd, unsigned long request, void* arg) override;
  void* mmap(int fd, size_t length, int64_t offset, int* error) override;
  int munmap(void* address, size_t length) override;
  int poll(int fd, int timeout_ms) override;

 private:
  FakeCamera* by_fd(int fd);
  std::vector<std::shared_ptr<FakeCamera>> cams_;
  std::map<int, FakeCamera*> fds_;
  std::map<const void*, FakeCamera*> maps_;
  int next_fd_{100};
};

}  // namespace vn::hal
