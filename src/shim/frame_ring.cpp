#include "shim/frame_ring.hpp"

#include <fcntl.h>
#include <sched.h>
#include <sys/mman.h>
#include <sys/stat.h>
#include <unistd.h>

#include <atomic>
#include <cerrno>
#include <cstring>
#include <utility>

// Seqlock memory model (Boehm, "Can seqlocks get along with programming language memory
// models?", 2012): every shared word — headers and pixels — is accessed through std::atomic_ref,
// relaxed, so there is no data race in the C++ sense and ThreadSanitizer sees none; ordering comes
// from release/acquire fences around the payload. TSan does not model standalone fences (GCC
// warns with -Wtsan), but with every access atomic it cannot report a false race either; the
// torn-frame stress test checks the ordering functionally.
#if defined(__SANITIZE_THREAD__)
#pragma GCC diagnostic ignored "-Wtsan"
#endif

namespace vn::shim {
namespace {

constexpr uint32_t kMagic = 0x564e5247;  // "VNRG"
constexpr uint32_t kLayoutVersion = 1;
constexpr std::size_t kHeaderBytes = 64;
constexpr std::size_t kSlotHeaderBytes = 64;
constexpr int kMaxReadAttempts = 256;

// Ring header offsets.
constexpr std::size_t kOffMagic = 0;
constexpr std::size_t kOffVersion = 4;
constexpr std::size_t kOffSlotCount = 8;
constexpr std::size_t kOffSlotSize = 12;
constexpr std::size_t kOffPublished = 16;  // u64: newest seq + 1
// Slot header offsets.
constexpr std::size_t kOffLock = 0;  // u64 seqlock: odd while writing, 0 = never written
constexpr std::size_t kOffSeq = 8;
constexpr std::size_t kOffWidth = 16;
constexpr std::size_t kOffHeight = 20;
constexpr std::size_t kOffStride = 24;
constexpr std::size_t kOffFormat = 28;
constexpr std::size_t kOffTs = 32;
constexpr std::size_t kOffPayload = 40;

constexpr std::size_t align_up(std::size_t n, std::size_t a) {
  return (n + a - 1) / a * a;
}
std::size_t slot_stride(uint32_t slot_size) {
  return align_up(kSlotHeaderBytes + align_up(slot_size, 8), 64);
}

template <class T>
std::atomic_ref<T> at(uint8_t* base, std::size_t off) {
  return std::atomic_ref<T>(*reinterpret_cast<T*>(base + off));
}

std::string errno_text(int err) {
  char buf[128];
  return strerror_r(err, buf, sizeof buf);
}

}  // namespace

std::size_t ring_bytes(uint32_t slot_count, uint32_t slot_size) {
  return kHeaderBytes + static_cast<std::size_t>(slot_count) * slot_stride(slot_size);
}

ShmMapping::ShmMapping(ShmMapping&& other) noexcept
    : data_(std::exchange(other.data_, nullptr)),
      size_(std::exchange(other.size_, 0)),
      unlink_name_(std::move(other.unlink_name_)) {
  other.unlink_name_.clear();
}
ShmMapping& ShmMapping::operator=(ShmMapping&& other) noexcept {
  if (this != &other) {
    this->~ShmMapping();
    data_ = std::exchange(other.data_, nullptr);
    size_ = std::exchange(other.size_, 0);
    unlink_name_ = std::move(other.unlink_name_);
    other.unlink_name_.clear();
  }
  return *this;
}
ShmMapping::~ShmMapping() {
  if (data_ != nullptr) ::munmap(data_, size_);
  if (!unlink_name_.empty()) ::shm_unlink(unlink_name_.c_str());
  data_ = nullptr;
  unlink_name_.clear();
}

Result<ShmMapping> ShmMapping::create(const std::string& name, std::size_t size) {
  const int fd = ::shm_open(name.c_str(), O_CREAT | O_EXCL | O_RDWR | O_CLOEXEC, 0600);
  if (fd < 0) return fail(ErrorCode::kIo, "shm_open {}: {}", name, errno_text(errno));
  ShmMapping m;
  m.unlink_name_ = name;
  if (::ftruncate(fd, static_cast<off_t>(size)) != 0) {
    const int err = errno;
    ::close(fd);
    return fail(ErrorCode::kIo, "ftruncate {} to {} bytes: {}", name, size, errno_text(err));
  }
  void* p = ::mmap(nullptr, size, PROT_READ | PROT_WRITE, MAP_SHARED, fd, 0);
  const int err = errno;
  ::close(fd);
  if (p == MAP_FAILED) return fail(ErrorCode::kIo, "mmap {}: {}", name, errno_text(err));
  m.data_ = static_cast<uint8_t*>(p);
  m.size_ = size;
  return m;
}

Result<ShmMapping> ShmMapping::open_readonly(const std::string& name) {
  const int fd = ::shm_open(name.c_str(), O_RDONLY | O_CLOEXEC, 0);
  if (fd < 0) return fail(ErrorCode::kNotFound, "shm_open {}: {}", name, errno_text(errno));
  struct stat st {};
  if (::fstat(fd, &st) != 0 || st.st_size < static_cast<off_t>(kHeaderBytes)) {
    ::close(fd);
    return fail(ErrorCode::kInvalidArgument, "shm {}: too small to be a frame ring", name);
  }
  const auto size = static_cast<std::size_t>(st.st_size);
  void* p = ::mmap(nullptr, size, PROT_READ, MAP_SHARED, fd, 0);
  const int err = errno;
  ::close(fd);
  if (p == MAP_FAILED) return fail(ErrorCode::kIo, "mmap {}: {}", name, errno_text(err));
  ShmMapping m;
  m.data_ = static_cast<uint8_t*>(p);
  m.size_ = size;
  return m;
}

Result<FrameRingWriter> FrameRingWriter::create(const std::string& name, uint32_t slot_count,
                                                uint32_t slot_size) {
  if (slot_count < 2 || slot_count > 64) {
    return fail(ErrorCode::kInvalidArgument, "ring slot_count: must be in [2, 64], got {}",
                slot_count);
  }
  if (slot_size == 0 || slot_size > 64u * 1024u * 1024u) {
    return fail(ErrorCode::kInvalidArgument, "ring slot_size: must be in [1, 64 MiB], got {}",
                slot_size);
  }
  auto map = ShmMapping::create(name, ring_bytes(slot_count, slot_size));
  if (!map) return tl::unexpected(map.error());
  FrameRingWriter w;
  uint8_t* base = map->data();
  at<uint32_t>(base, kOffVersion).store(kLayoutVersion, std::memory_order_relaxed);
  at<uint32_t>(base, kOffSlotCount).store(slot_count, std::memory_order_relaxed);
  at<uint32_t>(base, kOffSlotSize).store(slot_size, std::memory_order_relaxed);
  at<uint64_t>(base, kOffPublished).store(0, std::memory_order_relaxed);
  // The magic goes last: a reader that sees it sees a complete header.
  at<uint32_t>(base, kOffMagic).store(kMagic, std::memory_order_release);
  w.map_ = std::move(*map);
  w.name_ = name;
  w.slot_count_ = slot_count;
  w.slot_size_ = slot_size;
  return w;
}

Result<RingFrameInfo> FrameRingWriter::write(uint32_t width, uint32_t height, uint32_t stride,
                                             PixelFormat format, int64_t ts_ns,
                                             std::span<const uint8_t> pixels) {
  if (pixels.size() > slot_size_) {
    return fail(ErrorCode::kOutOfRange, "ring write: {} byte frame exceeds the {} byte slot",
                pixels.size(), slot_size_);
  }
  const std::size_t min_stride = format == PixelFormat::kRgb8 ? std::size_t{width} * 3 : width;
  const std::size_t rows = format == PixelFormat::kNv12 ? std::size_t{height} * 3 / 2 : height;
  if (stride < min_stride || std::size_t{stride} * rows != pixels.size()) {
    return fail(ErrorCode::kInvalidArgument,
                "ring write: {}x{} stride {} format {} does not match {} pixel bytes", width,
                height, stride, static_cast<uint32_t>(format), pixels.size());
  }
  const uint64_t seq = next_seq_++;
  const auto slot = static_cast<uint32_t>(seq % slot_count_);
  uint8_t* s = map_.data() + kHeaderBytes + slot * slot_stride(slot_size_);
  auto lock = at<uint64_t>(s, kOffLock);
  const uint64_t v = lock.load(std::memory_order_relaxed);
  lock.store(v + 1, std::memory_order_relaxed);
  std::atomic_thread_fence(std::memory_order_release);  // odd marker before any payload store

  at<uint64_t>(s, kOffSeq).store(seq, std::memory_order_relaxed);
  at<uint32_t>(s, kOffWidth).store(width, std::memory_order_relaxed);
  at<uint32_t>(s, kOffHeight).store(height, std::memory_order_relaxed);
  at<uint32_t>(s, kOffStride).store(stride, std::memory_order_relaxed);
  at<uint32_t>(s, kOffFormat).store(static_cast<uint32_t>(format), std::memory_order_relaxed);
  at<int64_t>(s, kOffTs).store(ts_ns, std::memory_order_relaxed);
  at<uint32_t>(s, kOffPayload)
      .store(static_cast<uint32_t>(pixels.size()), std::memory_order_relaxed);
  auto* words = reinterpret_cast<uint64_t*>(s + kSlotHeaderBytes);
  const std::size_t full = pixels.size() / 8;
  for (std::size_t i = 0; i < full; ++i) {
    uint64_t w = 0;
    std::memcpy(&w, pixels.data() + i * 8, 8);
    std::atomic_ref<uint64_t>(words[i]).store(w, std::memory_order_relaxed);
  }
  if (const std::size_t rest = pixels.size() % 8; rest != 0) {
    uint64_t w = 0;
    std::memcpy(&w, pixels.data() + full * 8, rest);
    std::atomic_ref<uint64_t>(words[full]).store(w, std::memory_order_relaxed);
  }
  lock.store(v + 2, std::memory_order_release);
  at<uint64_t>(map_.data(), kOffPublished).store(seq + 1, std::memory_order_release);
  return RingFrameInfo{seq,    slot,   width, height,
                       stride, format, ts_ns, static_cast<uint32_t>(pixels.size())};
}

Result<FrameRingReader> FrameRingReader::open(const std::string& name, uint32_t slot_count,
                                              uint32_t slot_size) {
  auto map = ShmMapping::open_readonly(name);
  if (!map) return tl::unexpected(map.error());
  uint8_t* base = map->data();
  if (at<uint32_t>(base, kOffMagic).load(std::memory_order_acquire) != kMagic) {
    return fail(ErrorCode::kInvalidArgument, "shm {}: not a vision-nav frame ring (bad magic)",
                name);
  }
  const uint32_t version = at<uint32_t>(base, kOffVersion).load(std::memory_order_relaxed);
  const uint32_t count = at<uint32_t>(base, kOffSlotCount).load(std::memory_order_relaxed);
  const uint32_t size = at<uint32_t>(base, kOffSlotSize).load(std::memory_order_relaxed);
  if (version != kLayoutVersion) {
    return fail(ErrorCode::kInvalidArgument, "shm {}: ring layout version {} (expected {})", name,
                version, kLayoutVersion);
  }
  if (count != slot_count || size != slot_size) {
    return fail(ErrorCode::kInvalidArgument,
                "shm {}: ring has {} slots of {} bytes, command line said {} of {}", name, count,
                size, slot_count, slot_size);
  }
  if (map->size() < ring_bytes(count, size)) {
    return fail(ErrorCode::kInvalidArgument, "shm {}: {} bytes, shape needs {}", name, map->size(),
                ring_bytes(count, size));
  }
  FrameRingReader r;
  r.map_ = std::move(*map);
  r.slot_count_ = count;
  r.slot_size_ = size;
  return r;
}

uint64_t FrameRingReader::published() const {
  return at<uint64_t>(map_.data(), kOffPublished).load(std::memory_order_acquire);
}

Result<RingFrameInfo> FrameRingReader::read_slot(uint32_t slot, uint64_t seq,
                                                 std::vector<uint8_t>& pixels) const {
  if (slot >= slot_count_) {
    return fail(ErrorCode::kOutOfRange, "ring read: slot {} out of [0, {})", slot, slot_count_);
  }
  uint8_t* s = map_.data() + kHeaderBytes + slot * slot_stride(slot_size_);
  auto lock = at<uint64_t>(s, kOffLock);
  const auto* words = reinterpret_cast<uint64_t*>(s + kSlotHeaderBytes);
  for (int attempt = 0; attempt < kMaxReadAttempts; ++attempt) {
    const uint64_t v1 = lock.load(std::memory_order_acquire);
    if (v1 == 0) return fail(ErrorCode::kNotFound, "ring read: slot {} never written", slot);
    if ((v1 & 1u) != 0) {
      sched_yield();  // writer mid-copy
      continue;
    }
    RingFrameInfo info;
    info.slot = slot;
    info.seq = at<uint64_t>(s, kOffSeq).load(std::memory_order_relaxed);
    info.width = at<uint32_t>(s, kOffWidth).load(std::memory_order_relaxed);
    info.height = at<uint32_t>(s, kOffHeight).load(std::memory_order_relaxed);
    info.stride = at<uint32_t>(s, kOffStride).load(std::memory_order_relaxed);
    info.format =
        static_cast<PixelFormat>(at<uint32_t>(s, kOffFormat).load(std::memory_order_relaxed));
    info.ts_ns = at<int64_t>(s, kOffTs).load(std::memory_order_relaxed);
    info.payload_size = at<uint32_t>(s, kOffPayload).load(std::memory_order_relaxed);
    const bool wanted = info.seq == seq && info.payload_size <= slot_size_;
    if (wanted) {
      pixels.resize(info.payload_size);
      const std::size_t full = info.payload_size / 8;
      for (std::size_t i = 0; i < full; ++i) {
        const uint64_t w = std::atomic_ref<uint64_t>(const_cast<uint64_t&>(words[i]))
                               .load(std::memory_order_relaxed);
        std::memcpy(pixels.data() + i * 8, &w, 8);
      }
      if (const std::size_t rest = info.payload_size % 8; rest != 0) {
        const uint64_t w = std::atomic_ref<uint64_t>(const_cast<uint64_t&>(words[full]))
                               .load(std::memory_order_relaxed);
        std::memcpy(pixels.data() + full * 8, &w, rest);
      }
    }
    std::atomic_thread_fence(std::memory_order_acquire);  // payload loads before the re-check
    const uint64_t v2 = lock.load(std::memory_order_relaxed);
    if (v1 != v2) continue;  // overwritten while copying: discard and retry
    if (!wanted) {
      return fail(ErrorCode::kNotFound, "ring read: slot {} holds seq {}, not {} (reader lapped)",
                  slot, info.seq, seq);
    }
    return info;
  }
  return fail(ErrorCode::kUnavailable, "ring read: slot {} busy for {} attempts", slot,
              kMaxReadAttempts);
}

Result<std::optional<RingFrameInfo>> FrameRingReader::read_latest(
    uint64_t min_seq, std::vector<uint8_t>& pixels) const {
  for (int attempt = 0; attempt < kMaxReadAttempts; ++attempt) {
    const uint64_t pub = published();
    if (pub == 0 || pub - 1 < min_seq) return std::optional<RingFrameInfo>{};
    const uint64_t seq = pub - 1;
    auto r = read_slot(static_cast<uint32_t>(seq % slot_count_), seq, pixels);
    if (r) return std::optional<RingFrameInfo>(*r);
    if (r.error().code != ErrorCode::kNotFound) return tl::unexpected(r.error());
    // Lapped between reading `published` and the slot: a newer frame exists; take it.
  }
  return fail(ErrorCode::kUnavailable, "ring read_latest: writer too fast for {} attempts",
              kMaxReadAttempts);
}

}  // namespace vn::shim
